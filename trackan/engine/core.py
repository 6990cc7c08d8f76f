"""Offline replay of the registered controllers on a FieldRun's references (docs/controllers.md).

`replay` runs one gain set per controller and keeps traces; `replay_batch` runs a table of gain
sets of one controller and keeps only metrics, for sweeps. Both go through the compiled kernels
of `trackan.engine.kernels` (one per controller, found through the registry
`trackan.control.CONTROLLERS`); `trackan.engine.reference` holds the plain-Python oracle they are
tested against.

The plant of each side is the drive model with (m, n) — and the dead time of
`trackan.model.drive.DriveParams.zoh_lag`, the first part of each period still under the
previous command — from ``plant`` (default nominal) and the load from ``disturbance``:
``"reconstructed"`` (the default: the Savitzky–Golay estimate
`trackan.model.drive.reconstruct_load`), ``"exact"`` (the residual of the log under the same
discrete model the replay integrates, `trackan.model.drive.invert_load`: the log's own
controller with its own gains replays as the log, to rounding), ``"none"``, or a mapping side →
array [V] on the run's samples. Either load from the log is a time series: the thrust's
dependence on slip (hence on ω) is not modelled, so a log of a chattering controller hands its
load chatter to every controller replayed on it (``benchmarks/bench_fidelity.py`` measures
what that costs; the exact residual reproduces the log and carries more of that chatter, which
is why it is not yet the default).

With ``plant=CoupledPlant(...)`` (`trackan.model.plant`) both sides run together on the coupled
plant — each drive's thrust depends on its slip, so on ω, the body speed and the yaw
rate, and the body couples the sides — and the result says so (``plant_model="coupled"``,
else ``"one-track"``). The run then needs both sides' ω, u and the body signals ``v`` and
``yaw_rate``; the residuals d_L, d_R, R, Mz that the model does not explain come from
`trackan.model.plant.invert_exact` on the logged states (optionally smoothed first by
``state_filter``) and commands, on the log's clock — ``disturbance="exact"``, the default on
this path — together with the rounding that inversion leaves per state, so the logged
controller with its own gains replays its log to the bit. ``"none"`` runs the model alone; a
mapping gives ``left``, ``right`` (and ``R``, ``Mz``) arrays. A pair diverges as one plant (see
`trackan.engine.kernels._common`). With ``rate_hz`` the residuals are held on the finer clock
and the identity holds only at the log's rate.

A coupled plant whose ``sensor`` is ``"mean"`` reads each track's ω as encoder counts
differenced per period do: the controllers see the mean over the period just ended, which the
kernels take as the trapezoid of the plant's ω at the last two samples. The log's ω are then
means, not samples: `mean_sensor_states` moves them onto the samples (y + Δy/2), the plant is
inverted there (`trackan.model.plant.invert_mean`), and what the log's means hold beyond the
trapezoid — noise, quantisation, the curve within a period — is the sensor's own residual
(`mean_sensor_residual`), which every replayed controller sees as the logged one did; the
logged controller still replays its log to the bit. To a loop a period mean is half a period
of dead time, but it also averages: a chattering controller's alternation is seen at a fraction
of its amplitude, which a dead time alone does not give (on the independent robot family of
``benchmarks/bench_family.py`` it moves the cross-controller RMSE error from 10.5 % to 3.3 %,
median).

The logged references are kept as they are: a path follower that would have reacted to a
different controller is out of scope. Every controller gets the reference's rate as the
central difference of the logged reference (a log whose controller differentiated otherwise
replays with that difference).
When the run has ω and u, the metrics hold the log's own as controller ``logged`` (first), on
the log's clock and window. With ``rate_hz`` above the log's rate the controller and plant run
on a finer clock: the reference is interpolated linearly, the load held. A run diverges when
|ω| exceeds ``omega_bound`` (default 1000 rad/s) or a state or command stops being finite; its
trace ends there and its metrics cover what ran.
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np
import pandas as pd

from trackan._numba import announce_compile
from trackan.control import CONTROLLERS, ControllerSpec, coerce_gains, spec
from trackan.control._gains import gains_to_array
from trackan.engine import kernels as kern
from trackan.errors import FieldRunError, ReplayError, TrackanError
from trackan.metrics import (
    DEFAULT_THRESHOLDS,
    HF_FLOOR,
    HF_TINY,
    METRIC_COLUMNS,
    VerdictThresholds,
    compute_metrics,
    highpass_coeffs,
    improvement,
    verdicts,
    window_slice,
)
from trackan.model.drive import DriveParams, invert_load, reconstruct_load
from trackan.model.plant import DEFECT_TOL, N_PLANT, CoupledPlant, invert_exact, invert_mean
from trackan.run import SIDES, FieldRun

__all__ = [
    "DEFAULT_OMEGA_BOUND",
    "REF_DERIVATIVES",
    "ReplayResult",
    "check_window",
    "replay",
    "replay_batch",
]

#: |ω| [rad/s] beyond which a replay has diverged.
DEFAULT_OMEGA_BOUND = 1e3
#: Loads taken from the log's ω and u.
_FROM_LOG = ("reconstructed", "exact")
#: The controller name of the log's own metrics.
LOGGED = "logged"
#: How the replays take the reference's derivative dω_ref/dt (`_refs`).
REF_DERIVATIVES: tuple[str, ...] = ("central", "backward")
#: The metrics of the command u (NaN in the log's own rows when the log has no u).
U_METRICS: tuple[str, ...] = ("energy", "tv_rate", "hf_share", "reversal_rate",
                              "saturated_share")
#: Body residuals a disturbance mapping may give on the coupled plant (besides the sides').
_BODY = ("R", "Mz")
#: The run's body signals the coupled plant needs (FieldRun vehicle columns).
_BODY_SIGNALS = ("v", "yaw_rate")

StateFilter = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True, slots=True)
class _Prepared:
    """What the kernels need, per side (rows in the order of ``sides``)."""

    sides: tuple[str, ...]
    t: np.ndarray
    ref: np.ndarray  # (ns, N)
    dref: np.ndarray
    dist: np.ndarray
    noise: np.ndarray
    omega0: np.ndarray  # (ns,)
    plants: Mapping[str, DriveParams]
    dt: float
    k0: int
    k1: int
    coupled: CoupledPlant | None = None
    # (10, N) coupled: d_L, d_R, R, Mz, the rounding of the 4 states, the means beyond the sensor
    body: np.ndarray | None = None
    x0: np.ndarray | None = None  # (2,): v, yaw rate at the first sample
    shown: tuple[str, ...] = ()  # sides reported (the coupled plant runs both)
    notes: tuple[str, ...] = ()

    @property
    def plant_model(self) -> str:
        return "one-track" if self.coupled is None else "coupled"

    @property
    def reported(self) -> tuple[str, ...]:
        return self.shown or self.sides


@dataclass(frozen=True)
class ReplayResult:
    """Outcome of `replay`.

    Attributes:
        metrics: DataFrame indexed by (controller, side), columns `METRIC_COLUMNS`.
        traces: (controller, side) → DataFrame indexed by t with ``omega_ref``, the controller's
            trace columns (``omega, u, e`` and, for AITSM, ``s, lambda_hat, d0_hat, d1_hat``)
            and ``d``, as long as the replay ran.
        stability: DataFrame indexed by (controller, side): ``predicted`` (stable / unstable /
            unknown), ``spectral_radius, band, escape, reason`` and ``agrees``: predicted stable
            and the verdict is ok or chattering (inside the predicted band), or predicted
            unstable and the verdict is diverged, chattering or saturated.
        gains: controller → gain set used.
        plant: side → drive (m, n) used (on the coupled plant, its drives).
        dt: replay period [s]; rate_hz: its rate [Hz].
        notes: assumptions and observations worth reading.
        plant_model: ``"coupled"`` (both sides and the body, `trackan.model.plant`) or
            ``"one-track"`` (each side's drive alone under its load).
    """

    metrics: pd.DataFrame
    traces: Mapping[tuple[str, str], pd.DataFrame]
    stability: pd.DataFrame
    gains: Mapping[str, Any]
    plant: Mapping[str, DriveParams]
    dt: float
    rate_hz: float
    u_max: float
    window: tuple[float, float] | None
    disturbance: str
    notes: tuple[str, ...] = field(default=())
    plant_model: str = "one-track"

    def trace(self, controller: str, side: str) -> pd.DataFrame:
        """The trace of one (controller, side)."""
        try:
            return self.traces[(controller, side)]
        except KeyError:
            raise KeyError(f"no trace for ({controller!r}, {side!r}); have {list(self.traces)}"
                           ) from None

    def table2(self, proposed: str = "aitsm", baselines: Sequence[str] = ("smc", "pid")
               ) -> pd.DataFrame:
        """The paper's Table 2 form: MAXE and RMSE per side, with improvements [%]
        (`trackan.metrics.improvement`)."""
        rows = []
        for side in dict.fromkeys(self.metrics.index.get_level_values("side")):
            for crit in ("maxe", "rmse"):
                row: dict[str, Any] = {"side": side, "criterion": crit.upper()}
                p = float(self.metrics.loc[(proposed, side), crit])
                row[proposed] = p
                for bl in baselines:
                    if (bl, side) not in self.metrics.index:
                        continue
                    v = float(self.metrics.loc[(bl, side), crit])
                    row[bl] = v
                    row[f"improvement_vs_{bl}_pct"] = 100.0 * cast(float, improvement(v, p))
                rows.append(row)
        return pd.DataFrame(rows).set_index(["side", "criterion"])


# -- inputs -------------------------------------------------------------------------------------


def _plants(plant: DriveParams | Mapping[str, DriveParams] | None, sides: Sequence[str]
            ) -> dict[str, DriveParams]:
    if plant is None:
        return {s: DriveParams.nominal() for s in sides}
    if isinstance(plant, DriveParams):
        return {s: plant for s in sides}
    missing = [s for s in sides if s not in plant]
    if missing:
        raise ReplayError(f"plant mapping has no entry for side(s) {', '.join(missing)}")
    for s in sides:
        if not isinstance(plant[s], DriveParams):
            raise ReplayError(f"plant[{s!r}] must be a DriveParams, got {type(plant[s]).__name__}")
    return {s: plant[s] for s in sides}


def _side_array(name: str, side: str, values: Any, n: int) -> np.ndarray:
    arr = np.asarray(values, dtype=np.float64)
    if arr.shape != (n,):
        raise ReplayError(f"{name}[{side!r}] must have shape ({n},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ReplayError(f"{name}[{side!r}] holds non-finite values")
    return arr


def _gap_free(run: FieldRun, sides: Sequence[str], disturbance: str | Mapping[str, Any] | None,
              coupled: bool = False) -> tuple[FieldRun, str | None]:
    """The longest stretch of ``run`` where every signal the replay needs is finite, and a note
    saying what was skipped (None when nothing was). A replay cannot cross a gap: the plant and
    the controller states would have to jump over it."""
    if coupled:
        sides = SIDES
        from_log = disturbance is None or disturbance == "exact"
    else:
        from_log = disturbance is None or disturbance in _FROM_LOG
    need = [f"{s}.omega_ref" for s in sides if s in SIDES]
    if from_log:
        need += [f"{s}.{g}" for s in sides if s in SIDES for g in ("omega", "u")]
        if coupled:
            need += list(_BODY_SIGNALS)
    cols = [c for c in need if c in run.data.columns]
    if not cols or len(run.data) < 2:
        return run, None
    ok = np.isfinite(run.data[cols].to_numpy(dtype=np.float64)).all(axis=1)
    if ok.all():
        return run, None
    edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(np.int8), [0]])))
    starts, stops = edges[::2], edges[1::2]
    if starts.size == 0:
        return run, None  # nothing finite: validate() names the column
    i = int(np.argmax(stops - starts))
    a, b = int(starts[i]), int(stops[i])
    if b - a < 2:
        return run, None
    t = run.t
    gaps = int(np.count_nonzero(np.diff(np.concatenate([[1], ok.astype(np.int8)])) == -1))
    note = (f"the run has {int((~ok).sum())} sample(s) without {', '.join(cols)} in {gaps} "
            f"gap(s); replayed the longest gap-free stretch {t[a]:.3f}–{t[b - 1]:.3f} s "
            f"({(b - a) / ok.size:.0%} of the samples)")
    return run.window(float(t[a]), float(t[b - 1])), note


def check_window(t: np.ndarray, window: tuple[float, float] | None) -> slice:
    """The metric window's slice of the times ``t``; a `ReplayError` when it is reversed or
    holds no sample (checked before any work: `trackan.analysis.analyse` asks first)."""
    if window is not None:
        t0, t1 = window
        if not t0 < t1:
            raise ReplayError(f"window must satisfy t0 < t1, got {t0}:{t1}")
    sl = window_slice(t, window)
    if sl.stop - sl.start == 0:
        raise ReplayError(
            f"window {window[0]}:{window[1]} s holds no sample of the run "  # type: ignore[index]
            f"({t[0]:.6g} to {t[-1]:.6g} s)"
        )
    return sl


def _clock(run: FieldRun, rate_hz: float | None, window: tuple[float, float] | None
           ) -> tuple[float, np.ndarray, slice, np.ndarray]:
    """The replay clock: period, times, the metric window's slice and, per replay sample, the
    log sample held (for loads on a finer clock)."""
    t_log = run.t
    dt_log = run.dt
    if rate_hz is None:
        dt, t = dt_log, t_log
    else:
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ReplayError(f"rate_hz must be finite and > 0, got {rate_hz!r}")
        dt = 1.0 / rate_hz
        m = math.floor((t_log[-1] - t_log[0]) / dt + 1e-9) + 1
        t = t_log[0] + dt * np.arange(m)
    sl = check_window(t, window)
    hold = np.clip(np.floor((t - t_log[0]) / dt_log + 1e-9).astype(np.int64), 0, t_log.size - 1)
    return dt, t, sl, hold


def _noise_of(noise: float | Mapping[str, Any] | None, seed: int, i: int, side: str, n: int
              ) -> np.ndarray:
    if noise is None or (isinstance(noise, int | float) and noise == 0):
        return np.zeros(n)
    if isinstance(noise, int | float):
        if not (math.isfinite(noise) and noise > 0):
            raise ReplayError(f"noise must be a finite standard deviation >= 0, got {noise!r}")
        return float(noise) * np.random.default_rng([seed, i]).standard_normal(n)
    if side not in noise:
        raise ReplayError(f"noise mapping has no entry for side {side!r}")
    return _side_array("noise", side, noise[side], n)


def _refs(run: FieldRun, side: str, t: np.ndarray, dt: float, rate_hz: float | None,
          ref_derivative: str = "central") -> tuple[np.ndarray, np.ndarray]:
    """A side's reference on the replay clock and its derivative by the rule
    ``ref_derivative`` (`REF_DERIVATIVES`): ``"central"`` (differences of the neighbours,
    one-sided at the ends: a reference known in advance) or ``"backward"`` (the change over the
    period just ended, 0 at the start: what a controller fed one reference at a time, by a path
    follower say, can take)."""
    ref_log = run.side(side, "omega_ref")
    ref = ref_log if rate_hz is None else np.interp(t, run.t, ref_log)
    if ref.size < 2:
        return ref, np.zeros_like(ref)
    if ref_derivative == "backward":
        dref = np.zeros_like(ref)
        dref[1:] = np.diff(ref) / dt
        return ref, dref
    return ref, np.gradient(ref, dt)


def _prepare(
    run: FieldRun,
    sides: Sequence[str],
    plant: DriveParams | Mapping[str, DriveParams] | CoupledPlant | None,
    disturbance: str | Mapping[str, Any] | None,
    noise: float | Mapping[str, Any] | None,
    seed: int,
    rate_hz: float | None,
    window: tuple[float, float] | None,
    state_filter: StateFilter | None = None,
    ref_derivative: str = "central",
) -> tuple[_Prepared, str]:
    bad = [s for s in sides if s not in SIDES]
    if ref_derivative not in REF_DERIVATIVES:
        raise ReplayError(f"ref_derivative must be one of {', '.join(REF_DERIVATIVES)}, got "
                          f"{ref_derivative!r}")
    if bad or not sides:
        raise ReplayError(f"sides must be among {SIDES}, got {list(sides)}")
    if isinstance(plant, CoupledPlant):
        return _prepare_coupled(run, sides, plant, disturbance, noise, seed, rate_hz, window,
                                state_filter, ref_derivative)
    if state_filter is not None:
        raise ReplayError("state_filter applies to the coupled plant's inversion; the plant "
                          "here is one-track (pass plant=CoupledPlant(...))")
    if disturbance is None:
        disturbance = "reconstructed"
    need = [f"{s}.omega_ref" for s in sides]
    if isinstance(disturbance, str):
        if disturbance not in (*_FROM_LOG, "none"):
            raise ReplayError(
                f"disturbance must be 'reconstructed', 'exact', 'none' or a mapping "
                f"side → array, got {disturbance!r}"
            )
        if disturbance in _FROM_LOG:
            need += [f"{s}.{g}" for s in sides for g in ("omega", "u")]
        dist_name = disturbance
    else:
        dist_name = "given"
    try:
        run.validate(need)
    except FieldRunError as err:
        raise ReplayError(f"cannot replay: {err}") from err
    plants = _plants(plant, sides)
    dt_log = run.dt
    n_log = run.t.size
    dt, t, sl, hold = _clock(run, rate_hz, window)
    refs, drefs, dists, noises, w0s = [], [], [], [], []
    for i, side in enumerate(sides):
        ref, dref = _refs(run, side, t, dt, rate_hz, ref_derivative)
        if isinstance(disturbance, str):
            if disturbance == "none":
                d_log = np.zeros(n_log)
            else:
                load = invert_load if disturbance == "exact" else reconstruct_load
                try:
                    d_log = load(run.side(side, "omega"), run.side(side, "u"), dt_log,
                                 plants[side])
                except FieldRunError as err:
                    raise ReplayError(f"{run.meta.source}: {side}: {err}") from err
        else:
            if side not in disturbance:
                raise ReplayError(f"disturbance mapping has no entry for side {side!r}")
            d_log = _side_array("disturbance", side, disturbance[side], n_log)
        dist = d_log if rate_hz is None else d_log[hold]
        nz = _noise_of(noise, seed, i, side, t.size)
        cols = run.data.columns
        w0 = float(run.data[f"{side}.omega"].iloc[0]) if f"{side}.omega" in cols else ref[0]
        if not math.isfinite(w0):
            w0 = float(ref[0])
        refs.append(ref)
        drefs.append(dref)
        dists.append(dist)
        noises.append(nz)
        w0s.append(w0)
    prep = _Prepared(tuple(sides), t, np.ascontiguousarray(np.stack(refs)),
                     np.ascontiguousarray(np.stack(drefs)), np.ascontiguousarray(np.stack(dists)),
                     np.ascontiguousarray(np.stack(noises)), np.asarray(w0s, dtype=np.float64),
                     plants, dt, sl.start, sl.stop)
    return prep, dist_name


def _logged_states(run: FieldRun, state_filter: StateFilter | None) -> np.ndarray:
    """The logged states (N, 4): ω_L, ω_R, v, yaw rate, through ``state_filter`` if given."""
    X = np.stack([run.side("left", "omega"), run.side("right", "omega"),
                  run.data["v"].to_numpy(dtype=np.float64),
                  run.data["yaw_rate"].to_numpy(dtype=np.float64)], axis=1)
    if state_filter is None:
        return X
    try:
        Y = np.asarray(state_filter(X.copy()), dtype=np.float64)
    except Exception as err:  # a user's callable: say where it failed, keep the cause
        raise ReplayError(f"state_filter failed: {type(err).__name__}: {err}") from err
    if Y.shape != X.shape:
        raise ReplayError(f"state_filter must return an array of shape {X.shape}, got "
                          f"{Y.shape}")
    if not np.isfinite(Y).all():
        raise ReplayError("state_filter returned non-finite states")
    return Y


def _prepare_coupled(
    run: FieldRun,
    sides: Sequence[str],
    plant: CoupledPlant,
    disturbance: str | Mapping[str, Any] | None,
    noise: float | Mapping[str, Any] | None,
    seed: int,
    rate_hz: float | None,
    window: tuple[float, float] | None,
    state_filter: StateFilter | None,
    ref_derivative: str = "central",
) -> tuple[_Prepared, str]:
    """The coupled plant's inputs: both sides always (they share the body; ``sides`` are the
    ones reported), residuals d_L, d_R, R, Mz on the replay clock."""
    if disturbance is None or disturbance == "exact":
        kind = "exact"
    elif disturbance == "none":
        kind = "none"
    elif isinstance(disturbance, str):
        raise ReplayError(
            f"on the coupled plant the disturbance must be 'exact' (the default: the residuals "
            f"of the inverted model), 'none' or a mapping of left, right (and R, Mz) → array, "
            f"got {disturbance!r}")
    else:
        kind = "given"
    need = [f"{s}.omega_ref" for s in SIDES]
    if kind == "exact":
        need += [f"{s}.{g}" for s in SIDES for g in ("omega", "u")]
        missing = [c for c in (*need, *_BODY_SIGNALS) if c not in run.data.columns]
        if missing:
            raise ReplayError(
                f"cannot replay on the coupled plant: {run.meta.source} has no "
                f"{', '.join(missing)} (it needs both sides' omega, u and the body's v and "
                f"yaw_rate); replay on a one-track plant (a DriveParams) instead")
        need += list(_BODY_SIGNALS)
    elif state_filter is not None:
        raise ReplayError("state_filter applies to the inversion of the logged states "
                          "(disturbance='exact')")
    try:
        run.validate(need)
    except FieldRunError as err:
        raise ReplayError(f"cannot replay: {err}") from err
    dt_log = run.dt
    n_log = run.t.size
    dt, t, sl, hold = _clock(run, rate_hz, window)
    try:
        plant.row(dt)
        if rate_hz is not None:
            plant.row(dt_log)
    except TrackanError as err:
        raise ReplayError(f"cannot replay on this plant: {err}") from err
    notes: list[str] = []
    cols = run.data.columns
    sensed = np.zeros((n_log, 2))
    if kind == "exact":
        X = _logged_states(run, state_filter)
        U = np.stack([run.side("left", "u"), run.side("right", "u")], axis=1)
        if plant.sensor == "mean":
            X, D, E, moved = invert_mean(mean_sensor_states(X), U, plant, dt_log)
            sensed = mean_sensor_residual(run, X)
            defect = 0.0 if np.isfinite(D).all() and np.isfinite(X).all() else math.inf
            if moved:
                notes.append(f"period-mean sensor: {moved} of {n_log} periods could not reach "
                             f"the speed estimated at their end; it was moved to where they "
                             f"lead (the sensor's residual keeps what the log measured)")
        else:
            D, defect, E = invert_exact(X, U, plant, dt_log)
        if not (defect < DEFECT_TOL):
            raise ReplayError(
                f"{run.meta.source}: the coupled plant cannot reproduce the logged states "
                f"(inversion defect {defect:.3g}); check the plant's parameters and units")
        x_start = X[0]
    else:
        if kind == "none":
            D = np.zeros((n_log, 4))
        else:
            if not isinstance(disturbance, Mapping):
                raise ReplayError(f"disturbance must be 'exact', 'none' or a mapping, got "
                                  f"{type(disturbance).__name__}")
            extra = [k for k in disturbance if k not in (*SIDES, *_BODY)]
            if extra:
                raise ReplayError(f"disturbance mapping: unknown key(s) {extra}; the coupled "
                                  f"plant takes left, right, R, Mz")
            D = np.zeros((n_log, 4))
            for i, key in enumerate((*SIDES, *_BODY)):
                if key in disturbance:
                    D[:, i] = _side_array("disturbance", key, disturbance[key], n_log)
                elif key in SIDES:
                    raise ReplayError(f"disturbance mapping has no entry for side {key!r}")
        w0 = []
        for side in SIDES:
            w = float(run.data[f"{side}.omega"].iloc[0]) if f"{side}.omega" in cols else math.nan
            w0.append(w if math.isfinite(w) else float(run.side(side, "omega_ref")[0]))
        # the body from the log when it has one, else rolling without slip
        v0 = plant.sprocket_radius * (w0[0] + w0[1]) / 2.0
        r0 = plant.sprocket_radius * (w0[1] - w0[0]) / plant.track_gauge
        if "v" in cols and math.isfinite(float(run.data["v"].iloc[0])):
            v0 = float(run.data["v"].iloc[0])
        if "yaw_rate" in cols and math.isfinite(float(run.data["yaw_rate"].iloc[0])):
            r0 = float(run.data["yaw_rate"].iloc[0])
        x_start = np.array([w0[0], w0[1], v0, r0])
    if kind != "exact":
        E = np.zeros((n_log, 4))
    if rate_hz is not None:
        D = D[hold]
        E = np.zeros((t.size, 4))  # the rounding of the log's clock means nothing on another
        sensed = sensed[hold]
        if kind == "exact":
            notes.append(f"the residuals are the log's at {1 / dt_log:g} Hz, held on the "
                         f"{1 / dt:g} Hz clock: the logged controller replays as the log only "
                         f"at the log's rate")
    refs, drefs, noises = [], [], []
    for i, side in enumerate(SIDES):
        ref, dref = _refs(run, side, t, dt, rate_hz, ref_derivative)
        refs.append(ref)
        drefs.append(dref)
        noises.append(_noise_of(noise, seed, i, side, t.size))
    prep = _Prepared(SIDES, t, np.ascontiguousarray(np.stack(refs)),
                     np.ascontiguousarray(np.stack(drefs)), np.ascontiguousarray(D[:, :2].T),
                     np.ascontiguousarray(np.stack(noises)),
                     np.asarray(x_start[:2], dtype=np.float64),
                     {"left": plant.left, "right": plant.right}, dt, sl.start, sl.stop,
                     coupled=plant, body=np.ascontiguousarray(np.concatenate([D, E, sensed], 1).T),
                     x0=np.asarray(x_start[2:], dtype=np.float64), shown=tuple(sides),
                     notes=tuple(notes))
    return prep, kind


def mean_sensor_states(X: np.ndarray) -> np.ndarray:
    """The logged states with each track's ω moved from the period's mean (what encoder
    counts differenced per period give) onto the sample: ω(t_k) ≈ y_k + (y_k − y_{k−1})/2, the
    means being at the periods' middles."""
    X = np.array(X, dtype=np.float64, copy=True)
    y = X[:, :2].copy()
    X[1:, :2] = y[1:] + 0.5 * (y[1:] - y[:-1])
    return X


