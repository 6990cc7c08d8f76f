"""The drive controllers and their registry: one module per controller (its gains, plain-Python
step, stability rule, trace columns, block grouping, design rule and ``SPEC``) and
`trackan.control.registry`, whose `CONTROLLERS` is the only place in trackan that maps a name to
a controller. Adding a controller = one module here, one law in `trackan.engine.kernels`, and
one entry in the registry. This front door only re-exports."""

from __future__ import annotations

from trackan.control._spec import BASE_TRACE, ControllerSpec, StabilityReport, Step
from trackan.control.aitsm import TABLE1_ASSUMPTIONS, AITSMGains
from trackan.control.ardupilot_wrc import ArduPilotWRCGains
from trackan.control.pid import PIDGains
from trackan.control.registry import (
    CONTROLLERS,
    coerce_gains,
    design_gains,
    make_step,
    spec,
    spec_of,
)
from trackan.control.smc import SMCGains
from trackan.control.stability import predict_stability, predict_stability_table

__all__ = [
    "BASE_TRACE",
    "CONTROLLERS",
    "TABLE1_ASSUMPTIONS",
    "AITSMGains",
    "ArduPilotWRCGains",
    "ControllerSpec",
    "PIDGains",
    "SMCGains",
    "StabilityReport",
    "Step",
    "coerce_gains",
    "design_gains",
    "make_step",
    "predict_stability",
    "predict_stability_table",
    "spec",
    "spec_of",
]
