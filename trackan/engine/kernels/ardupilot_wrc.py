"""The ArduPilot wheel-rate kernel (`trackan.control.ardupilot_wrc`; interface in
`trackan.engine.kernels`).

AC_PID's target, error and derivative filters, the integrator with IMAX and the limit flag,
FF + P + I + D in percent, the volts conversion, the plant step of `_common` and the divergence
check, in one loop (on the coupled plant: the law over both sides' lanes, then
`_common.coupled_step`, then the resets of lanes that died). Traces: ω, u, e, then the terms
ff_pct, p_pct, i_pct, d_pct [% of full throttle].
"""

from __future__ import annotations

import math

import numpy as np

from trackan._numba import njit, prange
from trackan.control.ardupilot_wrc import ArduPilotWRCGains
from trackan.engine.kernels import _common as cm
from trackan.model import plant as mp

__all__ = ["run"]

_F = ArduPilotWRCGains.column
_FF, _KP, _KI, _IMAX, _KD = (_F("WRC_RATE_FF"), _F("WRC_RATE_P"), _F("WRC_RATE_I"),
                             _F("WRC_RATE_IMAX"), _F("WRC_RATE_D"))
_FT, _FE, _FD, _RMAX, _VB = (_F("WRC_RATE_FLTT"), _F("WRC_RATE_FLTE"), _F("WRC_RATE_FLTD"),
                             _F("WRC_RATE_MAX"), _F("battery_v"))
_G = cm.R0
# controller rows: target, error, derivative, integrator, limited (0/1), the three alphas,
# the command limit min(u_max, battery_v); trace rows: ω, ff, p, i, d
(_T, _E, _D, _I, _LIM, _AT, _AE, _AD, _UL, _T_W, _T_FF, _T_P, _T_I, _T_D) = range(
    _G + len(ArduPilotWRCGains.KERNEL_FIELDS), _G + len(ArduPilotWRCGains.KERNEL_FIELDS) + 14)
_ROWS = _T_D + 1


@njit(cache=True, inline="always", error_model="numpy")
def _alpha(dt: float, hz: float) -> float:  # pragma: no cover - compiled
    return dt / (dt + 1.0 / (2.0 * math.pi * hz)) if hz > 0.0 else 1.0


