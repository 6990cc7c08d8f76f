"""Identifying the coupled plant (`trackan.model.plant.CoupledPlant`) from a driving log.

The one-track fit (`trackan.identify.drive`) absorbs the body into each drive's inertia; here
the drives, the body and the tracks' thrust are fitted jointly over both sides, in volts like
the plant (its docstring). Two stages.

**1. Drives and body, linear.** Adding the two drive equations and using the body's, and
subtracting them and using the yaw equation, eliminates the thrust::

    u_L + u_R = m_L·ω̇_L + m_R·ω̇_R + n_L·ω_L + n_R·ω_R + M·v̇ + R0·tanh(v/v_ε) + c_Σ
    u_R − u_L = m_R·ω̇_R − m_L·ω̇_L + n_R·ω_R − n_L·ω_L + (2/B)·(I·ṙ + Mz0·μ(v, r)) + c_Δ

with ``μ = tanh(r/r_ε)/(0.925 + 0.15·|v/r|/B)`` Wong's turning-resistance shape. Both are
linear in θ = (m_L, m_R, n_L, n_R, M, I, R0, Mz0, c_Σ, c_Δ). Every signal goes through the same
zero-phase low-pass (Butterworth, order 4, `FILTER_HZ`, forward–backward), derivatives are
central differences of the filtered signals, and the command is the half-sample mean
``(u[k−1] + u[k])/2`` that a central difference at k responds to (zero-order hold); a linear
filter applied to both sides keeps the equations, so regressors and targets see the same filter.

*Errors in variables.* v and r are noisy (a GNSS/odometry speed, σ ≈ 2 cm/s): the noise of v̇
is of the order of v̇ itself, and ordinary least squares pulls M towards 0 and hands its share to
m — with a spuriously small interval (m = 0.072 against 0.050, ±0.3 %, on a simulated log). So
the fit is instrumental-variables: v̇ and ṙ are instrumented by the kinematic body speed and yaw
rate from the wheels, ``r_s·(ω_L + ω_R)/2`` and ``r_s·(ω_R − ω_L)/B``, through a first-order lag
of `INSTRUMENT_LAG_S` (the body follows the tracks through the slip, a few ms behind) — free
of the body sensors' noise. Every other regressor is its own instrument (the wheel speeds'
encoder noise is small after the filter). The covariance is the Newey–West HAC sandwich of the
IV scores (`_intervals.iv_hac_covariance`, Bartlett lag by Andrews' rule, fixed-b critical
values), so the filter's colouring of the residuals is accounted for.

*What a log determines.* m and M separate only where ω moves faster than the body can follow
(the slip dynamics: a chattering controller, sharp steps). On a smooth log r_s·ω̇ ≈ v̇ and they
are collinear: the instrument is then weak, the interval of m wide, and the fit says "not
determined" and gives what is determined, ``m_eff = m + M·r_s/2`` (the inertia a slow
controller sees on a straight). A parameter is "ok" when its 95 % interval is within ±`REL_CI`
(m, M, I: ±`REL_CI_INERTIA`, tighter: the m–M split rests on millivolts of slip dynamics, and a
small deterministic residual — the stepped turns of a simulated log — moves it by 5–10 % where
the HAC interval says ±2 %) of its value. That model error is made part of the interval: it is
widened in quadrature by the range of the estimates over `SPEC_VARIANTS` (filter cut-off × 0.5,
× 2; instrument lag × 0.5, × 2.5).

**2. Thrust on slip, nonlinear.** Per side the load left after the drive,
``T_i = u_i − m_i·ω̇_i − n_i·ω_i``, against the slip of the filtered signals (the plant's
formula) gives T_max and κ of ``T = T_max·sgn(s)·S(|s|·κ)`` (the plant's rational shape) by
least squares in log-parameters, pooled over both sides, HAC intervals. The slip is the small
difference of two speeds, and the body speed's noise is of its order: the thrust stage filters
further (`THRUST_HZ`; the slip of driving changes over turns of seconds), which leaves an
errors-in-variables attenuation of the slip (−35 % of the stiffness at σ_v = 2 cm/s on the
simulator). It is corrected: the slip's noise variance, from the white noise of ω, v and r (their
second differences) in the band, against the slip's variance, stretches κ back (the correction's
own uncertainty is not in the interval). Driving logs span a small range of slip: T_max and κ
then trade off, and what is determined is the slip stiffness ``T_max·κ/2``.

Intervals are 90 % (`CoupledFit.ci`); `CoupledFit.draws` samples the parameters' uncertainty
(multivariate normal of the HAC covariance, scaled to the fixed-b critical value, truncated to
physical values: an undetermined direction is drawn over the range the data and physics allow).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import butter, filtfilt, lfilter

from trackan.errors import IdentificationError
from trackan.identify._intervals import Z95, fixed_b_critical, hac_covariance, iv_hac_covariance
from trackan.identify._rates import VERDICT as SLOW_VERDICT
from trackan.identify._rates import slow_source
from trackan.model.drive import DriveParams
from trackan.model.plant import CoupledPlant
from trackan.run import SIDES, FieldRun

__all__ = ["FILTER_HZ", "INSTRUMENT_LAG_S", "LINEAR_NAMES", "REL_CI", "REL_CI_INERTIA",
           "CoupledFit", "identify_coupled"]

FILTER_HZ = 8.0  # zero-phase low-pass applied to every signal [Hz]
THRUST_HZ = 1.0  # the thrust stage's low-pass: slip from a noisy v needs a narrower band [Hz]
INSTRUMENT_LAG_S = 0.02  # lag of the kinematic instruments for v̇ and ṙ [s]
REL_CI = 0.25  # a 95 % half-width above this share of the value: not determined
REL_CI_INERTIA = 0.05  # the same for m, M, I
#: (filter cut-off, instrument lag) multipliers of the model-error variants
SPEC_VARIANTS = ((0.5, 1.0), (2.0, 1.0), (1.0, 0.5), (1.0, 2.5))
MIN_SAMPLES = 300
SATURATED_SHARE = 0.5
EDGE_S = 0.25  # trimmed at each end of the filtered record [s]
V_EPS = 0.2  # slip regularisation [m/s] (the plant's default)
R_EPS = 0.02  # yaw-rate smoothing of the turning resistance [rad/s]
Z90 = 1.6448536269514722
#: the linear stage's parameters
LINEAR_NAMES = ("left.m", "right.m", "left.n", "right.n", "body_mass", "body_inertia",
                "rolling", "turning", "offset_sum", "offset_diff")
THRUST_NAMES = ("thrust_max", "slip_scale")
_INERTIA = ("left.m", "right.m", "body_mass", "body_inertia")
#: the units of the estimates (by the name's last part)
UNITS = {"m": "V·s²/rad", "n": "V·s/rad", "m_eff": "V·s²/rad", "body_mass": "V·s²/m",
         "body_inertia": "V·s²·m", "rolling": "V", "turning": "V·m", "offset_sum": "V",
         "offset_diff": "V", "thrust_max": "V", "slip_scale": "–", "slip_stiffness": "V"}
#: the estimates physics makes positive
POSITIVE = ("m", "n", "m_eff", "body_mass", "body_inertia", "thrust_max", "slip_scale",
            "slip_stiffness")


@dataclass(frozen=True)
class CoupledFit:
    """The identified coupled plant (module docstring).

    Attributes:
        plant: the point plant (undetermined parameters at their estimate, clipped to > 0).
        estimate: name → raw estimate (LINEAR_NAMES, THRUST_NAMES, ``slip_stiffness``,
            ``<side>.m_eff``). Units: m [V·s²/rad], n [V·s/rad], body_mass [V·s²/m],
            body_inertia [V·s²·m], rolling [V], turning [V·m], thrust_max [V], slip_scale [–].
        ci: name → 90 % interval. status: name → ``"ok"`` | ``"not determined"``.
        verdict: ``"ok"`` (m, n of both sides determined), ``"not-excited"`` (some are not:
            see m_eff), ``"slow-source"`` (they would be, but ω or u of a side comes from a
            source too slow for its time constant: its m and m_eff are not determined,
            `trackan.identify._rates`), ``"saturated"``.
        names, corr: the linear stage's names and correlation matrix.
        m_eff: side → (m + M·r_s/2, its 90 % interval).
    """

    plant: CoupledPlant
    estimate: dict[str, float]
    ci: dict[str, tuple[float, float]]
    status: dict[str, str]
    verdict: str
    names: tuple[str, ...]
    corr: np.ndarray
    m_eff: dict[str, tuple[float, tuple[float, float]]]
    notes: tuple[str, ...]
    n_samples: int
    dt: float
    filter_hz: float
    window: tuple[float, float] | None = None
    cov: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)), repr=False)
    thrust_cov: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)), repr=False)
    scale: float = 1.0  # draws: covariance × scale² gives the printed 90 % intervals

    def value(self, name: str) -> float | None:
        """The estimate of ``name`` when it is determined, else None."""
        return self.estimate[name] if self.status.get(name) == "ok" else None

    def effective_draws(self, n: int, seed: int = 0) -> np.ndarray:
        """``n`` draws of what a log determines when it does not split m and M: rows of
        (m_eff_L, m_eff_R, n_L, n_R), from the linear stage's uncertainty without the
        physical truncation of `draws` (m and M are nearly −1 correlated there, so keeping
        only M > 0 moves m_eff far from what the log says), the m_eff spread widened to its
        stated 90 % interval (which also spans the fit's filter and instrument variants)."""
        rng = np.random.default_rng(seed)
        th0 = np.array([self.estimate[k] for k in LINEAR_NAMES])
        cov = (self.cov + self.cov.T) / 2 * self.scale**2
        th = _normal(rng, th0, _normal_factor(cov), n)
        rs = self.plant.sprocket_radius
        out = np.empty((n, 4))
        for i, s in enumerate(SIDES):
            g = np.zeros(len(LINEAR_NAMES))
            g[i], g[4] = 1.0, rs / 2
            me, (lo, hi) = self.m_eff[s]
            dev = th @ g - float(g @ th0)
            sd = math.sqrt(max(float(g @ cov @ g), 0.0))
            want = (hi - lo) / 2 / Z90
            widen = want / sd if sd > 0 and math.isfinite(want) and want > sd else 1.0
            out[:, i] = me + widen * dev
            out[:, 2 + i] = th[:, 2 + i]
        return out

    def draws(self, n: int, seed: int = 0) -> list[CoupledPlant]:
        """``n`` plants sampled from the parameters' uncertainty (module docstring)."""
        rng = np.random.default_rng(seed)
        th0 = np.array([self.estimate[k] for k in LINEAR_NAMES])
        lt0 = np.log([self.estimate[k] for k in THRUST_NAMES])
        cov = (self.cov + self.cov.T) / 2 * self.scale**2
        tcov = self.thrust_cov
        if not np.isfinite(tcov).all():
            # T_max and κ not determined at all (the fit ran to a bound): a factor of 2 each way,
            # about the estimate, with the slip stiffness kept (anti-correlated logs)
            tcov = np.array([[1.0, -0.9], [-0.9, 1.0]]) * math.log(2.0) ** 2
        tcov = (tcov + tcov.T) / 2 * self.scale**2
        out: list[CoupledPlant] = []
        tries = 0
        p = self.plant
        # one factorisation of each covariance for all the rejection loop's draws
        fac, tfac = _normal_factor(cov), _normal_factor(tcov)
        while len(out) < n:
            tries += 1
            th = _normal(rng, th0, fac)
            lt = _normal(rng, lt0, tfac)
            phys = th[0] > 0 and th[1] > 0 and th[2] > 0 and th[3] > 0 and th[4] > 0 \
                and th[5] > 0
            if not phys and tries < 50 * n:
                continue
            th = np.where(np.isin(np.arange(th.size), [0, 1, 2, 3, 4, 5]),
                          np.maximum(th, 1e-3 * np.abs(th0) + 1e-9), th)
            out.append(p.with_(left=DriveParams(float(th[0]), float(th[2])),
                               right=DriveParams(float(th[1]), float(th[3])),
                               body_mass=float(th[4]), body_inertia=float(th[5]),
                               thrust_max=float(math.exp(lt[0])),
                               slip_scale=float(math.exp(lt[1]))))
        return out

    def to_dict(self) -> dict[str, Any]:
        """The ``trackan identify --model coupled --json`` shape."""
        def fin(x: float) -> float | None:
            return x if math.isfinite(x) else None

        params = {k: {"estimate": fin(v), "ci90": [fin(x) for x in self.ci[k]],
                      "status": self.status[k]} for k, v in self.estimate.items()}
        return {
            "model": "coupled", "verdict": self.verdict, "params": params,
            "m_eff": {s: {"estimate": fin(v), "ci90": [fin(x) for x in c]}
                      for s, (v, c) in self.m_eff.items()},
            "corr": {"names": list(self.names), "matrix": self.corr.tolist()},
            "plant": {"left": {"m": self.plant.left.m, "n": self.plant.left.n},
                      "right": {"m": self.plant.right.m, "n": self.plant.right.n},
                      "thrust_max": self.plant.thrust_max, "slip_scale": self.plant.slip_scale,
                      "body_mass": self.plant.body_mass,
                      "body_inertia": self.plant.body_inertia,
                      "sprocket_radius": self.plant.sprocket_radius,
                      "track_gauge": self.plant.track_gauge},
            "n_samples": self.n_samples, "dt": self.dt, "filter_hz": self.filter_hz,
            "window": list(self.window) if self.window is not None else None,
            "notes": list(self.notes),
        }

    def describe(self) -> list[str]:
        """Text lines for the CLI."""
        lines = [f"coupled plant: verdict {self.verdict}  ({self.n_samples} samples, "
                 f"filter {self.filter_hz:g} Hz; 90 % intervals)"]
        for k, v in self.estimate.items():
            lo, hi = self.ci[k]
            unit = UNITS.get(k.split(".")[-1], "")
            if self.status[k] == "ok":
                lines.append(f"  {k} = {v:.4g} {unit}  [{lo:.4g}, {hi:.4g}]")
            elif k.split(".")[-1] in POSITIVE and not (v > 0 and lo > 0):
                # a physical quantity > 0 the log leaves open: its bound, never a value <= 0
                lines.append(f"  {k}: not determined; > 0 by physics, at most {hi:.4g} {unit} "
                             "(the 90 % interval's upper end)" if hi > 0 else
                             f"  {k}: not determined (the log's 90 % interval holds no value "
                             "> 0)")
            else:
                lines.append(f"  {k} ≈ {v:.4g} {unit}  [{lo:.4g}, {hi:.4g}]   (not determined)")
        lines += [f"  note: {x}" for x in self.notes]
        return lines


def _normal_factor(cov: np.ndarray) -> np.ndarray:
    """The factor F with Fᵀ·F = cov that ``Generator.multivariate_normal(method="svd")``
    builds from the SVD on every call (u·√s, transposed), made once for many draws."""
    u, s, _ = np.linalg.svd(np.asarray(cov, dtype=np.float64))
    return np.asarray((u * np.sqrt(s)).T)


def _normal(rng: np.random.Generator, mean: np.ndarray, factor: np.ndarray,
            size: int | None = None) -> np.ndarray:
    """``rng.multivariate_normal(mean, cov, size, method="svd", check_valid="ignore")`` with
    the factor of `_normal_factor` (cov): the same standard normals, the same product: the
    same draws to the bit."""
    k = mean.shape[0]
    x = rng.standard_normal(k if size is None else (size, k))
    return np.asarray(x @ factor + mean)


# -- signal preparation -------------------------------------------------------------------------


def _lowpass(dt: float, fc: float) -> Any:

    nyq = 0.5 / dt
    if not 0 < fc < 0.8 * nyq:
        raise IdentificationError(f"filter_hz must lie in (0, {0.8 * nyq:g}) Hz at dt = {dt:g} s, "
                                  f"got {fc!r}")
    return butter(4, fc / nyq)


def _longest_finite(ok: np.ndarray) -> tuple[int, int]:
    edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(np.int8), [0]])))
    if edges.size == 0:
        return 0, 0
    starts, stops = edges[::2], edges[1::2]
    i = int(np.argmax(stops - starts))
    return int(starts[i]), int(stops[i])


