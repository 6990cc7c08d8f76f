"""The AITSM kernel (`trackan.control.aitsm`; interface in `trackan.engine.kernels`).

Each time step makes passes over a side's lanes: (1) the measured ω, |e| and |s|
(vectorised); (2) the general powers ``exp(μ·log x)`` in a tight scalar loop, only for exponents
a block has no cheap form for (libm calls do not vectorise); (3) the law, adaptation,
accumulators, the plant step of `_common` and the divergence check, which commits the states
(vectorised). On the coupled plant, pass (3) stops before the plant: the states are committed
after `_common.coupled_step` has stepped both sides and the body. Traces: ω, u, e, s, λ̂, D̂0,
D̂1 (the values used at step k).
"""

from __future__ import annotations

import math

import numpy as np

from trackan._numba import njit, prange
from trackan.control._pow import pow_cheap, pow_general, pow_mode
from trackan.control.aitsm import AITSMGains
from trackan.engine.kernels import _common as cm
from trackan.model import plant as mp

__all__ = ["run"]

_F = AITSMGains.column
(_K1, _K2, _LAM0, _ETA0, _ETA1, _ETA2, _MU1, _MU2, _MU3, _XI1, _XI2, _EPS1, _EPS2, _M0, _N0,
 _LMIN, _LMAX, _DMAX, _VAR) = (_F(n) for n in (
    "k1", "k2", "lambda0", "eta0", "eta1", "eta2", "mu1", "mu2", "mu3", "xi1", "xi2", "eps1",
    "eps2", "m0", "n0", "lambda_min", "lambda_max", "d_max", "variant"))
_CORRECTED = float(AITSMGains.VARIANTS.index("corrected"))
# rows: gains, states, per-step temporaries
_G = cm.R0
(_EI, _LAM, _D0, _D1, _T_WM, _T_AE, _T_AS, _T_P1, _T_P2, _T_P3, _T_S, _T_W, _T_LAM, _T_D0,
 _T_D1) = range(_G + len(AITSMGains.KERNEL_FIELDS), _G + len(AITSMGains.KERNEL_FIELDS) + 15)
_ROWS = _T_D1 + 1