@njit(cache=True, inline="always", error_model="numpy")
def _coupled(st, G, C, x0, lo, ref, noise, quant, res, body, rrow, dt, u_max,  # type: ignore[no-untyped-def]  # pragma: no cover
             omega_bound, k0, k1, hb, ha, hzi, measured, record, tr):
    """One block on the coupled plant (see `_common.coupled_step`).

    The block is inlined into `run`'s prange body: there numba marks the arrays no-alias and
    the loops vectorise (a separate function ran 4× slower, measured)."""
    cm.init_coupled(st, C, x0, lo)
    nsub = int(C[lo, mp.P_NSUB])
    gff, gkp, gki, gimax, gkd = (st[_G + _FF], st[_G + _KP], st[_G + _KI], st[_G + _IMAX],
                                 st[_G + _KD])
    grmax, gvb = st[_G + _RMAX], st[_G + _VB]
    tgt, err, der, integ, lim = st[_T], st[_E], st[_D], st[_I], st[_LIM]
    at, ae, ad, ul, w = st[_AT], st[_AE], st[_AD], st[_UL], st[cm.P_W]
    oku, okc, alive = st[cm.X_OKU], st[cm.X_OKC], st[cm.H_ALIVE]
    for k in range(ref.shape[1]):
        inwin = (k >= k0) & (k < k1)
        first = k == k0
        start = k == 0
        for sd in range(2):
            rk, _drk, nk, qk, iq, _r = cm.side_at(ref, ref, noise, quant, res, rrow, sd, k)
            for j in range(cm.BLOCK):
                ln = sd * cm.BLOCK + j
                wj = w[ln]
                wm = cm.measure(wj, nk, qk, iq)
                rm = grmax[ln]
                des = cm.clip(rk, -rm, rm)
                t_old, e_old, d_old = tgt[ln], err[ln], der[ln]
                t_new = t_old + at[ln] * (des - t_old)
                e_new = e_old + ae[ln] * ((t_new - wm) - e_old)
                d_new = d_old + ad[ln] * ((e_new - e_old) / dt - d_old)
                tk = des if start else t_new
                ek = des - wm if start else e_new
                dk = 0.0 if start else d_new
                i0 = integ[ln]
                free = (lim[ln] == 0.0) | ((i0 > 0.0) & (ek < 0.0)) | (
                    (i0 < 0.0) & (ek > 0.0))
                im = gimax[ln]
                ki = gki[ln]
                i_up = cm.clip(i0 + ek * ki * dt, -im, im) if free else i0
                ik = 0.0 if ki == 0.0 else i_up
                pk = ek * gkp[ln]
                dterm = dk * gkd[ln]
                ffk = tk * gff[ln]
                o = pk + ik + dterm + ffk
                u_raw = o * (gvb[ln] / 100.0)
                ok_u = abs(u_raw) < math.inf
                lu = ul[ln]
                u = cm.clip(u_raw, -lu, lu) if ok_u else 0.0
                valid = (alive[ln] > 0.0) & ok_u
                cm.acc_step(st, ln, k, inwin, first, valid, wm - rk if measured else wj - rk,
                            u, u_max, hb, ha, hzi)
                oku[ln] = 1.0 if ok_u else 0.0
                okc[ln] = 1.0 if ((abs(tk) < math.inf) & (abs(ek) < math.inf)
                                  & (abs(dk) < math.inf) & (abs(ik) < math.inf)) else 0.0
                tgt[ln] = tk
                err[ln] = ek
                der[ln] = dk
                integ[ln] = ik
                lim[ln] = 1.0 if ((o >= 100.0) | (o <= -100.0)) else 0.0
                st[cm.P_U, ln] = u
                st[_T_W, ln] = wj
                st[_T_FF, ln] = ffk
                st[_T_P, ln] = pk
                st[_T_I, ln] = ik
                st[_T_D, ln] = dterm
        cm.coupled_step(st, nsub, k, body, rrow, omega_bound)
        for ln in range(cm.LANES):
            still = alive[ln] > 0.0
            tgt[ln] = tgt[ln] if still else 0.0
            err[ln] = err[ln] if still else 0.0
            der[ln] = der[ln] if still else 0.0
            integ[ln] = integ[ln] if still else 0.0
            lim[ln] = lim[ln] if still else 0.0
        if record & (lo == 0):
            for sd in range(2):
                ln = sd * cm.BLOCK
                tr[sd, 0, k] = st[_T_W, ln]
                tr[sd, 1, k] = st[cm.P_U, ln]
                tr[sd, 2, k] = st[_T_W, ln] - ref[sd, k]
                tr[sd, 3, k] = st[_T_FF, ln]
                tr[sd, 4, k] = st[_T_P, ln]
                tr[sd, 5, k] = st[_T_I, ln]
                tr[sd, 6, k] = st[_T_D, ln]


