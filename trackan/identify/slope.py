"""The residual load's slope ∂d/∂ω left on the coupled plant (`calibrate_slope`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from trackan.identify._states import logged_states
from trackan.identify.deadtime import _minimum, _moment_grid, _t_half
from trackan.model.drive import DriveParams
from trackan.model.plant import CoupledPlant
from trackan.run import FieldRun

__all__ = ["SlopeFit", "calibrate_slope"]

#: the residual load slopes tried by `calibrate_slope`, as shares of the drives' mean n
SLOPE_SHARES = np.linspace(-0.5, 0.5, 21)


@dataclass(frozen=True)
class SlopeFit:
    """What the log says of the residual load's slope ∂d/∂ω on the plant (`calibrate_slope`).

    Attributes:
        slope: the estimate [V·s/rad] (0 when not determined).
        interval: its 90 % interval [V·s/rad], over what the log leaves possible.
        status: ``"ok"`` or ``"not determined"``.
        notes: how it came out.
    """

    slope: float
    interval: tuple[float, float]
    status: str
    notes: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        return {"slope": self.slope, "slope_lo": self.interval[0], "slope_hi": self.interval[1],
                "status": self.status, "notes": list(self.notes)}


def _interior_minimum(grid: np.ndarray, J: np.ndarray) -> float | None:
    """`_minimum` for a grid with no natural end: a minimum at either end is None."""
    ok = np.isfinite(J)
    if ok.sum() < 3 or int(np.nanargmin(np.where(ok, J, np.nan))) == 0:
        return None
    return _minimum(grid, J)


def calibrate_slope(run: FieldRun, plant: CoupledPlant, *, states: np.ndarray | None = None,
                    segments: int = 8) -> SlopeFit:
    """How much the residual load still moves with the wheel speed on ``plant``: the slope κ
    with ``d = d₀ + κ·ω`` left after the model (the thrust's dependence on slip that the
    fitted curve misses, a drive damping the log does not pin down).

    The replay keeps the residual as a time series, so a controller that drives ω elsewhere
    than the log did meets the same residual — right when κ = 0. A plant with damping n + κ
    has the residual d − κ·ω: the estimate is the κ at which that residual's changes are
    uncorrelated with the command's earlier changes — the moments and instruments of
    `calibrate_lag`, at the plant's dead time — on a grid of `SLOPE_SHARES` of the drives'
    mean n, refined by a parabola; the 90 % interval from the spread over ``segments``
    stretches of the log (a segment whose minimum is off the grid counts at the grid's end).
    κ trades off with the dead time (both move the residual with the command's changes), so it
    is read at the dead time calibrated on the same log; on the independent robot's logs the
    interval is ±0.06–0.18 V·s/rad from AITSM and SMC logs, ±0.2–0.3 from the smoother PID
    ones. The replay's intervals carry it (`trackan.analysis.analyse`); the point plant keeps κ =
    0."""

    X, U = logged_states(run)
    if states is not None:
        X = np.asarray(states, dtype=np.float64)
    nbar = (plant.left.n + plant.right.n) / 2
    grid = SLOPE_SHARES * nbar
    plants = [plant.with_(left=DriveParams(plant.left.m, plant.left.n + float(kap)),
                          right=DriveParams(plant.right.m, plant.right.n + float(kap)))
              if plant.left.n + kap > 0 and plant.right.n + kap > 0 else None for kap in grid]
    g = _moment_grid(X, U, plants, run.dt, segments)
    J = (g.sum(axis=1) ** 2).sum(axis=1)
    off = grid - grid[0]
    est = _interior_minimum(off, J)
    per = []
    for q in range(segments):
        jq = (g[:, q] ** 2).sum(axis=1)
        if np.isfinite(jq).sum() < 3:
            continue
        m = _interior_minimum(off, jq)
        # off the grid: the segment asks for a slope beyond it; it counts at the nearer end
        per.append(float(m) if m is not None else
                   float(off[int(np.nanargmin(np.where(np.isfinite(jq), jq, np.nan)))]))
    note = (f"residual load slope ∂d/∂ω from the moments of `calibrate_lag` over "
            f"{grid[0]:.3g}…{grid[-1]:.3g} V·s/rad; interval from {segments} stretches")
    if est is None or len(per) < max(3, segments // 2):
        return SlopeFit(0.0, (float(grid[0]), float(grid[-1])), "not determined",
                        (note, "the log does not determine it: drawn over the whole grid"))
    half = _t_half(per)
    c = float(est) + float(grid[0])
    lo, hi = max(c - half, float(grid[0])), min(c + half, float(grid[-1]))
    return SlopeFit(c, (lo, hi), "ok", (note,))
