"""trackan: read tracked-robot field logs, identify the robot, replay drive controllers offline.

The public API, by name (see docs/python.md for the glossary of signals and units). Names are
imported when first used (PEP 562), so ``import trackan`` and the command line start fast;
every subpackage is reachable as an attribute (``trackan.analysis``, ``trackan.report`` …).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from trackan._version import __version__

#: public name → the module that defines it
_EXPORTS: dict[str, str] = {
    "TABLE1_ASSUMPTIONS": "trackan.control",
    "AITSMGains": "trackan.control",
    "ArduPilotWRCGains": "trackan.control",
    "CONTROLLERS": "trackan.control",
    "ControllerSpec": "trackan.control",
    "PIDGains": "trackan.control",
    "SMCGains": "trackan.control",
    "StabilityReport": "trackan.control",
    "predict_stability": "trackan.control",
    "predict_stability_table": "trackan.control",
    "ConfigError": "trackan.errors",
    "FieldRunError": "trackan.errors",
    "IdentificationError": "trackan.errors",
    "LogReadError": "trackan.errors",
    "ModelError": "trackan.errors",
    "OutputError": "trackan.errors",
    "ReplayError": "trackan.errors",
    "SimulationError": "trackan.errors",
    "SoilFitError": "trackan.errors",
    "TrackanError": "trackan.errors",
    "DriveFit": "trackan.identify",
    "SoilFit": "trackan.identify",
    "identify_drive": "trackan.identify",
    "identify_soil": "trackan.identify",
    "open_run": "trackan.io",
    "sniff_format": "trackan.io",
    "Metrics": "trackan.metrics",
    "VerdictThresholds": "trackan.metrics",
    "compute_metrics": "trackan.metrics",
    "improvement": "trackan.metrics",
    "DriveParams": "trackan.model.drive",
    "reconstruct_load": "trackan.model.drive",
    "ReplayResult": "trackan.engine",
    "replay": "trackan.engine",
    "replay_batch": "trackan.engine",
    "FieldRun": "trackan.run",
    "ImportReport": "trackan.run",
    "RunMeta": "trackan.run",
    "SourceReport": "trackan.run",
    "VehicleGeometry": "trackan.run",
    "simulate_field_run": "trackan.analysis.simulate",
    "Analysis": "trackan.analysis.analyse",
    "analyse": "trackan.analysis.analyse",
    "Comparison": "trackan.analysis.compare",
    "compare_runs": "trackan.analysis.compare",
    "sweep": "trackan.analysis.sweep",
    "build_report": "trackan.batch.reports",
    "run_batch": "trackan.batch",
}

#: subpackages and modules reachable as attributes: the parts in the order of the flow, and the
#: modules' earlier top-level names (``trackan.tune`` is `trackan.analysis.sweep`)
_MODULES: dict[str, str] = {
    **{name: f"trackan.{name}" for name in (
        "errors", "run", "metrics", "io", "model", "control", "engine", "identify", "predict",
        "analysis", "report", "batch", "cli")},
    "pipeline": "trackan.analysis.analyse", "tune": "trackan.analysis.sweep",
    "compare": "trackan.analysis.compare", "simulate": "trackan.analysis.simulate",
    "files": "trackan.analysis.files",
}

__all__ = [
    "CONTROLLERS",
    "TABLE1_ASSUMPTIONS",
    "AITSMGains",
    "Analysis",
    "ArduPilotWRCGains",
    "Comparison",
    "ConfigError",
    "ControllerSpec",
    "DriveFit",
    "DriveParams",
    "FieldRun",
    "FieldRunError",
    "IdentificationError",
    "ImportReport",
    "LogReadError",
    "Metrics",
    "ModelError",
    "OutputError",
    "PIDGains",
    "ReplayError",
    "ReplayResult",
    "RunMeta",
    "SMCGains",
    "SimulationError",
    "SoilFit",
    "SoilFitError",
    "SourceReport",
    "StabilityReport",
    "TrackanError",
    "VehicleGeometry",
    "VerdictThresholds",
    "__version__",
    "analyse",
    "build_report",
    "compare_runs",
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
    "run_batch",
    "simulate_field_run",
    "sniff_format",
    "sweep",
]


def __getattr__(name: str) -> Any:
    where = _EXPORTS.get(name)
    if where is not None:
        value = getattr(importlib.import_module(where), name)
        globals()[name] = value
        return value
    if name in _MODULES:
        return importlib.import_module(_MODULES[name])
    raise AttributeError(f"module 'trackan' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*__all__, *_MODULES})


if TYPE_CHECKING:  # pragma: no cover - for type checkers and IDEs only
    from trackan.analysis.analyse import Analysis, analyse
    from trackan.analysis.compare import Comparison, compare_runs
    from trackan.analysis.simulate import simulate_field_run
    from trackan.analysis.sweep import sweep
    from trackan.batch import run_batch
    from trackan.batch.reports import build_report
    from trackan.control import (
        CONTROLLERS,
        TABLE1_ASSUMPTIONS,
        AITSMGains,
        ArduPilotWRCGains,
        ControllerSpec,
        PIDGains,
        SMCGains,
        StabilityReport,
        predict_stability,
        predict_stability_table,
    )
    from trackan.engine import ReplayResult, replay, replay_batch
    from trackan.errors import (
        ConfigError,
        FieldRunError,
        IdentificationError,
        LogReadError,
        ModelError,
        OutputError,
        ReplayError,
        SimulationError,
        SoilFitError,
        TrackanError,
    )
    from trackan.identify import DriveFit, SoilFit, identify_drive, identify_soil
    from trackan.io import open_run, sniff_format
    from trackan.metrics import Metrics, VerdictThresholds, compute_metrics, improvement
    from trackan.model.drive import DriveParams, reconstruct_load
    from trackan.run import FieldRun, ImportReport, RunMeta, SourceReport, VehicleGeometry
