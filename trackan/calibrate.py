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

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from trackan.model.plant import DEFECT_TOL, CoupledPlant, invert
from trackan.run import SIDES, FieldRun

__all__ = ["FastFit", "LagFit", "SlopeFit", "calibrate_lag", "calibrate_one_track",
           "calibrate_slope", "detect_logged",
           "identify_with_dead_time", "lag_states", "logged_states", "replay_plant",
           "split_determined", "split_plant"]

#: relative RMS difference of the replayed and logged command changes (Δu) below which a
#: controller is the one that made the log: the exact replay matches to ~1e-12 when the replay
#: feeds it the reference derivative the robot used; a robot that differenced its reference
#: otherwise (a path follower's backward difference) misses by far more, and is then not
#: recognised (the dead time stays at its prior, said so); the best must also be clearly ahead
#: of the next (`SEPARATION`)
MATCH_TOL = 0.05
SEPARATION = 3.0


def logged_states(run: FieldRun) -> tuple[np.ndarray, np.ndarray]:
    """The logged states (N, 4: ω_L, ω_R, v, yaw rate) and commands (N, 2) of the coupled
    plant."""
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


def lag_states(run: FieldRun) -> np.ndarray:
    """The states (N, 4) `calibrate_lag` inverts: the logged ones, with the body's (v, yaw
    rate) through their sensors' denoiser (`trackan.identify.state_filter`, from the noise
    `trackan.identify.estimate_sensor` measures on each).

    An odometry or GNSS speed carries noise of cm/s, and the thrust's slip stiffness turns it
    into volts of drive residual (σ_v 2 cm/s: ~0.5 V on the simulator), far above what a dead
    time leaves of a smooth command's changes: on a PID log the estimate wandered over most of
    the period (6.0 ms [1.8, 9.5] against a 2 ms motor lag; 2.4 ms [1.5, 3.3] with the
    denoiser). The noise is not in the instruments either way (the commands react to the
    wheels' sensors), so the denoiser only removes variance; a noise-free channel passes as it
    is (a low-pass there only removes real motion, which biased a clean PID log's estimate to
    6 ms). The wheels' speeds are not filtered: a zero-phase filter would spread their noise
    into the samples the instruments are taken from. The replay itself inverts the logged
    states as they are."""
    from trackan.errors import IdentificationError
    from trackan.identify.sensor import estimate_sensors, state_filter

    X, _ = logged_states(run)
    try:
        body = state_filter(estimate_sensors(run, ["v", "yaw_rate"]))
    except IdentificationError:
        return X
    out = X.copy()
    out[:, 2:] = np.asarray(body(X))[:, 2:]
    return out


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
    for i, p in enumerate(plants):
        if p is None:
            continue
        D, defect = invert(X, U, p, dt)
        if not defect < DEFECT_TOL:
            continue
        for q in range(segments):
            a, b = bounds[q], bounds[q + 1]
            g[i, q] = _moments(D[a:b], U[a:b])
    return g


def _t_half(values: Sequence[float]) -> float:
    """The 90 % half-width of the mean of ``values`` (Student t, len − 1 degrees of freedom)."""
    from scipy.stats import t as student_t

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
    ones. The replay's intervals carry it (`trackan.pipeline`); the point plant keeps κ = 0."""
    from trackan.model.drive import DriveParams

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


#: share of the effective inertia given to the body when the log does not split m and M
BODY_SHARE_PRIOR = 0.3


#: a drive inertia under this share of the effective inertia m_eff is not a split the log
#: determines: on a noisy SMC log the fit gave the drive 13 % of m_eff and the body the rest
MIN_DRIVE_SHARE = 0.3


def split_determined(fit: Any) -> bool:
    """Whether the coupled fit's split of m_eff between drive and body is one to replay on: M,
    I and both drives' m positive, and each m at least `MIN_DRIVE_SHARE` of its m_eff."""
    est = fit.estimate
    return bool(est.get("body_mass", 0.0) > 0 and est.get("body_inertia", 0.0) > 0 and all(
        est.get(f"{s}.m", 0.0) >= MIN_DRIVE_SHARE * float(fit.m_eff[s][0]) > 0
        for s in SIDES))


