"""The PID kernel (`trackan.control.pid`; interface in `trackan.engine.kernels`).

Backward-difference derivative (optionally low-passed), clamping anti-windup, the plant step
of `_common` and the divergence check, in one loop. Traces: ω, u, e.
"""

from __future__ import annotations

import math

import numpy as np

from trackan._numba import njit, prange
from trackan.control.pid import PIDGains
from trackan.engine.kernels._common import (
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
    store_out,
)

__all__ = ["run"]

_F = PIDGains.column
_NG = len(PIDGains.KERNEL_FIELDS)
_KP, _KI, _KD, _AW, _TAU = _F("kp"), _F("ki"), _F("kd"), _F("anti_windup"), _F("d_filter_tau")
_G = R0
_I, _EP, _DF, _AL, _T_W = range(_G + _NG, _G + _NG + 5)
_ROWS = _G + _NG + 5


@njit(cache=True, parallel=True, error_model="numpy")
def run(G, drive, plant, cfg, record, tr, out):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """PID over the gain sets in the rows of G (columns as PIDGains.KERNEL_FIELDS)."""
    # the typed inputs, unpacked once: NamedTuple field access inside the loops defeats LLVM's
    # vectorisation (measured: 3× slower)
    ref, _dref, noise, quant, omega0 = drive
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
            ep0 = ref[sd, 0] - measure(omega0[sd], noise[sd, 0], quant[sd],
                                       1.0 / quant[sd] if quant[sd] > 0.0 else 0.0)
            for j in range(BLOCK):
                ln = sd * BLOCK + j
                for q in range(_NG):
                    st[_G + q, ln] = G[lo + j, q]
                st[_EP, ln] = ep0
                st[_AL, ln] = G[lo + j, _TAU] / (G[lo + j, _TAU] + dt)
        gkp = st[_G + _KP]
        gki = st[_G + _KI]
        gkd = st[_G + _KD]
        gaw = st[_G + _AW]
        w = st[P_W]
        integ = st[_I]
        eprev = st[_EP]
        dfilt = st[_DF]
        alpha = st[_AL]
        for k in range(N):
            inwin = (k >= k0) & (k < k1)
            first = k == k0
            for sd in range(ns):
                rk = ref[sd, k]
                nk = noise[sd, k]
                qk = quant[sd]
                iq = 1.0 / qk if qk > 0.0 else 0.0
                base = sd * BLOCK
                r = res[rrow, sd, k]
                for j in range(BLOCK):
                    ln = base + j
                    wj = w[ln]
                    wm = measure(wj, nk, qk, iq)
                    ep = rk - wm
                    al = alpha[ln]
                    df = al * dfilt[ln] + (1.0 - al) * ((ep - eprev[ln]) / dt)
                    u_raw = gkp[ln] * ep + gki[ln] * integ[ln] + gkd[ln] * df
                    ok_u = abs(u_raw) < math.inf
                    u = clip(u_raw, -u_max, u_max) if ok_u else 0.0
                    valid = (st[H_ALIVE, ln] > 0.0) & ok_u
                    e_acc = -ep if measured else wj - rk
                    acc_step(st, ln, k, inwin, first, valid, e_acc, u, u_max, hb, ha, hzi)
                    clamp = (gaw[ln] != 0.0) & (
                        ((u_raw > u_max) & (ep > 0.0)) | ((u_raw < -u_max) & (ep < 0.0))
                    )
                    ni = integ[ln] if clamp else integ[ln] + dt * ep
                    wn = drive_next(st[P_A, ln], st[P_B, ln], st[P_BD, ln], wj, u,
                                    u if k == 0 else st[P_UP, ln], r)
                    still = mark(st, ln, ok_u, abs(wn) <= omega_bound, k)
                    integ[ln] = ni if still else 0.0
                    dfilt[ln] = df if still else 0.0
                    eprev[ln] = ep if still else 0.0
                    st[P_UP, ln] = u if still else 0.0
                    w[ln] = wn if still else 0.0
                    st[P_U, ln] = u
                    st[_T_W, ln] = wj
            if record & (lo == 0):
                for sd in range(ns):
                    ln = sd * BLOCK
                    tr[sd, 0, k] = st[_T_W, ln]
                    tr[sd, 1, k] = st[P_U, ln]
                    tr[sd, 2, k] = st[_T_W, ln] - ref[sd, k]
        store_out(st, out, lo, ns)
