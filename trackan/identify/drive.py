"""Identifying the drive plant ``m·dω/dt + n·ω + d = u`` of each track from a log.

The model is the exact discretisation of docs/controllers.md §1 at the log's period dt,
``ω[k+1] = a·ω[k] + b·(u[k] − d[k])`` with ``a = exp(−n·dt/m)``, ``b = (1 − a)/n``, and the
load a sum of basis terms of the logged speed (``load_model``):

* ``"constant"``: ``d = d0``;
* ``"coulomb"`` (default): ``d = d0 + dc·sgn(ω)``;
* ``"paper"``: ``d = d0 + d1·|ω|`` (the shape of the paper's bound D0 + D1·|ω|);
* ``"coulomb+paper"``: all three;
* ``"traction"``: ``d = d0 + kv·dv/dt + kr·dr/dt`` with the logged body speed v and yaw rate r
  (the thrust that accelerates the body, reflected into the drive);
* ``"drift"``: ``d(t)`` piecewise linear in time with knots every `DRIFT_S` seconds (a load
  that changes along the run, as terrain does), parameters ``d@<t>s``; a run longer than
  `DRIFT_MAX_KNOTS` seconds gets `DRIFT_MAX_KNOTS` knots spread evenly (the fit's cost grows
  with the square of the knot count: 600 knots took minutes on a 10-minute run).

On a driving log the drive also accelerates the vehicle through the track: without slip that
thrust is ``M/2·r_s·dω/dt`` per side and shows up as inertia, so what a driving log identifies is
the effective ``m_eff = m + G·M·r_s/2`` the controller sees (G: volts per newton of track
force). ``"traction"`` tries to separate the two through the logged body acceleration, which
works only as far as v is measured well.

Two stages (``method="ls+oe"``):

1. Linear least squares on the one-step equation, regressors ``[ω[k], u[k], −φ(ω[k])]`` and
   target ω[k+1], mapped back to (m, n, load) — fast, and unbiased when the speed noise is small
   against the speed's variation.
2. Output error: `scipy.optimize.least_squares` on the simulated trajectory (each contiguous
   segment started from its first logged speed; the load basis evaluated on the logged speed,
   so the simulation stays linear and runs as one IIR filter), started from stage 1. ``loss``
   may be any of least_squares' robust losses.

Uncertainty (``interval``, default ``"hac"``). The output-error residuals of a log are rarely
white: a load the model lacks (terrain that changes along the run, a brake that wanders) leaves
a slow, smooth residual, and ``s²·(JᵀJ)⁻¹`` then understates the spread of m and n several
times over (issue 14: the bench sample's coulomb fit gave m ± 5 % around an estimate 7 % off).
So the default is the Newey–West HAC sandwich (`_intervals.hac_covariance`): ``B·S·B`` with the
long-run covariance S of the scores ``J_k·r_k`` summed with Bartlett weights up to Andrews'
plug-in lag, the lags kept inside contiguous segments, and the fixed-b critical value of Kiefer
& Vogelsang for that lag instead of 1.96. Chosen over the moving-block bootstrap as the
default because it costs one matrix product instead of B output-error refits, needs no seed,
and its lag is chosen from the data; with white residuals the lag is ~0 and it reduces to the
heteroscedasticity-robust form of the old rule. ``interval="jacobian"`` keeps the old rule (only
for white residuals; a note says when they are not). ``bootstrap=B`` gives percentile
intervals of B refits on a moving-block residual bootstrap whose blocks default to the same
HAC lag, so both methods assume the same memory of the residuals; the verdict follows the
intervals printed, and when the bootstrap and the HAC intervals fall on either side of the
threshold a note says so.

Model error is part of the uncertainty too (``hint=True``): every other load model is fitted
(stage 1 to rank them, the winner by output error); when one that determines m and n cuts the
residual RMS by at least `HINT_CUT`, a note names it (``--load-model drift cuts the residual
by 95 %``), and the m and n intervals are widened by their shift under it, in quadrature
(``half' = hypot(half, θ − θ_alt)``). Without that term a slowly varying load that partly
mimics n·ω (a terrain patch met at a steady speed) leaves n's interval too narrow
(`benchmarks/bench_coverage.py`: 63 % → 90 % coverage on field-like runs).

The correlation matrix, R² and NRMSE (RMS of simulated − logged ω over the std of ω) of the
fit, and the condition number of the column-normalised stage-1 regressor matrix
(``condition_number``; lower is better — shown before as "excitation score") come with it.

What the data cannot determine is said, not returned as a number:

* a run shorter than `MIN_SAMPLES` per side: ``"too-short"``;
* a command at its limit most of the time: ``"saturated"``;
* ω that never changes sign: ``sgn(ω)`` is a constant, so ``dc`` cannot be told from ``d0``
  (they are fitted as one ``d0``), and ``|ω| = ±ω`` so ``d1`` cannot be told from ``n``;
* ω or u of a side resampled from a source too slow to show the drive's dynamics (the
  import's `ImportReport.source_intervals`; the rule is `trackan.identify._rates`): a median
  source interval longer than `SLOW_SOURCE_SHARE` of the drive's time constant m/n (the fit's
  own estimate), i.e. fewer than two source samples per time constant: what the log holds
  between them is the alignment's interpolation (or hold), not the drive's response, and the
  fit's m follows the interpolation (a bench drive of 75 ms sampled at 10 Hz gave m 14 % off
  with a verdict ok). ``"slow-source"``: m is None (listed in ``unknown``, with a note naming
  the signal, its source rate and the time constant); n and the load rest on the steady
  state and keep their own verdicts;
* m or n whose 95 % interval is wider than ±`REL_CI_MAX` of the value, m or n nearly
  collinear with a load term (|correlation| > 0.999, e.g. n·ω and d0 at constant speed), or a
  fit whose simulated speed explains less than `R2_MIN` of the logged speed's variation (the
  speed moves little beyond its noise): ``"not-excited"`` (``m``/``n`` are None; the raw estimate is
  kept in ``estimate`` for the curious).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import lfilter, savgol_filter

from trackan.errors import IdentificationError
from trackan.identify._intervals import (
    fixed_b_critical,
    hac_covariance,
    intervals,
    jacobian_covariance,
)
from trackan.identify._rates import SLOW_SOURCE_SHARE, slow_source
from trackan.identify._rates import VERDICT as SLOW_VERDICT
from trackan.model.drive import DriveParams, from_zoh, sg_window_samples, zoh
from trackan.run import SIDES, FieldRun

__all__ = ["LOAD_MODELS", "MIN_SAMPLES", "REL_CI_MAX", "SLOW_SOURCE_SHARE", "DriveFit", "SideFit",
           "identify_drive"]

#: load model → its basis terms.
LOAD_MODELS: Mapping[str, tuple[str, ...]] = {
    "constant": ("d0",),
    "coulomb": ("d0", "dc"),
    "paper": ("d0", "d1"),
    "coulomb+paper": ("d0", "dc", "d1"),
    "traction": ("d0", "kv", "kr"),
    "drift": ("drift",),
}
DRIFT_S = 1.0  # knot spacing of the piecewise-linear load of the "drift" model [s]
DRIFT_MAX_KNOTS = 64  # at most this many knots: a longer run spaces them further apart
#: the body-acceleration terms of the ``traction`` model: (logged signal, SG window [s]).
_BODY_TERMS = {"kv": "v", "kr": "yaw_rate"}
BODY_WINDOW_S = 0.31
MIN_SAMPLES = 300  # per side: 3 s at 100 Hz
MIN_SEGMENT = 20  # samples; shorter contiguous pieces are skipped
REL_CI_MAX = 0.25  # a 95 % interval wider than ±25 % of the value: not determined
LOAD_CI_MAX = 0.1  # V: a load term whose 95 % half-width exceeds this and 25 % of it
SATURATED_SHARE = 0.5
R2_MIN = 0.9  # below: the model explains too little of the speed's variation to trust m, n
RHO_COLOURED = 0.5  # lag-1 residual autocorrelation above which the residuals count as coloured
#: the load-model hint: another model whose residual RMS is at least this much lower
HINT_CUT = 0.3
INTERVALS = ("hac", "jacobian")
AUTO_BASE = "coulomb"  # load_model="auto": start here, switch to an alternative HINT_CUT better


@dataclass(frozen=True)
class SideFit:
    """The identified drive of one track (or of both, pooled).

    ``m``, ``n`` and ``load`` hold the values the data determine, None where they do not
    (``unknown`` lists those); ``estimate`` always has the raw numbers. ``ci`` are 95 %
    intervals; ``corr`` is the correlation matrix in the order of ``names``.
    """

    side: str
    m: float | None
    n: float | None
    load: dict[str, float | None]
    estimate: dict[str, float]
    se: dict[str, float]
    ci: dict[str, tuple[float, float]]
    names: tuple[str, ...]
    corr: np.ndarray
    r2: float
    nrmse: float
    condition_number: float
    verdict: str
    unknown: tuple[str, ...]
    notes: tuple[str, ...]
    n_samples: int
    method: str
    ls: dict[str, float] = field(default_factory=dict)
    simulated: np.ndarray | None = field(default=None, repr=False, compare=False)
    resid_rms: float = float("nan")

    @property
    def condition(self) -> float:
        """Deprecated alias of `condition_number` (it was shown as "excitation score")."""
        warnings.warn("SideFit.condition is deprecated; use condition_number (a condition "
                      "number: lower is better)", DeprecationWarning, stacklevel=2)
        return self.condition_number

    def params(self) -> DriveParams:
        """The identified plant; raises when m or n is not determined."""
        if self.m is None or self.n is None:
            raise IdentificationError(
                f"{self.side}: m, n are not determined ({self.verdict}); "
                f"{'; '.join(self.notes) or 'see the fit notes'}")
        return DriveParams(self.m, self.n)

    def to_dict(self) -> dict[str, Any]:
        """The ``trackan identify --json`` shape for this side."""
        out: dict[str, Any] = {
            "m": self.m, "n": self.n,
            "m_ci": list(self.ci["m"]) if self.m is not None else None,
            "n_ci": list(self.ci["n"]) if self.n is not None else None,
            "r2": self.r2, "nrmse": self.nrmse, "verdict": self.verdict,
            "unknown": list(self.unknown), "condition_number": self.condition_number,
            "condition": self.condition_number,  # deprecated key: use condition_number
            "n_samples": self.n_samples, "method": self.method,
        }
        for k, v in self.load.items():
            out[k] = v
            out[f"{k}_ci"] = list(self.ci[k]) if v is not None and k in self.ci else None
        out["estimate"] = dict(self.estimate)
        out["se"] = dict(self.se)
        out["corr"] = {"names": list(self.names), "matrix": self.corr.tolist()}
        out["notes"] = list(self.notes)
        return out


@dataclass(frozen=True)
class DriveFit:
    """Per-side fits (and the pooled one when asked), with the options used."""

    sides: dict[str, SideFit]
    dt: float
    load_model: str
    window: tuple[float, float] | None = None
    pooled: SideFit | None = None

    def __getitem__(self, side: str) -> SideFit:
        if side == "pooled" and self.pooled is not None:
            return self.pooled
        return self.sides[side]

    def params(self) -> dict[str, DriveParams]:
        """side → DriveParams for the sides whose m and n are determined."""
        return {s: f.params() for s, f in self.sides.items() if f.m is not None
                and f.n is not None}

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {s: f.to_dict() for s, f in self.sides.items()}
        if self.pooled is not None:
            out["pooled"] = self.pooled.to_dict()
        return out



# -- data preparation ---------------------------------------------------------------------------


def _segments(ok: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) of the runs of True at least MIN_SEGMENT long."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(np.int8), [0]])))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)
            if b - a >= MIN_SEGMENT]


def _drift_knots(t: np.ndarray) -> np.ndarray:
    step = max(DRIFT_S, (t[-1] - t[0]) / (DRIFT_MAX_KNOTS - 1))
    n = max(2, math.ceil((t[-1] - t[0]) / step - 1e-9) + 1)
    return np.linspace(t[0], t[0] + (n - 1) * step, n)


def _expand(terms: Sequence[str], t: np.ndarray) -> list[str]:
    out: list[str] = []
    for x in terms:
        out += [f"d@{k:g}s" for k in _drift_knots(t)] if x == "drift" else [x]
    return out


def _basis(omega: np.ndarray, terms: Sequence[str],
           body: Mapping[str, np.ndarray] | None = None, t: np.ndarray | None = None
           ) -> np.ndarray:
    cols = []
    for term in terms:
        if term.startswith("d@") and t is not None:
            knots = _drift_knots(t)
            k = float(term[2:-1])
            hat = np.zeros(knots.size)
            hat[int(np.argmin(np.abs(knots - k)))] = 1.0
            cols.append(np.interp(t, knots, hat))
            continue
        if term == "d0":
            cols.append(np.ones_like(omega))
        elif term == "dc":
            cols.append(np.sign(omega))
        elif term == "d1":
            cols.append(np.abs(omega))
        else:
            cols.append(np.asarray((body or {})[term]))
    return np.stack(cols, axis=1)


def _body_accel(run: FieldRun) -> dict[str, np.ndarray]:
    """dv/dt and dr/dt [m/s², rad/s²] of the logged body speed and yaw rate (Savitzky–Golay
    derivative, order 2, `BODY_WINDOW_S`)."""


    out = {}
    n = sg_window_samples(run.dt, BODY_WINDOW_S)
    for term, col in _BODY_TERMS.items():
        if col not in run.data.columns:
            raise IdentificationError(f"{run.meta.source}: the traction load model needs the body "
                                      f"signal {col!r}, which the run does not have")
        x = run.data[col].to_numpy(np.float64)
        if not np.isfinite(x).all() or x.size < n:
            x = np.nan_to_num(x)
        out[term] = savgol_filter(x, n, 2, deriv=1, delta=run.dt, mode="interp")
    return out


@dataclass
class _Channel:
    name: str
    omega: np.ndarray
    u: np.ndarray
    segs: list[tuple[int, int]]
    terms: tuple[str, ...]
    phi: np.ndarray  # basis on the logged speed, (K, p)


# -- the two stages -----------------------------------------------------------------------------


def _ls(chans: Sequence[_Channel], dt: float) -> tuple[np.ndarray | None, float, np.ndarray]:
    """Stage 1: θ = [m, n, loads…] (None: unphysical), the condition number, and the raw
    coefficient vector [a, b, g…]."""
    p_tot = sum(len(c.terms) for c in chans)
    rows, ys = [], []
    off = 2
    for c in chans:
        for s0, s1 in c.segs:
            k = np.arange(s0, s1 - 1)
            x = np.zeros((k.size, 2 + p_tot))
            x[:, 0] = c.omega[k]
            x[:, 1] = c.u[k]
            x[:, off:off + len(c.terms)] = -c.phi[k]
            rows.append(x)
            ys.append(c.omega[k + 1])
        off += len(c.terms)
    X = np.concatenate(rows)
    y = np.concatenate(ys)
    norms = np.linalg.norm(X, axis=0)
    norms[norms == 0] = 1.0
    cond = float(np.linalg.cond(X / norms))
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    mn = from_zoh(float(coef[0]), float(coef[1]), dt)
    if mn is None:
        return None, cond, coef
    loads = coef[2:] / coef[1]
    return np.concatenate([[mn[0], mn[1]], loads]), cond, coef


def _simulate(theta: np.ndarray, chans: Sequence[_Channel], dt: float) -> list[np.ndarray]:
    """ω̂ per channel (NaN outside the segments), each segment from its first logged speed."""

    a, b = zoh(float(theta[0]), float(theta[1]), dt)
    out = []
    off = 2
    for c in chans:
        w = np.full_like(c.omega, np.nan)
        d = c.phi @ theta[off:off + len(c.terms)]
        for s0, s1 in c.segs:
            x = c.u[s0:s1 - 1] - d[s0:s1 - 1]
            w[s0] = c.omega[s0]
            w[s0 + 1:s1] = lfilter([b], [1.0, -a], x, zi=[a * c.omega[s0]])[0]
        out.append(w)
        off += len(c.terms)
    return out


def _residuals(theta: np.ndarray, chans: Sequence[_Channel], dt: float,
               targets: Sequence[np.ndarray] | None = None) -> np.ndarray:
    sims = _simulate(theta, chans, dt)
    res = []
    for i, (c, w) in enumerate(zip(chans, sims, strict=True)):
        tgt = c.omega if targets is None else targets[i]
        for s0, s1 in c.segs:
            res.append(w[s0 + 1:s1] - tgt[s0 + 1:s1])
    return np.concatenate(res)


def _oe(theta0: np.ndarray, chans: Sequence[_Channel], dt: float, loss: str,
        targets: Sequence[np.ndarray] | None = None, tr_solver: str = "exact") -> Any:

    lo = np.full(theta0.size, -np.inf)
    lo[:2] = 1e-9
    x0 = theta0.copy()
    x0[:2] = np.maximum(x0[:2], 1e-6)
    resid0 = _residuals(x0, chans, dt, targets)
    f_scale = 1.0
    if loss != "linear":
        mad = float(np.median(np.abs(resid0 - np.median(resid0)))) * 1.4826
        f_scale = max(mad, 1e-9)
    return least_squares(_residuals, x0, bounds=(lo, np.full(theta0.size, np.inf)),
                         args=(chans, dt, targets), loss=loss, f_scale=f_scale,
                         x_scale="jac", method="trf", tr_solver=tr_solver)


def _block_bootstrap(resid: np.ndarray, block: int, rng: np.random.Generator) -> np.ndarray:
    n = resid.size
    starts = rng.integers(0, max(n - block, 1), size=n // block + 1)
    return np.concatenate([resid[s:s + block] for s in starts])[:n]


# -- the public function ------------------------------------------------------------------------


def _names(chans: Sequence[_Channel]) -> list[str]:
    names = ["m", "n"]
    for c in chans:
        names += [t if len(chans) == 1 else f"{c.name}.{t}" for t in c.terms]
    return names


def _bounds(chans: Sequence[_Channel]) -> list[tuple[int, int]]:
    """[start, stop) rows of each segment in the stacked residual vector."""
    out, pos = [], 0
    for c in chans:
        for s0, s1 in c.segs:
            out.append((pos, pos + s1 - s0 - 1))
            pos += s1 - s0 - 1
    return out


def _lag1(resid: np.ndarray, bounds: Sequence[tuple[int, int]]) -> float:
    """Lag-1 autocorrelation of the residuals within segments."""
    x0 = np.concatenate([resid[a:b - 1] for a, b in bounds])
    x1 = np.concatenate([resid[a + 1:b] for a, b in bounds])
    den = float(np.sqrt((x0 @ x0) * (x1 @ x1)))
    return float(x0 @ x1) / den if den > 0 else 0.0


def _undetermined(names: Sequence[str], est: Mapping[str, float],
                  ci: Mapping[str, tuple[float, float]]) -> list[str]:
    """The parameters whose 95 % interval is too wide to call them determined."""
    unknown: list[str] = []
    for nm in names:
        half = (ci[nm][1] - ci[nm][0]) / 2
        v = abs(est[nm])
        if nm in ("m", "n"):
            if not np.isfinite(half) or half > REL_CI_MAX * v:
                unknown.append(nm)
        elif nm.split(".")[-1].startswith("d@"):
            continue  # knots of a drifting load: judged by the fit as a whole
        elif not np.isfinite(half) or half > max(LOAD_CI_MAX, REL_CI_MAX * v):
            unknown.append(nm)
    return unknown


def _rel(ci: Mapping[str, tuple[float, float]], est: Mapping[str, float], nm: str) -> str:
    return f"±{(ci[nm][1] - ci[nm][0]) / 2 / abs(est[nm]):.0%}" if est[nm] else "±inf"


def _fit(chans: list[_Channel], dt: float, method: str, loss: str, bootstrap: int,
         block_s: float | None, seed: int, notes: list[str], label: str, sat: bool,
         interval: str = "hac", alt: _Alt | None = None, load_model: str = "") -> SideFit:
    names = _names(chans)
    n_samples = sum(s1 - s0 for c in chans for s0, s1 in c.segs)
    theta_ls, cond, coef = _ls(chans, dt)
    ls_vals = dict(zip(names, theta_ls.tolist(), strict=True)) if theta_ls is not None else {}
    if theta_ls is None:
        notes.append(f"the one-step least-squares map is unphysical (a = {coef[0]:.4g}, b = "
                     f"{coef[1]:.4g}); output error started from the nominal plant")
        nom = DriveParams.nominal()
        start = np.concatenate([[nom.m, nom.n], np.zeros(len(names) - 2)])
    else:
        start = theta_ls
    if method == "ls" and theta_ls is not None:
        theta = theta_ls
        jac = _num_jac(theta, chans, dt)
        resid = _residuals(theta, chans, dt)
    else:
        sol = _oe(start, chans, dt, loss)
        theta, jac, resid = sol.x, sol.jac, _residuals(sol.x, chans, dt)
    est = dict(zip(names, theta.tolist(), strict=True))
    bounds = _bounds(chans)
    rho = _lag1(resid, bounds)
    _, se_iid, corr_iid = jacobian_covariance(jac, resid)
    _, se_hac, corr_hac, lag = hac_covariance(jac, resid, bounds)
    z_hac = fixed_b_critical(lag / max(resid.size, 1))
    if interval == "jacobian":
        se, corr, ci = se_iid, corr_iid, intervals(names, theta, se_iid)
        what = "Jacobian s²·(JᵀJ)⁻¹, ±1.96·se (assumes white residuals)"
        if rho > RHO_COLOURED:
            notes.append(f"the residuals are coloured (lag-1 autocorrelation {rho:.2f}): these "
                         "Jacobian intervals are too narrow; the default (HAC) ones are not")
    else:
        se, corr, ci = se_hac, corr_hac, intervals(names, theta, se_hac, z_hac)
        what = (f"Newey–West HAC sandwich, Bartlett lag {lag} ({lag * dt:.3g} s), ±{z_hac:.3g}·se "
                "(fixed-b)")
    ci_ref = ci
    if bootstrap > 0:
        rng = np.random.default_rng(seed)
        sims = _simulate(theta, chans, dt)
        block = max(1, round(block_s / dt)) if block_s is not None else max(1, lag)
        draws = []
        for _ in range(bootstrap):
            rstar = _block_bootstrap(resid, block, rng)
            targets, pos = [], 0
            for c, w in zip(chans, sims, strict=True):
                tgt = w.copy()
                for s0, s1 in c.segs:
                    tgt[s0 + 1:s1] = w[s0 + 1:s1] + rstar[pos:pos + s1 - s0 - 1]
                    pos += s1 - s0 - 1
                targets.append(tgt)
            draws.append(_oe(theta, chans, dt, loss, targets).x)
        arr = np.array(draws)
        lo, hi = np.percentile(arr, [2.5, 97.5], axis=0)
        ci = {nm: (float(a), float(b)) for nm, a, b in zip(names, lo, hi, strict=True)}
        se = arr.std(axis=0, ddof=1)
        what = (f"percentile, {bootstrap} moving-block bootstrap refits (blocks of {block} "
                f"samples{'' if block_s is not None else ', the HAC lag'})")
    notes.append(f"intervals: {what}; residual lag-1 autocorrelation {rho:.2f}")
    rms = float(np.sqrt(np.mean(resid**2)))
    if alt is not None and rms > 0 and alt.rms <= (1 - HINT_CUT) * rms:
        notes.append(f"--load-model {alt.model} cuts the residual by {1 - alt.rms / rms:.0%} "
                     f"(RMS {rms:.3g} → {alt.rms:.3g} rad/s): the {load_model!r} load leaves out "
                     f"part of what drives this log; consider it (there m = {alt.m:.4g}, "
                     f"n = {alt.n:.4g})")
        if interval != "jacobian":
            ci = dict(ci)
            for nm, v in (("m", alt.m), ("n", alt.n)):
                half = (ci[nm][1] - ci[nm][0]) / 2
                wide = math.hypot(half, est[nm] - v)
                ci[nm] = (est[nm] - wide, est[nm] + wide)
            notes.append(f"m and n intervals widened by their shift under {alt.model!r} (added "
                         "in quadrature): the model error is part of the uncertainty")
    unknown = _undetermined(names, est, ci)
    if bootstrap > 0:
        other = _undetermined(names, est, ci_ref)
        for nm in ("m", "n"):
            if (nm in unknown) != (nm in other):
                ref_name = "Jacobian" if interval == "jacobian" else "HAC"
                notes.append(
                    f"{nm}: the bootstrap interval ({_rel(ci, est, nm)}) and the {ref_name} one "
                    f"({_rel(ci_ref, est, nm)}) fall on either side of the ±{REL_CI_MAX:.0%} "
                    f"threshold; the verdict follows the bootstrap, whose intervals are printed")
    sims = _simulate(theta, chans, dt)
    logged = np.concatenate([c.omega[s0 + 1:s1] for c in chans for s0, s1 in c.segs])
    ss_tot = float(((logged - logged.mean()) ** 2).sum())
    r2 = 1.0 - float(resid @ resid) / ss_tot if ss_tot > 0 else float("nan")
    nrmse = float(np.sqrt(np.mean(resid**2)) / logged.std()) if logged.std() > 0 else float(
        "inf")
    sed = dict(zip(names, np.asarray(se).tolist(), strict=True))
    for i, a_name in enumerate(names):
        for j in range(i + 1, len(names)):
            if abs(corr_iid[i, j]) > 0.999 and not (a_name.startswith("d@")
                                                     and names[j].startswith("d@")):
                notes.append(f"{a_name} and {names[j]} are nearly collinear in this log "
                             f"(correlation {corr_iid[i, j]:+.4f}): only a combination of them is "
                             "determined")
                unknown += [x for x in (a_name, names[j]) if x not in unknown]
    if np.isfinite(r2) and r2 < R2_MIN:
        notes.append(f"the simulated speed explains only {r2:.0%} of the logged speed's "
                     f"variation (std {logged.std():.3g} rad/s): the speed hardly moves beyond "
                     "its noise")
        unknown += [x for x in ("m", "n") if x not in unknown]
    if n_samples < MIN_SAMPLES:
        verdict = "too-short"
        unknown = list(names)
        notes.append(f"{n_samples} usable samples, fewer than {MIN_SAMPLES}")
    elif sat:
        verdict = "saturated"
        unknown = sorted(set(unknown) | {"m", "n"}, key=names.index)
    elif "m" in unknown or "n" in unknown:
        verdict = "not-excited"
        which = [x for x in ("m", "n") if x in unknown]
        ci_white = intervals(names, theta, se_iid)
        white = _undetermined(names, est, ci_white)
        if rho > RHO_COLOURED and not any(x in white for x in which):
            notes.append(
                f"{' and '.join(which)} not determined: the 95 % interval of "
                f"{' and '.join(f'{x} is {_rel(ci, est, x)}' for x in which)} (more than "
                f"±{REL_CI_MAX:.0%}) because the residuals are coloured (lag-1 autocorrelation "
                f"{rho:.2f}) — the load model leaves something out; with white residuals it "
                f"would be {', '.join(_rel(ci_white, est, x) for x in which)}"
                f" (condition number {cond:.3g})")
        else:
            notes.append("the log does not excite the drive enough to determine "
                         f"{' and '.join(which)}; condition number {cond:.3g} of the "
                         "regressors (lower is better)")
    else:
        verdict = "ok"
    known = {nm: (None if nm in unknown else est[nm]) for nm in names}
    load = {nm: known[nm] for nm in names[2:]}
    return SideFit(label, known["m"], known["n"], load, est, sed, ci, tuple(names), corr,
                   r2, nrmse, cond, verdict, tuple(unknown), tuple(notes), n_samples,
                   method, ls_vals, sims[0] if len(sims) == 1 else None,
                   rms)


def _num_jac(theta: np.ndarray, chans: Sequence[_Channel], dt: float) -> np.ndarray:
    base = _residuals(theta, chans, dt)
    jac = np.empty((base.size, theta.size))
    for i in range(theta.size):
        h = 1e-6 * max(abs(theta[i]), 1e-3)
        tp = theta.copy()
        tp[i] += h
        jac[:, i] = (_residuals(tp, chans, dt) - base) / h
    return jac


def _channels(run: FieldRun, data: Mapping[str, tuple[np.ndarray, np.ndarray]],
              sel: np.ndarray, load_model: str, u_max: float | None = None
              ) -> tuple[dict[str, _Channel], dict[str, list[str]], dict[str, bool]]:
    """The fit's channels per side for one load model, with their notes and saturation."""
    t = run.t
    terms = LOAD_MODELS[load_model]
    body = _body_accel(run) if any(x in _BODY_TERMS for x in terms) else None
    sides = list(data)
    chans: dict[str, _Channel] = {}
    side_notes: dict[str, list[str]] = {}
    sat: dict[str, bool] = {}
    for s in sides:
        w, u = data[s]
        ok = sel & np.isfinite(w) & np.isfinite(u)
        notes: list[str] = []
        gaps = int(np.count_nonzero(sel & ~(np.isfinite(w) & np.isfinite(u))))
        segs = _segments(ok)
        if gaps:
            notes.append(f"{gaps} sample(s) without ω or u; fitted on {len(segs)} segment(s) "
                         "between them")
        if not segs:
            raise IdentificationError(f"{run.meta.source}: {s} side has no stretch of "
                                      f"{MIN_SEGMENT} usable samples to fit")
        used = np.zeros_like(ok)
        for s0, s1 in segs:
            used[s0:s1] = True
        ws = w[used]
        st = list(terms)
        if not ((ws > 0).any() and (ws < 0).any()):
            dropped = [x for x in ("dc", "d1") if x in st]
            st = [x for x in st if x not in ("dc", "d1")]
            if "dc" in dropped:
                notes.append("ω never changes sign: dc (Coulomb) cannot be told from d0; "
                             "fitted as one constant load d0")
            if "d1" in dropped:
                notes.append("ω never changes sign: d1·|ω| cannot be told from the viscous "
                             "n·ω; n includes it")
        lim = u_max if u_max is not None else float(np.nanmax(np.abs(u[used])))
        share = float(np.mean(np.abs(u[used]) >= 0.99 * lim)) if lim > 0 else 0.0
        sat[s] = share > SATURATED_SHARE and lim > 0
        if sat[s]:
            notes.append(f"the command is at its limit (|u| ≥ {0.99 * lim:.3g} V) {share:.0%} of "
                         "the time: the drive's response to u is not observed")
        st = _expand(st, t)
        chans[s] = _Channel(s, w, u, segs, tuple(st), _basis(np.nan_to_num(w), st, body, t))
        side_notes[s] = notes
    return chans, side_notes, sat