def replay_plant(fit: Any) -> tuple[CoupledPlant, tuple[str, ...]]:
    """The coupled plant to replay on from an identification (`trackan.identify.CoupledFit`):
    its point plant, except where the log did not determine the split of the effective inertia
    m_eff = m + M·r_s/2 between drive and body and the estimate is not one to replay on
    (`split_determined`: M or I not positive, or a drive's m a small part of its m_eff): then
    m_eff is kept and split by a stated prior (`BODY_SHARE_PRIOR` to the body),
    the yaw inertia from the body mass and the gauge (a uniform box), and the notes say so."""
    p: CoupledPlant = fit.plant
    notes: list[str] = []
    if split_determined(fit):
        return p, ()
    me = {s: float(fit.m_eff[s][0]) for s in SIDES}
    small = [s for s in SIDES if 0 < fit.estimate.get(f"{s}.m", 0.0) < MIN_DRIVE_SHARE * me[s]]
    why = (f" ({', '.join(small)} drive m under {100 * MIN_DRIVE_SHARE:.0f} % of m_eff: the "
           "fit handed the drive's inertia to the body)" if small else "")
    notes.append(f"the log does not split the effective inertia between drive and body{why}: "
                 f"m_eff kept, {100 * BODY_SHARE_PRIOR:.0f} % of it given to the body (a "
                 f"prior), the yaw inertia from the body mass and the gauge")
    return split_plant(p, me, {s: p.drive(s).n for s in SIDES}, BODY_SHARE_PRIOR), tuple(notes)


def split_plant(p: CoupledPlant, m_eff: Mapping[str, float], n: Mapping[str, float],
                share: float) -> CoupledPlant:
    """``p`` with each side's effective inertia ``m_eff`` split: ``share`` of it to the body
    (M = share·2·mean(m_eff)/r_s, so that m + M·r_s/2 = m_eff on average), the rest the drive's
    m; the yaw inertia that of a uniform box of the body mass over the gauge (×1.3)."""
    from trackan.model.drive import DriveParams

    rs, half = p.sprocket_radius, p.track_gauge / 2
    mass = share * 2 * (m_eff["left"] + m_eff["right"]) / 2 / rs
    return p.with_(left=DriveParams((1 - share) * m_eff["left"], n["left"]),
                   right=DriveParams((1 - share) * m_eff["right"], n["right"]),
                   body_mass=mass, body_inertia=mass * half * half * 1.3)


#: the substeps per period tried for the coupled plant, fewest first
SUBSTEP_CHOICES = (2, 4, 8, 16)


def _substeps(run: FieldRun, plant: CoupledPlant, least: int) -> int | None:
    """The fewest substeps (of `SUBSTEP_CHOICES`, at least ``least``) at which the discrete
    model reproduces the logged states under ``plant`` (a stiff slip needs finer steps), or
    None."""
    X, U = logged_states(run)
    for n in (k for k in SUBSTEP_CHOICES if k >= least):
        _, defect = invert(X, U, plant.with_(substeps=n), run.dt)
        if defect < DEFECT_TOL:
            return n
    return None


