"""The PID kernel (`trackan.control.pid`; interface in `trackan.engine.kernels`).

Backward-difference derivative (optionally low-passed), clamping anti-windup, the plant step
of `_common` and the divergence check, in one loop; on the coupled plant, the law over both
sides' lanes, then `_common.coupled_step`, then the resets of lanes that died. Traces: ω, u, e.
"""

from __future__ import annotations

import math

import numpy as np

from trackan._numba import njit, prange
from trackan.control.pid import PIDGains
from trackan.engine.kernels import _common as cm
from trackan.model import plant as mp

__all__ = ["run"]

_F = PIDGains.column
_KP, _KI, _KD, _AW, _TAU = _F("kp"), _F("ki"), _F("kd"), _F("anti_windup"), _F("d_filter_tau")
_G = cm.R0
_I, _EP, _DF, _AL, _T_W = range(_G + len(PIDGains.KERNEL_FIELDS),
                                _G + len(PIDGains.KERNEL_FIELDS) + 5)
_ROWS = _T_W + 1


@njit(cache=True, inline="always", error_model="numpy")
def _coupled(st, G, C, x0, lo, ref, noise, quant, res, body, rrow, dt, u_max,  # type: ignore[no-untyped-def]  # pragma: no cover
             omega_bound, k0, k1, hb, ha, hzi, measured, record, tr):
    """One block on the coupled plant (see `_common.coupled_step`).

    The block is inlined into `run`'s prange body: there numba marks the arrays no-alias and
    the loops vectorise (a separate function ran 4× slower, measured)."""
    cm.init_coupled(st, C, x0, lo)
    nsub = int(C[lo, mp.P_NSUB])
    gkp, gki, gkd, gaw = st[_G + _KP], st[_G + _KI], st[_G + _KD], st[_G + _AW]
    w, integ, eprev, dfilt, alpha = st[cm.P_W], st[_I], st[_EP], st[_DF], st[_AL]
    oku, okc, alive = st[cm.X_OKU], st[cm.X_OKC], st[cm.H_ALIVE]
    for k in range(ref.shape[1]):
        inwin = (k >= k0) & (k < k1)
        first = k == k0
        for sd in range(2):
            rk, _drk, nk, qk, iq, _r = cm.side_at(ref, ref, noise, quant, res, rrow, sd, k)
            for j in range(cm.BLOCK):
                ln = sd * cm.BLOCK + j
                wj = w[ln]
                ep = rk - cm.measure(wj, nk, qk, iq)
                al = alpha[ln]
                df = al * dfilt[ln] + (1.0 - al) * ((ep - eprev[ln]) / dt)
                u_raw = gkp[ln] * ep + gki[ln] * integ[ln] + gkd[ln] * df
                ok_u = abs(u_raw) < math.inf
                u = cm.clip(u_raw, -u_max, u_max) if ok_u else 0.0
                valid = (alive[ln] > 0.0) & ok_u
                cm.acc_step(st, ln, k, inwin, first, valid, -ep if measured else wj - rk, u,
                            u_max, hb, ha, hzi)
                clamp = (gaw[ln] != 0.0) & (
                    ((u_raw > u_max) & (ep > 0.0)) | ((u_raw < -u_max) & (ep < 0.0))
                )
                integ[ln] = integ[ln] if clamp else integ[ln] + dt * ep
                dfilt[ln] = df
                eprev[ln] = ep
                oku[ln] = 1.0 if ok_u else 0.0
                okc[ln] = 1.0
                st[cm.P_U, ln] = u
                st[_T_W, ln] = wj
        cm.coupled_step(st, nsub, k, body, rrow, omega_bound)
        for ln in range(cm.LANES):
            still = alive[ln] > 0.0
            integ[ln] = integ[ln] if still else 0.0
            dfilt[ln] = dfilt[ln] if still else 0.0
            eprev[ln] = eprev[ln] if still else 0.0
        if record & (lo == 0):
            for sd in range(2):
                ln = sd * cm.BLOCK
                tr[sd, 0, k] = st[_T_W, ln]
                tr[sd, 1, k] = st[cm.P_U, ln]
                tr[sd, 2, k] = st[_T_W, ln] - ref[sd, k]


@njit(cache=True, parallel=True, error_model="numpy")
def run(G, drive, plant, cfg, record, tr, out):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """PID over the gain sets in the rows of G (columns as PIDGains.KERNEL_FIELDS)."""
    # the typed inputs, unpacked once: NamedTuple field access inside the loops defeats LLVM's
    # vectorisation (measured: 3× slower)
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
            ep0 = -cm.first_error(ref, noise, quant, omega0, sd)
            for j in range(cm.BLOCK):
                st[_EP, sd * cm.BLOCK + j] = ep0
                st[_AL, sd * cm.BLOCK + j] = G[lo + j, _TAU] / (G[lo + j, _TAU] + dt)
        if coupled:
            _coupled(st, G, C, x0, lo, ref, noise, quant, res, body, rrow, dt, u_max,
                     omega_bound, k0, k1, hb, ha, hzi, measured, record, tr)
            cm.store_out(st, out, lo, ns)
            continue
        gkp, gki, gkd, gaw = st[_G + _KP], st[_G + _KI], st[_G + _KD], st[_G + _AW]
        w, integ, eprev, dfilt, alpha = st[cm.P_W], st[_I], st[_EP], st[_DF], st[_AL]
        for k in range(N):
            inwin = (k >= k0) & (k < k1)
            first = k == k0
            for sd in range(ns):
                rk, _drk, nk, qk, iq, r = cm.side_at(ref, dref, noise, quant, res, rrow, sd, k)
                for j in range(cm.BLOCK):
                    ln = sd * cm.BLOCK + j
                    wj = w[ln]
                    ep = rk - cm.measure(wj, nk, qk, iq)
                    al = alpha[ln]
                    df = al * dfilt[ln] + (1.0 - al) * ((ep - eprev[ln]) / dt)
                    u_raw = gkp[ln] * ep + gki[ln] * integ[ln] + gkd[ln] * df
                    ok_u = abs(u_raw) < math.inf
                    u = cm.clip(u_raw, -u_max, u_max) if ok_u else 0.0
                    valid = (st[cm.H_ALIVE, ln] > 0.0) & ok_u
                    cm.acc_step(st, ln, k, inwin, first, valid, -ep if measured else wj - rk, u,
                                u_max, hb, ha, hzi)
                    clamp = (gaw[ln] != 0.0) & (
                        ((u_raw > u_max) & (ep > 0.0)) | ((u_raw < -u_max) & (ep < 0.0))
                    )
                    ni = integ[ln] if clamp else integ[ln] + dt * ep
                    wn = cm.drive_next(st[cm.P_A, ln], st[cm.P_B, ln], st[cm.P_BD, ln], wj, u,
                                       u if k == 0 else st[cm.P_UP, ln], r)
                    still = cm.mark(st, ln, ok_u, abs(wn) <= omega_bound, k)
                    integ[ln] = ni if still else 0.0
                    dfilt[ln] = df if still else 0.0
                    eprev[ln] = ep if still else 0.0
                    st[cm.P_UP, ln] = u if still else 0.0
                    w[ln] = wn if still else 0.0
                    st[cm.P_U, ln] = u
                    st[_T_W, ln] = wj
            if record & (lo == 0):
                for sd in range(ns):
                    ln = sd * cm.BLOCK
                    tr[sd, 0, k] = st[_T_W, ln]
                    tr[sd, 1, k] = st[cm.P_U, ln]
                    tr[sd, 2, k] = st[_T_W, ln] - ref[sd, k]
        cm.store_out(st, out, lo, ns)