def mean_sensor_residual(run: FieldRun, X: np.ndarray) -> np.ndarray:
    """What is left of the log's means after the replay kernels' period-mean sensor (the
    trapezoid of the last two samples of the states X) — the sensor's own residual (noise,
    quantisation, curvature), which every replayed controller then sees as the logged one did:
    ``y_k − (ω_{k−1} + ω_k)/2`` in the kernels' arithmetic, so that on the logged states the
    sensor gives the log's y to the bit (where the difference is exact, Sterbenz)."""
    y = np.stack([run.side("left", "omega"), run.side("right", "omega")], axis=1)
    sensed = np.zeros_like(y)
    sensed[1:] = y[1:] - 0.5 * (X[:-1, :2] + X[1:, :2])
    return sensed


# -- kernels --------------------------------------------------------------------------------------


def _arrange(sp: ControllerSpec, mat: np.ndarray, gains: Sequence[Any]
             ) -> tuple[np.ndarray, np.ndarray]:
    """Sort sets so every block of `BLOCK` rows shares the spec's block key; pad groups.

    Returns (arranged matrix, original index per row, −1 for padding).
    """
    keys = [sp.block_key(g) for g in gains]
    order = sorted(range(len(gains)), key=lambda i: keys[i])
    rows: list[int] = []
    idx: list[int] = []
    for _, grp in itertools.groupby(order, key=keys.__getitem__):
        members = list(grp)
        pad = (-len(members)) % kern.BLOCK
        rows += members + [members[-1]] * pad
        idx += members + [-1] * pad
    return np.ascontiguousarray(mat[rows]), np.asarray(idx, dtype=np.int64)


