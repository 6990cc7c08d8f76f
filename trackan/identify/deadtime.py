"""What a log says about its own controller: which one made it, and the loop's dead time.

Two questions the coupled replay (`trackan.model.plant`) cannot answer from the plant's
identification alone:

* **Which controller made the log** (`detect_logged`). On the coupled plant with the exact
  residual (`trackan.replay`, ``disturbance="exact"``), the controller that made the log
  replays its command sample for sample — to rounding; any other controller, or other gains,
  does not. So among the candidates given (a gains file with every controller's table, say),
  the one whose replayed command matches the logged one to ``tol`` is the logged controller.
  None matches when the log's controller is not among them: said so, not guessed.

* **The loop's effective dead time** (`calibrate_lag`): the share of a control period during
  which the plant still acts on the previous command. It sums the motor's electrical lag, the
  computation and, above all, the measurement: a speed differenced from encoder counts is the
  mean ω over the last period, which to the loop is half a period of dead time. A chattering
  controller's amplitude is set by it: 1 ms of it moves an SMC's RMSE by ~15 %. With a wrong
  dead time the residual of the discrete model keeps part of every command change; the
  estimate is the dead time at which the residual's changes stop following the command's
  earlier changes (a method of moments with the command's changes 3–7 periods back as
  instruments, which the measurement noise in the residual — white, or an encoder's
  differenced counts — cannot reach). Its 90 % interval comes from the spread over stretches of
  the log, widened by the instruments' scale factor where they disagree beyond that spread
  (`_consistency`: the dead time a model needs is then not the same at every frequency the log
  holds — on the independent robot's encoder-count logs an SMC log gives 5.5 ms from the odd
  lags and 7.0 ms from the even ones, each ±0.1 ms).

The detection needs the candidates' gains; the dead time needs only the log. Neither changes
the plant's other parameters.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.stats import t as student_t

from trackan.identify._states import logged_states
from trackan.model.plant import DEFECT_TOL, CoupledPlant, invert_many
from trackan.run import FieldRun

__all__ = ["LagFit", "calibrate_lag", "prior"]

@dataclass(frozen=True)
class LagFit:
    """The calibrated dead time.

    Attributes:
        lag: the estimate [s] (the prior's centre when not determined).
        interval: its 90 % interval [s].
        status: ``"ok"`` or ``"not determined"``.
        controller: the logged controller it was calibrated on.
        grid: the candidate lags [s]; ratio: the sum of squares of the moments at each, per side.
        notes: how it came out.
        states: the states inverted (`lag_states`), for a re-calibration on another plant.
    """

    lag: float
    interval: tuple[float, float]
    status: str
    controller: str | None
    grid: tuple[float, ...] = ()
    ratio: tuple[tuple[float, float], ...] = ()
    notes: tuple[str, ...] = ()
    states: np.ndarray | None = field(default=None, repr=False, compare=False)
    scale: float = 1.0
    spread: float = math.nan

    @property
    def precision(self) -> float:
        """The interval's width before the instruments' scale factor (`_consistency`): how
        precisely the log's stretches agree, the basis for choosing between two estimates."""
        return self.spread if math.isfinite(self.spread) else float(np.ptp(self.interval))

    def to_dict(self) -> dict[str, Any]:
        return {"lag_s": self.lag, "lag_lo_s": self.interval[0], "lag_hi_s": self.interval[1],
                "status": self.status, "controller": self.controller,
                "scale_factor": self.scale, "notes": list(self.notes)}


def prior(dt: float) -> tuple[float, tuple[float, float]]:
    """The dead time when the log cannot say: half a period (a speed differenced per period),
    anywhere in [0, 0.95·dt]."""
    return 0.5 * dt, (0.0, 0.95 * dt)


#: the instruments: the command's changes this many periods before the residual's change.
#: Δd[k] holds the measurements at k−1, k and k+1; the command at k−L was computed from the
#: measurements up to k−L. L ≥ 2 keeps white measurement noise out of the moments, L ≥ 3 also
#: the error of a speed differenced from encoder counts per period (the difference of two
#: quantisation errors: neighbouring samples share one). The previous command change (L = 1)
#: shares the noise of sample k−1 with the residual and took the dead time 1 ms low on such
#: logs. Several lags keep the instruments strong on smooth and chattering commands alike.
IV_LAGS = (3, 4, 5, 6, 7)


def _moments(D: np.ndarray, U: np.ndarray) -> np.ndarray:
    """Σ Δd[k]·Δu[k−L] per side and L of `IV_LAGS` (2·len(IV_LAGS),), over the rows given."""
    out = np.zeros(2 * len(IV_LAGS))
    top = max(IV_LAGS)
    for j in (0, 1):
        dd = np.diff(D[:, j])
        du = np.diff(U[:, j])
        for q, lag in enumerate(IV_LAGS):
            y, z = dd[top:], du[top - lag:du.size - lag]
            ok = np.isfinite(y) & np.isfinite(z)
            out[j * len(IV_LAGS) + q] = float(np.dot(y[ok], z[ok]))
    return out


def _moment_grid(X: np.ndarray, U: np.ndarray, plants: Sequence[CoupledPlant | None],
                 dt: float, segments: int) -> np.ndarray:
    """The moments (`_moments`) of the residual inverted on each plant, per contiguous
    stretch of the log: (len(plants), segments, 2·len(IV_LAGS)); NaN for a plant that is None
    or whose model cannot reproduce the states."""
    bounds = np.linspace(0, X.shape[0], segments + 1).astype(int)
    g = np.full((len(plants), segments, 2 * len(IV_LAGS)), np.nan)
    for i, inv in enumerate(invert_many(X, U, plants, dt)):
        if inv is None:
            continue
        D, defect = inv
        if not defect < DEFECT_TOL:
            continue
        for q in range(segments):
            a, b = bounds[q], bounds[q + 1]
            g[i, q] = _moments(D[a:b], U[a:b])
    return g


def _t_half(values: Sequence[float]) -> float:
    """The 90 % half-width of the mean of ``values`` (Student t, len − 1 degrees of freedom)."""

    k = len(values)
    return float(student_t.ppf(0.95, k - 1)) * float(np.std(values, ddof=1)) / math.sqrt(k)


def _minimum(grid: np.ndarray, J: np.ndarray) -> float | None:
    """The minimum of J over grid, refined by the parabola through its neighbours; at the
    grid's first point, that point (no dead time: the log asks for none beyond what the plant's
    inertia holds); None at the last (more than the period can hold: the model cannot place
    it) or when J is not finite at and around it."""
    ok = np.isfinite(J)
    if ok.sum() < 3:
        return None
    i = int(np.nanargmin(np.where(ok, J, np.nan)))
    if i == 0:
        return float(grid[0])
    if i == len(grid) - 1 or not (ok[i - 1] and ok[i + 1]):
        return None
    y0, y1, y2 = J[i - 1], J[i], J[i + 1]
    h = grid[i + 1] - grid[i]
    curv = y0 - 2 * y1 + y2
    shift = 0.5 * (y0 - y2) / curv if curv > 0 else 0.0
    return float(grid[i] + h * min(max(shift, -0.5), 0.5))


def _consistency(grid: np.ndarray, g: np.ndarray) -> tuple[float, str]:
    """Whether the instruments agree on the dead time (an over-identification check): the
    estimate of each side from its odd and from its even `IV_LAGS` alone, each with the
    standard error of its spread over the log's stretches, and the scale factor
    S = sqrt(χ²/(K − 1)) of those K estimates about their weighted mean (the Particle Data
    Group's rule for averaging measurements that disagree: S > 1 says the errors are larger
    than each claims, by S). A model whose dead time is right at every frequency gives S ≈ 1;
    a model that is not — an encoder speed differenced per period is a period's mean, not a
    dead time, and a chattering log's alternation sees it one way at odd lags and another at
    even ones — gives S > 1, and the interval is widened by S. Groups the log does not determine
    (fewer than half the stretches with a minimum) are left out, and with three or more groups
    S is the smallest over the sets with one group left out that still hold both parities (one
    group alone does not make a disagreement; an odd–even split does). An estimate at no dead
    time is not refined by the parabola, so its error is at least half a grid step. Returns
    (S, the estimates as text); S = 1 with fewer than two groups."""
    ns = len(IV_LAGS)
    segments = g.shape[1]
    step = float(grid[1] - grid[0]) if grid.size > 1 else 0.0
    est, var, par, text = [], [], [], []
    for j, side in enumerate(("L", "R")):
        for parity, name in ((1, "odd"), (0, "even")):
            cols = [j * ns + q for q, lag in enumerate(IV_LAGS) if lag % 2 == parity]
            if not cols:
                continue
            x = _minimum(grid, (g[:, :, cols].sum(axis=1) ** 2).sum(axis=1))
            per = [_minimum(grid, (g[:, q, cols] ** 2).sum(axis=1)) for q in range(segments)]
            found = [v for v in per if v is not None]
            if x is None or len(found) < max(3, segments // 2):
                continue
            # a stretch's estimate is on the grid's parabola: no finer than a tenth of a step;
            # one at no dead time is not refined (the minimum may lie beyond the grid), so its
            # stretches agree on grid[0] to the bit: no finer than half a step
            floor = (0.5 if x == grid[0] else 0.1) * step
            se = max(float(np.std(found, ddof=1)) / math.sqrt(len(found)), floor)
            if not se > 0:
                continue
            est.append(x)
            var.append(se * se)
            par.append(parity)
            text.append(f"{side} {name} {x * 1e3:.2f}±{se * 1e3:.2f} ms")
    if len(est) < 2:
        return 1.0, ", ".join(text)

    def scale(keep: list[int]) -> float:
        w = 1.0 / np.asarray([var[i] for i in keep])
        xs = np.asarray([est[i] for i in keep])
        mean = float(np.sum(w * xs) / np.sum(w))
        return math.sqrt(float(np.sum(w * (xs - mean) ** 2)) / (len(keep) - 1))

    every = list(range(len(est)))
    # one group alone does not make the disagreement: a weak group's flat moments can put its
    # minimum anywhere, with stretches that agree on it (an AITSM log's even lags at 9.0 ms
    # against 0.0–0.5 ms from the three others); the factor is the smallest with one left
    # out, of the sets that still hold both parities (an odd–even split stays visible)
    subsets = [[i for i in every if i != j] for j in every] if len(est) >= 3 else []
    subsets = [k for k in subsets if len({par[i] for i in k}) == 2]
    return min(scale(k) for k in (subsets or [every])), ", ".join(text)


def calibrate_lag(run: FieldRun, plant: CoupledPlant, *, controller: str | None = None,
                  points: int = 20, segments: int = 8, states: np.ndarray | None = None
                  ) -> LagFit:
    """The loop's dead time from the log (module docstring): the dead time at which the
    residual of the discrete model stops following the command.

    A wrong dead time leaves part of each command change in the residual: too little, and the
    residual moves with the command; too much, against it. At the right one the residual's
    changes are uncorrelated with the command's earlier changes (`IV_LAGS` periods back, which
    the measurement noise in the residual cannot reach). The estimate minimises the sum of
    squares of those moments (a method-of-moments fit with several instruments) over a grid of
    dead times in [0, 0.95·dt], refined by a parabola. ``states`` (N, 4) are what is
    inverted: pass `lag_states` (the body's sensors denoised; their noise, amplified by the
    slip stiffness, swamps the moments of a smooth log); default the logged states as they
    are. It needs no controller: ``controller``
    only names the log's in the notes. Its 90 % interval comes from the spread of the same
    estimate over ``segments`` contiguous stretches of the log (Student t over the segments'
    mean); a log whose commands barely change, or that asks for a period or more, leaves it
    "not determined". A minimum at no dead time is taken as 0, and said so."""
    dt = run.dt
    X, U = logged_states(run)
    if states is not None:
        X = np.asarray(states, dtype=np.float64)
    grid = np.linspace(0.0, 0.95 * dt, points)
    lag0, (lo0, hi0) = prior(dt)
    g = _moment_grid(X, U, [plant.with_(lag=float(lag)) for lag in grid], dt, segments)
    whole = g.sum(axis=1)  # NaN where the inversion failed
    J = (whole ** 2).sum(axis=1)
    on = ", on the given states (the body's v and yaw rate denoised)" if states is not None \
        else ""
    notes = [f"dead time where the residual's changes stop following the command's earlier "
             f"changes (moments of {len(IV_LAGS)} instruments per side, {points} dead times in "
             f"[0, 0.95·dt]{on}); interval from {segments} stretches of the log"]
    if controller is not None:
        notes.append(f"the log's controller: {controller}")
    est = _minimum(grid, J)
    per = [_minimum(grid, (g[:, q] ** 2).sum(axis=1)) for q in range(segments)]
    found = [x for x in per if x is not None]
    if est is None or len(found) < max(3, segments // 2):
        notes.append("the log does not determine it (too few stretches of the log with a "
                     "minimum)")
        return LagFit(lag0, (lo0, hi0), "not determined", controller, tuple(grid), (),
                      tuple(notes), states)
    half = _t_half(found)
    spread = min(0.95 * dt, est + half) - max(0.0, est - half)
    scale, parts = _consistency(grid, g)
    if scale > 1.0:
        notes.append(f"the instruments disagree beyond their own spread ({parts}): the "
                     f"interval is widened by their scale factor {scale:.2g} (the model's "
                     "dead time is not the same at every frequency the log holds)")
        half *= scale
    lo, hi = max(0.0, est - half), min(0.95 * dt, est + half)
    if est == grid[0]:
        notes.append("the moments are smallest at no dead time: the log asks for none beyond "
                     "what the plant's inertia holds")
    side = [(float(np.sum(w[:len(IV_LAGS)] ** 2)), float(np.sum(w[len(IV_LAGS):] ** 2)))
            for w in whole]
    return LagFit(est, (lo, hi), "ok", controller, tuple(grid), tuple(side), tuple(notes),
                  states, max(scale, 1.0), spread)