@dataclass(frozen=True)
class _Alt:
    """The best other load model of a side: its name, residual RMS [rad/s] and (m, n)."""

    model: str
    rms: float
    m: float
    n: float


def _alternatives(run: FieldRun, data: Mapping[str, tuple[np.ndarray, np.ndarray]],
                  sel: np.ndarray, load_model: str, fits: Mapping[str, SideFit], dt: float,
                  loss: str, u_max: float | None) -> dict[str, _Alt]:
    """side → the other load model with the lowest residual RMS among those that determine
    m and n, when it beats the fitted model's by `HINT_CUT`.

    The candidates are ranked by stage 1 alone (``method="ls"``; the residual is still that of
    the simulated speed, so it can only overstate theirs); the winner is then refitted by
    output error, whose m, n and residual are the ones reported (stage 1 is biased by speed
    noise and quantisation). A model that needs body signals the run lacks is skipped."""
    rank: dict[str, tuple[float, str, _Channel]] = {}
    for cand in LOAD_MODELS:
        if cand == load_model:
            continue
        if any(x in _BODY_TERMS for x in LOAD_MODELS[cand]) and not all(
                col in run.data.columns for col in _BODY_TERMS.values()):
            continue
        try:
            chans, _, sat = _channels(run, data, sel, cand, u_max)
        except IdentificationError:
            continue
        for s, c in chans.items():
            f = _fit([c], dt, "ls", "linear", 0, None, 0, [], s, sat[s])
            if f.verdict == "ok" and (s not in rank or f.resid_rms < rank[s][0]):
                rank[s] = (f.resid_rms, cand, c)
    out: dict[str, _Alt] = {}
    for s, (rms_ls, cand, c) in rank.items():
        base = fits[s].resid_rms
        if not (np.isfinite(base) and base > 0 and rms_ls <= (1 - HINT_CUT) * base):
            continue
        theta_ls, _, _ = _ls([c], dt)
        if theta_ls is None:
            continue
        # lsmr: no dense SVD per step (the candidate is only a reference, not the reported fit)
        sol = _oe(theta_ls, [c], dt, loss, tr_solver="lsmr")
        out[s] = _Alt(cand, float(np.sqrt(np.mean(sol.fun**2))), float(sol.x[0]),
                      float(sol.x[1]))
    return out