def _lag(x: np.ndarray, dt: float, tau: float) -> np.ndarray:

    a = math.exp(-dt / tau)
    return np.asarray(lfilter([1 - a], [1.0, -a], x, zi=[a * x[0]])[0])


def _shape(x: np.ndarray) -> np.ndarray:
    return np.asarray(x * (x + 3.0) / (x * x + 4.0 * x + 6.0))


def _slip(w: np.ndarray, vs: np.ndarray, rs: float) -> np.ndarray:
    vt = rs * w
    return np.asarray((vt - vs) / np.maximum(np.maximum(np.abs(vt), np.abs(vs)), V_EPS))


@dataclass(frozen=True)
class _Linear:
    theta: np.ndarray
    cov: np.ndarray
    se: np.ndarray
    corr: np.ndarray
    lag: int
    k: int
    keep: slice
    dw: tuple[np.ndarray, np.ndarray]
    fw: tuple[np.ndarray, np.ndarray]
    uf: tuple[np.ndarray, np.ndarray]
    fv: np.ndarray
    fr: np.ndarray


def _held(u: np.ndarray) -> np.ndarray:
    """The half-sample mean (u[k−1] + u[k])/2 a central difference at k responds to."""
    return np.concatenate([[u[0]], (u[1:] + u[:-1]) / 2])


