"""The three controllers as plain-Python, one-step-at-a-time objects (CONTROLLERS.md §3–5).

For closed-loop simulation (`trackan.simulate`) and as the oracle the numba kernels are tested
against (`trackan.replay._reference` runs these in a loop). Each ``step`` takes the measured
speed ``wm`` [rad/s], the reference ``ref`` [rad/s] and its derivative ``dref`` [rad/s²] of this
period and returns ``(u_raw, u)``: the law's command and the command clipped to ±u_max [V]. The
controller's states then advance by forward Euler with ``dt``. Attributes after a step hold the
values used in it (AITSM: ``s, lam, d0, d1``).
"""

from __future__ import annotations

import math

from trackan.control.aitsm import AITSMGains
from trackan.control.pid import PIDGains
from trackan.control.smc import SMCGains
from trackan.model.drive import M0, N0
from trackan.replay._pow import pow_mode, pow_ref

__all__ = ["AITSMController", "PIDController", "SMCController", "make_controller"]


def _sign(x: float) -> float:
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else (hi if x > hi else x)


class AITSMController:
    """AITSM (eqs 21–31), corrected or printed law, with dead zones and projections."""

    def __init__(self, g: AITSMGains, dt: float, u_max: float = 24.0) -> None:
        self.g, self.dt, self.u_max = g, dt, u_max
        self.m1, self.m2, self.m3 = pow_mode(g.mu1), pow_mode(g.mu2), pow_mode(g.mu3)
        self.corrected = g.variant == "corrected"
        self.lam = g.lambda0
        self.ei = 0.0
        self.d0 = 0.0
        self.d1 = 0.0
        self.s = 0.0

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
        eid = (g.k1 * pow_ref(ae, g.mu1, self.m1) + g.k2 * pow_ref(ae, g.mu2, self.m2)) * sg
        lam, ei, d0, d1 = self.lam, self.ei, self.d0, self.d1
        s = e + lam * ei
        a_s = abs(s)
        ss = _sign(s)
        rs = g.xi1 * s + g.xi2 * pow_ref(a_s, g.mu3, self.m3) * ss
        dh = d0 + d1 * abs(wm)
        if self.corrected:
            u_raw = g.n0 * wm + g.m0 * (dref - lam * eid - dh * ss - rs)
        else:
            u_raw = g.n0 * wm + g.m0 * ref - g.m0 * lam * eid + dh * sg - rs
        self.s = s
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


class SMCController:
    """SMC (eqs 38–39): feed-forward ω_d (paper) or n0·ω_d + m0·dω_d/dt (model)."""

    def __init__(self, g: SMCGains, dt: float, u_max: float = 24.0) -> None:
        self.g, self.dt, self.u_max = g, dt, u_max
        self.paper = g.variant == "paper"

    def reset(self, e0: float) -> None:
        """SMC has no state."""

    def step(self, wm: float, ref: float, dref: float) -> tuple[float, float]:
        g = self.g
        s = wm - ref
        sw = _sign(s) if g.boundary == 0.0 else _clip(s / g.boundary, -1.0, 1.0)
        ff = ref if self.paper else N0 * ref + M0 * dref
        u_raw = ff - g.k * s - g.eta * sw
        if not math.isfinite(u_raw):
            return u_raw, u_raw
        return u_raw, _clip(u_raw, -self.u_max, self.u_max)


class PIDController:
    """PID (eq 37): backward-difference derivative (optionally low-passed), clamping
    anti-windup; ``u[k] = Kp·e_p[k] + Ki·dt·Σ_{j<k} e_p[j] + Kd·D[k]``."""

    def __init__(self, g: PIDGains, dt: float, u_max: float = 24.0) -> None:
        self.g, self.dt, self.u_max = g, dt, u_max
        self.alpha = g.d_filter_tau / (g.d_filter_tau + dt)
        self.integ = 0.0
        self.e_prev = 0.0
        self.dfilt = 0.0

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


Controller = AITSMController | SMCController | PIDController


def make_controller(g: AITSMGains | SMCGains | PIDGains, dt: float, u_max: float = 24.0
                    ) -> Controller:
    """The step object for a gain set."""
    if isinstance(g, AITSMGains):
        return AITSMController(g, dt, u_max)
    if isinstance(g, SMCGains):
        return SMCController(g, dt, u_max)
    return PIDController(g, dt, u_max)
