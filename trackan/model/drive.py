"""One track's drive: ``m·dω/dt + n·ω + d = u`` (paper eqs 8–15, docs/controllers.md §1).

ω [rad/s] drive-wheel speed, u [V] armature voltage, d [V] lumped load. The replay engine and
the identification use one discretisation, `zoh`: the exact zero-order-hold solution of this
linear ODE (`from_zoh` is its inverse). Two ways turn logged signals into a load:

* `invert_load`, what the replay uses: the exact inverse of the discrete model the replay
  integrates, ``d[k] = u[k] − (ω[k+1] − a·ω[k])/b``. Replaying the logged controller with its
  own gains on this residual reproduces the logged ω and u to rounding (the identity "the
  log's own controller replays as the log"); whatever the drive model does not explain (slip,
  the body, a motor lag, the encoder's noise and quantisation) is in the residual, on the
  replay clock.
* `reconstruct_load`, a smoothed estimate of the physical load for identification and plots
  (below); it breaks that identity (the smoothing moves load chatter in time), so the replay
  does not use it.

Reconstruction, ``d = S[u] − m·S'[ω] − n·S[ω]``: S and S' are one Savitzky–Golay filter and its
derivative, applied alike to every term (the filter is linear, so this estimates the smoothed
load; filtering u too matters: the raw command of a closed loop changes every period in ways
the smoothed ω̇ cannot follow, and leaving it unfiltered puts that high-frequency content into
d — on the bundled bench sample it made the load error five times larger). The filter is
`scipy.signal.savgol_filter` (polynomial order ``SG_ORDER`` = 2, window ``SG_WINDOW_S`` = 0.11 s,
i.e. 11 samples at 100 Hz, rounded to an odd count of at least 5; ``mode="interp"`` fits the
ends). The window trades noise for bandwidth: on white speed noise of σ rad/s the estimate
carries ``σ·sqrt((m·g_d)² + (n·g_s)²)`` of noise, with the derivative gain
``g_d = sqrt(12/(N(N²−1)))/dt`` and the smoothing gain ``g_s = sqrt(3(3N²−7)/(4N(N²−4)))`` (the
two terms are uncorrelated): 0.62·σ V for the nominal plant at 100 Hz. Loads faster than about
1/window are smoothed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from trackan.errors import FieldRunError, ModelError

__all__ = ["M0", "N0", "SG_ORDER", "SG_WINDOW_S", "DriveParams", "from_zoh", "invert_load",
           "reconstruct_load", "sg_window_samples", "zoh"]

#: Nominal TR400 values (paper, after eq 15).
M0 = 0.043
N0 = 1.025


@dataclass(frozen=True, slots=True)
class DriveParams:
    """Drive plant of one track.

    Attributes:
        m: inertia term [V·s²/rad] (paper's m, eq 13), > 0.
        n: damping / back-EMF term [V·s/rad] (paper's n, eq 13), finite.
        lag: the loop's dead time [s], 0 <= lag < the period: the first ``lag`` seconds of
            a period the drive still acts on the previous command (a motor's electrical lag,
            the computation, a speed differenced per period; `zoh_lag`). 0, the default, is
            the paper's drive.
    """

    m: float
    n: float
    lag: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.m) and self.m > 0.0):
            raise ModelError(f"DriveParams.m must be finite and > 0, got {self.m!r}")
        if not math.isfinite(self.n):
            raise ModelError(f"DriveParams.n must be finite, got {self.n!r}")
        if not (math.isfinite(self.lag) and self.lag >= 0.0):
            raise ModelError(f"DriveParams.lag must be finite and >= 0, got {self.lag!r}")

    @classmethod
    def nominal(cls) -> DriveParams:
        """The paper's TR400 nominal plant, m0 = 0.043, n0 = 1.025."""
        return cls(M0, N0)

    @classmethod
    def from_physical(
        cls,
        *,
        J_L: float,
        J_m: float,
        B_L: float,
        B_m: float,
        k_t: float,
        k_e: float,
        R_d: float,
        gear_ratio: float,
        efficiency: float = 1.0,
    ) -> DriveParams:
        """Build (m, n) from the motor and track parameters (paper eq 12–13).

        Args:
            J_L: track-system inertia at the drive wheel [kg·m²].
            J_m: motor inertia [kg·m²].
            B_L: track-system viscous damping [N·m·s/rad].
            B_m: motor viscous damping [N·m·s/rad].
            k_t: motor torque constant [N·m/A].
            k_e: back-EMF constant [V·s/rad].
            R_d: armature-circuit resistance [Ω].
            gear_ratio: i, motor turns per drive-wheel turn [–].
            efficiency: ς, torque transmission coefficient [–].

        ``m = (J_L + i²ς J_m) R_d / (i ς k_t)``,
        ``n = (B_L + i²ς B_m + i²ς k_t k_e / R_d) R_d / (i ς k_t)``.
        """
        i, sg = gear_ratio, efficiency
        gain = R_d / (i * sg * k_t)
        m = (J_L + i * i * sg * J_m) * gain
        n = (B_L + i * i * sg * B_m + i * i * sg * k_t * k_e / R_d) * gain
        return cls(m, n)

    @staticmethod
    def load_from_torque(tau_F: float, *, k_t: float, R_d: float, gear_ratio: float,
                         efficiency: float = 1.0) -> float:
        """Lumped load d [V] for a load torque τ_F [N·m] at the drive wheel (eq 13)."""
        return tau_F * R_d / (gear_ratio * efficiency * k_t)

    def zoh(self, dt: float) -> tuple[float, float]:
        """Exact zero-order-hold coefficients (a, b) for period ``dt`` [s] (`zoh`)."""
        return zoh(self.m, self.n, dt)

    def zoh_lag(self, dt: float) -> tuple[float, float, float]:
        """The exact step with the dead time: ``ω[k+1] = a·ω[k] + b·(u[k] − d[k]) −
        bd·(u[k] − u[k−1])``, where ``bd`` is what the previous command contributes over the
        first ``lag`` seconds of the period, ``(exp(−n·(dt − lag)/m) − a)/n`` (``lag/m`` when
        n = 0); (a, b, 0) without a dead time. Raises `ModelError` when lag >= dt."""
        a, b = self.zoh(dt)
        if self.lag == 0.0:
            return a, b, 0.0
        if not self.lag < dt:
            raise ModelError(f"the dead time {self.lag:g} s must be shorter than the period "
                             f"{dt:g} s")
        # the period's own command acts over the last dt − lag seconds, the previous one over
        # the first lag seconds: b − b_rest of the period's input response
        b_rest = zoh(self.m, self.n, dt - self.lag)[1]
        return a, b, b - b_rest

    def step(self, omega: float, u: float, d: float, dt: float) -> float:
        """One exact ZOH step of the drive from speed ``omega`` under held ``u`` and ``d``."""
        a, b = self.zoh(dt)
        return a * omega + b * (u - d)


def zoh(m: float, n: float, dt: float) -> tuple[float, float]:
    """Exact zero-order-hold coefficients of ``m·dω/dt + n·ω + d = u`` for period ``dt`` [s].

    ``ω[k+1] = a·ω[k] + b·(u[k] − d[k])`` with ``a = exp(−n·dt/m)`` and ``b = (1 − a)/n``
    (``dt/m`` when n = 0), computed with expm1 so that small n·dt/m keeps full precision.
    """
    if not (math.isfinite(dt) and dt > 0.0):
        raise ModelError(f"dt must be finite and > 0, got {dt!r}")
    x = n * dt / m
    a = math.exp(-x)
    b = dt / m if x == 0.0 else -math.expm1(-x) / n
    return a, b


def from_zoh(a: float, b: float, dt: float) -> tuple[float, float] | None:
    """The inverse of `zoh`: (m, n) from (a, b), or None when no drive with m > 0, n > 0 has
    those coefficients (a outside (0, 1) or b <= 0)."""
    if not (0.0 < a < 1.0) or b <= 0.0:
        return None
    n = (1.0 - a) / b
    return -n * dt / math.log(a), n


def invert_load(omega: np.ndarray, u: np.ndarray, dt: float, plant: DriveParams) -> np.ndarray:
    """The residual load [V] per sample that makes the discrete drive (`zoh` over ``dt``)
    reproduce the logged ω [rad/s] under the logged u [V] exactly:
    ``d[k] = u[k] − (ω[k+1] − a·ω[k])/b``, with the plant's dead time
    ``d[k] = u[k] − (bd/b)·(u[k] − u[k−1]) − (ω[k+1] − a·ω[k])/b`` (`DriveParams.zoh_lag`; the
    first sample's previous command is its own, as in the replay); the last sample, which has
    no successor, repeats the one before (it drives no logged sample). NaN where ω[k], ω[k+1]
    or u[k] is."""
    omega = np.asarray(omega, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    if omega.shape != u.shape or omega.ndim != 1:
        raise FieldRunError(
            f"omega and u must be 1-D of equal length, got {omega.shape}, {u.shape}")
    if omega.size < 2:
        raise FieldRunError(f"the run has {omega.size} sample(s); the load needs at least 2")
    a, b, bd = plant.zoh_lag(dt)
    d = np.empty_like(omega)
    d[:-1] = u[:-1] - (omega[1:] - a * omega[:-1]) / b
    if bd:
        du = np.diff(u, prepend=u[0])
        d[:-1] -= (bd / b) * du[:-1]
    d[-1] = d[-2]
    return d


SG_ORDER = 2
SG_WINDOW_S = 0.11


def sg_window_samples(dt: float, window_s: float = SG_WINDOW_S, order: int = SG_ORDER) -> int:
    """Odd sample count of the Savitzky–Golay window for period ``dt`` [s]."""
    n = round(window_s / dt)
    n = max(n, order + 3)
    return n if n % 2 == 1 else n + 1


def reconstruct_load(
    omega: np.ndarray,
    u: np.ndarray,
    dt: float,
    plant: DriveParams,
    *,
    window_s: float = SG_WINDOW_S,
    order: int = SG_ORDER,
) -> np.ndarray:
    """The lumped load d [V] per sample from logged ω [rad/s] and u [V] (module docstring)."""
    from scipy.signal import savgol_filter  # lazy: scipy loads only for this computation (start-up)

    omega = np.asarray(omega, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    if omega.shape != u.shape or omega.ndim != 1:
        raise FieldRunError(
            f"omega and u must be 1-D of equal length, got {omega.shape}, {u.shape}")
    n = sg_window_samples(dt, window_s, order)
    if omega.size < n:
        raise FieldRunError(
            f"the run has {omega.size} samples, fewer than the {n}-sample derivative window"
        )
    w = savgol_filter(omega, n, order, deriv=0, mode="interp")
    dw = savgol_filter(omega, n, order, deriv=1, delta=dt, mode="interp")
    us = savgol_filter(u, n, order, deriv=0, mode="interp")
    return np.asarray(us - plant.m * dw - plant.n * w, dtype=np.float64)
