"""The AITSM kernel (`trackan.control.aitsm`; interface in `trackan.engine.kernels`).

Each time step makes passes over a side's lanes: (1) the measured ω, |e| and |s|
(vectorised); (2) the general powers ``exp(μ·log x)`` in a tight scalar loop, only for exponents
a block has no cheap form for (libm calls do not vectorise); (3) the law, adaptation,
accumulators, the plant step of `_common` and the divergence check, which commits the states
(vectorised). Traces: ω, u, e, s, λ̂, D̂0, D̂1 (the values used at step k).
"""

from __future__ import annotations

import math

import numpy as np

from trackan._numba import njit, prange
from trackan.control._pow import pow_cheap, pow_general, pow_mode
from trackan.control.aitsm import AITSMGains
from trackan.engine.kernels._common import (
    ACC_PROJ,
    BLOCK,
    H_ALIVE,
    LANES,
    P_A,
    P_B,
    P_BD,
    P_U,
    P_UP,
    P_W,
    R0,
    acc_step,
    clip,
    drive_next,
    init_block,
    mark,
    measure,
    sign,
    store_out,
)

__all__ = ["run"]

_F = AITSMGains.column
_NG = len(AITSMGains.KERNEL_FIELDS)
(_K1, _K2, _LAM0, _ETA0, _ETA1, _ETA2, _MU1, _MU2, _MU3, _XI1, _XI2, _EPS1, _EPS2, _M0, _N0,
 _LMIN, _LMAX, _DMAX, _VAR) = (
    _F("k1"), _F("k2"), _F("lambda0"), _F("eta0"), _F("eta1"), _F("eta2"), _F("mu1"), _F("mu2"),
    _F("mu3"), _F("xi1"), _F("xi2"), _F("eps1"), _F("eps2"), _F("m0"), _F("n0"),
    _F("lambda_min"), _F("lambda_max"), _F("d_max"), _F("variant"))
_CORRECTED = float(AITSMGains.VARIANTS.index("corrected"))
# rows: gains, states, their next values, per-step temporaries
_G = R0
_EI, _LAM, _D0, _D1 = range(_G + _NG, _G + _NG + 4)
(_T_WM, _T_AE, _T_AS, _T_P1, _T_P2, _T_P3, _T_S, _T_W, _T_LAM, _T_D0,
 _T_D1) = range(_G + _NG + 4, _G + _NG + 15)
_ROWS = _G + _NG + 15