def _run_kernel(sp: ControllerSpec, mat: np.ndarray, gains: Sequence[Any], pr: _Prepared,
                u_max: float, omega_bound: float, cutoff_hz: float, record: bool,
                k0: int, k1: int) -> tuple[np.ndarray, np.ndarray | None]:
    """Accumulators (S, ns, N_ACC) in the order of ``gains``, and traces (ns, ntr, N) of the
    first set."""
    G, idx = _arrange(sp, mat, gains)
    hb, ha, hzi = highpass_coeffs(pr.dt, cutoff_hz)
    ns, n = pr.ref.shape
    prow = np.zeros(len(kern.PLANT_FIELDS))
    for i, s in enumerate(pr.sides):
        try:
            prow[3 * i:3 * i + 3] = pr.plants[s].zoh_lag(pr.dt)
        except TrackanError as err:
            raise ReplayError(f"cannot replay on this plant: {err}") from err
    P = np.ascontiguousarray(np.broadcast_to(prow, (G.shape[0], prow.size)))
    if pr.coupled is not None and pr.body is not None and pr.x0 is not None:
        C = np.ascontiguousarray(np.broadcast_to(pr.coupled.row(pr.dt), (G.shape[0], N_PLANT)))
        body = np.ascontiguousarray(pr.body[None])
        x0 = pr.x0
    else:
        C, body, x0 = np.zeros((1, N_PLANT)), np.zeros((1, 10, 1)), np.zeros(2)
    plant = kern.PlantInputs(P, np.ascontiguousarray(pr.dist[None]),
                             np.zeros(G.shape[0], dtype=np.int64), C, body,
                             np.asarray(x0, dtype=np.float64), pr.coupled is not None)
    drive = kern.DriveInputs(pr.ref, pr.dref, pr.noise, np.zeros(ns), pr.omega0)
    cfg = kern.AccConfig(float(pr.dt), float(u_max), float(omega_bound), int(k0), int(k1),
                         hb, ha, hzi, False)
    # the recorded set must sit in row 0: with a single set it does (padding copies it)
    tr = np.full((ns, len(sp.trace), n), np.nan) if record else np.zeros((ns, 1, 1))
    out = np.zeros((G.shape[0], ns, kern.N_ACC))
    run, parallel = kern.choose_kernel(sp.kernel, pr.coupled is not None,
                                       float(G.shape[0]) * ns * n)
    announce_compile(run, f"the {sp.name} replay kernel ({'coupled' if pr.coupled else 'one-track'}"
                          f" plant{', parallel' if parallel else ''})")
    kern.run_blocks(run, parallel, G, drive, plant, cfg, record, tr, out)
    res = np.empty((len(gains), ns, kern.N_ACC))
    keep = idx >= 0
    res[idx[keep]] = out[keep]
    return res, (tr if record else None)


