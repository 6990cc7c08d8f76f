"""Uncertainty of a least-squares fit: the one rule every fit in trackan uses.

``cov = s²·(JᵀJ)⁻¹`` with ``s² = Σr²/(N − p)`` the residual variance (pseudo-inverse when JᵀJ
is singular), standard errors from its diagonal, the correlation matrix, and intervals
``θ ± z·se`` (95 % by default: z = `Z95`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["Z95", "intervals", "jacobian_covariance"]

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
