"""The paper's drive controllers: gain records with Table 1 defaults, and stability checks."""

from trackan.control.aitsm import TABLE1_ASSUMPTIONS, AITSMGains
from trackan.control.pid import PIDGains
from trackan.control.smc import SMCGains
from trackan.control.stability import (
    StabilityReport,
    predict_stability,
    predict_stability_table,
)

__all__ = [
    "TABLE1_ASSUMPTIONS",
    "AITSMGains",
    "PIDGains",
    "SMCGains",
    "StabilityReport",
    "predict_stability",
    "predict_stability_table",
]