def _auto_refit(run: FieldRun, fits: Mapping[str, SideFit], alts: Mapping[str, _Alt],
                **kw: Any) -> DriveFit:
    """``load_model="auto"``: the fit under the alternative that cuts the residual most (summed
    over the sides), with a note that says so."""
    cut: dict[str, float] = {}
    for s, a in alts.items():
        cut[a.model] = cut.get(a.model, 0.0) + (1 - a.rms / fits[s].resid_rms)
    chosen = max(cut, key=lambda k: cut[k])
    out = identify_drive(run, load_model=chosen, hint=False, **kw)
    notes = {s: f"load model chosen automatically: {chosen!r} "
                + (f"cuts the residual by {1 - alts[s].rms / fits[s].resid_rms:.0%} against "
                   f"{AUTO_BASE!r}" if s in alts and alts[s].model == chosen else
                   f"(for the other side; against {AUTO_BASE!r} here it is not "
                   f"{HINT_CUT:.0%} better)")
             for s in out.sides}
    sides = {s: replace(f, notes=(notes[s], *f.notes)) for s, f in out.sides.items()}
    return replace(out, sides=sides)


def identify_drive(
    run: FieldRun,
    side: str = "both",
    load_model: str = "coulomb",
    method: str = "ls+oe",
    *,
    window: tuple[float, float] | None = None,
    moving_only: bool = False,
    min_speed: float = 0.05,
    pooled: bool = False,
    loss: str = "linear",
    bootstrap: int = 0,
    block_s: float | None = None,
    seed: int = 0,
    u_max: float | None = None,
    interval: str = "hac",
    hint: bool = True,
) -> DriveFit:
    """Identify m, n and the load per side (module docstring).

    Args:
        side: ``"left"``, ``"right"`` or ``"both"``.
        load_model: a key of `LOAD_MODELS`, or ``"auto"``: `AUTO_BASE` unless another model
            cuts its residual by `HINT_CUT` or more (the one that cuts most; a note says so).
        method: ``"ls"`` (stage 1 only) or ``"ls+oe"``.
        window: (t0, t1) [s] of the run to use.
        moving_only: use only samples where both tracks turn faster than ``min_speed`` [rad/s].
        pooled: also fit one (m, n) shared by both sides (each side keeps its own load).
        loss: least_squares loss for the output-error stage (``"soft_l1"``, ``"huber"``, …).
        bootstrap: number of moving-block bootstrap refits for the intervals (0: the
            ``interval`` method).
        block_s: bootstrap block length [s] (default: the HAC lag, so that both methods assume
            the same memory of the residuals).
        interval: ``"hac"`` (default: Newey–West sandwich, honest with coloured residuals) or
            ``"jacobian"`` (``s²·(JᵀJ)⁻¹``, valid only for white residuals).
        hint: fit the other load models too and note one that cuts the residual RMS by at
            least `HINT_CUT`.
        u_max: the command limit, for the saturation check (default: the largest |u| logged).
    """
    if load_model != "auto" and load_model not in LOAD_MODELS:
        raise IdentificationError(f"load_model must be 'auto' or one of {list(LOAD_MODELS)}, "
                                  f"got {load_model!r}")
    auto = load_model == "auto"
    if auto:
        load_model, hint = AUTO_BASE, True
    if interval not in INTERVALS:
        raise IdentificationError(f"interval must be one of {list(INTERVALS)}, got {interval!r}")
    if method not in ("ls", "ls+oe"):
        raise IdentificationError(f"method must be 'ls' or 'ls+oe', got {method!r}")
    sides = list(SIDES) if side == "both" else [side]
    if any(s not in SIDES for s in sides):
        raise IdentificationError(f"side must be left, right or both, got {side!r}")
    dt = run.dt
    t = run.t
    sel = np.ones(t.size, dtype=bool)
    if window is not None:
        t0, t1 = window
        sel &= (t >= t0) & (t <= t1)
        if not sel.any():
            raise IdentificationError(f"{run.meta.source}: window {t0:g}:{t1:g} s holds no samples "
                                      f"(the run spans {t[0]:g}–{t[-1]:g} s)")
    data = {}
    for s in sides:
        for sig in ("omega", "u"):
            if f"{s}.{sig}" not in run.data.columns:
                raise IdentificationError(f"{run.meta.source}: no {s}.{sig} signal; identification "
                                          "needs the speed and the voltage of each side")
        data[s] = (run.data[f"{s}.omega"].to_numpy(np.float64),
                   run.data[f"{s}.u"].to_numpy(np.float64))
    if moving_only:
        for s in SIDES:
            col = f"{s}.omega"
            if col in run.data.columns:
                sel &= np.abs(run.data[col].to_numpy(np.float64)) > min_speed
    chans, side_notes, sat = _channels(run, data, sel, load_model, u_max)
    # with the hint, a first pass without the bootstrap gives the residual to compare against;
    # the fit is then redone with the alternative in hand (its note, the widened m, n intervals)
    fits = {s: _fit([chans[s]], dt, method, loss, 0 if hint else bootstrap, block_s, seed,
                    list(side_notes[s]), s, sat[s], interval) for s in sides}
    if hint:
        alts = _alternatives(run, data, sel, load_model, fits, dt, loss, u_max)
        if auto and alts:
            return _auto_refit(run, fits, alts, side=side, method=method, window=window,
                               moving_only=moving_only, min_speed=min_speed, pooled=pooled,
                               loss=loss, bootstrap=bootstrap, block_s=block_s, seed=seed,
                               u_max=u_max, interval=interval)
        for s in sides:
            if s in alts or bootstrap > 0:
                fits[s] = _fit([chans[s]], dt, method, loss, bootstrap, block_s, seed,
                               list(side_notes[s]), s, sat[s], interval, alts.get(s),
                               load_model)
    pooled_fit = None
    if pooled and len(sides) == 2:
        pooled_fit = _fit([chans[s] for s in sides], dt, method, loss, bootstrap, block_s,
                          seed, [f"{s}: {x}" for s in sides for x in side_notes[s]], "pooled",
                          any(sat.values()), interval)
        pooled_fit = _slow_source(run, pooled_fit, sides)
    fits = {s: _slow_source(run, f, [s]) for s, f in fits.items()}
    return DriveFit(fits, dt, load_model, window, pooled_fit)


def _slow_source(run: FieldRun, fit: SideFit, sides: Sequence[str]) -> SideFit:
    """``fit`` with m not determined when ω or u of one of ``sides`` was resampled from a
    source too slow for the time constant m/n (`trackan.identify._rates`)."""
    note = slow_source(run, sides, fit.estimate.get("m", math.nan),
                       fit.estimate.get("n", math.nan))
    if note is None:
        return fit
    unknown = (*fit.unknown, "m") if "m" not in fit.unknown else fit.unknown
    verdict = SLOW_VERDICT if fit.verdict == "ok" else fit.verdict
    return replace(fit, m=None, unknown=unknown, verdict=verdict, notes=(*fit.notes, note))