def _linear(sig: dict[str, np.ndarray], a: int, b: int, dt: float, rs: float, gauge: float,
            filter_hz: float, tau: float, edge: int, src: str) -> _Linear:
    """Stage 1 (module docstring) on samples [a, b)."""

    fb, fa = _lowpass(dt, filter_hz)
    pad = min(3 * round(1 / (filter_hz * dt)), b - a - 1)

    def filt(x: np.ndarray) -> np.ndarray:
        return np.asarray(filtfilt(fb, fa, x, padlen=pad))

    def deriv(x: np.ndarray) -> np.ndarray:
        return np.asarray(np.gradient(filt(x), dt))

    wl, wr = sig["left.omega"][a:b], sig["right.omega"][a:b]
    ul, ur = sig["left.u"][a:b], sig["right.u"][a:b]
    v, yr = sig["v"][a:b], sig["yaw_rate"][a:b]
    dwl, dwr, dv, dr = deriv(wl), deriv(wr), deriv(v), deriv(yr)
    fwl, fwr, fv, fr = filt(wl), filt(wr), filt(v), filt(yr)
    zv = deriv(_lag(rs * (wl + wr) / 2, dt, tau))
    zr = deriv(_lag(rs * (wr - wl) / gauge, dt, tau))
    radius = np.abs(v) / np.maximum(np.abs(yr), 1e-9)
    tv = filt(np.tanh(v / V_EPS))
    mu = filt(np.tanh(yr / R_EPS) / (0.925 + 0.15 * radius / gauge))
    zero, one = np.zeros(b - a), np.ones(b - a)
    x_sum = np.c_[dwl, dwr, fwl, fwr, dv, zero, tv, zero, one, zero]
    x_dif = np.c_[-dwl, dwr, -fwl, fwr, zero, 2 / gauge * dr, zero, 2 / gauge * mu, zero, one]
    z_sum = x_sum.copy()
    z_sum[:, 4] = zv
    z_dif = x_dif.copy()
    z_dif[:, 5] = 2 / gauge * zr
    ufl, ufr = filt(_held(ul)), filt(_held(ur))
    keep = slice(edge, b - a - edge)
    k = b - a - 2 * edge
    X = np.concatenate([x_sum[keep], x_dif[keep]])
    Z = np.concatenate([z_sum[keep], z_dif[keep]])
    Y = np.concatenate([(ufl + ufr)[keep], (ufr - ufl)[keep]])
    norms = np.linalg.norm(X, axis=0)
    norms[norms == 0] = 1.0
    zx = (Z / norms).T @ (X / norms)
    try:
        theta = np.linalg.solve(zx, (Z / norms).T @ Y) / norms
    except np.linalg.LinAlgError as err:
        raise IdentificationError(f"{src}: the coupled regressors are singular (no speed "
                                  "variation, or no turning): the model cannot be fitted") from err
    resid = Y - X @ theta
    cov, se, corr, lag = iv_hac_covariance(Z, X, resid, [(0, k), (k, 2 * k)])
    return _Linear(theta, cov, se, corr, lag, k, keep, (dwl, dwr), (fwl, fwr), (ufl, ufr), fv,
                   fr)


