"""The SMC kernel (`trackan.control.smc`; interface in `trackan.engine.kernels`).

Stateless law per lane, the plant step of `_common` and the divergence check, in one loop; on
the coupled plant, the law over both sides' lanes, then `_common.coupled_step`.
The variant (feed-forward) is uniform over a block. Traces: ω, u, e.
"""

from __future__ import annotations

import math

import numpy as np

from trackan._numba import njit, prange
from trackan.control.smc import SMCGains
from trackan.engine.kernels import _common as cm
from trackan.model import plant as mp

__all__ = ["run"]

_F = SMCGains.column
_K, _ETA, _VAR, _PHI, _M0, _N0 = (_F("k"), _F("eta"), _F("variant"), _F("boundary"), _F("m0"),
                                  _F("n0"))
_PAPER = float(SMCGains.VARIANTS.index("paper"))
_G = cm.R0
_T_W = _G + len(SMCGains.KERNEL_FIELDS)
_ROWS = _T_W + 1


@njit(cache=True, inline="always", error_model="numpy")
def _coupled(st, G, C, x0, lo, ref, dref, noise, quant, res, body, rrow, paper, u_max,  # type: ignore[no-untyped-def]  # pragma: no cover
             omega_bound, k0, k1, hb, ha, hzi, measured, record, tr):
    """One block on the coupled plant: the law over both sides' lanes, then the plant pass of
    `_common.coupled_step`.

    The block is inlined into `run`'s prange body: there numba marks the arrays no-alias and
    the loops vectorise (a separate function ran 4× slower, measured)."""
    cm.init_coupled(st, C, x0, lo)
    nsub = int(C[lo, mp.P_NSUB])
    gk, geta, gphi, gm0, gn0 = (st[_G + _K], st[_G + _ETA], st[_G + _PHI], st[_G + _M0],
                                st[_G + _N0])
    w, oku, okc = st[cm.P_W], st[cm.X_OKU], st[cm.X_OKC]
    for k in range(ref.shape[1]):
        inwin = (k >= k0) & (k < k1)
        first = k == k0
        for sd in range(2):
            rk, drk, nk, qk, iq, _r = cm.side_at(ref, dref, noise, quant, res, rrow, sd, k)
            for j in range(cm.BLOCK):
                ln = sd * cm.BLOCK + j
                wj = w[ln]
                s = cm.measure(wj, nk, qk, iq) - rk
                phi = gphi[ln]
                pos = phi > 0.0
                bl = cm.clip(s / (phi if pos else 1.0), -1.0, 1.0)
                sw = bl if pos else cm.sign(s)
                ff = rk if paper else gn0[ln] * rk + gm0[ln] * drk
                u_raw = ff - gk[ln] * s - geta[ln] * sw
                ok_u = abs(u_raw) < math.inf
                u = cm.clip(u_raw, -u_max, u_max) if ok_u else 0.0
                valid = (st[cm.H_ALIVE, ln] > 0.0) & ok_u
                cm.acc_step(st, ln, k, inwin, first, valid, s if measured else wj - rk, u,
                            u_max, hb, ha, hzi)
                oku[ln] = 1.0 if ok_u else 0.0
                okc[ln] = 1.0
                st[cm.P_U, ln] = u
                st[_T_W, ln] = wj
        cm.coupled_step(st, nsub, k, body, rrow, omega_bound)
        if record & (lo == 0):
            for sd in range(2):
                ln = sd * cm.BLOCK
                tr[sd, 0, k] = st[_T_W, ln]
                tr[sd, 1, k] = st[cm.P_U, ln]
                tr[sd, 2, k] = st[_T_W, ln] - ref[sd, k]


@njit(cache=True, parallel=True, error_model="numpy")
def run(G, drive, plant, cfg, record, tr, out):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """SMC over the gain sets in the rows of G (columns as SMCGains.KERNEL_FIELDS)."""
    # the typed inputs, unpacked once (see pid.py)
    ref, dref, noise, quant, omega0 = drive
    P, res, ridx, C, body, x0, coupled = plant
    _dt, u_max, omega_bound, k0, k1, hb, ha, hzi, measured = cfg
    ns, N = ref.shape
    for blk in prange(G.shape[0] // cm.BLOCK):
        lo = blk * cm.BLOCK
        st = np.zeros((_ROWS, cm.LANES))
        cm.init_block(st, G, _G, P, omega0, lo, ns)
        rrow = ridx[lo]
        paper = G[lo, _VAR] == _PAPER
        gk, geta, gphi, gm0, gn0 = (st[_G + _K], st[_G + _ETA], st[_G + _PHI], st[_G + _M0],
                                    st[_G + _N0])
        w = st[cm.P_W]
        if coupled:
            _coupled(st, G, C, x0, lo, ref, dref, noise, quant, res, body, rrow, paper, u_max,
                     omega_bound, k0, k1, hb, ha, hzi, measured, record, tr)
            cm.store_out(st, out, lo, ns)
            continue
        for k in range(N):
            inwin = (k >= k0) & (k < k1)
            first = k == k0
            for sd in range(ns):
                rk, drk, nk, qk, iq, r = cm.side_at(ref, dref, noise, quant, res, rrow, sd, k)
                for j in range(cm.BLOCK):
                    ln = sd * cm.BLOCK + j
                    wj = w[ln]
                    s = cm.measure(wj, nk, qk, iq) - rk
                    phi = gphi[ln]
                    pos = phi > 0.0
                    bl = cm.clip(s / (phi if pos else 1.0), -1.0, 1.0)
                    sw = bl if pos else cm.sign(s)
                    ff = rk if paper else gn0[ln] * rk + gm0[ln] * drk
                    u_raw = ff - gk[ln] * s - geta[ln] * sw
                    ok_u = abs(u_raw) < math.inf
                    u = cm.clip(u_raw, -u_max, u_max) if ok_u else 0.0
                    valid = (st[cm.H_ALIVE, ln] > 0.0) & ok_u
                    cm.acc_step(st, ln, k, inwin, first, valid, s if measured else wj - rk, u,
                                u_max, hb, ha, hzi)
                    wn = cm.drive_next(st[cm.P_A, ln], st[cm.P_B, ln], st[cm.P_BD, ln], wj, u,
                                       u if k == 0 else st[cm.P_UP, ln], r)
                    still = cm.mark(st, ln, ok_u, abs(wn) <= omega_bound, k)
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
