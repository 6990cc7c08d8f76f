"""SMC baseline (paper eqs 38–39, docs/controllers.md §4): gains, step, stability, spec."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from trackan.control._gains import GainsBase, check_finite
from trackan.control._spec import BASE_TRACE, StabilityReport, module_spec
from trackan.errors import ConfigError
from trackan.model.drive import M0, N0, zoh

__all__ = ["SPEC", "SMCGains", "SMCStep"]


@dataclass(frozen=True, slots=True)
class SMCGains(GainsBase):
    """SMC gains; defaults are the paper's Table 1.

    ``s = ω − ω_d``; ``u = FF − k·s − eta·sw(s)`` with ``sw = sgn`` (``boundary = 0``, the paper)
    or ``sat(s/boundary)``. Feed-forward ``FF = ω_d`` as printed (``variant="paper"``) or
    ``n0·ω_d + m0·dω_d/dt`` with the controller's own model (``variant="model"``).

    Attributes:
        k: proportional sliding gain K [V·s/rad].
        eta: switching gain η [V].
        variant: ``"paper"`` or ``"model"``.
        boundary: boundary-layer width φ [rad/s]; 0 is the discontinuous sgn.
        m0, n0: the drive model of the ``"model"`` feed-forward (nominal TR400 by default).
    """

    k: float = 3.2
    eta: float = 0.51
    variant: str = "paper"
    boundary: float = 0.0
    m0: float = M0
    n0: float = N0

    NAME: ClassVar[str] = "smc"
    VARIANTS: ClassVar[tuple[str, ...]] = ("paper", "model")
    KERNEL_FIELDS: ClassVar[tuple[str, ...]] = ("k", "eta", "variant", "boundary", "m0", "n0")

    def __post_init__(self) -> None:
        check_finite(self, ("k", "eta", "boundary", "m0", "n0"))
        if self.variant not in self.VARIANTS:
            raise ConfigError(
                f"SMCGains.variant must be one of {self.VARIANTS}, got {self.variant!r}"
            )
        if self.boundary < 0:
            raise ConfigError(f"SMCGains.boundary must be >= 0, got {self.boundary!r}")


def _sign(x: float) -> float:
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else (hi if x > hi else x)


class SMCStep:
    """SMC (eqs 38–39), one period at a time; it has no state."""

    def __init__(self, g: SMCGains, dt: float, u_max: float = 24.0) -> None:
        self.g, self.dt, self.u_max = g, dt, u_max
        self.paper = g.variant == "paper"
        self.used: tuple[float, ...] = ()

    def reset(self, e0: float) -> None:
        """SMC has no state."""

    def step(self, wm: float, ref: float, dref: float) -> tuple[float, float]:
        g = self.g
        s = wm - ref
        sw = _sign(s) if g.boundary == 0.0 else _clip(s / g.boundary, -1.0, 1.0)
        ff = ref if self.paper else g.n0 * ref + g.m0 * dref
        u_raw = ff - g.k * s - g.eta * sw
        if not math.isfinite(u_raw):
            return u_raw, u_raw
        return u_raw, _clip(u_raw, -self.u_max, self.u_max)

    def state_ok(self) -> bool:
        return True


def stability(g: SMCGains, a: float, b: float, dt: float) -> StabilityReport:
    """The linear part's pole ``a − b·K`` (inside a boundary layer φ > 0: ``a − b·(K + η/φ)``);
    the switching term leaves a chattering band of about ``b·η`` rad/s."""
    del dt
    k_eff = g.k + (g.eta / g.boundary if g.boundary > 0 else 0.0)
    pole = a - b * k_eff
    rho = abs(pole)
    band = b * g.eta if g.boundary == 0 else 0.0
    why = f"pole a − b·K = {pole:.4g}"
    if g.boundary == 0:
        why += f"; switching leaves a chattering band of about {band:.3g} rad/s"
    return StabilityReport("smc", rho < 1.0, rho, (complex(pole),), band=band, reason=why)


#: Discrete pole the SMC design rule places the linear part at.
DESIGN_POLE = 0.25


def design(m: float, n: float, dt: float) -> tuple[SMCGains, str]:
    """The model variant (feed-forward ``n0·ω_d + m0·dω_d/dt`` with the plant's m, n), the
    linear part's pole ``a − b·K`` placed at `DESIGN_POLE` (K = 0 when the drive's own pole is
    already faster), and Table 1's switching gain η."""

    a, b = zoh(m, n, dt)
    k = max(0.0, (a - DESIGN_POLE) / b)
    g = SMCGains(k=k, variant="model", m0=m, n0=n)
    return g, (f"model-based SMC: m0, n0 from the plant, K = {k:.3g} puts the pole a − b·K at "
               f"{DESIGN_POLE:g}, η = {g.eta:g} (Table 1)")


def sample(rng: np.random.Generator) -> SMCGains:
    """A random SMC gain set: both variants, with and without a boundary layer."""
    return SMCGains(k=float(rng.uniform(0.0, 8.0)), eta=float(rng.uniform(0.0, 2.0)),
                    variant=str(rng.choice(SMCGains.VARIANTS)),
                    boundary=0.0 if rng.random() < 0.5 else float(rng.uniform(0.01, 1.0)),
                    m0=float(rng.uniform(0.02, 0.1)), n0=float(rng.uniform(0.0, 2.0)))


def _block_key(g: SMCGains) -> tuple[Any, ...]:
    return (g.variant,)


SPEC = module_spec(globals(), name="smc", title="sliding mode baseline (paper eqs 38–39)",
                   gains=SMCGains, step=SMCStep, trace=BASE_TRACE)