# -- the fit ------------------------------------------------------------------------------------


def _thrust_fit(slip: np.ndarray, load: np.ndarray, bounds: Sequence[tuple[int, int]]
                ) -> tuple[np.ndarray, np.ndarray, int]:
    """log(T_max), log(κ), their HAC covariance and lag."""

    def resid(p: np.ndarray) -> np.ndarray:
        tm, kap = np.exp(p)
        return np.asarray(tm * np.sign(slip) * _shape(np.abs(slip) * kap) - load)

    # start: the slope through the origin as stiffness, the largest load as T_max
    tmax0 = max(1.5 * float(np.percentile(np.abs(load), 99)), 1e-3)
    k0 = float(slip @ load / max(slip @ slip, 1e-12))
    kap0 = max(2 * k0 / tmax0, 1e-2)
    cap = math.log(max(20 * float(np.abs(load).max()), 1e-3))
    x0 = np.clip(np.log([tmax0, kap0]), [-12.0, math.log(0.1)], [cap - 1e-3, math.log(1e3)])
    sol = least_squares(resid, x0, bounds=([-12.0, math.log(0.1)], [cap, math.log(1e3)]),
                        method="trf")
    if np.any(np.isclose(sol.x, [-12.0, math.log(0.1)], atol=1e-3)) or np.any(
            np.isclose(sol.x, [cap, math.log(1e3)], atol=1e-3)):
        return np.asarray(sol.x), np.full((2, 2), np.inf), 0
    cov, _, _, lag = hac_covariance(sol.jac, sol.fun, bounds)
    return np.asarray(sol.x), cov, lag


