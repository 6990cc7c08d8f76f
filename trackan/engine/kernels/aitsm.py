"""The AITSM law (`trackan.control.aitsm`) for the driver loops of `_drive`, and its ``run``.

Each side's step makes two passes over its lanes before the lane loop (`_side`): |e| and |s|
(vectorised), then the general powers ``exp(μ·log x)`` in a tight scalar loop, only for
exponents a block has no cheap form for (libm calls do not vectorise); the lane loop runs the
law and the adaptation with its dead zones and projections (`_step`; the projections count in
``ACC_PROJ``). Traces: ω, u, e, s, λ̂, D̂0, D̂1 (the values used at step k).
"""

from __future__ import annotations

import math

from trackan._numba import njit
from trackan.control._pow import pow_cheap, pow_general, pow_mode
from trackan.control.aitsm import AITSMGains
from trackan.engine.kernels import BLOCK
from trackan.engine.kernels import _common as cm
from trackan.engine.kernels._drive import copy_trace, keep_or_zero, replay_coupled, replay_track

__all__ = ["prun", "prun_coupled", "run", "run_coupled"]

_F = AITSMGains.column
(_K1, _K2, _LAM0, _ETA0, _ETA1, _ETA2, _MU1, _MU2, _MU3, _XI1, _XI2, _EPS1, _EPS2, _M0, _N0,
 _LMIN, _LMAX, _DMAX, _VAR) = (_F(n) for n in (
    "k1", "k2", "lambda0", "eta0", "eta1", "eta2", "mu1", "mu2", "mu3", "xi1", "xi2", "eps1",
    "eps2", "m0", "n0", "lambda_min", "lambda_max", "d_max", "variant"))
_CORRECTED = float(AITSMGains.VARIANTS.index("corrected"))
# rows: gains, states (∫e, λ̂, D̂0, D̂1), per-step temporaries (|e|, |s|, the general powers),
# trace rows (s, λ̂, D̂0, D̂1 used at step k)
_G = cm.R0
(_EI, _LAM, _D0, _D1, _T_AE, _T_AS, _T_P1, _T_P2, _T_P3, _T_S, _T_LAM, _T_D0,
 _T_D1) = range(_G + len(AITSMGains.KERNEL_FIELDS), _G + len(AITSMGains.KERNEL_FIELDS) + 13)
_ROWS = _T_D1 + 1


@njit(cache=True, inline="always", error_model="numpy")
def _init(st, G, lo, ns, ref, noise, quant, omega0, dt, u_max):  # type: ignore[no-untyped-def]  # pragma: no cover
    """λ̂ = λ0 and ∫e = −e0/λ0 (s starts at zero); a block shares the exponents' power modes and
    the variant."""
    for sd in range(ns):
        e0 = cm.first_error(ref, noise, quant, omega0, sd)
        for j in range(BLOCK):
            st[_LAM, sd * BLOCK + j] = G[lo + j, _LAM0]
            st[_EI, sd * BLOCK + j] = -e0 / G[lo + j, _LAM0]
    return (pow_mode(G[lo, _MU1]), pow_mode(G[lo, _MU2]), pow_mode(G[lo, _MU3]),
            G[lo, _VAR] == _CORRECTED)


@njit(cache=True, inline="always", error_model="numpy")
def _side(st, bc, base, rk, nk, qk, iq):  # type: ignore[no-untyped-def]  # pragma: no cover
    """|e|, |s| of one side's lanes, then the general powers (per-set exponents: a block shares
    modes, not values)."""
    m1, m2, m3, _corrected = bc
    w, lam, ei = st[cm.P_W], st[_LAM], st[_EI]
    tae, tas, tp1, tp2, tp3 = st[_T_AE], st[_T_AS], st[_T_P1], st[_T_P2], st[_T_P3]
    for j in range(BLOCK):
        ln = base + j
        e = cm.measure(w[ln], nk, qk, iq) - rk
        tae[ln] = abs(e)
        tas[ln] = abs(e + lam[ln] * ei[ln])
    if m1 == 0:
        gmu1 = st[_G + _MU1]
        for j in range(BLOCK):
            tp1[base + j] = pow_general(tae[base + j], gmu1[base + j])
    if m2 == 0:
        gmu2 = st[_G + _MU2]
        for j in range(BLOCK):
            tp2[base + j] = pow_general(tae[base + j], gmu2[base + j])
    if m3 == 0:
        gmu3 = st[_G + _MU3]
        for j in range(BLOCK):
            tp3[base + j] = pow_general(tas[base + j], gmu3[base + j])