@njit(cache=True, parallel=True, error_model="numpy")
def run(G, drive, plant, cfg, record, tr, out):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """AITSM over the gain sets in the rows of G (columns as AITSMGains.KERNEL_FIELDS)."""
    # the typed inputs, unpacked once: NamedTuple field access inside the loops defeats LLVM's
    # vectorisation (measured: 3× slower)
    ref, dref, noise, quant, omega0 = drive
    P, res, ridx = plant
    dt, u_max, omega_bound, k0, k1, hb, ha, hzi, measured = cfg
    ns = ref.shape[0]
    N = ref.shape[1]
    for blk in prange(G.shape[0] // BLOCK):
        lo = blk * BLOCK
        st = np.zeros((_ROWS, LANES))
        init_block(st, P, omega0, lo, ns)
        rrow = ridx[lo]
        for sd in range(ns):
            e0 = measure(omega0[sd], noise[sd, 0], quant[sd],
                         1.0 / quant[sd] if quant[sd] > 0.0 else 0.0) - ref[sd, 0]
            for j in range(BLOCK):
                ln = sd * BLOCK + j
                for q in range(_NG):
                    st[_G + q, ln] = G[lo + j, q]
                st[_LAM, ln] = G[lo + j, _LAM0]
                st[_EI, ln] = -e0 / G[lo + j, _LAM0]
        m1 = pow_mode(G[lo, _MU1])
        m2 = pow_mode(G[lo, _MU2])
        m3 = pow_mode(G[lo, _MU3])
        corrected = G[lo, _VAR] == _CORRECTED
        gk1 = st[_G + _K1]
        gk2 = st[_G + _K2]
        geta0 = st[_G + _ETA0]
        geta1 = st[_G + _ETA1]
        geta2 = st[_G + _ETA2]
        gmu1 = st[_G + _MU1]
        gmu2 = st[_G + _MU2]
        gmu3 = st[_G + _MU3]
        gxi1 = st[_G + _XI1]
        gxi2 = st[_G + _XI2]
        geps1 = st[_G + _EPS1]
        geps2 = st[_G + _EPS2]
        gm0 = st[_G + _M0]
        gn0 = st[_G + _N0]
        glmin = st[_G + _LMIN]
        glmax = st[_G + _LMAX]
        gdmax = st[_G + _DMAX]
        w = st[P_W]
        ei = st[_EI]
        lam = st[_LAM]
        d0 = st[_D0]
        d1 = st[_D1]
        twm = st[_T_WM]
        tae = st[_T_AE]
        tas = st[_T_AS]
        tp1 = st[_T_P1]
        tp2 = st[_T_P2]
        tp3 = st[_T_P3]
        for k in range(N):
            inwin = (k >= k0) & (k < k1)
            first = k == k0
            for sd in range(ns):
                rk = ref[sd, k]
                drk = dref[sd, k]
                nk = noise[sd, k]
                qk = quant[sd]
                iq = 1.0 / qk if qk > 0.0 else 0.0
                base = sd * BLOCK
                r = res[rrow, sd, k]
                for j in range(BLOCK):
                    ln = base + j
                    wm = measure(w[ln], nk, qk, iq)
                    e = wm - rk
                    twm[ln] = wm
                    tae[ln] = abs(e)
                    tas[ln] = abs(e + lam[ln] * ei[ln])
                # general powers: per-set exponents (a block shares modes, not values)
                if m1 == 0:
                    for j in range(BLOCK):
                        tp1[base + j] = pow_general(tae[base + j], gmu1[base + j])
                if m2 == 0:
                    for j in range(BLOCK):
                        tp2[base + j] = pow_general(tae[base + j], gmu2[base + j])
                if m3 == 0:
                    for j in range(BLOCK):
                        tp3[base + j] = pow_general(tas[base + j], gmu3[base + j])
                for j in range(BLOCK):
                    ln = base + j
                    wj = w[ln]
                    wm = twm[ln]
                    e = wm - rk
                    ae = tae[ln]
                    sg = sign(e)
                    p1 = pow_cheap(ae, m1, tp1[ln])
                    p2 = pow_cheap(ae, m2, tp2[ln])
                    eid = (gk1[ln] * p1 + gk2[ln] * p2) * sg
                    lj = lam[ln]
                    eij = ei[ln]
                    s = e + lj * eij
                    a_s = tas[ln]
                    ss = sign(s)
                    p3 = pow_cheap(a_s, m3, tp3[ln])
                    rs = gxi1[ln] * s + gxi2[ln] * p3 * ss
                    awm = abs(wm)
                    d0j = d0[ln]
                    d1j = d1[ln]
                    dh = d0j + d1j * awm
                    m0 = gm0[ln]
                    uc = gn0[ln] * wm + m0 * (drk - lj * eid - dh * ss - rs)
                    up = gn0[ln] * wm + m0 * rk - m0 * lj * eid + dh * sg - rs
                    u_raw = uc if corrected else up
                    ok_u = abs(u_raw) < math.inf
                    u = clip(u_raw, -u_max, u_max) if ok_u else 0.0
                    valid = (st[H_ALIVE, ln] > 0.0) & ok_u
                    e_acc = e if measured else wj - rk
                    acc_step(st, ln, k, inwin, first, valid, e_acc, u, u_max, hb, ha, hzi)
                    # dead zones and projections as selects
                    z1 = a_s if a_s >= geps1[ln] else 0.0
                    nd0 = d0j + dt * geta0[ln] * z1
                    nd1 = d1j + dt * geta1[ln] * z1 * awm
                    z2 = s if a_s >= geps2[ln] else 0.0
                    nl = lj - dt * geta2[ln] * eij * z2
                    cl = clip(nl, glmin[ln], glmax[ln])
                    c0 = clip(nd0, 0.0, gdmax[ln])
                    c1 = clip(nd1, 0.0, gdmax[ln])
                    proj = (cl != nl) | (c0 != nd0) | (c1 != nd1)
                    st[ACC_PROJ, ln] += 1.0 if (inwin & valid & proj) else 0.0
                    nei = eij + dt * eid
                    wn = drive_next(st[P_A, ln], st[P_B, ln], st[P_BD, ln], wj, u,
                                    u if k == 0 else st[P_UP, ln], r)
                    ok_state = (abs(wn) <= omega_bound) & (abs(nei) < math.inf)
                    still = mark(st, ln, ok_u, ok_state, k)
                    lam[ln] = cl if still else glmin[ln]
                    d0[ln] = c0 if still else 0.0
                    d1[ln] = c1 if still else 0.0
                    ei[ln] = nei if still else 0.0
                    st[P_UP, ln] = u if still else 0.0
                    w[ln] = wn if still else 0.0
                    st[P_U, ln] = u
                    st[_T_S, ln] = s
                    st[_T_W, ln] = wj
                    st[_T_LAM, ln] = lj
                    st[_T_D0, ln] = d0j
                    st[_T_D1, ln] = d1j
            if record & (lo == 0):
                for sd in range(ns):
                    ln = sd * BLOCK
                    tr[sd, 0, k] = st[_T_W, ln]
                    tr[sd, 1, k] = st[P_U, ln]
                    tr[sd, 2, k] = st[_T_W, ln] - ref[sd, k]
                    tr[sd, 3, k] = st[_T_S, ln]
                    tr[sd, 4, k] = st[_T_LAM, ln]
                    tr[sd, 5, k] = st[_T_D0, ln]
                    tr[sd, 6, k] = st[_T_D1, ln]
        store_out(st, out, lo, ns)
