"""Predicted stability of a gain set on a plant at a control period (CONTROLLERS.md §7).

Checked before any replay, from the exact ZOH coefficients ``a, b`` of the plant:

* **SMC**: the linear part's pole ``a − b·K`` (inside a boundary layer φ > 0: ``a − b·(K + η/φ)``);
  the switching term leaves a chattering band of about ``b·η`` rad/s.
* **PID** (§5 discretisation, derivative optionally low-passed with α = τ/(τ+dt)): the roots of
  ``(z − a)(z − 1)(z − α) + b·[Kp(z − 1)(z − α) + Ki·dt·(z − α) + (Kd/dt)(1 − α)(z − 1)²]``
  (for α = 0 this is the polynomial printed in CONTROLLERS.md §7).
* **AITSM** (corrected law): the reaching pole on s, ``1 − b·m0·ξ1`` (≈ 1 − dt·ξ1 when m0 = m),
  and the terminal dynamics on s = 0, ``e[k+1] = e[k] − dt·λ̂·(k1|e|^μ1 + k2|e|^μ2)·sgn e``. A step
  contracts |e| only where ``dt·λ̂·(k1 x^μ1 + k2 x^μ2) < 2x``: for μ2 < 1 < μ1 that is an
  interval ``(band, escape)``. Below ``band`` the error chatters with about that amplitude;
  above ``escape`` it grows until the command saturates. No such interval: unstable. Evaluated at
  λ̂(0); λ̂ adapts, so the table also gives the band at ``lambda_max``.
  The ``"paper"`` variant has no such analysis (its sign slip makes the switching term push s
  away): it is reported as not predicted.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from scipy.optimize import brentq

from trackan.control.aitsm import AITSMGains
from trackan.control.pid import PIDGains
from trackan.control.smc import SMCGains
from trackan.model.drive import DriveParams

__all__ = ["StabilityReport", "predict_stability", "predict_stability_table"]

GainSet = AITSMGains | SMCGains | PIDGains


@dataclass(frozen=True, slots=True)
class StabilityReport:
    """Prediction for one gain set.

    Attributes:
        controller: ``"aitsm"``, ``"smc"`` or ``"pid"``.
        stable: predicted stable (None when no prediction is made, e.g. AITSM ``"paper"``).
        spectral_radius: largest pole modulus of the linear part.
        poles: the poles.
        band: AITSM terminal chatter band [rad/s] (SMC: chattering band b·η), else NaN.
        escape: AITSM error beyond which the terminal dynamics diverge [rad/s], else NaN.
        reason: one line saying why.
    """

    controller: str
    stable: bool | None
    spectral_radius: float
    poles: tuple[complex, ...]
    band: float = math.nan
    escape: float = math.nan
    reason: str = ""


def _pid(g: PIDGains, a: float, b: float, dt: float) -> StabilityReport:
    al = g.d_filter_tau / (g.d_filter_tau + dt)
    P = np.polynomial.Polynomial
    z = P([0.0, 1.0])
    char = (z - a) * (z - 1) * (z - al) + b * (
        g.kp * (z - 1) * (z - al) + g.ki * dt * (z - al) + (g.kd / dt) * (1 - al) * (z - 1) ** 2
    )
    roots = char.roots()
    rho = float(np.max(np.abs(roots)))
    stable = rho < 1.0
    why = f"largest closed-loop root |z| = {rho:.4g}"
    if not stable and g.kd > 0 and b * g.kd / dt > 1.0:
        why += f" (derivative term b·Kd/dt = {b * g.kd / dt:.3g} > 1)"
    return StabilityReport("pid", stable, rho, tuple(complex(r) for r in roots), reason=why)


def _smc(g: SMCGains, a: float, b: float) -> StabilityReport:
    k_eff = g.k + (g.eta / g.boundary if g.boundary > 0 else 0.0)
    pole = a - b * k_eff
    rho = abs(pole)
    band = b * g.eta if g.boundary == 0 else 0.0
    why = f"pole a − b·K = {pole:.4g}"
    if g.boundary == 0:
        why += f"; switching leaves a chattering band of about {band:.3g} rad/s"
    return StabilityReport("smc", rho < 1.0, rho, (complex(pole),), band=band, reason=why)


_GRID = np.logspace(-9, 4, 1400)


def _terminal_interval(g: AITSMGains, dt: float, lam: float) -> tuple[float, float]:
    """(band, escape) of the terminal dynamics at λ̂ = lam; (nan, nan) if no contraction."""

    def f(x: float) -> float:  # < 0 where a step contracts
        return float(dt * lam * (g.k1 * x ** (g.mu1 - 1) + g.k2 * x ** (g.mu2 - 1)) - 2.0)

    xs = _GRID
    vals = dt * lam * (g.k1 * xs ** (g.mu1 - 1) + g.k2 * xs ** (g.mu2 - 1)) - 2.0
    neg = np.flatnonzero(vals < 0)
    if neg.size == 0:
        return math.nan, math.nan
    i0, i1 = int(neg[0]), int(neg[-1])
    lo = brentq(f, xs[i0 - 1], xs[i0]) if i0 > 0 else 0.0
    hi = brentq(f, xs[i1], xs[i1 + 1]) if i1 + 1 < xs.size else math.inf
    return float(lo), float(hi)


def _aitsm(g: AITSMGains, a: float, b: float, dt: float) -> StabilityReport:
    del a
    pole = 1.0 - b * g.m0 * g.xi1
    rho = abs(pole)
    if g.variant != "corrected":
        return StabilityReport("aitsm", None, rho, (complex(pole),),
                               reason="no prediction for the printed ('paper') law")
    band, escape = _terminal_interval(g, dt, g.lambda0)
    if math.isnan(band):
        return StabilityReport(
            "aitsm", False, rho, (complex(pole),),
            reason=(
                f"terminal dynamics never contract at dt = {dt:g} s, λ̂(0) = {g.lambda0:g} "
                f"(dt·λ̂·k2 = {dt * g.lambda0 * g.k2:.3g}): errors chatter or grow"
            ),
        )
    stable = rho < 1.0
    why = (
        f"reaching pole 1 − b·m0·ξ1 = {pole:.4g}; terminal dynamics contract for "
        f"{band:.3g} < |e| < {escape:.3g} rad/s"
    )
    return StabilityReport("aitsm", stable, rho, (complex(pole),), band=band, escape=escape,
                           reason=why)


def predict_stability(gains: GainSet, plant: DriveParams | None = None, dt: float = 0.01
                      ) -> StabilityReport:
    """Predict the stability of one gain set (see the module docstring)."""
    plant = plant or DriveParams.nominal()
    a, b = plant.zoh(dt)
    if isinstance(gains, PIDGains):
        return _pid(gains, a, b, dt)
    if isinstance(gains, SMCGains):
        return _smc(gains, a, b)
    if isinstance(gains, AITSMGains):
        return _aitsm(gains, a, b, dt)
    raise TypeError(f"unknown gains type {type(gains).__name__}")


def predict_stability_table(gains: Sequence[GainSet], plant: DriveParams | None = None,
                            dt: float = 0.01) -> pd.DataFrame:
    """One row per gain set: ``stable, spectral_radius, band, escape, reason``."""
    rows: list[dict[str, Any]] = []
    for g in gains:
        r = predict_stability(g, plant, dt)
        rows.append({"stable": r.stable, "spectral_radius": r.spectral_radius, "band": r.band,
                     "escape": r.escape, "reason": r.reason})
    return pd.DataFrame(rows, columns=["stable", "spectral_radius", "band", "escape", "reason"])
