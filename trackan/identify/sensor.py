"""The log's measurement: quantisation and noise of the logged speeds (issue 13, item 3).

A prediction is compared with the next field log, and that log carries the encoder's
quantisation and the sensors' noise; `estimate_sensor` measures both on a log so that a replay
can put them back (`DriveInputs.quant`, `.noise`), and `state_filter` takes them out of the
logged states before a residual load is inverted from them.

Channels: ``"left"`` and ``"right"`` (the logged ω [rad/s] of each track), ``"v"`` [m/s] and
``"yaw_rate"`` [rad/s] (the body signals, when logged). The measurement model is

    y[k] = Q(x[k] + e[k]),    Q(z) = c + q·round((z − c)/q)

with x the true signal, e white noise of sd σ, and Q a lattice of step q and offset c (q = 0:
none). That is the simulator's model (`trackan.analysis.simulate.SensorModel`: noise, then rounding
to
the lattice q = 2π/(4096·30·dt) of a 4096-count encoder behind a 30:1 gear read per period),
and, as far as the lattice goes, the common one for an encoder read per period (whose count
difference is also the mean over the period, which this model does not describe).

**Quantisation** (`_lattice`). Every difference between two logged values of a lattice is a
whole multiple of q, whatever c. Candidates for q are the smallest gaps between the sorted
distinct values (and their halves, thirds, quarters, and the 10 % quantile of the gaps); the
largest candidate that divides at least `LATTICE_SHARE` of the gaps, within the float32 storage
resolution of the values, is q. q and c are then a least-squares line through the distinct
values against their lattice index; the 90 % interval is ±1.645 standard errors of that line,
never narrower than the storage resolution. Fewer than `MIN_LEVELS` distinct values:
``"not-determined"``. A lattice finer than 100 × the storage resolution is the storage format,
not a sensor: q = 0. A lattice with noise added *after* it (rare) does not show; its
quantisation is then part of σ.

**Noise** (`_noise`). The real signal under the noise may move fast (a sliding-mode
controller's chatter is real motion of the drive, not noise), so σ is not taken from the
signal's own differences. Instead y[k+1] is predicted from what the log says drove it: the
logged commands u of both tracks at k, k−1, … (a free response: `FIR_S` of lags sample by
sample, then first-order tails with time constants `TAU_S`; the products of the latest
`QUAD_LAGS` commands, second-order Volterra terms for the slip's curvature, which cut the
misfit of a noise-free SMC field run from 5e-3 to 6e-4 rad/s), the free decay of the state at
the start of each piece, and a slow load — a cubic B-spline in time with knots every `KNOT_S`
— fitted by least squares in windows of `WINDOW_S`. The commands up to k were computed from
measurements up to k, so in closed loop they are independent of e[k+1]; what the fit leaves
is e[k+1] plus the part of the plant it does not explain. (Only predetermined, not strictly
exogenous: the controller's later commands react to e[k+1], and a fit with many nearly
collinear command columns absorbs more of the noise than its parameter count says — 7 tails
and drifting coefficients took σ 10 % low on the bench — hence few, distinct columns.) To keep
slow misfit out, σ_tot² (noise plus quantisation error) is the mean square of the *first
difference* of the residual divided by its expectation under white noise,
2 − ‖Q_{k+1} − Q_k‖² per row (Q: orthonormal basis of the regressors; this corrects for the
fitted parameters). The 90 % interval is a ratio-estimator batch-means interval over blocks of
`BLOCK_S` (t quantile with B − 1 degrees of freedom), so it does not assume Gaussian or
independent errors within a block. Then

    σ² = σ_tot² − q²/12

(the quantisation error of Q(x + e) is uniform on ±q/2 and independent of e when the signal's
position within a cell is spread over the run — Widrow; it holds when σ ≳ q/2 or the signal
crosses many cells). Below q/2 the noise hides inside the cells and cannot be resolved: the
verdict is ``"within-quantisation"`` and the interval is [0, max(upper, q/2)].

What it assumes: the logged command at k acts after the speed logged at k (the controller's
order); the plant is close to linear over a window and the load slow against `KNOT_S`; the
noise is white. Without a logged command (``u``) the slow B-spline alone is the prediction (knots
every `KNOT_FALLBACK_S`) and whatever the signal does faster counts as noise: σ is then an
upper bound, and a note says so. Samples that are not finite split the log into pieces; with no
lattice, exact repeats of one value over `STALE_SAMPLES` samples or more (a stopped encoder, a
stale reading) are left out of the noise estimate and counted in a note.

**Verdicts.** q: ``"quantised"``, ``"none"``, ``"not-determined"``. σ: ``"ok"``,
``"noise-free"`` (q = 0 and the upper bound of σ_tot below `FREE_REL` of the spread of the
signal's step-to-step change, or below the storage resolution), ``"within-quantisation"``,
``"not-determined"`` (fewer than `MIN_ROWS` usable samples).

**Filter** (`state_filter`). Each channel's error is white with variance σ_tot², a flat
one-sided spectrum 2·σ_tot²·dt. The cutoff ``cutoff_hz`` of the estimate is the frequency above
which the logged signal's spectrum stays below the noise floor: on average over the log below
`PSD_RATIO` × the floor (signal power below noise power: removing it lowers the mean-square
error, the Wiener rule applied as a band edge), and in every 256-sample stretch below
`PEAK_RATIO` × the floor (a step response is not averaged away). Spectra are of the first
difference (against the floor times |2·sin(π·f·dt)|²), so a log's large slow swings do not
leak into the band edge. The filter is a second-order Butterworth low-pass at the cutoff run
forward and backward (zero phase, Gustafsson's ends; −6 dB at the cutoff), over each finite
piece separately, and it moves no sample by more than `CLIP_SIGMAS`·σ_tot — more than that
cannot be the sensor's (a command step's transient is kept). A channel whose cutoff is above
`MAX_CUTOFF_SHARE` of Nyquist (the signal fills the band: a chattering log), or that is
noise-free and unquantised, passes unchanged — exactly; when every channel passes, the filter
returns its input itself.

Known limits: a body signal (v, yaw rate) under a chattering controller is explained less well
by the commands than ω is — in the field simulator under SMC the yaw rate's σ comes out 7–11 %
high and its interval covers the truth in 53–67 % of seeds (ω, v: 87–100 %); a lattice with
noise added after it, or speeds divided by a jittering Δt, show no lattice and their
quantisation is counted in σ.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.interpolate import BSpline
from scipy.linalg import solve_triangular
from scipy.ndimage import median_filter
from scipy.signal import butter, filtfilt, lfilter, spectrogram
from scipy.stats import t as student_t

from trackan.errors import IdentificationError
from trackan.run import SIDES, FieldRun

__all__ = [
    "CHANNELS",
    "LEVEL",
    "STATE_CHANNELS",
    "SensorEstimate",
    "estimate_sensor",
    "estimate_sensors",
    "state_filter",
]

#: channel → logged column and unit
CHANNELS: Mapping[str, tuple[str, str]] = {
    "left": ("left.omega", "rad/s"),
    "right": ("right.omega", "rad/s"),
    "v": ("v", "m/s"),
    "yaw_rate": ("yaw_rate", "rad/s"),
}
#: the columns of the state array `state_filter` takes: ω_L, ω_R, v, yaw_rate
STATE_CHANNELS: tuple[str, ...] = ("left", "right", "v", "yaw_rate")
LEVEL = 0.90  # the intervals' coverage
Z90 = 1.6448536269514722

# lattice
MIN_LEVELS = 12  # distinct values needed to tell a lattice from chance
LATTICE_SHARE = 0.99  # share of the gaps between distinct values that must be multiples of q
STORAGE_REL = 2.0**-21  # storage resolution: 4 float32 ulps of the largest |value|
LATTICE_MIN = 100.0  # a lattice must be this many storage resolutions wide

# noise
FIR_S = 0.2  # command lags taken one by one [s] (at least MIN_LAGS)
MIN_LAGS = 4
QUAD_LAGS = 3  # latest command lags whose products are regressors
RCOND = 1e-10  # relative singular-value cut of the regressors
TAU_S = (0.05, 0.2)  # time constants of the command tails [s]
KNOT_S = 0.5  # knot spacing of the slow load's B-spline [s]
KNOT_FALLBACK_S = 0.1  # the same without a logged command
WINDOW_S = 5.0  # fit window [s]
BLOCK_S = 0.5  # batch-means block [s]
MIN_ROWS = 200  # usable samples for a noise estimate
MIN_BLOCKS = 8
STALE_SAMPLES = 10
FREE_REL = 1e-4

# filter
PSD_SEGMENT = 256
PSD_SMOOTH = 3
PSD_RATIO = 2.0
PEAK_RATIO = 10.0  # one stretch's spectrum (χ² with 2·3 dof after smoothing) over the floor
MAX_CUTOFF_SHARE = 0.8
MIN_CUTOFF_HZ = 0.1
CLIP_SIGMAS = 3.0  # the filter moves no sample by more than this many σ_tot


@dataclass(frozen=True)
class SensorEstimate:
    """The measurement of one logged channel (see the module docstring).

    ``q`` [unit]: the quantisation step (0: none), values on ``offset + k·q``; ``sigma``
    [unit]: the additive noise sd beyond quantisation; ``sigma_total``: the sd of all of the
    measurement error (noise and quantisation) that `state_filter` removes. ``q_ci`` and
    ``sigma_ci`` are `LEVEL` (90 %) intervals. ``cutoff_hz``: the filter's band edge (None:
    the channel passes unfiltered). ``method``: ``"commands"`` (prediction from the logged
    commands) or ``"smooth"`` (no command logged: σ is an upper bound).
    """

    channel: str
    column: str
    unit: str
    dt: float
    q: float
    q_ci: tuple[float, float]
    offset: float
    q_verdict: str
    sigma: float
    sigma_ci: tuple[float, float]
    sigma_verdict: str
    sigma_total: float
    sigma_total_ci: tuple[float, float]
    cutoff_hz: float | None
    method: str
    n_samples: int
    notes: tuple[str, ...]

    @property
    def noise_free(self) -> bool:
        """True when the log shows neither noise nor quantisation on this channel."""
        return self.q == 0.0 and self.sigma_verdict == "noise-free"

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready mapping."""
        return {
            "channel": self.channel, "column": self.column, "unit": self.unit, "dt": self.dt,
            "q": self.q, "q_ci": list(self.q_ci), "offset": self.offset,
            "q_verdict": self.q_verdict, "sigma": self.sigma, "sigma_ci": list(self.sigma_ci),
            "sigma_verdict": self.sigma_verdict, "sigma_total": self.sigma_total,
            "sigma_total_ci": list(self.sigma_total_ci), "cutoff_hz": self.cutoff_hz,
            "method": self.method, "n_samples": self.n_samples, "level": LEVEL,
            "notes": list(self.notes),
        }