def _precise_lag(run: FieldRun, plant: CoupledPlant, denoised: np.ndarray) -> LagFit:
    """`calibrate_lag` on the logged states and on the body-denoised ones (`lag_states`):
    both are consistent (the instruments reach neither the body's sensor noise nor the
    denoiser's smoothing), so the one the log determines more precisely — the narrower 90 %
    interval of the two that are determined, before the instruments' scale factor
    (`LagFit.precision`) — is kept, and said so. The denoiser wins where the
    body's noise swamps a smooth log's moments (a noisy PID log on the simulator: 2.4 ms
    [1.5, 3.3] against 6.0 ms [1.8, 9.5]); where the body's signals are clean enough, smoothing
    them only takes real motion out of the residual, and the logged states win (5.7 ms
    [5.4, 6.0] against 6.3 ms [5.9, 6.8] on a log of the independent robot). A denoised
    estimate at no dead time does not compete: its interval is cut at 0."""
    raw = calibrate_lag(run, plant)
    if np.array_equal(denoised, logged_states(run)[0]):  # nothing was denoised
        return raw
    den = calibrate_lag(run, plant, states=denoised)
    # an estimate at no dead time has an interval cut at 0, narrower than what the log says
    # (an SMC log: 0.00 [0.00, 0.10] on the denoised states against 0.88 [0.78, 0.98]): it
    # does not win on width
    if den.status != "ok" or den.lag <= 0.0 or (
            raw.status == "ok" and raw.precision <= den.precision):
        return raw
    return replace(den, notes=(*den.notes, "on the body's denoised states (the stretches "
                                           f"agree closer: {den.precision * 1e3:.3g} ms "
                                           f"wide against {raw.precision * 1e3:.3g} ms "
                                           "on the logged ones)"))


def identify_with_dead_time(run: FieldRun, *, window: tuple[float, float] | None = None,
                            substeps: int = 2) -> tuple[Any, CoupledPlant, LagFit,
                                                        tuple[str, ...]]:
    """The coupled identification and the loop's dead time, each with the other.

    The fit (`trackan.identify.identify_coupled`) assumes a command acts at once; the dead time
    (`calibrate_lag`) needs a plant. So: fit as if without dead time, calibrate the dead time on
    that plant, fit again with the period's mean command under that dead time, and calibrate
    once more on the new plant. On logs whose speed is differenced from encoder counts (half a
    period of delay) the second fit moves the effective inertia m_eff by 5–12 % — to within
    2 % of an independent robot model's, on both sides alike, where the first fit split them
    by 12 % (benchmarks/bench_indep.py). The plant integrates with ``substeps`` per period, or
    the fewest more (`SUBSTEP_CHOICES`) at which it reproduces the log (a stiff slip needs
    finer steps; said so). Returns the fit, the replay plant (`replay_plant`, with the final
    dead time), the dead-time fit and the notes. Raises `IdentificationError` when no substep
    count reproduces the log."""
    from trackan.errors import IdentificationError
    from trackan.identify import identify_coupled

    def steps(p: CoupledPlant) -> int:
        n = _substeps(run, p, substeps)
        if n is None:
            raise IdentificationError(
                f"{run.meta.source}: the identified coupled plant cannot reproduce the logged "
                f"states at up to {SUBSTEP_CHOICES[-1]} substeps per period")
        return n

    fit = identify_coupled(run, window=window)
    plant, _ = replay_plant(fit)
    plant = plant.with_(lag=prior(run.dt)[0])
    xs = lag_states(run)
    first = _precise_lag(run, plant.with_(substeps=steps(plant)), xs)
    if first.status == "ok" and first.lag > 0:
        fit = identify_coupled(run, window=window, dead_time=first.lag)
    plant, notes = replay_plant(fit)
    plant = plant.with_(lag=first.lag)
    n = steps(plant)
    lag = _precise_lag(run, plant.with_(substeps=n), xs)
    plant = plant.with_(substeps=n, lag=lag.lag)
    n2 = steps(plant)
    if n2 != n:
        plant = plant.with_(substeps=n2)
    if plant.substeps != substeps:
        notes = (*notes, f"the coupled plant integrates with {plant.substeps} substeps per "
                         f"period (the slip is too stiff for {substeps})")
    return fit, plant, lag, notes


# -- the one-track fallback ------------------------------------------------------------------

