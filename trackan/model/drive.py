"""One track's drive: ``m·dω/dt + n·ω + d = u`` (paper eqs 8–15, CONTROLLERS.md §1).

ω [rad/s] drive-wheel speed, u [V] armature voltage, d [V] lumped load. The replay engine and
the identification (to come) use the exact zero-order-hold discretisation of this linear ODE.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from trackan.errors import ModelError

__all__ = ["M0", "N0", "DriveParams"]

#: Nominal TR400 values (paper, after eq 15).
M0 = 0.043
N0 = 1.025


@dataclass(frozen=True, slots=True)
class DriveParams:
    """Drive plant of one track.

    Attributes:
        m: inertia term [V·s²/rad] (paper's m, eq 13), > 0.
        n: damping / back-EMF term [V·s/rad] (paper's n, eq 13), finite.
    """

    m: float
    n: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.m) and self.m > 0.0):
            raise ModelError(f"DriveParams.m must be finite and > 0, got {self.m!r}")
        if not math.isfinite(self.n):
            raise ModelError(f"DriveParams.n must be finite, got {self.n!r}")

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
        """Exact zero-order-hold coefficients (a, b) for period ``dt`` [s].

        ``ω[k+1] = a·ω[k] + b·(u[k] − d[k])`` with ``a = exp(−n·dt/m)`` and
        ``b = (1 − a)/n`` (``dt/m`` when n = 0), computed with expm1 so that small n·dt/m
        keeps full precision.
        """
        if not (math.isfinite(dt) and dt > 0.0):
            raise ModelError(f"dt must be finite and > 0, got {dt!r}")
        x = self.n * dt / self.m
        a = math.exp(-x)
        b = dt / self.m if x == 0.0 else -math.expm1(-x) / self.n
        return a, b

    def step(self, omega: float, u: float, d: float, dt: float) -> float:
        """One exact ZOH step of the drive from speed ``omega`` under held ``u`` and ``d``."""
        a, b = self.zoh(dt)
        return a * omega + b * (u - d)