# -- quantisation ------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Lattice:
    q: float
    ci: tuple[float, float]
    offset: float
    verdict: str
    note: str | None


def _lattice(x: np.ndarray) -> _Lattice:
    """The lattice step and offset of the finite values of ``x`` (module docstring)."""
    x = x[np.isfinite(x)]
    if x.size == 0:
        return _Lattice(0.0, (0.0, 0.0), 0.0, "not-determined", "no finite samples")
    res = float(np.max(np.abs(x))) * STORAGE_REL
    u = np.unique(x)
    if u.size > 1:
        u = u[np.concatenate([[True], np.diff(u) > res])]
    if u.size < MIN_LEVELS:
        return _Lattice(0.0, (0.0, math.inf), 0.0, "not-determined",
                        f"quantisation not determined: only {u.size} distinct value(s) "
                        f"(at least {MIN_LEVELS} needed)")
    g = np.diff(u)
    cands = {*np.sort(g)[:5].tolist(), float(np.quantile(g, 0.1))}
    best, best_tol = 0.0, 0.0
    for c in cands:
        for k in (1, 2, 3, 4):
            qc = c / k
            if qc <= LATTICE_MIN * res or qc <= best:
                continue
            tol = max(2.0 * res, 1e-9 * qc)
            r = g / qc
            if np.mean(np.abs(r - np.round(r)) * qc <= tol) >= LATTICE_SHARE:
                best, best_tol = qc, tol
    if best == 0.0:
        return _Lattice(0.0, (0.0, 0.0), 0.0, "none", None)
    r = g / best
    on_gap = np.abs(r - np.round(r)) * best <= best_tol
    i0 = int(np.flatnonzero(on_gap)[0])
    idx = np.round((u - u[i0]) / best)
    on = np.abs(u - u[i0] - idx * best) <= 2 * best_tol
    A = np.stack([np.ones(int(on.sum())), idx[on]], axis=1)
    coef, *_ = np.linalg.lstsq(A, u[on], rcond=None)
    c0, q = float(coef[0]), float(coef[1])
    resid = u[on] - A @ coef
    dof = max(int(on.sum()) - 2, 1)
    s2 = float(resid @ resid) / dof
    cov = np.linalg.pinv(A.T @ A) * s2
    half = max(Z90 * math.sqrt(max(float(cov[1, 1]), 0.0)), res / max(float(np.ptp(idx)), 1.0))
    off = c0 - q * math.floor(c0 / q + 0.5)
    if abs(off) <= 2 * best_tol:
        off = 0.0
    note = None
    if int(on.sum()) < u.size:
        note = f"{u.size - int(on.sum())} distinct value(s) off the lattice"
    return _Lattice(q, (q - half, q + half), off, "quantised", note)