#: a side's fast inertia is determined when its 90 % interval is within this share of it
FAST_REL_LIMIT = 0.2
#: the instruments are weak below this Cragg–Donald statistic (`_cragg_donald`): Staiger and
#: Stock's rule of thumb for the first-stage F (10), in its matrix form. Stock and Yogo's
#: (2005) stricter value for two regressors and five instruments at a 10 % maximal size of a
#: 5 % Wald test is 19.45 (as the R package cragg tabulates it); it would also refuse
#: chattering logs whose estimates are right (a plain-Python SMC log in
#: tests/test_one_track_fast.py gives 13–32 with m within 1 %). On the independent robot's
#: logs AITSM and SMC give 66–1209, PID 1.2–5.4
WEAK_IV_CRITICAL = 10.0
#: the range the fast inertia is drawn over when the log does not determine it, as shares of
#: the low-frequency fit's m (which holds the body's share of the inertia and what the
#: dead time adds to it: the inertia the controller meets at its own frequencies is at most
#: that, and the drive's own m is part of it)
FAST_PRIOR = (0.5, 1.0)
#: the same when the low-frequency fit did not determine the side and ``plant`` is a nominal
#: drive (another robot's: it bounds nothing), as shares of that drive's m
FAST_PRIOR_NOMINAL = (0.5, 2.0)


@dataclass(frozen=True)
class FastFit:
    """The one-track plant's fast dynamics on a log without the body's signals
    (`calibrate_one_track`), per side.

    Attributes:
        plant: side → the drive to replay on (m at the controller's frequencies, the
            low-frequency fit's n, the dead time).
        m_interval, lag_interval: side → 90 % intervals [V·s²/rad], [s] (the prior's range
            when not determined).
        status: side → ``"ok"`` or ``"not determined"``.
        n_source: side → where n came from (``"identified"`` or ``"nominal"``).
        notes: how it came out.
    """

    plant: dict[str, Any]
    m_interval: dict[str, tuple[float, float]]
    lag_interval: dict[str, tuple[float, float]]
    status: dict[str, str]
    n_source: dict[str, str]
    notes: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        return {s: {"m": p.m, "n": p.n, "lag_s": p.lag, "m_lo": self.m_interval[s][0],
                    "m_hi": self.m_interval[s][1], "lag_lo_s": self.lag_interval[s][0],
                    "lag_hi_s": self.lag_interval[s][1], "status": self.status[s],
                    "n_source": self.n_source[s]} for s, p in self.plant.items()} | {
            "notes": list(self.notes)}

    def draws(self, n: int, seed: int = 0) -> list[dict[str, Any]]:
        """``n`` plants with each side's m and dead time uniform over their intervals."""
        from trackan.model.drive import DriveParams

        rng = np.random.default_rng([seed, 2011])
        out = []
        for _ in range(n):
            out.append({s: DriveParams(float(rng.uniform(*self.m_interval[s])), p.n,
                                       float(rng.uniform(*self.lag_interval[s])))
                        for s, p in self.plant.items()})
        return out