@njit(cache=True, inline="always", error_model="numpy")
def _step(st, bc, ln, k, wj, wm, rk, drk, dt, u_max):  # type: ignore[no-untyped-def]  # pragma: no cover
    m1, m2, m3, corrected = bc
    e = wm - rk
    ae = st[_T_AE, ln]
    sg = cm.sign(e)
    p1 = pow_cheap(ae, m1, st[_T_P1, ln])
    p2 = pow_cheap(ae, m2, st[_T_P2, ln])
    eid = (st[_G + _K1, ln] * p1 + st[_G + _K2, ln] * p2) * sg
    lj = st[_LAM, ln]
    eij = st[_EI, ln]
    s = e + lj * eij
    a_s = st[_T_AS, ln]
    ss = cm.sign(s)
    p3 = pow_cheap(a_s, m3, st[_T_P3, ln])
    rs = st[_G + _XI1, ln] * s + st[_G + _XI2, ln] * p3 * ss
    awm = abs(wm)
    d0j = st[_D0, ln]
    d1j = st[_D1, ln]
    dh = d0j + d1j * awm
    m0 = st[_G + _M0, ln]
    n0 = st[_G + _N0, ln]
    uc = n0 * wm + m0 * (drk - lj * eid - dh * ss - rs)
    up = n0 * wm + m0 * rk - m0 * lj * eid + dh * sg - rs
    # dead zones and projections as selects
    z1 = a_s if a_s >= st[_G + _EPS1, ln] else 0.0
    nd0 = d0j + dt * st[_G + _ETA0, ln] * z1
    nd1 = d1j + dt * st[_G + _ETA1, ln] * z1 * awm
    z2 = s if a_s >= st[_G + _EPS2, ln] else 0.0
    nl = lj - dt * st[_G + _ETA2, ln] * eij * z2
    gdmax = st[_G + _DMAX, ln]
    cl = cm.clip(nl, st[_G + _LMIN, ln], st[_G + _LMAX, ln])
    c0 = cm.clip(nd0, 0.0, gdmax)
    c1 = cm.clip(nd1, 0.0, gdmax)
    nei = eij + dt * eid
    st[_LAM, ln] = cl
    st[_D0, ln] = c0
    st[_D1, ln] = c1
    st[_EI, ln] = nei
    st[_T_S, ln] = s
    st[_T_LAM, ln] = lj
    st[_T_D0, ln] = d0j
    st[_T_D1, ln] = d1j
    return (uc if corrected else up, u_max, (cl != nl) | (c0 != nd0) | (c1 != nd1),
            abs(nei) < math.inf)


@njit(cache=True, inline="always", error_model="numpy")
def _reset(st, ln, still):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    keep_or_zero(st, ln, still, _EI, _D1 + 1)  # ∫e, λ̂, D̂0, D̂1; then λ̂ restarts at λ_min
    st[_LAM, ln] = st[_LAM, ln] if still else st[_G + _LMIN, ln]


@njit(cache=True, inline="always", error_model="numpy")
def _trace(st, tr, sd, k, ln):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    copy_trace(st, tr, sd, k, ln, _T_S)


@njit(cache=True, nogil=True, error_model="numpy")
def run(G, drive, plant, cfg, record, tr, out):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """AITSM over the gain sets in the rows of G (columns as AITSMGains.KERNEL_FIELDS), on the
    one-track plant, block after block (`trackan.engine.kernels._drive`)."""
    replay_track(G, drive, plant, cfg, record, tr, out, _ROWS,
                 _init, _side, _step, _reset, _trace)


@njit(cache=True, nogil=True, error_model="numpy")
def run_coupled(G, drive, plant, cfg, record, tr, out):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """As `run`, on the coupled plant."""
    replay_coupled(G, drive, plant, cfg, record, tr, out, _ROWS,
                   _init, _side, _step, _reset, _trace)


@njit(cache=True, parallel=True, error_model="numpy")
def prun(G, drive, plant, cfg, record, tr, out):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """As `run`, the blocks in parallel."""
    replay_track(G, drive, plant, cfg, record, tr, out, _ROWS,
                 _init, _side, _step, _reset, _trace)


@njit(cache=True, parallel=True, error_model="numpy")
def prun_coupled(G, drive, plant, cfg, record, tr, out):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """As `run_coupled`, the blocks in parallel."""
    replay_coupled(G, drive, plant, cfg, record, tr, out, _ROWS,
                   _init, _side, _step, _reset, _trace)
