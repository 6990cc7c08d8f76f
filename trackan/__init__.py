"""trackan: read tracked-robot field logs, replay drive controllers offline, simulate field runs.

The public API, by name (see README.md for the glossary of signals and units).
"""

from trackan._version import __version__
from trackan.control import (
    TABLE1_ASSUMPTIONS,
    AITSMGains,
    PIDGains,
    SMCGains,
    StabilityReport,
    predict_stability,
    predict_stability_table,
)
from trackan.errors import (
    ConfigError,
    FieldRunError,
    LogReadError,
    ReplayError,
    TrackanError,
)
from trackan.identify import DriveFit, SoilFit, identify_drive, identify_soil
from trackan.io import open_run, sniff_format
from trackan.metrics import Metrics, VerdictThresholds, compute_metrics, improvement
from trackan.model.drive import DriveParams
from trackan.replay import ReplayResult, reconstruct_load, replay, replay_batch
from trackan.run import FieldRun, ImportReport, RunMeta, SourceReport, VehicleGeometry
from trackan.simulate import simulate_field_run

__all__ = [
    "TABLE1_ASSUMPTIONS",
    "AITSMGains",
    "ConfigError",
    "DriveFit",
    "DriveParams",
    "FieldRun",
    "FieldRunError",
    "ImportReport",
    "LogReadError",
    "Metrics",
    "PIDGains",
    "ReplayError",
    "ReplayResult",
    "RunMeta",
    "SMCGains",
    "SoilFit",
    "SourceReport",
    "StabilityReport",
    "TrackanError",
    "VehicleGeometry",
    "VerdictThresholds",
    "__version__",
    "compute_metrics",
    "identify_drive",
    "identify_soil",
    "improvement",
    "open_run",
    "predict_stability",
    "predict_stability_table",
    "reconstruct_load",
    "replay",
    "replay_batch",
    "simulate_field_run",
    "sniff_format",
]