def _finalize(acc: np.ndarray, t: np.ndarray, dt: float, th: VerdictThresholds,
              ref_rms: float = 0.0) -> dict[str, np.ndarray]:
    """Metrics of one side from its accumulators (S, N_ACC); ``ref_rms``, the reference's RMS
    over the window, for the ``off-track`` verdict."""
    n = acc[:, kern.ACC_N]
    nn = np.maximum(n, 1.0)
    span = nn * dt
    den = acc[:, kern.ACC_S2] - acc[:, kern.ACC_S1] ** 2 / nn
    live = (den > HF_FLOOR * acc[:, kern.ACC_SU2]) & (den > HF_TINY)
    hf = np.minimum(1.0, np.where(live, acc[:, kern.ACC_HF] / np.where(live, den, 1.0), 0.0))
    sat = acc[:, kern.ACC_SAT] / nn
    rev = acc[:, kern.ACC_REV] / span
    div = acc[:, kern.ACC_DIV]
    diverged = div >= 0
    div_t = np.where(diverged, t[0] + np.maximum(div, 0) * dt, np.nan)
    return {
        "rmse": np.sqrt(acc[:, kern.ACC_SE2] / nn),
        "maxe": acc[:, kern.ACC_MAXE],
        "iae": acc[:, kern.ACC_SAE] * dt,
        "energy": acc[:, kern.ACC_SU2] * dt,
        "tv_rate": acc[:, kern.ACC_TV] / span,
        "hf_share": hf,
        "reversal_rate": rev,
        "verdict": verdicts(diverged, sat, hf, rev, dt, th,
                            np.sqrt(acc[:, kern.ACC_SE2] / nn), ref_rms),
        "diverged_at": div_t,
        "saturated_share": sat,
        "projection_share": acc[:, kern.ACC_PROJ] / nn,
        "samples": n,
        "div_k": div,
    }