@njit(cache=True, inline="always", error_model="numpy")
def _coupled(st, G, C, x0, lo, ref, dref, noise, quant, res, body, rrow, dt, u_max,  # type: ignore[no-untyped-def]  # pragma: no cover
             omega_bound, k0, k1, hb, ha, hzi, measured, record, tr):
    """One block on the coupled plant: passes (1)–(3) over both sides' lanes without the plant
    step, then `_common.coupled_step`, then the states of lanes that died reset.

    The block is inlined into `run`'s prange body: there numba marks the arrays no-alias and
    the loops vectorise (a separate function ran 4× slower, measured)."""
    cm.init_coupled(st, C, x0, lo)
    nsub = int(C[lo, mp.P_NSUB])
    m1, m2, m3 = pow_mode(G[lo, _MU1]), pow_mode(G[lo, _MU2]), pow_mode(G[lo, _MU3])
    corrected = G[lo, _VAR] == _CORRECTED
    gk1, gk2, gmu1, gmu2, gmu3 = (st[_G + _K1], st[_G + _K2], st[_G + _MU1], st[_G + _MU2],
                                  st[_G + _MU3])
    geta0, geta1, geta2 = st[_G + _ETA0], st[_G + _ETA1], st[_G + _ETA2]
    gxi1, gxi2, geps1, geps2 = st[_G + _XI1], st[_G + _XI2], st[_G + _EPS1], st[_G + _EPS2]
    gm0, gn0 = st[_G + _M0], st[_G + _N0]
    glmin, glmax, gdmax = st[_G + _LMIN], st[_G + _LMAX], st[_G + _DMAX]
    w, ei, lam, d0, d1 = st[cm.P_W], st[_EI], st[_LAM], st[_D0], st[_D1]
    twm, tae, tas = st[_T_WM], st[_T_AE], st[_T_AS]
    tp1, tp2, tp3 = st[_T_P1], st[_T_P2], st[_T_P3]
    oku, okc, alive = st[cm.X_OKU], st[cm.X_OKC], st[cm.H_ALIVE]
    for k in range(ref.shape[1]):
        inwin = (k >= k0) & (k < k1)
        first = k == k0
        for sd in range(2):
            rk, drk, nk, qk, iq, _r = cm.side_at(ref, dref, noise, quant, res, rrow, sd, k)
            base = sd * cm.BLOCK
            for j in range(cm.BLOCK):
                ln = base + j
                wm = cm.measure(w[ln], nk, qk, iq)
                e = wm - rk
                twm[ln] = wm
                tae[ln] = abs(e)
                tas[ln] = abs(e + lam[ln] * ei[ln])
            if m1 == 0:
                for j in range(cm.BLOCK):
                    tp1[base + j] = pow_general(tae[base + j], gmu1[base + j])
            if m2 == 0:
                for j in range(cm.BLOCK):
                    tp2[base + j] = pow_general(tae[base + j], gmu2[base + j])
            if m3 == 0:
                for j in range(cm.BLOCK):
                    tp3[base + j] = pow_general(tas[base + j], gmu3[base + j])
            for j in range(cm.BLOCK):
                ln = base + j
                wj = w[ln]
                wm = twm[ln]
                e = wm - rk
                ae = tae[ln]
                sg = cm.sign(e)
                p1 = pow_cheap(ae, m1, tp1[ln])
                p2 = pow_cheap(ae, m2, tp2[ln])
                eid = (gk1[ln] * p1 + gk2[ln] * p2) * sg
                lj = lam[ln]
                eij = ei[ln]
                s = e + lj * eij
                a_s = tas[ln]
                ss = cm.sign(s)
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
                u = cm.clip(u_raw, -u_max, u_max) if ok_u else 0.0
                valid = (alive[ln] > 0.0) & ok_u
                cm.acc_step(st, ln, k, inwin, first, valid, e if measured else wj - rk, u,
                            u_max, hb, ha, hzi)
                z1 = a_s if a_s >= geps1[ln] else 0.0
                nd0 = d0j + dt * geta0[ln] * z1
                nd1 = d1j + dt * geta1[ln] * z1 * awm
                z2 = s if a_s >= geps2[ln] else 0.0
                nl = lj - dt * geta2[ln] * eij * z2
                cl = cm.clip(nl, glmin[ln], glmax[ln])
                c0 = cm.clip(nd0, 0.0, gdmax[ln])
                c1 = cm.clip(nd1, 0.0, gdmax[ln])
                proj = (cl != nl) | (c0 != nd0) | (c1 != nd1)
                st[cm.ACC_PROJ, ln] += 1.0 if (inwin & valid & proj) else 0.0
                nei = eij + dt * eid
                oku[ln] = 1.0 if ok_u else 0.0
                okc[ln] = 1.0 if abs(nei) < math.inf else 0.0
                lam[ln] = cl
                d0[ln] = c0
                d1[ln] = c1
                ei[ln] = nei
                st[cm.P_U, ln] = u
                st[_T_S, ln] = s
                st[_T_W, ln] = wj
                st[_T_LAM, ln] = lj
                st[_T_D0, ln] = d0j
                st[_T_D1, ln] = d1j
        cm.coupled_step(st, nsub, k, body, rrow, omega_bound)
        for ln in range(cm.LANES):
            still = alive[ln] > 0.0
            lam[ln] = lam[ln] if still else glmin[ln]
            d0[ln] = d0[ln] if still else 0.0
            d1[ln] = d1[ln] if still else 0.0
            ei[ln] = ei[ln] if still else 0.0
        if record & (lo == 0):
            for sd in range(2):
                ln = sd * cm.BLOCK
                tr[sd, 0, k] = st[_T_W, ln]
                tr[sd, 1, k] = st[cm.P_U, ln]
                tr[sd, 2, k] = st[_T_W, ln] - ref[sd, k]
                tr[sd, 3, k] = st[_T_S, ln]
                tr[sd, 4, k] = st[_T_LAM, ln]
                tr[sd, 5, k] = st[_T_D0, ln]
                tr[sd, 6, k] = st[_T_D1, ln]


