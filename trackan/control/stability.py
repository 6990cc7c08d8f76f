"""Predicted stability of a gain set on a plant at a control period (docs/controllers.md §7).

Checked before any replay, from the exact ZOH coefficients ``a, b`` of the plant; each
controller's own rule lives in its module (``SPEC.stability``): SMC's pole ``a − b·K``, PID's
closed-loop roots, AITSM's reaching pole and terminal interval.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import pandas as pd

from trackan.control._spec import StabilityReport
from trackan.control.registry import spec_of
from trackan.model.drive import DriveParams

__all__ = ["StabilityReport", "predict_stability", "predict_stability_table"]


def predict_stability(gains: Any, plant: DriveParams | None = None, dt: float = 0.01
                      ) -> StabilityReport:
    """Predict the stability of one gain set (see the module docstring)."""
    plant = plant or DriveParams.nominal()
    a, b = plant.zoh(dt)
    return spec_of(gains).stability(gains, a, b, dt)


def predict_stability_table(gains: Sequence[Any], plant: DriveParams | None = None,
                            dt: float = 0.01) -> pd.DataFrame:
    """One row per gain set: ``stable, spectral_radius, band, escape, reason``."""
    rows: list[dict[str, Any]] = []
    for g in gains:
        r = predict_stability(g, plant, dt)
        rows.append({"stable": r.stable, "spectral_radius": r.spectral_radius, "band": r.band,
                     "escape": r.escape, "reason": r.reason})
    return pd.DataFrame(rows, columns=["stable", "spectral_radius", "band", "escape", "reason"])