def _fast_moments(w: np.ndarray, u: np.ndarray, n: float
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The linear moment problem of the drive with a dead time, for one side: the residual of
    ``ω[k+1] = a·ω[k] + b·(u[k] − d[k]) − bd·(u[k] − u[k−1])`` is
    ``d[k] = u[k] − φ·Δu[k] − α·ω[k+1] + (α − n)·ω[k]`` (α = 1/b, φ = bd/b, and α − a/b = n
    exactly), so its change ``Δd[k] = Δu[k] − n·Δω[k] − φ·Δ²u[k] − α·Δ²ω[k+1]`` is linear in
    (φ, α). Returns (y, X, Z): y = Δu − n·Δω, X the two regressors, Z the instruments (the
    command's changes `IV_LAGS` periods back, as `calibrate_lag`)."""
    du = np.diff(u, prepend=u[0])
    d2u = np.diff(du, prepend=du[0])
    dw = np.diff(w, prepend=w[0])
    top = max(IV_LAGS) + 1
    k = np.arange(top, w.size - 1)
    y = du[k] - n * dw[k]
    X = np.stack([d2u[k], dw[k + 1] - dw[k]], axis=1)
    Z = np.stack([du[k - j] for j in IV_LAGS], axis=1)
    ok = np.isfinite(y) & np.isfinite(X).all(axis=1) & np.isfinite(Z).all(axis=1)
    return y[ok], X[ok], Z[ok]


def _fast_theta(y: np.ndarray, X: np.ndarray, Z: np.ndarray, segments: int
                ) -> tuple[np.ndarray, np.ndarray] | None:
    """The two-stage least-squares solution θ = (φ, α) of the moments (`_fast_moments`) and
    its covariance, robust to the residual's correlation within each of ``segments``
    contiguous stretches of the log (the stretches as clusters: the sandwich
    ``(G'WG)⁻¹ G'W S W G (G'WG)⁻¹`` with S the sum over stretches of their moments' outer
    product, G = Z'X, W = (Z'Z)⁻¹, and the small-sample factor Q/(Q − 1)). None when the
    moments do not determine θ."""
    if y.size < 4 * Z.shape[1] * segments:
        return None
    try:
        G = Z.T @ X
        W = np.linalg.inv(Z.T @ Z)
        A = np.linalg.inv(G.T @ W @ G)
        th = A @ (G.T @ W @ (Z.T @ y))
        r = y - X @ th
        bounds = np.linspace(0, y.size, segments + 1).astype(int)
        g = np.stack([Z[a:b].T @ r[a:b] for a, b in itertools.pairwise(bounds)])
        S = g.T @ g * segments / (segments - 1)
        V = A @ G.T @ W @ S @ W @ G @ A
    except np.linalg.LinAlgError:
        return None
    if not (np.isfinite(th).all() and np.isfinite(V).all()):
        return None
    return th, V


def _cragg_donald(X: np.ndarray, Z: np.ndarray) -> float:
    """The Cragg–Donald statistic of the first stage: the smallest eigenvalue of
    ``Σ^(−1/2)' X'P_Z X Σ^(−1/2) / K`` (Σ the first stage's residual covariance, K the
    instruments) — the matrix form of the first-stage F, small when the instruments barely
    move the regressors (a weak-instrument two-stage estimate is biased towards least squares
    and its interval too narrow). NaN when it cannot be formed."""
    k = Z.shape[1]
    try:
        pi = np.linalg.lstsq(Z, X, rcond=None)[0]
        v = X - Z @ pi
        sig = v.T @ v / (X.shape[0] - k)
        chol = np.linalg.cholesky(np.linalg.inv(sig))
        fitted = X.T @ Z @ np.linalg.solve(Z.T @ Z, Z.T @ X)
        return float(np.min(np.linalg.eigvalsh(chol.T @ fitted @ chol / k)))
    except np.linalg.LinAlgError:
        return math.nan


def _fast_params(th: np.ndarray, n: float, dt: float, *, clip: bool = True
                 ) -> tuple[float, float] | None:
    """(m, dead time) of θ = (φ, α) with damping n, or None when θ is not a drive (b = 1/α
    outside (0, 1/n), a dead time outside the period; with ``clip=False`` a negative dead time
    is returned as it is, for derivatives at the boundary)."""
    from trackan.model.drive import DriveParams

    phi, alpha = float(th[0]), float(th[1])
    if not (math.isfinite(phi) and math.isfinite(alpha) and alpha > 0):
        return None
    b = 1.0 / alpha
    if not 0.0 < n * b < 1.0:
        return None
    m = -n * dt / math.log1p(-n * b)
    _, b_full = DriveParams(m, n).zoh(dt)
    b_rest = b_full * (1.0 - phi)  # the part of b the period's own command carries
    if not 0.0 < n * b_rest < 1.0:
        return None
    lag = dt + math.log1p(-n * b_rest) * m / n
    if not lag < dt or (clip and not lag >= -1e-12):
        return None
    return m, max(lag, 0.0) if clip else lag


def _fast_halves(th: np.ndarray, V: np.ndarray, n: float, dt: float, segments: int
                 ) -> tuple[float, float] | None:
    """The 90 % half-widths of m and the dead time: the delta method on `_fast_params`
    (central differences) with Student t over ``segments`` − 1 degrees of freedom; None where
    a neighbour of θ is not a drive."""
    from scipy.stats import t as student_t

    J = np.zeros((2, 2))
    for i in range(2):
        h = 1e-4 * max(abs(float(th[i])), 1e-6)
        up, dn = th.copy(), th.copy()
        up[i] += h
        dn[i] -= h
        pu, pd = _fast_params(up, n, dt, clip=False), _fast_params(dn, n, dt, clip=False)
        if pu is None or pd is None:
            return None
        J[:, i] = (np.asarray(pu) - np.asarray(pd)) / (2 * h)
    cov = J @ V @ J.T
    tq = float(student_t.ppf(0.95, segments - 1))
    return tq * math.sqrt(max(cov[0, 0], 0.0)), tq * math.sqrt(max(cov[1, 1], 0.0))


def calibrate_one_track(run: FieldRun, plant: Mapping[str, Any], *,
                        sources: Mapping[str, str] | None = None, segments: int = 8
                        ) -> FastFit:
    """The one-track plant's fast dynamics when the log has no body signals: per side, the
    inertia the controller meets at its own frequencies and the loop's dead time.

    Without the body's v, the thrust's dependence on slip cannot be modelled; what it does to
    the drive is frequency-dependent. At the low frequencies a least-squares fit of
    ``m·dω/dt + n·ω + d = u`` sees (`trackan.identify.identify_drive`), the body follows the
    track and the drive meets m_eff = m + the body's share, with the load's slope ∂d/∂ω in the
    damping n; at a chattering controller's frequencies it meets less of the body, and the
    fit's m also absorbs the dead time a speed differenced per period adds (the independent
    robot's encoder-count logs: m 0.063–0.079 against m_eff 0.058, one-track m 0.045–0.050 and
    5.6–6.5 ms from AITSM and SMC logs here). So n is kept from that fit (``plant``), and (m,
    dead time) are the values at which the residual of the discrete model with the dead time
    (`trackan.model.drive.DriveParams.zoh_lag`, what the replay integrates) stops following the
    command's earlier changes — the instruments of `calibrate_lag`, linear in (φ, 1/b)
    (`_fast_moments`), solved by two-stage least squares over the whole log. Each side's 90 %
    intervals come from its covariance robust to the residual's correlation within
    ``segments`` stretches of the log (`_fast_theta`; the delta method and Student t,
    `_fast_halves`); a solution per stretch would not do, as a stretch where the command barely
    chatters has weak instruments and a two-stage estimate biased low. A side whose
    instruments are weak (`_cragg_donald` below `WEAK_IV_CRITICAL`: a smooth PID log) or whose
    m is not within `FAST_REL_LIMIT` at 90 % is "not determined": its m is drawn over
    `FAST_PRIOR` of the low-frequency fit's m and its dead time over [0, 0.95·dt], and the
    point is the low-frequency fit as it is, without a dead time (a weak-instrument estimate is
    biased, so it is not used; on a drive bench without a body that fit is the plant); when
    ``sources`` (side → where ``plant`` came from) says ``"nominal"``, over
    `FAST_PRIOR_NOMINAL` of that drive's m. An estimate that asks for a negative dead time (a
    first-order motor lag with no measurement delay acts at once, and then some) is fitted
    again without one."""
    from trackan.errors import ConfigError
    from trackan.model.drive import DriveParams

    if segments < 2:
        raise ConfigError(f"segments must be at least 2, got {segments}")
    dt = run.dt
    top = 0.95 * dt
    src = dict(sources) if sources is not None else {s: "identified" for s in SIDES}
    out: dict[str, Any] = {}
    m_iv: dict[str, tuple[float, float]] = {}
    l_iv: dict[str, tuple[float, float]] = {}
    status: dict[str, str] = {}
    n_from = ("n from the low-frequency fit" if all(v != "nominal" for v in src.values())
              else "n of the nominal drive (the low-frequency fit did not determine it)")
    notes = [f"one-track fast dynamics: inertia and dead time where the residual's changes stop "
             f"following the command's earlier changes ({len(IV_LAGS)} instruments per side); "
             f"{n_from}; intervals robust to the residual's correlation within "
             f"{segments} stretches of the log"]
    for s in SIDES:
        w, u = run.side(s, "omega"), run.side(s, "u")
        base = plant[s]
        n = float(base.n)
        y, X, Z = _fast_moments(w, u, n)
        sol = _fast_theta(y, X, Z, segments) if n > 0 else None
        whole = _fast_params(sol[0], n, dt, clip=False) if sol is not None else None
        halves = _fast_halves(sol[0], sol[1], n, dt, segments) if (
            sol is not None and whole is not None) else None
        at_zero = whole is not None and whole[1] < 0.0
        if at_zero and halves is not None:
            # the moments ask for a negative dead time (a first-order motor lag with no
            # measurement delay: the command acts at once and then some): fit without one,
            # the dead time's interval the unconstrained one's half-width above 0
            one = _fast_theta(y, X[:, 1:], Z, segments)
            th0 = np.array([0.0, one[0][0]]) if one is not None else None
            v0 = (np.array([[0.0, 0.0], [0.0, float(one[1][0, 0])]]) if one is not None
                  else None)
            whole = _fast_params(th0, n, dt) if th0 is not None else None
            h0 = (_fast_halves(th0, v0, n, dt, segments) if th0 is not None and v0 is not None
                  and whole is not None else None)
            halves = (h0[0], halves[1]) if h0 is not None else None
        shares = FAST_PRIOR if src[s] != "nominal" else FAST_PRIOR_NOMINAL
        prior_m = (shares[0] * base.m, shares[1] * base.m)
        strength = _cragg_donald(X, Z) if y.size > 2 * Z.shape[1] else math.nan
        ok = (whole is not None and halves is not None and strength >= WEAK_IV_CRITICAL
              and halves[0] <= FAST_REL_LIMIT * whole[0])
        if ok and whole is not None and halves is not None:
            hm, hl = halves
            m, lag = whole[0], min(whole[1], top)  # the replay's dead time stays under dt
            m_iv[s] = (max(m - hm, 1e-6 * m), m + hm)
            l_iv[s] = (min(max(lag - hl, 0.0), lag), min(max(lag + hl, lag), top))
            status[s] = "ok"
            notes.append(f"{s}: m {m:.4g} [{m_iv[s][0]:.4g}, {m_iv[s][1]:.4g}], dead time "
                         f"{lag * 1e3:.2f} ms [{l_iv[s][0] * 1e3:.2f}, {l_iv[s][1] * 1e3:.2f}]"
                         + (" (the moments ask for none: fitted without)" if at_zero else ""))
        else:
            # the low-frequency fit as it is (a weak-instrument estimate is biased towards
            # least squares, and nothing else here says more): on a drive bench without a body
            # or a dead time it is the plant (the bundled bench sample: m within 1 %)
            m, lag = float(base.m), 0.0
            m_iv[s], l_iv[s] = prior_m, (0.0, top)
            status[s] = "not determined"
            short = y.size < 4 * Z.shape[1] * segments
            why = (f"the log is too short: {y.size} usable samples, the fit needs "
                   f"{4 * Z.shape[1] * segments}" if short else
                   f"the instruments are weak, Cragg–Donald {strength:.3g} < "
                   f"{WEAK_IV_CRITICAL:g}: the commands barely change at the controller's "
                   f"frequencies" if not strength >= WEAK_IV_CRITICAL else
                   "no drive solves the moments" if whole is None or halves is None else
                   f"its 90 % interval is wider than ±{100 * FAST_REL_LIMIT:.0f} %")
            notes.append(f"{s}: the log does not determine the fast inertia ({why}): m "
                         f"{m:.4g} drawn over [{prior_m[0]:.4g}, {prior_m[1]:.4g}] "
                         f"({shares[0]:g}–{shares[1]:g}× the "
                         f"{'low-frequency fit' if src[s] != 'nominal' else 'nominal drive'}"
                         f"'s), "
                         f"dead time {lag * 1e3:.2f} ms drawn over [0, {top * 1e3:.2f}]")
        out[s] = DriveParams(m, n, lag)
    return FastFit(out, m_iv, l_iv, status, src, tuple(notes))
