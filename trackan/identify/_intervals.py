"""Uncertainty of a least-squares fit.

`jacobian_covariance`: ``cov = s²·(JᵀJ)⁻¹`` with ``s² = Σr²/(N − p)`` the residual variance
(pseudo-inverse when JᵀJ is singular) — right for white residuals only. `hac_covariance`: the
Newey–West sandwich for autocorrelated residuals (Bartlett kernel, Andrews' lag), used by the
drive fit, with `fixed_b_critical` for its critical value. Both give standard errors, the
correlation matrix, and intervals ``θ ± z·se`` (`intervals`; 95 %: z = `Z95`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = ["Z95", "andrews_bandwidth", "fixed_b_critical", "hac_covariance", "intervals",
           "iv_hac_covariance",
           "jacobian_covariance"]

#: two-sided 95 % quantile of the standard normal
Z95 = 1.959963984540054


def jacobian_covariance(jac: np.ndarray, resid: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(cov, se, corr) of a least-squares fit from its Jacobian and residuals."""
    p = jac.shape[1]
    dof = max(resid.size - p, 1)
    s2 = float(resid @ resid) / dof
    jtj = jac.T @ jac
    try:
        cov = np.linalg.inv(jtj) * s2
    except np.linalg.LinAlgError:
        cov = np.linalg.pinv(jtj) * s2
    se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se, se)
    return cov, se, np.where(np.isfinite(corr), corr, 0.0)


def intervals(names: Sequence[str], theta: np.ndarray, se: np.ndarray, z: float = Z95
              ) -> dict[str, tuple[float, float]]:
    """name → (θ − z·se, θ + z·se)."""
    return {nm: (float(v - z * e), float(v + z * e)) for nm, v, e in zip(names, theta, se,
                                                                         strict=True)}


def _bartlett_meat(g: np.ndarray, lag: int, bounds: Sequence[tuple[int, int]]) -> np.ndarray:
    """``Σ_{|l|≤L} (1 − |l|/(L+1))·Γ_l`` within segments, in one product: with ``S_t`` the sum
    of the scores over the window [t − L, t] (zero outside the segment), a pair of rows l apart
    shares L + 1 − l windows, so ``Σ_t S_t·S_tᵀ / (L + 1)`` is exactly the Bartlett sum."""
    p = g.shape[1]
    out = np.zeros((p, p))
    for s0, s1 in bounds:
        n = s1 - s0
        if n <= 0:
            continue
        c = np.vstack([np.zeros((1, p)), np.cumsum(g[s0:s1], axis=0)])
        t = np.arange(n + lag)
        win = c[np.minimum(t, n - 1) + 1] - c[np.maximum(t - lag, 0)]
        out += win.T @ win
    return out / (lag + 1)


def andrews_bandwidth(g: np.ndarray, bounds: Sequence[tuple[int, int]]) -> int:
    """Andrews' (1991) plug-in lag for the Bartlett kernel, from AR(1) fits of each column of
    the scores ``g``: ``L = 1.1447·(α·N)^(1/3)``, ``α = Σ 4ρ²σ⁴/((1−ρ)⁶(1+ρ)²) / Σ σ⁴/(1−ρ)⁴``."""
    num = den = 0.0
    for j in range(g.shape[1]):
        x = g[:, j]
        x0 = np.concatenate([x[s0:s1 - 1] for s0, s1 in bounds])
        x1 = np.concatenate([x[s0 + 1:s1] for s0, s1 in bounds])
        dd = float(x0 @ x0)
        if dd <= 0:
            continue
        rho = min(max(float(x0 @ x1) / dd, -0.99), 0.99)
        s2 = float(np.mean((x1 - rho * x0) ** 2))
        num += 4 * rho**2 * s2**2 / ((1 - rho) ** 6 * (1 + rho) ** 2)
        den += s2**2 / (1 - rho) ** 4
    n = g.shape[0]
    if den <= 0:
        return 0
    return int(min(math.ceil(1.1447 * (num / den * n) ** (1 / 3)), n // 4))


def hac_covariance(jac: np.ndarray, resid: np.ndarray,
                   bounds: Sequence[tuple[int, int]] | None = None, lag: int | None = None
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """(cov, se, corr, lag) of a least-squares fit whose residuals are autocorrelated: the
    Newey–West sandwich ``B·S·B`` with ``B = (JᵀJ)⁻¹`` and ``S = Γ0 + Σ_l w_l·(Γ_l + Γ_lᵀ)``,
    ``Γ_l = Σ_k g_k·g_{k−l}ᵀ``, ``g_k = J_k·r_k``, Bartlett weights ``w_l = 1 − l/(L+1)``.

    ``bounds`` are the [start, stop) rows of the contiguous pieces (lags never cross them);
    ``lag`` defaults to `andrews_bandwidth`. Scaled by N/(N − p) like ``s²``.
    """
    # least squares is the instrumental fit with every regressor its own instrument
    return iv_hac_covariance(jac, jac, resid, bounds, lag)


def fixed_b_critical(b: float) -> float:
    """Two-sided 95 % critical value of a Bartlett-kernel HAC t-statistic under fixed-b
    asymptotics, ``b = lag/N`` (Kiefer & Vogelsang 2005, polynomial fit for the Bartlett
    kernel): ``1.96 + 2.9694·b + 0.4160·b² − 0.5324·b³``. At b → 0 it is `Z95`; it widens the
    interval when the lag is a sizeable share of the record, where the normal value under-covers.
    """
    b = min(max(b, 0.0), 1.0)
    return Z95 + 2.9694 * b + 0.4160 * b**2 - 0.5324 * b**3


def iv_hac_covariance(z: np.ndarray, x: np.ndarray, resid: np.ndarray,
                      bounds: Sequence[tuple[int, int]] | None = None, lag: int | None = None
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """(cov, se, corr, lag) of a just-identified instrumental-variable fit
    ``θ = (ZᵀX)⁻¹·Zᵀy`` with autocorrelated residuals: ``A⁻¹·S·A⁻ᵀ``, ``A = ZᵀX``, S the
    Bartlett long-run covariance of the scores ``z_k·r_k`` (as `hac_covariance`; with Z = X it
    is the same). Scaled by N/(N − p)."""
    n, p = x.shape
    bounds = list(bounds) if bounds is not None else [(0, n)]
    g = z * resid[:, None]
    big_l = andrews_bandwidth(g, bounds) if lag is None else lag
    meat = _bartlett_meat(g, big_l, bounds)
    a = z.T @ x
    try:
        ai = np.linalg.inv(a)
    except np.linalg.LinAlgError:
        ai = np.linalg.pinv(a)
    cov = ai @ meat @ ai.T * (n / max(n - p, 1))
    se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se, se)
    return cov, se, np.where(np.isfinite(corr), corr, 0.0), big_l
