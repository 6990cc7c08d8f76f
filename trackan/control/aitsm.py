"""Adaptive integral terminal sliding mode controller (paper eqs 21–31, docs/controllers.md §3).

Everything about AITSM in one place: its gains (Table 1 defaults), its plain-Python step (the
oracle of `trackan.engine.kernels.aitsm`), its stability prediction (§7), its trace columns and
how its gain sets group into kernel blocks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from trackan.control._gains import GainsBase, check_finite
from trackan.control._pow import mode_of, pow_of
from trackan.control._spec import BASE_TRACE, StabilityReport, module_spec
from trackan.errors import ConfigError
from trackan.model.drive import M0, N0, zoh

__all__ = ["SPEC", "TABLE1_ASSUMPTIONS", "AITSMGains", "AITSMStep"]

#: What the Table 1 defaults assume beyond the paper.
TABLE1_ASSUMPTIONS: dict[str, str] = {
    "xi2": "the paper gives no ξ2; trackan assumes ξ2 = 5",
    "d0_d1_init": "the paper gives no D̂0(0), D̂1(0); trackan starts both at 0",
    "bounds": "projection bounds λ̂ ∈ [0.1, 1000], D̂ ∈ [0, 1e4] are trackan's, not the paper's",
}


@dataclass(frozen=True, slots=True)
class AITSMGains(GainsBase):
    """AITSM gains; defaults are the paper's Table 1 (ξ2 = 5 assumed, see TABLE1_ASSUMPTIONS).

    Law (``variant="corrected"``, default)::

        e = ω − ω_d;  ė_I = k1|e|^μ1 sgn e + k2|e|^μ2 sgn e;  s = e + λ̂ e_I,  e_I(0) = −e(0)/λ̂(0)
        u = n0 ω + m0 (dω_d/dt − λ̂ ė_I − d̂ sgn s − ξ1 s − ξ2 |s|^μ3 sgn s),  d̂ = D̂0 + D̂1 |ω|

    ``variant="paper"`` is eq 23–26 as printed:
    ``u = n0 ω + m0 ω_d − m0 λ̂ ė_I + d̂ sgn e − ξ1 s − ξ2 |s|^μ3 sgn s``.
    Adaptation with dead zones (eqs 27–31), projected onto ``λ̂ ∈ [lambda_min, lambda_max]``,
    ``D̂0, D̂1 ∈ [0, d_max]``.
    """

    k1: float = 20.0
    k2: float = 20.0
    lambda0: float = 20.0
    eta0: float = 300.0
    eta1: float = 60.0
    eta2: float = 300.0
    mu1: float = 2.5
    mu2: float = 0.4
    mu3: float = 0.25
    xi1: float = 80.0
    xi2: float = 5.0
    eps1: float = 2.3
    eps2: float = 0.002
    m0: float = M0
    n0: float = N0
    lambda_min: float = 0.1
    lambda_max: float = 1000.0
    d_max: float = 1e4
    variant: str = "corrected"

    NAME: ClassVar[str] = "aitsm"
    VARIANTS: ClassVar[tuple[str, ...]] = ("corrected", "paper")
    KERNEL_FIELDS: ClassVar[tuple[str, ...]] = (
        "k1", "k2", "lambda0", "eta0", "eta1", "eta2", "mu1", "mu2", "mu3", "xi1", "xi2",
        "eps1", "eps2", "m0", "n0", "lambda_min", "lambda_max", "d_max", "variant",
    )

    def __post_init__(self) -> None:
        check_finite(self, self.KERNEL_FIELDS[:-1])
        if self.variant not in self.VARIANTS:
            raise ConfigError(
                f"AITSMGains.variant must be one of {self.VARIANTS}, got {self.variant!r}"
            )
        for n in ("mu1", "mu2", "mu3", "m0", "lambda_min"):
            if getattr(self, n) <= 0:
                raise ConfigError(f"AITSMGains.{n} must be > 0, got {getattr(self, n)!r}")
        for n in ("k1", "k2", "eta0", "eta1", "eta2", "xi1", "xi2", "eps1", "eps2", "d_max"):
            if getattr(self, n) < 0:
                raise ConfigError(f"AITSMGains.{n} must be >= 0, got {getattr(self, n)!r}")
        if not self.lambda_min <= self.lambda0 <= self.lambda_max:
            raise ConfigError(
                f"AITSMGains.lambda0 = {self.lambda0!r} must lie in [lambda_min, lambda_max] = "
                f"[{self.lambda_min!r}, {self.lambda_max!r}]"
            )


def _sign(x: float) -> float:
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else (hi if x > hi else x)


class AITSMStep:
    """AITSM (eqs 21–31), corrected or printed law, with dead zones and projections, one
    period at a time. ``used`` after a step: (s, λ̂, D̂0, D̂1) used in it."""

    def __init__(self, g: AITSMGains, dt: float, u_max: float = 24.0) -> None:
        self.g, self.dt, self.u_max = g, dt, u_max
        self.m1 = mode_of(g.mu1)
        self.m2 = mode_of(g.mu2)
        self.m3 = mode_of(g.mu3)
        self.corrected = g.variant == "corrected"
        self.lam = g.lambda0
        self.ei = 0.0
        self.d0 = 0.0
        self.d1 = 0.0
        self.used: tuple[float, ...] = (0.0, g.lambda0, 0.0, 0.0)

    def reset(self, e0: float) -> None:
        """Start on the sliding surface: ``e_I(0) = −e(0)/λ̂(0)``, D̂0 = D̂1 = 0."""
        self.lam = self.g.lambda0
        self.ei = -e0 / self.lam
        self.d0 = self.d1 = 0.0

    def step(self, wm: float, ref: float, dref: float) -> tuple[float, float]:
        g, dt = self.g, self.dt
        e = wm - ref
        ae = abs(e)
        sg = _sign(e)
        eid = (g.k1 * pow_of(ae, g.mu1, self.m1) + g.k2 * pow_of(ae, g.mu2, self.m2)) * sg
        lam, ei, d0, d1 = self.lam, self.ei, self.d0, self.d1
        s = e + lam * ei
        a_s = abs(s)
        ss = _sign(s)
        rs = g.xi1 * s + g.xi2 * pow_of(a_s, g.mu3, self.m3) * ss
        dh = d0 + d1 * abs(wm)
        if self.corrected:
            u_raw = g.n0 * wm + g.m0 * (dref - lam * eid - dh * ss - rs)
        else:
            u_raw = g.n0 * wm + g.m0 * ref - g.m0 * lam * eid + dh * sg - rs
        self.used = (s, lam, d0, d1)
        if not math.isfinite(u_raw):
            return u_raw, u_raw
        if a_s >= g.eps1:
            d0 = d0 + dt * g.eta0 * a_s
            d1 = d1 + dt * g.eta1 * a_s * abs(wm)
        if a_s >= g.eps2:
            lam = lam - dt * g.eta2 * ei * s
        self.ei = ei + dt * eid
        self.lam = _clip(lam, g.lambda_min, g.lambda_max)
        self.d0 = _clip(d0, 0.0, g.d_max)
        self.d1 = _clip(d1, 0.0, g.d_max)
        return u_raw, _clip(u_raw, -self.u_max, self.u_max)

    def state_ok(self) -> bool:
        return math.isfinite(self.ei)


# -- stability (docs/controllers.md §7) ------------------------------------------------------

_GRID = np.logspace(-9, 4, 1400)


def terminal_interval(g: AITSMGains, dt: float, lam: float) -> tuple[float, float]:
    """(band, escape) of the terminal dynamics at λ̂ = lam; (nan, nan) if no contraction.

    On s = 0, ``e[k+1] = e[k] − dt·λ̂·(k1|e|^μ1 + k2|e|^μ2)·sgn e`` contracts |e| only where
    ``dt·λ̂·(k1 x^μ1 + k2 x^μ2) < 2x``: for μ2 < 1 < μ1 an interval ``(band, escape)``.
    """
    from scipy.optimize import brentq  # lazy: scipy loads only for this computation (start-up)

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


def stability(g: AITSMGains, a: float, b: float, dt: float) -> StabilityReport:
    """The reaching pole on s, ``1 − b·m0·ξ1`` (≈ 1 − dt·ξ1 when m0 = m), and the terminal
    interval at λ̂(0) (`terminal_interval`). Below the band the error chatters with about that
    amplitude; above the escape it grows until the command saturates; no interval: unstable.
    The ``"paper"`` variant has no such analysis (its sign slip makes the switching term push
    s away): it is reported as not predicted."""
    del a
    pole = 1.0 - b * g.m0 * g.xi1
    rho = abs(pole)
    if g.variant != "corrected":
        return StabilityReport("aitsm", None, rho, (complex(pole),),
                               reason="no prediction for the printed ('paper') law")
    band, escape = terminal_interval(g, dt, g.lambda0)
    if math.isnan(band):
        return StabilityReport(
            "aitsm", False, rho, (complex(pole),),
            reason=(
                f"terminal dynamics never contract at dt = {dt:g} s, λ̂(0) = {g.lambda0:g} "
                f"(dt·λ̂·k2 = {dt * g.lambda0 * g.k2:.3g}): errors chatter or grow"
            ),
        )
    why = (
        f"reaching pole 1 − b·m0·ξ1 = {pole:.4g}; terminal dynamics contract for "
        f"{band:.3g} < |e| < {escape:.3g} rad/s"
    )
    return StabilityReport("aitsm", rho < 1.0, rho, (complex(pole),), band=band, escape=escape,
                           reason=why)


def design(m: float, n: float, dt: float) -> tuple[AITSMGains, str]:
    """The corrected law with m0, n0 from the plant, k1 = 0.5, k2 = 2, η2 = 10, λ̂(0) with
    ``dt·λ̂(0)·k2 = 0.1`` (the terminal dynamics contract at this rate), ξ1 capped so the
    reaching pole ``1 − b·m0·ξ1`` stays at or above 0.5; λ̂(0) halved until `stability` says
    stable."""

    a, b = zoh(m, n, dt)
    k2 = 2.0
    lam = 0.1 / (dt * k2)
    table1 = AITSMGains()
    xi1 = min(table1.xi1, 0.5 / (b * m))
    for _ in range(8):
        g = AITSMGains(k1=0.5, k2=k2, lambda0=max(lam, table1.lambda_min), eta2=10.0,
                       xi1=xi1, m0=m, n0=n)
        if stability(g, a, b, dt).stable:
            break
        lam /= 2.0
    return g, (f"corrected AITSM: m0, n0 from the plant, k1 = 0.5, k2 = 2, η2 = 10, "
               f"λ̂(0) = {g.lambda0:.3g} (dt·λ̂·k2 = {dt * g.lambda0 * k2:.2g}), "
               f"ξ1 = {xi1:.3g}")


def _block_key(g: AITSMGains) -> tuple[Any, ...]:
    """A kernel block shares its exponent modes and its variant (loop-invariant there)."""
    return (mode_of(g.mu1), mode_of(g.mu2), mode_of(g.mu3),
            g.variant)


def sample(rng: np.random.Generator) -> AITSMGains:
    """A random AITSM gain set: both variants, cheap and general exponents, zeros included."""

    def pick(cheap: tuple[float, ...], lo: float, hi: float) -> float:
        return float(rng.choice(cheap)) if rng.random() < 0.5 else float(rng.uniform(lo, hi))

    def gain(hi: float) -> float:
        return 0.0 if rng.random() < 0.1 else float(rng.uniform(0.0, hi))

    return AITSMGains(
        k1=gain(3.0), k2=gain(5.0), lambda0=float(rng.uniform(0.5, 20.0)), eta0=gain(300.0),
        eta1=gain(60.0), eta2=gain(300.0), mu1=pick((2.5, 1.5, 2.0, 1.0, 3.0), 1.05, 3.0),
        mu2=pick((0.5, 0.25, 0.75), 0.1, 0.95), mu3=pick((0.25, 0.5), 0.1, 0.95),
        xi1=gain(80.0), xi2=gain(10.0), eps1=gain(3.0), eps2=gain(0.01),
        variant=str(rng.choice(AITSMGains.VARIANTS)))


def _notes(g: AITSMGains) -> tuple[str, ...]:
    if g.xi2 == AITSMGains().xi2:
        return ("aitsm: ξ2 = 5 is trackan's assumption (the paper gives no ξ2)",)
    return ()


#: Corrected-law gains that suit the 100 Hz drive bench (Table 1's diverge there: docs/python.md,
#: "What it says about the paper's own gains"): what the simulator drives AITSM with when no
#: gains are given.
BENCH_GAINS = AITSMGains(k1=0.5, k2=2.0, lambda0=5.0, eta2=10.0)

SPEC = module_spec(globals(), name="aitsm", proposed=True, bench_gains=BENCH_GAINS,
                   title="adaptive integral terminal sliding mode (Li et al., eqs 21–31)",
                   gains=AITSMGains, step=AITSMStep, projection="λ̂/D̂",
                   trace=(*BASE_TRACE, "s", "lambda_hat", "d0_hat", "d1_hat"))