@njit(cache=True, parallel=True, error_model="numpy")
def run(G, drive, plant, cfg, record, tr, out):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """The wheel-rate controller over the gain sets in the rows of G (columns as
    ArduPilotWRCGains.KERNEL_FIELDS)."""
    # the typed inputs, unpacked once (NamedTuple field access inside the loops defeats
    # LLVM's vectorisation)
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
            for j in range(cm.BLOCK):
                ln = sd * cm.BLOCK + j
                st[_AT, ln] = _alpha(dt, G[lo + j, _FT])
                st[_AE, ln] = _alpha(dt, G[lo + j, _FE])
                st[_AD, ln] = _alpha(dt, G[lo + j, _FD])
                st[_UL, ln] = min(u_max, G[lo + j, _VB])
        if coupled:
            _coupled(st, G, C, x0, lo, ref, noise, quant, res, body, rrow, dt, u_max,
                     omega_bound, k0, k1, hb, ha, hzi, measured, record, tr)
            cm.store_out(st, out, lo, ns)
            continue
        gff, gkp, gki, gimax, gkd = (st[_G + _FF], st[_G + _KP], st[_G + _KI], st[_G + _IMAX],
                                     st[_G + _KD])
        grmax, gvb = st[_G + _RMAX], st[_G + _VB]
        tgt, err, der, integ, lim = st[_T], st[_E], st[_D], st[_I], st[_LIM]
        at, ae, ad, ul, w = st[_AT], st[_AE], st[_AD], st[_UL], st[cm.P_W]
        for k in range(N):
            inwin = (k >= k0) & (k < k1)
            first = k == k0
            start = k == 0
            for sd in range(ns):
                rk, _drk, nk, qk, iq, r = cm.side_at(ref, dref, noise, quant, res, rrow, sd, k)
                for j in range(cm.BLOCK):
                    ln = sd * cm.BLOCK + j
                    wj = w[ln]
                    wm = cm.measure(wj, nk, qk, iq)
                    rm = grmax[ln]
                    des = cm.clip(rk, -rm, rm)
                    t_old, e_old, d_old = tgt[ln], err[ln], der[ln]
                    t_new = t_old + at[ln] * (des - t_old)
                    e_new = e_old + ae[ln] * ((t_new - wm) - e_old)
                    d_new = d_old + ad[ln] * ((e_new - e_old) / dt - d_old)
                    tk = des if start else t_new
                    ek = des - wm if start else e_new
                    dk = 0.0 if start else d_new
                    i0 = integ[ln]
                    free = (lim[ln] == 0.0) | ((i0 > 0.0) & (ek < 0.0)) | (
                        (i0 < 0.0) & (ek > 0.0))
                    im = gimax[ln]
                    ki = gki[ln]
                    i_up = cm.clip(i0 + ek * ki * dt, -im, im) if free else i0
                    ik = 0.0 if ki == 0.0 else i_up
                    pk = ek * gkp[ln]
                    dterm = dk * gkd[ln]
                    ffk = tk * gff[ln]
                    o = pk + ik + dterm + ffk
                    u_raw = o * (gvb[ln] / 100.0)
                    ok_u = abs(u_raw) < math.inf
                    lu = ul[ln]
                    u = cm.clip(u_raw, -lu, lu) if ok_u else 0.0
                    valid = (st[cm.H_ALIVE, ln] > 0.0) & ok_u
                    cm.acc_step(st, ln, k, inwin, first, valid, wm - rk if measured else wj - rk,
                                u, u_max, hb, ha, hzi)
                    wn = cm.drive_next(st[cm.P_A, ln], st[cm.P_B, ln], st[cm.P_BD, ln], wj, u,
                                       u if k == 0 else st[cm.P_UP, ln], r)
                    ok_s = ((abs(wn) <= omega_bound) & (abs(tk) < math.inf) & (abs(ek) < math.inf)
                            & (abs(dk) < math.inf) & (abs(ik) < math.inf))
                    still = cm.mark(st, ln, ok_u, ok_s, k)
                    tgt[ln] = tk if still else 0.0
                    err[ln] = ek if still else 0.0
                    der[ln] = dk if still else 0.0
                    integ[ln] = ik if still else 0.0
                    lim[ln] = 1.0 if (still & ((o >= 100.0) | (o <= -100.0))) else 0.0
                    st[cm.P_UP, ln] = u if still else 0.0
                    w[ln] = wn if still else 0.0
                    st[cm.P_U, ln] = u
                    st[_T_W, ln] = wj
                    st[_T_FF, ln] = ffk
                    st[_T_P, ln] = pk
                    st[_T_I, ln] = ik
                    st[_T_D, ln] = dterm
            if record & (lo == 0):
                for sd in range(ns):
                    ln = sd * cm.BLOCK
                    tr[sd, 0, k] = st[_T_W, ln]
                    tr[sd, 1, k] = st[cm.P_U, ln]
                    tr[sd, 2, k] = st[_T_W, ln] - ref[sd, k]
                    tr[sd, 3, k] = st[_T_FF, ln]
                    tr[sd, 4, k] = st[_T_P, ln]
                    tr[sd, 5, k] = st[_T_I, ln]
                    tr[sd, 6, k] = st[_T_D, ln]
        cm.store_out(st, out, lo, ns)
