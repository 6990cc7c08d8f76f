"""The one-track plant's fast dynamics on a log without the body's signals
(`calibrate_one_track`): per side, the inertia the controller meets at its own frequencies and
the loop's dead time."""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.stats import t as student_t

from trackan.errors import ConfigError
from trackan.identify.deadtime import IV_LAGS
from trackan.model.drive import DriveParams
from trackan.run import SIDES, FieldRun

__all__ = ["FastFit", "calibrate_one_track"]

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
