"""PID baseline (paper eq 37, docs/controllers.md §5): gains, step, stability, spec."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from trackan.control._gains import GainsBase, check_finite
from trackan.control._spec import BASE_TRACE, StabilityReport, module_spec
from trackan.errors import ConfigError
from trackan.model.drive import zoh

__all__ = ["SPEC", "PIDGains", "PIDStep"]


@dataclass(frozen=True, slots=True)
class PIDGains(GainsBase):
    """PID gains; defaults are the paper's Table 1.

    ``e_p = ω_d − ω``; ``u[k] = kp·e_p[k] + ki·dt·Σ_{j<k} e_p[j] + kd·D[k]`` with
    ``D[k] = (e_p[k] − e_p[k−1])/dt`` (backward difference, ``e_p[−1] = e_p[0]``), optionally
    low-pass filtered with time constant ``d_filter_tau`` [s] (0 = off, the paper's PID).

    Attributes:
        kp: proportional gain [V·s/rad].
        ki: integral gain [V/rad].
        kd: derivative gain [V·s²/rad].
        anti_windup: clamp the integrator while ``u`` is saturated in the direction of ``e_p``
            (False reproduces a plain PID).
        d_filter_tau: derivative low-pass time constant [s] (trackan extension, default off).
    """

    kp: float = 8.2
    ki: float = 1.3
    kd: float = 0.1
    anti_windup: bool = True
    d_filter_tau: float = 0.0

    NAME: ClassVar[str] = "pid"
    KERNEL_FIELDS: ClassVar[tuple[str, ...]] = ("kp", "ki", "kd", "anti_windup", "d_filter_tau")

    def __post_init__(self) -> None:
        check_finite(self, ("kp", "ki", "kd", "d_filter_tau"))
        if self.d_filter_tau < 0:
            raise ConfigError(f"PIDGains.d_filter_tau must be >= 0, got {self.d_filter_tau!r}")


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else (hi if x > hi else x)


class PIDStep:
    """PID (eq 37): backward-difference derivative (optionally low-passed), clamping
    anti-windup; ``u[k] = Kp·e_p[k] + Ki·dt·Σ_{j<k} e_p[j] + Kd·D[k]``."""

    def __init__(self, g: PIDGains, dt: float, u_max: float = 24.0) -> None:
        self.g, self.dt, self.u_max = g, dt, u_max
        self.alpha = g.d_filter_tau / (g.d_filter_tau + dt)
        self.integ = 0.0
        self.e_prev = 0.0
        self.dfilt = 0.0
        self.used: tuple[float, ...] = ()

    def reset(self, e0: float) -> None:
        """Zero integral, no derivative kick: ``e_p[−1] = e_p[0] = −e0``."""
        self.integ = 0.0
        self.e_prev = -e0
        self.dfilt = 0.0

    def step(self, wm: float, ref: float, dref: float) -> tuple[float, float]:
        g, dt, u_max = self.g, self.dt, self.u_max
        ep = ref - wm
        self.dfilt = self.alpha * self.dfilt + (1.0 - self.alpha) * ((ep - self.e_prev) / dt)
        u_raw = g.kp * ep + g.ki * self.integ + g.kd * self.dfilt
        if not math.isfinite(u_raw):
            return u_raw, u_raw
        clamp = g.anti_windup and ((u_raw > u_max and ep > 0.0) or (u_raw < -u_max and ep < 0.0))
        if not clamp:
            self.integ = self.integ + dt * ep
        self.e_prev = ep
        return u_raw, _clip(u_raw, -u_max, u_max)

    def state_ok(self) -> bool:
        return True


def stability(g: PIDGains, a: float, b: float, dt: float) -> StabilityReport:
    """The roots of ``(z − a)(z − 1)(z − α) + b·[Kp(z − 1)(z − α) + Ki·dt·(z − α) +
    (Kd/dt)(1 − α)(z − 1)²]`` with α = τ/(τ+dt) the derivative filter (for α = 0 this is the
    polynomial printed in docs/controllers.md §7)."""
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


def design(m: float, n: float, dt: float) -> tuple[PIDGains, str]:
    """PI by internal-model control for the first-order drive: ``kp = m/τc``, ``ki = n/τc``
    (the controller's zero cancels the drive's pole, leaving a first-order loop of time
    constant τc), τc = 4·dt, doubled until `stability` says stable; no derivative term
    (encoder noise), anti-windup on."""

    a, b = zoh(m, n, dt)
    tau = 4.0 * dt
    for _ in range(8):
        g = PIDGains(kp=m / tau, ki=n / tau, kd=0.0, anti_windup=True)
        if stability(g, a, b, dt).stable:
            break
        tau *= 2.0
    return g, (f"PI by internal-model control: kp = m/τc, ki = n/τc with τc = {tau:.3g} s "
               f"({tau / dt:.3g} periods), kd = 0, anti-windup")


def sample(rng: np.random.Generator) -> PIDGains:
    """A random PID gain set: with and without anti-windup and a derivative filter."""
    return PIDGains(kp=float(rng.uniform(0.0, 10.0)), ki=float(rng.uniform(0.0, 5.0)),
                    kd=float(rng.uniform(0.0, 0.05)), anti_windup=bool(rng.random() < 0.5),
                    d_filter_tau=0.0 if rng.random() < 0.5 else float(rng.uniform(0.001, 0.1)))


def _block_key(g: PIDGains) -> tuple[Any, ...]:
    return ()


SPEC = module_spec(globals(), name="pid", title="PID baseline (paper eq 37)", gains=PIDGains,
                   step=PIDStep, trace=BASE_TRACE)
