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
  controller's amplitude is set by it: 1 ms of it moves an SMC's RMSE by ~15 %. It cannot be
  read from an open-loop fit of a closed-loop log; it is calibrated on the log's own closed
  loop: for each candidate lag, the residual of the model with that lag is smoothed (what is
  exogenous — the soil, the body's slow loads — stays, the loop's own chatter goes), the logged
  controller is replayed on it, and its RMSE is compared with the log's. The lag where the
  two agree is the estimate (linear interpolation of log(RMSE ratio) between grid points); the
  90 % interval is where they agree within the criterion's own spread (the two sides' ratios
  differ by about that much); a log whose controller does not react to the lag (a smooth PID
  far from its limits) leaves it "not determined", its interval the whole period.

Both need the logged controller's gains; neither changes the plant's other parameters.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from trackan.errors import ReplayError
from trackan.model.plant import CoupledPlant, invert
from trackan.run import SIDES, FieldRun

__all__ = ["LagFit", "calibrate_lag", "detect_logged"]

#: relative RMS difference of the replayed and logged command changes (Δu) below which a
#: controller is the one that made the log: the exact replay matches to ~1e-12 when the replay
#: feeds it the reference derivative the robot used; a robot that differenced its reference
#: otherwise (a path follower's backward difference) misses by far more, and is then not
#: recognised (the dead time stays at its prior, said so); the best must also be clearly ahead
#: of the next (`SEPARATION`)
MATCH_TOL = 0.05
SEPARATION = 3.0


def _states(run: FieldRun) -> tuple[np.ndarray, np.ndarray]:
    X = np.stack([run.side("left", "omega"), run.side("right", "omega"),
                  run.data["v"].to_numpy(dtype=np.float64),
                  run.data["yaw_rate"].to_numpy(dtype=np.float64)], axis=1)
    U = np.stack([run.side("left", "u"), run.side("right", "u")], axis=1)
    return X, U


def detect_logged(run: FieldRun, controllers: Sequence[str], gains: Mapping[str, Any],
                  plant: CoupledPlant, *, u_max: float = 24.0, tol: float = MATCH_TOL
                  ) -> tuple[str | None, dict[str, float]]:
    """The controller among ``controllers`` (with ``gains``) that made the log, or None; and
    each candidate's mismatch: the RMS difference of the replayed and logged command changes
    Δu, relative to the RMS of the logged Δu."""
    from trackan.engine import replay

    res = replay(run, controllers=tuple(controllers), gains=dict(gains), plant=plant,
                 u_max=u_max, logged=False)
    miss: dict[str, float] = {}
    for c in controllers:
        num = den = 0.0
        for s in SIDES:
            u_rep = res.trace(c, s)["u"].to_numpy(dtype=np.float64)
            u_log = run.side(s, "u")[: u_rep.size]
            # the command's changes: what a controller does beyond holding the load (a gain set
            # that differs shows there first; the mean load is the same for every controller)
            d_rep, d_log = np.diff(u_rep), np.diff(u_log)
            ok = np.isfinite(d_rep) & np.isfinite(d_log)
            num += float(np.sum((d_rep[ok] - d_log[ok]) ** 2))
            den += float(np.sum(d_log[ok] ** 2))
        miss[c] = math.sqrt(num / den) if den > 0 else math.inf
    ranked = sorted(miss, key=lambda c: miss[c])
    if not ranked or not miss[ranked[0]] < tol:
        return None, miss
    if len(ranked) > 1 and not miss[ranked[1]] > SEPARATION * miss[ranked[0]]:
        return None, miss
    return ranked[0], miss


@dataclass(frozen=True)
class LagFit:
    """The calibrated dead time.

    Attributes:
        lag: the estimate [s] (the prior's centre when not determined).
        interval: its 90 % interval [s].
        status: ``"ok"`` or ``"not determined"``.
        controller: the logged controller it was calibrated on.
        grid: the candidate lags [s]; ratio: log(replayed/logged RMSE) at each, per side.
        notes: how it came out.
    """

    lag: float
    interval: tuple[float, float]
    status: str
    controller: str | None
    grid: tuple[float, ...] = ()
    ratio: tuple[tuple[float, float], ...] = ()
    notes: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        return {"lag_s": self.lag, "lag_lo_s": self.interval[0], "lag_hi_s": self.interval[1],
                "status": self.status, "controller": self.controller,
                "notes": list(self.notes)}


def _smooth(D: np.ndarray, n: int) -> np.ndarray:
    from scipy.signal import savgol_filter

    w = n if n % 2 else n + 1
    if D.shape[0] <= w:
        return np.repeat(D.mean(axis=0, keepdims=True), D.shape[0], axis=0)
    return np.asarray(savgol_filter(D, w, 2, axis=0))


def prior(dt: float) -> tuple[float, tuple[float, float]]:
    """The dead time when the log cannot say: half a period (a speed differenced per period),
    anywhere in [0, 0.95·dt]."""
    return 0.5 * dt, (0.0, 0.95 * dt)