def identify_coupled(
    run: FieldRun,
    *,
    window: tuple[float, float] | None = None,
    filter_hz: float = FILTER_HZ,
    instrument_lag: float = INSTRUMENT_LAG_S,
    thrust_hz: float = THRUST_HZ,
    u_max: float | None = None,
    dead_time: float = 0.0,
) -> CoupledFit:
    """Identify the coupled plant of ``run`` (module docstring).

    Args:
        window: (t0, t1) [s] of the run to use.
        filter_hz: cut-off of the common zero-phase low-pass [Hz].
        instrument_lag: time constant of the kinematic instruments of v̇ and ṙ [s].
        thrust_hz: the (lower) cut-off of the thrust stage's filter [Hz].
        u_max: the command limit, for the saturation check (default: the largest |u| logged).
        dead_time: the loop's dead time [s] (`trackan.identify.deadtime.calibrate_lag`; in
            [0, dt)): over each period the drives felt the previous command for this long, so
            the fit's equations take the period's mean command ``u − (dead_time/dt)·Δu``. A
            speed differenced from encoder counts lags the command by about half a period;
            fitted as if the command acted at once, that delay moves m_eff by 10 % and
            differently per side (`trackan.identify.replay_plant.identify_with_dead_time` estimates
            both).
            The plant returned carries it as its ``lag``.
    """
    src = run.meta.source
    need = [f"{s}.{x}" for s in SIDES for x in ("omega", "u")] + ["v", "yaw_rate"]
    missing = [c for c in need if c not in run.data.columns]
    if missing:
        raise IdentificationError(f"{src}: the coupled model needs {', '.join(missing)}, which "
                                  "the run does not have (use --model one-track)")
    if not (math.isfinite(instrument_lag) and instrument_lag > 0):
        raise IdentificationError(f"instrument_lag must be > 0 s, got {instrument_lag!r}")
    dt = run.dt
    t = run.t
    sel = np.ones(t.size, dtype=bool)
    if window is not None:
        sel &= (t >= window[0]) & (t <= window[1])
    sig = {c: run.data[c].to_numpy(np.float64) for c in need}
    if not (math.isfinite(dead_time) and 0.0 <= dead_time < dt):
        raise IdentificationError(f"dead_time must lie in [0, dt = {dt:g} s), got {dead_time!r}")
    if dead_time > 0:
        share = dead_time / dt
        for s in SIDES:
            u = sig[f"{s}.u"]
            sig[f"{s}.u"] = u - share * (u - np.concatenate([u[:1], u[:-1]]))
    ok = sel & np.logical_and.reduce([np.isfinite(x) for x in sig.values()])
    a, b = _longest_finite(ok)
    edge = max(1, round(EDGE_S / dt))
    if b - a - 2 * edge < MIN_SAMPLES:
        raise IdentificationError(f"{src}: {max(b - a - 2 * edge, 0)} usable contiguous samples "
                                  f"with ω, u, v and yaw rate, fewer than {MIN_SAMPLES}")
    notes: list[str] = []
    if b - a < int(sel.sum()):
        notes.append(f"fitted on the longest gap-free stretch, {t[a]:.3g}–{t[b - 1]:.3g} s "
                     f"({b - a} of {int(sel.sum())} samples)")
    geo = run.meta.vehicle
    rs, gauge = float(geo.sprocket_radius), float(geo.track_gauge)
    half = gauge / 2
    ul, ur = sig["left.u"], sig["right.u"]
    lim = u_max if u_max is not None else float(max(np.abs(ul[a:b]).max(), np.abs(ur[a:b]).max()))
    sat_share = float(np.mean((np.abs(ul[a:b]) >= 0.99 * lim) | (np.abs(ur[a:b]) >= 0.99 * lim)))
    saturated = lim > 0 and sat_share > SATURATED_SHARE
    if saturated:
        notes.append(f"a command is at its limit {sat_share:.0%} of the time: the drives' "
                     "response is not observed")
    lin = _linear(sig, a, b, dt, rs, gauge, filter_hz, instrument_lag, edge, src)
    theta, cov, se, corr, lag, k = lin.theta, lin.cov, lin.se, lin.corr, lin.lag, lin.k
    bounds = [(0, k), (k, 2 * k)]
    z95 = fixed_b_critical(lag / max(k, 1))
    z90 = z95 * Z90 / Z95
    # model error: the spread of the estimates over nearby filter cut-offs and instrument lags
    # (the IV is consistent only as far as the equations hold; a small deterministic residual,
    # e.g. at a stepped turn, moves a weakly identified m–M split) widens the intervals
    variants = []
    for fmul, tmul in SPEC_VARIANTS:
        fc2 = filter_hz * fmul
        if fc2 >= 0.8 * 0.5 / dt:
            continue
        try:
            variants.append(_linear(sig, a, b, dt, rs, gauge, fc2, instrument_lag * tmul, edge,
                                    src).theta)
        except IdentificationError:
            continue
    spread = (np.ptp(np.array([*variants, theta]), axis=0) if variants
              else np.zeros_like(theta))
    names = LINEAR_NAMES
    est = {nm: float(x) for nm, x in zip(names, theta, strict=True)}
    half90 = np.hypot(z90 * se, spread)
    ci = {nm: (est[nm] - float(h), est[nm] + float(h)) for nm, h in zip(names, half90, strict=True)}
    status: dict[str, str] = {}
    for nm, h in zip(names, half90, strict=True):
        rel = REL_CI_INERTIA if nm in _INERTIA else REL_CI
        good = math.isfinite(h) and h * Z95 / Z90 <= rel * abs(est[nm]) and (
            est[nm] > 0 or nm not in (*_INERTIA, "left.n", "right.n"))
        if nm in ("rolling", "turning", "offset_sum", "offset_diff"):
            good = math.isfinite(h)  # loads: a value near 0 is a fine answer
        status[nm] = "ok" if good else "not determined"
    # m_eff = m + M·r_s/2: a linear combination, its variance from the covariance
    m_eff: dict[str, tuple[float, tuple[float, float]]] = {}
    for i, s in enumerate(SIDES):
        g = np.zeros(len(names))
        g[i], g[4] = 1.0, rs / 2
        val = float(g @ theta)
        half_w = math.hypot(z90 * math.sqrt(max(float(g @ cov @ g), 0.0)),
                            float(np.ptp([g @ x for x in [*variants, theta]])))
        m_eff[s] = (val, (val - half_w, val + half_w))
        est[f"{s}.m_eff"] = val
        ci[f"{s}.m_eff"] = m_eff[s][1]
        status[f"{s}.m_eff"] = "ok" if Z95 / Z90 * half_w <= REL_CI_INERTIA * abs(val) else \
            "not determined"
    i_m = names.index("body_mass")
    if status["left.m"] != "ok" or status["right.m"] != "ok":
        notes.append(
            f"m and the body mass M are not separated by this log (correlation "
            f"{corr[0, i_m]:+.2f} left, {corr[1, i_m]:+.2f} right): ω hardly moves faster than "
            "the body follows; what is determined is m_eff = m + M·r_s/2 "
            f"(left {m_eff['left'][0]:.4g}, right {m_eff['right'][0]:.4g})")
    # stage 2: the thrust on slip, pooled over both sides
    slips, loads = [], []
    keep = lin.keep

    tb, ta = _lowpass(dt, min(thrust_hz, filter_hz))
    tpad = min(3 * round(1 / (min(thrust_hz, filter_hz) * dt)), lin.fv.size - 1)

    def slow(x: np.ndarray) -> np.ndarray:
        return np.asarray(filtfilt(tb, ta, x, padlen=tpad))

    fv, fr = slow(lin.fv), slow(lin.fr)
    for i, s in enumerate(SIDES):
        dw, fw, u_f = slow(lin.dw[i]), slow(lin.fw[i]), slow(lin.uf[i])
        vs = fv + (half if s == "right" else -half) * fr
        loads.append((u_f - theta[i] * dw - theta[2 + i] * fw)[keep])
        slips.append(_slip(fw, vs, rs)[keep])
    slip, load = np.concatenate(slips), np.concatenate(loads)
    # errors in variables: the slip's noise variance from the white noise of ω, v and r (second
    # differences: 6σ² for white noise) in the thrust band, against the slip's variance
    band = 2 * min(thrust_hz, filter_hz) * dt

    def white(x: np.ndarray) -> float:
        return float(np.var(np.diff(x[a:b], 2)) / 6)

    s_v = white(sig["v"]) + half**2 * white(sig["yaw_rate"])
    den = np.concatenate([np.maximum(np.maximum(np.abs(rs * lin.fw[i]), np.abs(lin.fv)),
                                     V_EPS)[keep] for i in range(2)])
    s_noise = band * float(np.mean((s_v + rs**2 * (white(sig["left.omega"])
                                                   + white(sig["right.omega"])) / 2) / den**2))
    atten = max(1.0 - s_noise / max(float(np.var(slip)), 1e-18), 0.2)
    lt, tcov, tlag = _thrust_fit(slip, load, bounds)
    lt = lt.copy()
    lt[1] -= math.log(atten)  # T(s_obs) ≈ T(λ·s): stretch κ back by 1/λ
    band_hz = min(thrust_hz, filter_hz)
    notes.append(f"slip noise (the speeds' white noise in the {band_hz:g} Hz band) is "
                 f"{s_noise / max(float(np.var(slip)), 1e-18):.0%} of the slip's "
                 f"variance: κ corrected by 1/{atten:.3g} for the attenuation")
    zt95 = fixed_b_critical(tlag / max(k, 1))
    zt90 = zt95 * Z90 / Z95
    tse = np.sqrt(np.clip(np.diag(tcov), 0.0, None))
    for j, nm in enumerate(THRUST_NAMES):
        est[nm] = float(math.exp(lt[j]))
        ci[nm] = (float(math.exp(lt[j] - zt90 * tse[j])), float(math.exp(lt[j] + zt90 * tse[j])))
        status[nm] = "ok" if zt95 * tse[j] <= math.log1p(REL_CI) else "not determined"
    gk = np.array([1.0, 1.0])  # log(T_max·κ/2) = log T_max + log κ − log 2
    lk = float(gk @ lt) - math.log(2)
    sk = z90 * math.sqrt(max(float(gk @ tcov @ gk), 0.0)) * zt90 / z90
    est["slip_stiffness"] = math.exp(lk)
    ci["slip_stiffness"] = (math.exp(lk - sk), math.exp(lk + sk))
    status["slip_stiffness"] = "ok" if sk * zt95 / zt90 <= math.log1p(REL_CI) else \
        "not determined"
    notes.append(f"slip seen {np.percentile(slip, 1):+.3g} … {np.percentile(slip, 99):+.3g} "
                 "(1–99 %)" + ("" if status["thrust_max"] == status["slip_scale"] == "ok" else
                               ": T_max and κ trade off over it; the slip stiffness T_max·κ/2 is "
                               "what the log determines"))
    for nm in ("left.n", "right.n", "left.m", "right.m"):
        if est[nm] <= 0:
            notes.append(f"{nm} estimate {est[nm]:.3g} is not physical; the point plant clips it")
    if est["body_mass"] <= 0 or est["body_inertia"] <= 0:
        notes.append("the body mass or inertia estimate is not positive: the log does not "
                     "determine it; the point plant clips it")
    notes.append(f"intervals: instrumental-variables Newey–West HAC, Bartlett lag {lag} "
                 f"({lag * dt:.3g} s), ±{z90:.3g}·se (90 %, fixed-b), widened in quadrature "
                 f"by the spread over {len(variants)} nearby filter/instrument settings")

    def pos(x: float, ref: float) -> float:
        return x if x > 0 else max(1e-3 * abs(ref), 1e-6)

    me_l, me_r = m_eff["left"][0], m_eff["right"][0]
    plant = CoupledPlant(
        left=DriveParams(pos(est["left.m"], me_l), pos(est["left.n"], 1.0)),
        right=DriveParams(pos(est["right.m"], me_r), pos(est["right.n"], 1.0)),
        thrust_max=est["thrust_max"], slip_scale=est["slip_scale"],
        body_mass=pos(est["body_mass"], 2 * max(me_l, me_r) / rs),
        body_inertia=pos(est["body_inertia"], gauge**2 * max(me_l, me_r) / rs),
        sprocket_radius=rs, track_gauge=gauge, slip_eps=V_EPS, lag=float(dead_time),
        notes=("identified by trackan.identify.identify_coupled",))
    if dead_time > 0:
        notes.append(f"fitted with the loop's dead time {dead_time * 1e3:.3g} ms (the period's "
                     "mean command)")
    m_n = ("left.m", "right.m", "left.n", "right.n")
    excited = all(status[x] == "ok" for x in m_n)
    slow_side = False
    for s in SIDES:  # a slow source hides m and m_eff (trackan.identify._rates)
        why = slow_source(run, [s], est[f"{s}.m_eff"], est[f"{s}.n"])
        if why is not None:
            status[f"{s}.m"] = status[f"{s}.m_eff"] = "not determined"
            notes.append(f"{s}: {why.replace('the inertia m', 'the inertia m (nor m_eff)')}")
            slow_side = True
    verdict = "saturated" if saturated else (
        "ok" if excited and not slow_side else SLOW_VERDICT if excited else "not-excited")
    return CoupledFit(plant, est, ci, status, verdict, names, corr, m_eff, tuple(notes), k, dt,
                      filter_hz, window, cov, tcov, z90 / Z90)