def _metrics_for(sp: ControllerSpec, mat: np.ndarray, gains: Sequence[Any], pr: _Prepared,
                 u_max: float, omega_bound: float, cutoff_hz: float, th: VerdictThresholds,
                 record: bool) -> tuple[dict[str, dict[str, np.ndarray]], np.ndarray | None]:
    """side → metric arrays (one entry per gain set), and the traces of set 0."""
    acc, tr = _run_kernel(sp, mat, gains, pr, u_max, omega_bound, cutoff_hz, record, pr.k0,
                          pr.k1)
    n_all = pr.ref.shape[1]
    empty = np.flatnonzero((acc[:, :, kern.ACC_N] == 0).any(axis=1))
    if empty.size and (pr.k0 > 0 or pr.k1 < n_all):
        # diverged before the window: metrics over everything that ran instead
        sub = [gains[int(i)] for i in empty]
        acc2, _ = _run_kernel(sp, mat[empty], sub, pr, u_max, omega_bound, cutoff_hz, False, 0,
                              n_all)
        for q, i in enumerate(empty):
            for sd in range(acc.shape[1]):
                if acc[i, sd, kern.ACC_N] == 0:
                    acc[i, sd] = acc2[q, sd]
    rms = [float(np.sqrt(np.mean(pr.ref[sd, pr.k0:pr.k1] ** 2))) if pr.k1 > pr.k0 else 0.0
           for sd in range(len(pr.sides))]
    return {s: _finalize(acc[:, sd], pr.t, pr.dt, th, rms[sd])
            for sd, s in enumerate(pr.sides)}, tr