# -- noise -------------------------------------------------------------------------------------


def _pieces(ok: np.ndarray, min_len: int) -> list[tuple[int, int]]:
    """[start, stop) of the runs of True at least ``min_len`` long."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(np.int8), [0]])))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)
            if b - a >= min_len]


def _stale(y: np.ndarray) -> np.ndarray:
    """True at samples inside runs of one exactly repeated value `STALE_SAMPLES` long."""
    out = np.zeros(y.size, dtype=bool)
    same = np.concatenate([[False], y[1:] == y[:-1]])
    start = 0
    for k in range(1, y.size + 1):
        if k == y.size or not same[k]:
            if k - start >= STALE_SAMPLES:
                out[start:k] = True
            start = k
    return out


def _spline_basis(t: np.ndarray, knot_s: float) -> np.ndarray:
    """Cubic B-splines over [t0, t1] with knots about every ``knot_s`` seconds."""

    t0, t1 = float(t[0]), float(t[-1])
    n_int = max(1, math.ceil((t1 - t0) / knot_s - 1e-9))
    inner = np.linspace(t0, t1, n_int + 1)
    knots = np.concatenate([[t0] * 3, inner, [t1] * 3])
    return np.asarray(BSpline.design_matrix(np.clip(t, t0, t1), knots, 3).toarray())


def _command_columns(u: np.ndarray, dt: float, lags: int) -> np.ndarray:
    """(K, lags + len(TAU_S)) regressors of y[k+1] from one piece's command: u[k−j] for
    j < lags, then first-order tails of u[k−lags], u[k−lags−1], … (unit DC gain)."""

    K = u.size
    cols = np.zeros((K, lags + len(TAU_S)))
    for j in range(lags):
        cols[j:, j] = u[:K - j]
    late = np.zeros(K)
    late[lags:] = u[:K - lags]
    for i, tau in enumerate(TAU_S):
        p = math.exp(-dt / tau)
        cols[:, lags + i] = lfilter([1.0 - p], [1.0, -p], late)
    return cols


@dataclass
class _NoiseStat:
    z: list[float]  # per block: Σ (Δr)²
    f: list[float]  # per block: Σ of its expectation over σ²
    rows: int
    stale: int
    skipped: int


def _noise(y: np.ndarray, cmds: Sequence[np.ndarray], dt: float, *, drop_stale: bool
           ) -> _NoiseStat:
    """The per-block sums of the squared first difference of the prediction residual."""
    have_u = bool(cmds)
    lags = max(MIN_LAGS, round(FIR_S / dt)) if have_u else 0
    knot_s = KNOT_S if have_u else KNOT_FALLBACK_S
    ok = np.isfinite(y)
    for u in cmds:
        ok &= np.isfinite(u)
    stale = _stale(np.where(ok, y, np.nan)) & ok if drop_stale else np.zeros(y.size, bool)
    n_stale = int(stale.sum())
    stat = _NoiseStat([], [], 0, n_stale, 0)
    win = max(round(WINDOW_S / dt), 1)
    # blocks of BLOCK_S, shorter on a short log so that there are 2·MIN_BLOCKS of them
    blk = max(min(round(BLOCK_S / dt), int(ok.sum()) // (2 * MIN_BLOCKS)), 4)
    tail_decay = [math.exp(-dt / tau) for tau in TAU_S]
    for s0, s1 in _pieces(ok, lags + 2 + 8):
        # regressors for the targets y[k+1], k in [s0 + lags − 1, s1 − 2]
        cols = [_command_columns(u[s0:s1], dt, lags) for u in cmds]
        k_lo = s0 + max(lags - 1, 0)
        k_all = np.arange(k_lo, s1 - 1)
        n_piece = k_all.size
        n_win = max(1, round(n_piece / win))
        for w in np.array_split(np.arange(n_piece), n_win):
            k = k_all[w]
            tgt = k + 1
            keep = ~stale[tgt]
            parts = [c[k - s0] for c in cols]
            # second-order (Volterra) terms of the latest commands: the slip's curvature
            for c in cols:
                lo = c[k - s0][:, :QUAD_LAGS]
                parts += [lo[:, i:i + 1] * lo[:, i:] for i in range(QUAD_LAGS)]
            if len(cols) == 2:
                parts.append(cols[0][k - s0][:, :QUAD_LAGS] * cols[1][k - s0][:, :QUAD_LAGS])
            age = (k - s0).astype(np.float64)
            free = [p**age for p in tail_decay if p ** age[0] > 1e-3] if have_u else []
            if free:
                parts.append(np.stack(free, axis=1))
            tt = tgt * dt
            parts.append(_spline_basis(tt, knot_s))
            X = np.concatenate(parts, axis=1)[keep]
            yy = y[tgt][keep]
            # only contiguous rows can be differenced: the stale gaps cut the window
            contig = np.concatenate([[False], np.diff(tgt[keep]) == 1])
            if yy.size < 3 * X.shape[1] or yy.size < 2 * blk:
                stat.skipped += int(yy.size)
                continue
            Q = _basis(X)
            r = yy - Q @ (Q.T @ yy)
            dr = (r[1:] - r[:-1])[contig[1:]]
            dq = (Q[1:] - Q[:-1])[contig[1:]]
            fexp = 2.0 - np.einsum("ij,ij->i", dq, dq)
            z2 = dr * dr
            for b in range(0, z2.size, blk):
                if z2.size - b < blk // 2 and stat.z:
                    stat.z[-1] += float(z2[b:].sum())
                    stat.f[-1] += float(fexp[b:].sum())
                    break
                stat.z.append(float(z2[b:b + blk].sum()))
                stat.f.append(float(fexp[b:b + blk].sum()))
            stat.rows += int(yy.size)
    return stat


#: the largest condition number of the scaled regressors for which `_basis` takes the
#: Cholesky–QR route (CholeskyQR2 is orthonormal to rounding below ~1e8; the fits here
#: stay under 1e6): above it, or at a rank the singular-value cut `RCOND` trims, the SVD
CHOLQR_MAX_COND = 1e7


def _basis(X: np.ndarray) -> np.ndarray:
    """An orthonormal basis Q of the column space of the regressors ``X`` (columns scaled to
    unit norm), singular values below `RCOND` of the largest cut off.

    The noise estimate needs only the projection onto that space (the residual y − Q·Qᵀy and
    the rows' ‖Q_{k+1} − Q_k‖², both the same for any orthonormal basis of it), so where the
    cut trims nothing the basis comes from Cholesky–QR twice (CholeskyQR2: the normal
    equations' Cholesky factor, then once more on the result, which restores orthogonality to
    rounding) — a few matrix products instead of the SVD's many small ones; the singular
    values are those of the small triangular factor. Otherwise, and when the regressors are
    too ill-conditioned for it (`CHOLQR_MAX_COND`), the SVD's left singular vectors as
    before."""
    scale = np.linalg.norm(X, axis=0)
    scale[scale == 0] = 1.0
    Xs = X / scale
    try:
        R1 = np.linalg.cholesky(Xs.T @ Xs).T
        Q1 = solve_triangular(R1, Xs.T, trans="T").T
        R2 = np.linalg.cholesky(Q1.T @ Q1).T
        Q = solve_triangular(R2, Q1.T, trans="T").T
        sv = np.linalg.svd(R2 @ R1, compute_uv=False)
    except np.linalg.LinAlgError:
        sv = np.zeros(1)
    if np.all(np.isfinite(sv)) and sv[-1] > 0 and sv[0] / sv[-1] <= CHOLQR_MAX_COND \
            and sv[-1] > sv[0] * RCOND:
        return np.asarray(Q)
    U, sv, _ = np.linalg.svd(Xs, full_matrices=False)
    return np.asarray(U[:, sv > sv[0] * RCOND])


def _t90(dof: int) -> float:

    return float(student_t.ppf(0.5 + LEVEL / 2, dof))


# -- the estimate ------------------------------------------------------------------------------


def _cutoff(y: np.ndarray, dt: float, sigma_total: float) -> float | None:
    """The band edge above which the signal's spectrum stays below the noise floor, on
    average over the log and in every stretch of it (a transient is not averaged away)."""

    if sigma_total <= 0:
        return None
    acc: np.ndarray | None = None
    peak: np.ndarray | None = None
    weight = 0
    freqs = np.zeros(0)
    for s0, s1 in _pieces(np.isfinite(y), PSD_SEGMENT + 1):
        # the spectrum of the first difference: the same signal-to-noise ratio per frequency,
        # without the leakage of a log's large slow swings into the band edge
        freqs, _, sxx = spectrogram(np.diff(y[s0:s1]), fs=1.0 / dt, nperseg=PSD_SEGMENT,
                                    detrend="linear", scaling="density")
        sxx = median_filter(sxx, (PSD_SMOOTH, 1), mode="nearest")
        acc = sxx.sum(axis=1) if acc is None else acc + sxx.sum(axis=1)
        mx = sxx.max(axis=1)
        peak = mx if peak is None else np.maximum(peak, mx)
        weight += sxx.shape[1]
    if acc is None or peak is None:
        return None
    floor = 2.0 * sigma_total**2 * dt * (2.0 * np.sin(np.pi * freqs * dt)) ** 2
    above = np.flatnonzero((acc[1:] / weight > PSD_RATIO * floor[1:])
                           | (peak[1:] > PEAK_RATIO * floor[1:])) + 1
    nyq = 0.5 / dt
    i = int(above[-1]) if above.size else 0
    fc = max(float(freqs[min(i + 1, freqs.size - 1)]), MIN_CUTOFF_HZ)
    return None if fc >= MAX_CUTOFF_SHARE * nyq else fc


def _column(run: FieldRun, channel: str) -> tuple[str, str]:
    if channel in CHANNELS:
        return CHANNELS[channel]
    for ch, (col, _unit) in CHANNELS.items():
        if channel == col:
            return CHANNELS[ch]
    raise IdentificationError(f"{run.meta.source}: unknown sensor channel {channel!r}; "
                              f"choose from {list(CHANNELS)}")


def estimate_sensor(run: FieldRun, channel: str, *, commands: bool = True) -> SensorEstimate:
    """The quantisation step and noise of one logged channel, with 90 % intervals.

    Args:
        run: the FieldRun.
        channel: ``"left"`` or ``"right"`` (that track's ω), ``"v"`` or ``"yaw_rate"`` (the
            column names ``"left.omega"``, ``"right.omega"`` are accepted too).
        commands: predict the signal from the logged commands (default; when the log has
            them); False: from a slow spline only (σ is then an upper bound).

    Raises `IdentificationError` for an unknown channel or one the run does not have; every
    other shortcoming of the data (too short, all NaN, constant) is a verdict and a note.
    """
    col, unit = _column(run, channel)
    ch = next(c for c, (cc, _) in CHANNELS.items() if cc == col)
    if col not in run.data.columns:
        raise IdentificationError(f"{run.meta.source}: the run has no column {col!r}")
    y = run.data[col].to_numpy(np.float64)
    dt = run.dt
    notes: list[str] = []
    n_fin = int(np.isfinite(y).sum())
    if n_fin < y.size:
        notes.append(f"{y.size - n_fin} of {y.size} samples not finite (left out)")
    lat = _lattice(y)
    if lat.note:
        notes.append(lat.note)
    if lat.verdict == "quantised":
        notes.append(f"values on a lattice of step {lat.q:.6g} {unit}"
                     + (f", offset {lat.offset:.3g}" if lat.offset else ""))
    cmds = [run.data[f"{s}.u"].to_numpy(np.float64) for s in SIDES
            if commands and f"{s}.u" in run.data.columns]
    cmds = [u for u in cmds if np.isfinite(u).sum() >= MIN_ROWS]
    method = "commands" if cmds else "smooth"
    if not cmds:
        notes.append("no logged command used: the signal is predicted by a smooth curve "
                     f"(knots every {KNOT_FALLBACK_S:g} s), so what it does faster counts "
                     "as noise — σ is an upper bound")
    stat = _noise(y, cmds, dt, drop_stale=lat.q == 0.0)
    if stat.stale:
        notes.append(f"{stat.stale} sample(s) in exact repeats of one value "
                     f"(≥ {STALE_SAMPLES} samples: stopped or stale) left out of the noise")
    if stat.skipped:
        notes.append(f"{stat.skipped} sample(s) in pieces too short to fit left out")
    inf_ci = (0.0, math.inf)

    def result(sigma: float, sigma_ci: tuple[float, float], verdict: str, st: float,
               st_ci: tuple[float, float], cutoff: float | None) -> SensorEstimate:
        return SensorEstimate(ch, col, unit, dt, lat.q, lat.ci, lat.offset, lat.verdict,
                              sigma, sigma_ci, verdict, st, st_ci, cutoff, method,
                              stat.rows, tuple(notes))

    B = len(stat.z)
    if stat.rows < MIN_ROWS or B < MIN_BLOCKS:
        notes.append(f"noise not determined: {stat.rows} usable sample(s) in {B} block(s) "
                     f"(at least {MIN_ROWS} in {MIN_BLOCKS} needed)")
        return result(math.nan, inf_ci, "not-determined", math.nan, inf_ci, None)
    Z = np.asarray(stat.z)
    F = np.asarray(stat.f)
    s2 = float(Z.sum() / F.sum())
    e = Z - s2 * F
    se = math.sqrt(float(e @ e) / (B * (B - 1))) / float(F.mean())
    t = _t90(B - 1)
    st2_ci = (max(s2 - t * se, 0.0), s2 + t * se)
    st = math.sqrt(max(s2, 0.0))
    st_ci = (math.sqrt(st2_ci[0]), math.sqrt(st2_ci[1]))
    q2 = lat.q**2 / 12.0
    sig = math.sqrt(max(s2 - q2, 0.0))
    sig_ci = (math.sqrt(max(st2_ci[0] - q2, 0.0)), math.sqrt(max(st2_ci[1] - q2, 0.0)))
    dy = np.diff(y)
    dy = dy[np.isfinite(dy)]
    spread = float(np.std(dy)) if dy.size > 1 else 0.0
    level = float(np.nanmax(np.abs(y))) if n_fin else 0.0
    res = level * STORAGE_REL
    verdict = "ok"
    if lat.q == 0.0 and st_ci[1] <= max(FREE_REL * level, res):
        verdict = "noise-free"
        notes.append(f"noise-free: the error sd is below {st_ci[1]:.3g} {unit}, "
                     f"{FREE_REL:g} of the signal's largest |value|")
        return result(0.0, (0.0, st_ci[1]), verdict, 0.0, (0.0, st_ci[1]), None)
    if lat.q > 0.0 and sig_ci[1] < lat.q / 2:
        verdict = "within-quantisation"
        sig_ci = (0.0, lat.q / 2)
        notes.append(f"σ below half the quantisation step ({lat.q / 2:.3g} {unit}) cannot be "
                     "resolved")
    if spread == 0.0:
        notes.append("the signal is constant")
    return result(sig, sig_ci, verdict, st, st_ci, _cutoff(y, dt, st))


def estimate_sensors(run: FieldRun, channels: Sequence[str] | None = None, *,
                     commands: bool = True) -> dict[str, SensorEstimate]:
    """`estimate_sensor` for each channel (default: those of `STATE_CHANNELS` the run has)."""
    if channels is None:
        channels = [c for c in STATE_CHANNELS if CHANNELS[c][0] in run.data.columns]
    return {c: estimate_sensor(run, c, commands=commands) for c in channels}


# -- the filter --------------------------------------------------------------------------------


def _lowpass(x: np.ndarray, dt: float, fc: float) -> np.ndarray:

    out = x.copy()
    b, a = butter(2, fc, fs=1.0 / dt)
    for s0, s1 in _pieces(np.isfinite(x), 8):
        # Gustafsson's initial conditions: forward-backward with matched ends, no padding
        out[s0:s1] = filtfilt(b, a, x[s0:s1], method="gust")
    return out


def state_filter(estimates: Mapping[str, SensorEstimate] | Sequence[SensorEstimate]
                 ) -> Callable[[np.ndarray], np.ndarray]:
    """A zero-phase denoiser of the logged states (N, 4: ω_L, ω_R, v, yaw_rate), from the
    channels' estimates (module docstring, **Filter**). Columns without an estimate, noise-free
    and unquantised ones, and ones whose signal fills the band pass unchanged; when every
    column passes, the filter returns its input array itself."""
    ests = list(estimates.values()) if isinstance(estimates, Mapping) else list(estimates)
    by = {e.channel: e for e in ests}
    dts = {e.dt for e in ests}
    if len(dts) > 1:
        raise IdentificationError(f"state_filter: estimates of different periods {sorted(dts)}")
    plan = {i: (by[c].dt, by[c].cutoff_hz, CLIP_SIGMAS * by[c].sigma_total)
            for i, c in enumerate(STATE_CHANNELS)
            if c in by and not by[c].noise_free and by[c].cutoff_hz is not None}

    def apply(states: np.ndarray) -> np.ndarray:
        x = np.asarray(states)
        if x.ndim != 2 or x.shape[1] != len(STATE_CHANNELS):
            raise IdentificationError(f"state_filter: states must be (N, 4) — ω_L, ω_R, v, "
                                      f"yaw_rate — got shape {x.shape}")
        if not plan:
            return states
        out = np.array(x, dtype=np.float64)
        for i, (dt, fc, bound) in plan.items():
            if fc is not None:
                # never move a sample further than the sensor's error could have
                out[:, i] += np.clip(_lowpass(out[:, i], dt, fc) - out[:, i], -bound, bound)
        return out

    return apply
