"""The SMC kernel (`trackan.control.smc`; interface in `trackan.engine.kernels`).

Stateless law per lane, the plant step of `_common` and the divergence check, in one loop.
The variant (feed-forward) is uniform over a block. Traces: ω, u, e.
"""

from __future__ import annotations

import math

import numpy as np

from trackan._numba import njit, prange
from trackan.control.smc import SMCGains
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
    sign,
    store_out,
)

__all__ = ["run"]

_F = SMCGains.column
_NG = len(SMCGains.KERNEL_FIELDS)
_K, _ETA, _VAR, _PHI, _M0, _N0 = (_F("k"), _F("eta"), _F("variant"), _F("boundary"), _F("m0"),
                                  _F("n0"))
_PAPER = float(SMCGains.VARIANTS.index("paper"))
_G = R0
_T_W = _G + _NG
_ROWS = _G + _NG + 1


@njit(cache=True, parallel=True, error_model="numpy")
def run(G, drive, plant, cfg, record, tr, out):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """SMC over the gain sets in the rows of G (columns as SMCGains.KERNEL_FIELDS)."""
    # the typed inputs, unpacked once: NamedTuple field access inside the loops defeats LLVM's
    # vectorisation (measured: 3× slower)
    ref, dref, noise, quant, omega0 = drive
    P, res, ridx = plant
    _dt, u_max, omega_bound, k0, k1, hb, ha, hzi, measured = cfg
    ns = ref.shape[0]
    N = ref.shape[1]
    for blk in prange(G.shape[0] // BLOCK):
        lo = blk * BLOCK
        st = np.zeros((_ROWS, LANES))
        init_block(st, P, omega0, lo, ns)
        rrow = ridx[lo]
        for ln in range(ns * BLOCK):
            j = ln % BLOCK
            for q in range(_NG):
                st[_G + q, ln] = G[lo + j, q]
        paper = G[lo, _VAR] == _PAPER
        gk = st[_G + _K]
        geta = st[_G + _ETA]
        gphi = st[_G + _PHI]
        gm0 = st[_G + _M0]
        gn0 = st[_G + _N0]
        w = st[P_W]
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
                    wj = w[ln]
                    wm = measure(wj, nk, qk, iq)
                    s = wm - rk
                    phi = gphi[ln]
                    pos = phi > 0.0
                    bl = clip(s / (phi if pos else 1.0), -1.0, 1.0)
                    sw = bl if pos else sign(s)
                    ff = rk if paper else gn0[ln] * rk + gm0[ln] * drk
                    u_raw = ff - gk[ln] * s - geta[ln] * sw
                    ok_u = abs(u_raw) < math.inf
                    u = clip(u_raw, -u_max, u_max) if ok_u else 0.0
                    valid = (st[H_ALIVE, ln] > 0.0) & ok_u
                    e_acc = s if measured else wj - rk
                    acc_step(st, ln, k, inwin, first, valid, e_acc, u, u_max, hb, ha, hzi)
                    wn = drive_next(st[P_A, ln], st[P_B, ln], st[P_BD, ln], wj, u,
                                    u if k == 0 else st[P_UP, ln], r)
                    still = mark(st, ln, ok_u, abs(wn) <= omega_bound, k)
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
