"""Identification from field logs: the drive plant (`identify_drive`, one track per side), the
coupled plant of drives, thrust and body (`identify_coupled`) and the soil (`identify_soil`)."""

from trackan.identify.coupled import CoupledFit, identify_coupled
from trackan.identify.drive import LOAD_MODELS, DriveFit, SideFit, identify_drive
from trackan.identify.sensor import SensorEstimate, estimate_sensor, estimate_sensors, state_filter
from trackan.identify.soil import SoilFit, identify_soil, identify_soil_from_run

__all__ = ["LOAD_MODELS", "CoupledFit", "DriveFit", "SensorEstimate", "SideFit", "SoilFit",
           "estimate_sensor", "estimate_sensors", "identify_coupled", "identify_drive",
           "identify_soil", "identify_soil_from_run", "state_filter"]
