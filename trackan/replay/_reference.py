"""Plain-Python replay loops: the oracle the numba kernels are tested against.

One gain set, one side, no numpy in the step. The semantics (CONTROLLERS.md §1–5) of step k:

1. the controller sees ``ωm = ω[k] + noise[k]``;
2. it computes ``u_raw[k]`` from its state, clipped to ``u[k] ∈ [−u_max, u_max]``;
3. its states advance by forward Euler with ``dt``;
4. the plant advances exactly: ``ω[k+1] = a·ω[k] + b·(u[k] − d[k])``;
5. the run has diverged at ``t[k]`` when ``u_raw[k]`` is not finite (the trace ends before
   sample k), or at ``t[k+1]`` when ``ω[k+1]`` or a controller state is not finite or
   ``|ω[k+1]| > omega_bound`` (the trace ends with sample k).

Traces hold, per sample k: ``omega`` (plant, noise-free), ``u`` (clipped), ``e = ω − ω_ref``,
and for AITSM ``s, lambda_hat, d0_hat, d1_hat`` (the values used at step k).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from trackan.control.aitsm import AITSMGains
from trackan.control.pid import PIDGains
from trackan.control.smc import SMCGains
from trackan.model.drive import M0, N0
from trackan.replay._pow import pow_mode, pow_ref

__all__ = ["aitsm_ref", "pid_ref", "smc_ref"]

Trace = dict[str, list[float]]


def _sign(x: float) -> float:
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else (hi if x > hi else x)


def _bad(w: float, bound: float) -> bool:
    return not math.isfinite(w) or abs(w) > bound


def aitsm_ref(
    g: AITSMGains,
    ref: Sequence[float],
    dref: Sequence[float],
    dist: Sequence[float],
    noise: Sequence[float],
    a: float,
    b: float,
    dt: float,
    u_max: float,
    omega0: float,
    omega_bound: float,
) -> tuple[Trace, int]:
    """AITSM replay of one gain set. Returns (trace, diverged_k) with −1 for no divergence."""
    m1, m2, m3 = pow_mode(g.mu1), pow_mode(g.mu2), pow_mode(g.mu3)
    corrected = g.variant == "corrected"
    tr: Trace = {k: [] for k in ("omega", "u", "e", "s", "lambda_hat", "d0_hat", "d1_hat")}
    w = omega0
    lam = g.lambda0
    ei = -(w + noise[0] - ref[0]) / lam
    d0 = 0.0
    d1 = 0.0
    for k in range(len(ref)):
        wm = w + noise[k]
        e = wm - ref[k]
        ae = abs(e)
        sg = _sign(e)
        eid = (g.k1 * pow_ref(ae, g.mu1, m1) + g.k2 * pow_ref(ae, g.mu2, m2)) * sg
        s = e + lam * ei
        a_s = abs(s)
        ss = _sign(s)
        rs = g.xi1 * s + g.xi2 * pow_ref(a_s, g.mu3, m3) * ss
        dh = d0 + d1 * abs(wm)
        if corrected:
            u_raw = g.n0 * wm + g.m0 * (dref[k] - lam * eid - dh * ss - rs)
        else:
            u_raw = g.n0 * wm + g.m0 * ref[k] - g.m0 * lam * eid + dh * sg - rs
        if not math.isfinite(u_raw):
            return tr, k
        u = _clip(u_raw, -u_max, u_max)
        tr["omega"].append(w)
        tr["u"].append(u)
        tr["e"].append(w - ref[k])
        tr["s"].append(s)
        tr["lambda_hat"].append(lam)
        tr["d0_hat"].append(d0)
        tr["d1_hat"].append(d1)
        if a_s >= g.eps1:
            d0 = d0 + dt * g.eta0 * a_s
            d1 = d1 + dt * g.eta1 * a_s * abs(wm)
        if a_s >= g.eps2:
            lam = lam - dt * g.eta2 * ei * s
        ei = ei + dt * eid
        lam = _clip(lam, g.lambda_min, g.lambda_max)
        d0 = _clip(d0, 0.0, g.d_max)
        d1 = _clip(d1, 0.0, g.d_max)
        w = a * w + b * (u - dist[k])
        if _bad(w, omega_bound) or not math.isfinite(ei):
            return tr, k + 1
    return tr, -1


def smc_ref(
    g: SMCGains,
    ref: Sequence[float],
    dref: Sequence[float],
    dist: Sequence[float],
    noise: Sequence[float],
    a: float,
    b: float,
    dt: float,
    u_max: float,
    omega0: float,
    omega_bound: float,
) -> tuple[Trace, int]:
    """SMC replay of one gain set. Returns (trace, diverged_k) with −1 for no divergence."""
    paper = g.variant == "paper"
    tr: Trace = {k: [] for k in ("omega", "u", "e")}
    w = omega0
    for k in range(len(ref)):
        wm = w + noise[k]
        s = wm - ref[k]
        sw = _sign(s) if g.boundary == 0.0 else _clip(s / g.boundary, -1.0, 1.0)
        ff = ref[k] if paper else N0 * ref[k] + M0 * dref[k]
        u_raw = ff - g.k * s - g.eta * sw
        if not math.isfinite(u_raw):
            return tr, k
        u = _clip(u_raw, -u_max, u_max)
        tr["omega"].append(w)
        tr["u"].append(u)
        tr["e"].append(w - ref[k])
        w = a * w + b * (u - dist[k])
        if _bad(w, omega_bound):
            return tr, k + 1
    return tr, -1


def pid_ref(
    g: PIDGains,
    ref: Sequence[float],
    dref: Sequence[float],
    dist: Sequence[float],
    noise: Sequence[float],
    a: float,
    b: float,
    dt: float,
    u_max: float,
    omega0: float,
    omega_bound: float,
) -> tuple[Trace, int]:
    """PID replay of one gain set. Returns (trace, diverged_k) with −1 for no divergence."""
    del dref  # the PID has no feed-forward
    tr: Trace = {k: [] for k in ("omega", "u", "e")}
    alpha = g.d_filter_tau / (g.d_filter_tau + dt)
    w = omega0
    integ = 0.0
    e_prev = ref[0] - (w + noise[0])
    dfilt = 0.0
    for k in range(len(ref)):
        wm = w + noise[k]
        ep = ref[k] - wm
        dfilt = alpha * dfilt + (1.0 - alpha) * ((ep - e_prev) / dt)
        u_raw = g.kp * ep + g.ki * integ + g.kd * dfilt
        if not math.isfinite(u_raw):
            return tr, k
        u = _clip(u_raw, -u_max, u_max)
        tr["omega"].append(w)
        tr["u"].append(u)
        tr["e"].append(w - ref[k])
        clamp = g.anti_windup and (
            (u_raw > u_max and ep > 0.0) or (u_raw < -u_max and ep < 0.0)
        )
        if not clamp:
            integ = integ + dt * ep
        e_prev = ep
        w = a * w + b * (u - dist[k])
        if _bad(w, omega_bound):
            return tr, k + 1
    return tr, -1