def fit_cutoff(cutoff_hz: float, dt: float) -> tuple[float, str | None]:
    """The high-pass cutoff of ``hf_share`` usable at period ``dt``: ``cutoff_hz`` when it lies
    below half the rate; else a quarter of the rate, with a note saying so (a 15 Hz log has no
    content above 10 Hz to measure chattering by)."""
    fs = 1.0 / dt
    if not (math.isfinite(cutoff_hz) and cutoff_hz > 0):
        raise ReplayError(f"cutoff_hz must be finite and > 0, got {cutoff_hz!r}")
    if cutoff_hz < fs / 2:
        return cutoff_hz, None
    return fs / 4, (f"hf_share: the {cutoff_hz:g} Hz cutoff is not below half the {fs:g} Hz "
                    f"clock; measured above {fs / 4:g} Hz (a quarter of the rate) instead")


def _logged_rows(run: FieldRun, sides: Sequence[str], u_max: float,
                 window: tuple[float, float] | None, cutoff_hz: float, th: VerdictThresholds
                 ) -> list[dict[str, Any]]:
    """The log's own metrics per side (controller `LOGGED`), on the log's clock; none when a
    side lacks a finite ω or ω_ref. A log without a finite u of every side (no voltage
    logged) still has its tracking measured — rmse, maxe, iae and the verdict's ``off-track``
    test — and the metrics of u (`U_METRICS`) are NaN: not known, never 0."""
    cols = run.data.columns
    if not all(f"{s}.{g}" in cols for s in sides for g in ("omega", "omega_ref")):
        return []
    refs = {s: (run.side(s, "omega_ref"), run.side(s, "omega")) for s in sides}
    if not all(np.isfinite(r).all() and np.isfinite(w).all() for r, w in refs.values()):
        return []
    us = {s: run.side(s, "u") if f"{s}.u" in cols else None for s in sides}
    has_u = all(u is not None and np.isfinite(u).all() for u in us.values())
    rows = []
    for side in sides:
        ref, w = refs[side]
        u_side = us[side]
        u = u_side if has_u and u_side is not None else np.zeros_like(w)
        m = compute_metrics(run.t, ref - w, u, dt=run.dt, u_max=u_max, window=window,
                            cutoff_hz=cutoff_hz, thresholds=th, ref=ref)
        rec: dict[str, Any] = {"controller": LOGGED, "side": side}
        rec.update({k: getattr(m, k) for k in METRIC_COLUMNS})
        rec["diverged_at"] = None
        if not has_u:  # the verdict of u = 0 is the tracking's alone: ok or off-track
            rec.update(dict.fromkeys(U_METRICS, math.nan))
        rows.append(rec)
    return rows