def calibrate_lag(run: FieldRun, controller: str, gains: Any, plant: CoupledPlant, *,
                  u_max: float = 24.0, points: int = 20, smooth_s: float = 0.3) -> LagFit:
    """The loop's dead time calibrated on the logged controller's own closed loop (module
    docstring). ``plant``'s other parameters are kept."""
    from trackan.engine import replay

    dt = run.dt
    X, U = _states(run)
    grid = np.linspace(0.0, 0.95 * dt, points)
    win = max(5, round(smooth_s / dt))
    logged = None
    ratios: list[tuple[float, float]] = []
    for lag in grid:
        p = plant.with_(lag=float(lag))
        try:
            D, _ = invert(X, U, p, dt)
        except Exception as err:
            raise ReplayError(f"lag calibration: inversion failed at lag {lag:g} s: {err}"
                              ) from err
        Ds = _smooth(D, win)
        dist = {"left": Ds[:, 0], "right": Ds[:, 1], "R": Ds[:, 2], "Mz": Ds[:, 3]}
        res = replay(run, controllers=(controller,), gains={controller: gains}, plant=p,
                     disturbance=dist, u_max=u_max, logged=logged is None)
        if logged is None:
            logged = res.metrics.loc["logged"]
        r = []
        for s in SIDES:
            rep = float(res.metrics["rmse"].to_numpy()[res.metrics.index.get_loc(
                (controller, s))])
            log = float(logged["rmse"].to_numpy()[logged.index.get_loc(s)])
            r.append(math.log(rep / log) if rep > 0 and log > 0 and math.isfinite(rep)
                     else math.inf)
        ratios.append((r[0], r[1]))
    R = np.array(ratios)
    mean = R.mean(axis=1)
    spread = float(np.nanmedian(np.abs(R[:, 0] - R[:, 1]))) if np.isfinite(R).all() else 0.0
    tol = max(0.03, spread)
    lag0, (lo0, hi0) = prior(dt)
    finite = np.isfinite(mean)
    notes = [f"calibrated on {controller}'s own closed loop ({points} lags in [0, 0.95·dt], "
             f"residual smoothed over {win * dt:g} s)"]
    if finite.sum() < 3 or (np.nanmax(mean[finite]) - np.nanmin(mean[finite])) < 2 * tol:
        notes.append("the logged controller's RMSE hardly depends on the dead time: not "
                     "determined")
        return LagFit(lag0, (lo0, hi0), "not determined", controller, tuple(grid),
                      tuple(map(tuple, R.tolist())), tuple(notes))
    # the crossing of zero where more dead time means more error (the physical branch: a
    # crossing the other way sits between two chatter regimes), the first from small lags up
    est = None
    k_est = 0
    for i in range(len(grid) - 1):
        a, b = mean[i], mean[i + 1]
        if np.isfinite(a) and np.isfinite(b) and a <= 0.0 <= b and b > a:
            est = float(grid[i] + (grid[i + 1] - grid[i]) * (0 - a) / (b - a))
            k_est = i if -a <= b else i + 1
            break
    if est is None:
        k_est = int(np.nanargmin(np.abs(mean)))
        est = float(grid[k_est])
        notes.append(f"the replay never agrees with the log (closest at {est * 1e3:.2g} ms, "
                     f"RMSE off by {100 * math.expm1(abs(mean[k_est])):.0f} %): interval widened")
        inside = np.abs(mean - mean[k_est]) <= tol
    else:
        inside = np.abs(mean) <= tol
    inside[k_est] = True
    # the interval: the contiguous grid span around the estimate where replay and log agree
    lo_i = hi_i = k_est
    while lo_i > 0 and inside[lo_i - 1]:
        lo_i -= 1
    while hi_i < len(grid) - 1 and inside[hi_i + 1]:
        hi_i += 1
    step = float(grid[1] - grid[0])
    lo = max(0.0, min(float(grid[lo_i]), est) - step / 2)
    hi = min(0.95 * dt, max(float(grid[hi_i]), est) + step / 2)
    return LagFit(est, (lo, hi), "ok", controller, tuple(grid),
                  tuple(map(tuple, R.tolist())), tuple(notes))


#: share of the effective inertia given to the body when the log does not split m and M
BODY_SHARE_PRIOR = 0.3


def replay_plant(fit: Any) -> tuple[CoupledPlant, tuple[str, ...]]:
    """The coupled plant to replay on from an identification (`trackan.identify.CoupledFit`):
    its point plant, except where the log did not determine the split of the effective inertia
    m_eff = m + M·r_s/2 between drive and body and the estimate is not physical (M or I not
    positive): then m_eff is kept and split by a stated prior (`BODY_SHARE_PRIOR` to the body),
    the yaw inertia from the body mass and the gauge (a uniform box), and the notes say so."""
    from trackan.model.drive import DriveParams

    p: CoupledPlant = fit.plant
    est = fit.estimate
    notes: list[str] = []
    if est.get("body_mass", 0.0) > 0 and est.get("body_inertia", 0.0) > 0 and all(
            est.get(f"{s}.m", 0.0) > 0 for s in SIDES):
        return p, ()
    rs, half = p.sprocket_radius, p.track_gauge / 2
    me = {s: float(fit.m_eff[s][0]) for s in SIDES}
    mass = BODY_SHARE_PRIOR * 2 * (me["left"] + me["right"]) / 2 / rs
    inertia = mass * half * half * 1.3
    drives = {s: DriveParams((1 - BODY_SHARE_PRIOR) * me[s], p.drive(s).n) for s in SIDES}
    notes.append(f"the log does not split the effective inertia between drive and body: "
                 f"m_eff kept, {100 * BODY_SHARE_PRIOR:.0f} % of it given to the body (a "
                 f"prior), the yaw inertia from the body mass and the gauge")
    return p.with_(left=drives["left"], right=drives["right"], body_mass=mass,
                   body_inertia=inertia), tuple(notes)
