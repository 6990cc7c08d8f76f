"""Identification from field logs: the drive plant (`identify_drive`) and the soil
(`identify_soil`)."""

from trackan.identify.drive import LOAD_MODELS, DriveFit, SideFit, identify_drive
from trackan.identify.sensor import SensorEstimate, estimate_sensor, estimate_sensors, state_filter
from trackan.identify.soil import SoilFit, identify_soil, identify_soil_from_run

__all__ = ["LOAD_MODELS", "DriveFit", "SideFit", "SoilFit", "identify_drive", "identify_soil",
           "identify_soil_from_run"]
__all__ += ["SensorEstimate", "estimate_sensor", "estimate_sensors", "state_filter"]