# -- public -------------------------------------------------------------------------------------


def _agrees(stable: bool, verdict: str) -> bool:
    """Does the replay's verdict match the prediction? Chattering fits both: a stable switching
    law chatters inside its predicted band; an unstable one ends bang-bang at the limits."""
    if stable:
        return verdict in ("ok", "chattering", "off-track")
    return verdict in ("diverged", "chattering", "saturated")


def _check_common(u_max: float, omega_bound: float) -> None:
    if not (u_max > 0):
        raise ReplayError(f"u_max must be > 0 (use math.inf for no limit), got {u_max!r}")
    if not (omega_bound > 0):
        raise ReplayError(f"omega_bound must be > 0, got {omega_bound!r}")


def _sides_of(side: str | Sequence[str]) -> tuple[str, ...]:
    if isinstance(side, str):
        return SIDES if side == "both" else (side,)
    return tuple(side)


def replay(
    run: FieldRun,
    controllers: Sequence[str] = ("aitsm", "smc", "pid"),
    gains: Mapping[str, Any] | None = None,
    plant: DriveParams | Mapping[str, DriveParams] | CoupledPlant | None = None,
    disturbance: str | Mapping[str, Any] | None = None,
    u_max: float = 24.0,
    window: tuple[float, float] | None = None,
    noise: float | Mapping[str, Any] | None = None,
    seed: int = 0,
    rate_hz: float | None = None,
    *,
    sides: str | Sequence[str] = "both",
    omega_bound: float = DEFAULT_OMEGA_BOUND,
    cutoff_hz: float = 10.0,
    thresholds: VerdictThresholds = DEFAULT_THRESHOLDS,
    logged: bool = True,
    state_filter: StateFilter | None = None,
    ref_derivative: str = "central",
) -> ReplayResult:
    """Replay controllers on the logged references of ``run`` (see the module docstring).

    Args:
        run: the FieldRun (needs ``<side>.omega_ref``; ``omega`` and ``u`` for the reconstructed
            load).
        controllers: names in the registry `trackan.control.CONTROLLERS`.
        gains: controller → gain dataclass or mapping of fields (defaults: the spec's).
        plant: one DriveParams for both sides, or side → DriveParams (default nominal): the
            one-track plant; or a `trackan.model.plant.CoupledPlant`: both sides and the body
            together (the run needs both sides' ω, u and the body's ``v``, ``yaw_rate``; both
            sides always run, ``sides`` picks the ones reported).
        disturbance: one-track: ``"reconstructed"`` (the default), ``"exact"``, ``"none"`` or
            side → load array [V]. Coupled: ``"exact"`` (the default: the residuals d_L, d_R,
            R, Mz of `trackan.model.plant.invert` on the logged states and commands), ``"none"``
            or a mapping ``left``, ``right`` [V] (and optionally ``R`` [V], ``Mz`` [V·m]) →
            array on the run's samples.
        u_max: command limit [V].
        window: (t0, t1) [s] for the metrics (the replay always runs the whole run).
        noise: measurement-noise standard deviation [rad/s] added to the ω the controller sees
            (seeded by ``seed`` and the side), or side → array on the replay clock.
        seed: seed of the noise.
        rate_hz: controller/plant rate (default the log's).
        sides: ``"both"``, ``"left"``, ``"right"``.
        omega_bound: |ω| beyond which the replay has diverged [rad/s].
        cutoff_hz: high-pass cutoff of ``hf_share`` [Hz].
        thresholds: verdict thresholds.
        logged: put the log's own metrics first, as controller ``logged`` (when every side
            has ω and u).
        state_filter: coupled plant only: a function applied to the (N, 4) logged states
            (ω_L, ω_R, v, yaw rate) before the inversion, returning the same shape (e.g. a
            sensor-noise estimator's smoother); None inverts the states as logged (exact).
        ref_derivative: how the controllers take dω_ref/dt (`REF_DERIVATIVES`, `_refs`):
            ``"central"`` (the default) or ``"backward"`` (the change over the last period;
            the logged controller replays its log exactly only with the rule it ran).
    """
    _check_common(u_max, omega_bound)
    unknown = [c for c in controllers if c not in CONTROLLERS]
    if unknown or not controllers:
        raise ReplayError(f"unknown controller(s) {unknown}; choose from {list(CONTROLLERS)}")
    gains = dict(gains or {})
    extra = [k for k in gains if k not in CONTROLLERS]
    if extra:
        raise ReplayError(f"gains for unknown controller(s) {extra}")
    used = {c: coerce_gains(c, gains.get(c)) for c in controllers}
    coupled = isinstance(plant, CoupledPlant)
    run, gap_note = _gap_free(run, _sides_of(sides), disturbance, coupled)
    pr, dist_name = _prepare(run, _sides_of(sides), plant, disturbance, noise, seed, rate_hz,
                             window, state_filter, ref_derivative)
    log_cutoff, _ = fit_cutoff(cutoff_hz, run.dt)
    rows: list[dict[str, Any]] = (_logged_rows(run, pr.reported, u_max, window, log_cutoff,
                                               thresholds) if logged else [])
    stab_rows: list[dict[str, Any]] = []
    traces: dict[tuple[str, str], pd.DataFrame] = {}
    notes: list[str] = [gap_note] if gap_note else []
    notes += pr.notes
    if coupled:
        notes.append("stability predictions use each side's drive (m, n) alone, not the "
                     "coupled plant")
    cutoff_hz, cut_note = fit_cutoff(cutoff_hz, pr.dt)
    if cut_note:
        notes.append(cut_note)
    for c in controllers:
        sp = spec(c)
        g = used[c]
        notes += sp.notes(g)
        mat = np.array([g.as_row()], dtype=np.float64)
        per_side, tr = _metrics_for(sp, mat, [g], pr, u_max, omega_bound, cutoff_hz, thresholds,
                                    True)
        if tr is None:  # pragma: no cover - record=True always returns traces
            raise RuntimeError("the kernel returned no trace")
        for sd, side in enumerate(pr.sides):
            if side not in pr.reported:
                continue
            m = per_side[side]
            rec: dict[str, Any] = {"controller": c, "side": side}
            rec.update({k: m[k][0] for k in METRIC_COLUMNS})
            rec["diverged_at"] = None if math.isnan(m["diverged_at"][0]) else float(
                m["diverged_at"][0])
            rows.append(rec)
            if sp.projection and m["projection_share"][0] > 0:
                notes.append(f"{c} {side}: {sp.projection} projection active in "
                             f"{100 * m['projection_share'][0]:.1f} % of the steps")
            dk = int(m["div_k"][0])
            nrec = dk if dk >= 0 else pr.ref.shape[1]
            df = pd.DataFrame({"omega_ref": pr.ref[sd, :nrec]},
                              index=pd.Index(pr.t[:nrec], name="t"))
            for i, col in enumerate(sp.trace):
                df[col] = tr[sd, i, :nrec]
            df["d"] = pr.dist[sd, :nrec]
            traces[(c, side)] = df
            rep = sp.stability(g, *pr.plants[side].zoh(pr.dt), pr.dt)
            pred = "unknown" if rep.stable is None else ("stable" if rep.stable else "unstable")
            agrees = None if rep.stable is None else _agrees(rep.stable, rec["verdict"])
            stab_rows.append({"controller": c, "side": side, "predicted": pred,
                              "spectral_radius": rep.spectral_radius, "band": rep.band,
                              "escape": rep.escape, "reason": rep.reason, "agrees": agrees})
            if agrees is False:
                notes.append(f"{c} {side}: predicted {pred} but the replay says "
                             f"{rec['verdict']}")
    lagged = [s for s in pr.sides if pr.coupled is None and pr.plants[s].lag > 0]
    if lagged:
        notes.append(f"the predicted stability is for the drive without its dead time "
                     f"({', '.join(f'{s} {pr.plants[s].lag * 1e3:.2f} ms' for s in lagged)}); "
                     "the replay integrates it")
    metrics = pd.DataFrame(rows).set_index(["controller", "side"])[list(METRIC_COLUMNS)]
    stability = pd.DataFrame(stab_rows).set_index(["controller", "side"])
    return ReplayResult(
        metrics=metrics, traces=traces, stability=stability, gains=used,
        plant=dict(pr.plants), dt=pr.dt, rate_hz=1.0 / pr.dt, u_max=u_max,
        window=window, disturbance=dist_name, notes=tuple(dict.fromkeys(notes)),
        plant_model=pr.plant_model,
    )