@njit(cache=True, parallel=True, error_model="numpy")
def run(G, drive, plant, cfg, record, tr, out):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """AITSM over the gain sets in the rows of G (columns as AITSMGains.KERNEL_FIELDS)."""
    # the typed inputs, unpacked once (see pid.py)
    ref, dref, noise, quant, omega0 = drive
    P, res, ridx, C, body, x0, coupled = plant
    dt, u_max, omega_bound, k0, k1, hb, ha, hzi, measured = cfg
    ns, N = ref.shape
    for blk in prange(G.shape[0] // cm.BLOCK):
        lo = blk * cm.BLOCK
        st = np.zeros((_ROWS, cm.LANES))
        cm.init_block(st, G, _G, P, omega0, lo, ns)
        rrow = ridx[lo]
        for sd in range(ns):
            e0 = cm.first_error(ref, noise, quant, omega0, sd)
            for j in range(cm.BLOCK):
                st[_LAM, sd * cm.BLOCK + j] = G[lo + j, _LAM0]
                st[_EI, sd * cm.BLOCK + j] = -e0 / G[lo + j, _LAM0]
        if coupled:
            _coupled(st, G, C, x0, lo, ref, dref, noise, quant, res, body, rrow, dt, u_max,
                     omega_bound, k0, k1, hb, ha, hzi, measured, record, tr)
            cm.store_out(st, out, lo, ns)
            continue
        m1, m2, m3 = pow_mode(G[lo, _MU1]), pow_mode(G[lo, _MU2]), pow_mode(G[lo, _MU3])
        corrected = G[lo, _VAR] == _CORRECTED
        gk1, gk2, gmu1, gmu2, gmu3 = (st[_G + _K1], st[_G + _K2], st[_G + _MU1], st[_G + _MU2],
                                      st[_G + _MU3])
        geta0, geta1, geta2 = st[_G + _ETA0], st[_G + _ETA1], st[_G + _ETA2]
        gxi1, gxi2, geps1, geps2 = st[_G + _XI1], st[_G + _XI2], st[_G + _EPS1], st[_G + _EPS2]
        gm0, gn0 = st[_G + _M0], st[_G + _N0]
        glmin, glmax, gdmax = st[_G + _LMIN], st[_G + _LMAX], st[_G + _DMAX]
        w, ei, lam, d0, d1 = st[cm.P_W], st[_EI], st[_LAM], st[_D0], st[_D1]
        twm, tae, tas = st[_T_WM], st[_T_AE], st[_T_AS]
        tp1, tp2, tp3 = st[_T_P1], st[_T_P2], st[_T_P3]
        for k in range(N):
            inwin = (k >= k0) & (k < k1)
            first = k == k0
            for sd in range(ns):
                rk, drk, nk, qk, iq, r = cm.side_at(ref, dref, noise, quant, res, rrow, sd, k)
                base = sd * cm.BLOCK
                for j in range(cm.BLOCK):
                    ln = base + j
                    wm = cm.measure(w[ln], nk, qk, iq)
                    e = wm - rk
                    twm[ln] = wm
                    tae[ln] = abs(e)
                    tas[ln] = abs(e + lam[ln] * ei[ln])
                # general powers: per-set exponents (a block shares modes, not values)
                if m1 == 0:
                    for j in range(cm.BLOCK):
                        tp1[base + j] = pow_general(tae[base + j], gmu1[base + j])
                if m2 == 0:
                    for j in range(cm.BLOCK):
                        tp2[base + j] = pow_general(tae[base + j], gmu2[base + j])
                if m3 == 0:
                    for j in range(cm.BLOCK):
                        tp3[base + j] = pow_general(tas[base + j], gmu3[base + j])
                for j in range(cm.BLOCK):
                    ln = base + j
                    wj = w[ln]
                    wm = twm[ln]
                    e = wm - rk
                    ae = tae[ln]
                    sg = cm.sign(e)
                    p1 = pow_cheap(ae, m1, tp1[ln])
                    p2 = pow_cheap(ae, m2, tp2[ln])
                    eid = (gk1[ln] * p1 + gk2[ln] * p2) * sg
                    lj = lam[ln]
                    eij = ei[ln]
                    s = e + lj * eij
                    a_s = tas[ln]
                    ss = cm.sign(s)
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
                    u = cm.clip(u_raw, -u_max, u_max) if ok_u else 0.0
                    valid = (st[cm.H_ALIVE, ln] > 0.0) & ok_u
                    cm.acc_step(st, ln, k, inwin, first, valid, e if measured else wj - rk, u,
                                u_max, hb, ha, hzi)
                    # dead zones and projections as selects
                    z1 = a_s if a_s >= geps1[ln] else 0.0
                    nd0 = d0j + dt * geta0[ln] * z1
                    nd1 = d1j + dt * geta1[ln] * z1 * awm
                    z2 = s if a_s >= geps2[ln] else 0.0
                    nl = lj - dt * geta2[ln] * eij * z2
                    cl = cm.clip(nl, glmin[ln], glmax[ln])
                    c0 = cm.clip(nd0, 0.0, gdmax[ln])
                    c1 = cm.clip(nd1, 0.0, gdmax[ln])
                    proj = (cl != nl) | (c0 != nd0) | (c1 != nd1)
                    st[cm.ACC_PROJ, ln] += 1.0 if (inwin & valid & proj) else 0.0
                    nei = eij + dt * eid
                    wn = cm.drive_next(st[cm.P_A, ln], st[cm.P_B, ln], st[cm.P_BD, ln], wj, u,
                                       u if k == 0 else st[cm.P_UP, ln], r)
                    ok_state = (abs(wn) <= omega_bound) & (abs(nei) < math.inf)
                    still = cm.mark(st, ln, ok_u, ok_state, k)
                    lam[ln] = cl if still else glmin[ln]
                    d0[ln] = c0 if still else 0.0
                    d1[ln] = c1 if still else 0.0
                    ei[ln] = nei if still else 0.0
                    st[cm.P_UP, ln] = u if still else 0.0
                    w[ln] = wn if still else 0.0
                    st[cm.P_U, ln] = u
                    st[_T_S, ln] = s
                    st[_T_W, ln] = wj
                    st[_T_LAM, ln] = lj
                    st[_T_D0, ln] = d0j
                    st[_T_D1, ln] = d1j
            if record & (lo == 0):
                for sd in range(ns):
                    ln = sd * cm.BLOCK
                    tr[sd, 0, k] = st[_T_W, ln]
                    tr[sd, 1, k] = st[cm.P_U, ln]
                    tr[sd, 2, k] = st[_T_W, ln] - ref[sd, k]
                    tr[sd, 3, k] = st[_T_S, ln]
                    tr[sd, 4, k] = st[_T_LAM, ln]
                    tr[sd, 5, k] = st[_T_D0, ln]
                    tr[sd, 6, k] = st[_T_D1, ln]
        cm.store_out(st, out, lo, ns)