def replay_batch(
    run: FieldRun,
    controller: str,
    gains_table: pd.DataFrame | Sequence[Any],
    side: str = "both",
    plant: DriveParams | Mapping[str, DriveParams] | CoupledPlant | None = None,
    disturbance: str | Mapping[str, Any] | None = None,
    u_max: float = 24.0,
    window: tuple[float, float] | None = None,
    noise: float | Mapping[str, Any] | None = None,
    seed: int = 0,
    rate_hz: float | None = None,
    *,
    omega_bound: float = DEFAULT_OMEGA_BOUND,
    cutoff_hz: float = 10.0,
    thresholds: VerdictThresholds = DEFAULT_THRESHOLDS,
    state_filter: StateFilter | None = None,
    ref_derivative: str = "central",
) -> pd.DataFrame:
    """Metrics of many gain sets of one controller, no traces (for sweeps).

    ``gains_table``: a DataFrame whose columns are field names of the controller's gain
    dataclass (absent columns take the defaults), or a list of gain dataclasses. Returns one row
    per gain set and side: ``set`` (row number), ``side``, every gain field, then the metric
    columns of `replay` plus ``projection_share``. ``plant``, ``disturbance`` and
    ``state_filter``, ``ref_derivative`` as in `replay` (a `trackan.model.plant.CoupledPlant`
    runs both sides of every set together; ``side`` picks the rows returned).
    """
    _check_common(u_max, omega_bound)
    if controller not in CONTROLLERS:
        raise ReplayError(f"unknown controller {controller!r}; choose from {list(CONTROLLERS)}")
    sp = spec(controller)
    if len(gains_table) == 0:
        raise ReplayError("the gains table is empty")
    if isinstance(gains_table, pd.DataFrame):
        mat, glist = gains_to_array(sp.gains, gains_table)
    else:
        glist = [coerce_gains(controller, g) for g in gains_table]
        mat, glist = gains_to_array(sp.gains, None, glist)
    run, gap_note = _gap_free(run, _sides_of(side), disturbance,
                              isinstance(plant, CoupledPlant))
    if gap_note:
        warnings.warn(gap_note, stacklevel=2)
    pr, _ = _prepare(run, _sides_of(side), plant, disturbance, noise, seed, rate_hz, window,
                     state_filter, ref_derivative)
    cutoff_hz, _note = fit_cutoff(cutoff_hz, pr.dt)
    gain_cols = pd.DataFrame([g.to_dict() for g in glist])
    per_side, _ = _metrics_for(sp, mat, glist, pr, u_max, omega_bound, cutoff_hz, thresholds,
                               False)
    frames = []
    for s in pr.reported:
        m = per_side[s]
        df = pd.DataFrame({"set": np.arange(len(glist)), "side": s})
        df = pd.concat([df, gain_cols], axis=1)
        for k in (*METRIC_COLUMNS, "projection_share"):
            df[k] = m[k]
        frames.append(df)
    return pd.concat(frames, ignore_index=True)
