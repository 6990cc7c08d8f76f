"""The driver loops, written once: the blocks of gain sets, time, sides and lanes, on the
one-track plant and on the coupled plant, around any controller's law.

A law module (``aitsm.py``, ``pid.py``, …) defines its law as a few ``inline="always"``
compiled functions and four entry points, each one call of `replay_track` (one-track plant)
or `replay_coupled` (coupled plant) with them: ``run``, ``run_coupled`` (serial, ``nogil``:
the engine runs blocks of sets on threads; they compile in seconds) and ``prun``,
``prun_coupled`` (the same body compiled ``parallel=True``: the blocks in one ``prange``,
about twice as fast per core, and four times slower to compile, so the engine takes them for
large batches or once cached; `trackan.engine.kernels.kernel_of`)::

    @njit(cache=True, nogil=True, error_model="numpy")
    def run(G, drive, plant, cfg, record, tr, out):
        replay_track(G, drive, plant, cfg, record, tr, out, ROWS, init, side, step, reset,
                     trace)

* ``ROWS``: the rows of a block's state matrix (the law's from `_common.R0` on);
* ``init(st, G, lo, ns, ref, noise, quant, omega0, dt, u_max) -> bc``: the law's states at the
  start (the gains are in rows ``R0…``), and what a block shares (``bc``, any value);
* ``side(st, bc, base, rk, nk, qk, iq)``: a pass over one side's lanes before the lane loop
  (AITSM's powers; `no_side` for none);
* ``step(st, bc, ln, k, wj, wm, rk, drk, dt, u_max) -> (u_raw, u_lim, proj, ok)``: the law at
  step k on lane ln, from ω ``wj`` and its measurement ``wm``: the raw command, its limit, the
  projection flag, whether its next states are finite; it writes the next states
  unconditionally (a lane that died is reset after the plant step) and its trace rows;
* ``reset(st, ln, still)``: the states of a lane that died (``still`` False) reset
  (`no_reset` for a stateless law);
* ``trace(st, tr, sd, k, ln)``: the law's trace columns from 3 on (0–2 are ω, u, e;
  `no_trace` for none).

numba resolves the functions passed down to a constant per ``run`` and inlines them, so the
law and the loops compile into one function with no calls in the lane loops: inlined into
``prun``'s prange body, numba marks the arrays no-alias and the lane loops vectorise (a block
as a separate function ran 4× slower, measured; the serial ``run`` runs at about half
``prun``'s speed per core). Each entry point is a function of its law's module, so numba
caches it there; only the ones a replay uses are compiled.
"""

from __future__ import annotations

import math

import numpy as np

from trackan._numba import njit, prange
from trackan.engine.kernels import ACC_PROJ, BLOCK
from trackan.engine.kernels import _common as cm
from trackan.model import plant as mp

__all__ = ["copy_trace", "keep_or_zero", "no_reset", "no_side", "no_trace", "replay_coupled",
           "replay_track"]


@njit(cache=True, inline="always", error_model="numpy")
def no_side(st, bc, base, rk, nk, qk, iq):  # type: ignore[no-untyped-def]  # pragma: no cover
    """No pass before the lane loop."""
    return None


@njit(cache=True, inline="always", error_model="numpy")
def no_reset(st, ln, still):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """No controller state to reset."""
    return None


@njit(cache=True, inline="always", error_model="numpy")
def copy_trace(st, tr, sd, k, ln, row):  # type: ignore[no-untyped-def]  # pragma: no cover
    """A law's ``trace`` when its trace values sit in consecutive state rows from ``row``:
    they become the trace columns 3, 4, …"""
    for j in range(tr.shape[1] - 3):
        tr[sd, 3 + j, k] = st[row + j, ln]


@njit(cache=True, inline="always", error_model="numpy")
def keep_or_zero(st, ln, still, lo, hi):  # type: ignore[no-untyped-def]  # pragma: no cover
    """A law's ``reset`` of its state rows ``lo``…``hi - 1``: kept while the lane is
    ``still`` alive, else 0."""
    for r in range(lo, hi):
        st[r, ln] = st[r, ln] if still else 0.0


@njit(cache=True, inline="always", error_model="numpy")
def no_trace(st, tr, sd, k, ln):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """No trace beyond ω, u, e."""
    return None


@njit(cache=True, inline="always", error_model="numpy")
def _lane(st, bc, step, ln, k, inwin, first, wj, nk, qk, iq, rk, drk, dt, u_max, measured,  # type: ignore[no-untyped-def]  # pragma: no cover
          hb, ha, hzi):
    """Step k of lane ln up to the plant: the measurement, the law, the clipped command, the
    accumulators. Returns the command, whether it was finite, whether the law's states are."""
    wm = cm.measure(wj, nk, qk, iq)
    e = wm - rk
    u_raw, u_lim, proj, ok_c = step(st, bc, ln, k, wj, wm, rk, drk, dt, u_max)
    ok_u = abs(u_raw) < math.inf
    u = cm.clip(u_raw, -u_lim, u_lim) if ok_u else 0.0
    valid = (st[cm.H_ALIVE, ln] > 0.0) & ok_u
    cm.acc_step(st, ln, k, inwin, first, valid, e if measured else wj - rk, u, u_max, hb, ha,
                hzi)
    st[ACC_PROJ, ln] += 1.0 if (inwin & valid & proj) else 0.0
    st[cm.P_U, ln] = u
    st[cm.T_W, ln] = wj
    return u, ok_u, ok_c


@njit(cache=True, inline="always", error_model="numpy")
def _record(st, tr, ref, ns, k, trace):  # type: ignore[no-untyped-def]  # pragma: no cover
    """The traces of the block's first set at step k: ω, u, e, then the law's."""
    for sd in range(ns):
        ln = sd * BLOCK
        tr[sd, 0, k] = st[cm.T_W, ln]
        tr[sd, 1, k] = st[cm.P_U, ln]
        tr[sd, 2, k] = st[cm.T_W, ln] - ref[sd, k]
        trace(st, tr, sd, k, ln)


@njit(cache=True, inline="always", error_model="numpy")
def _one_track(st, bc, lo, rrow, ref, dref, noise, quant, res, dt, u_max, omega_bound, k0,  # type: ignore[no-untyped-def]  # pragma: no cover
               k1, hb, ha, hzi, measured, record, tr, side, step, reset, trace):
    """One block on the one-track plant: per lane the law, the accumulators, the drive step
    and the divergence check in one loop (separate passes cost 8 %, measured)."""
    ns, N = ref.shape
    w = st[cm.P_W]
    for k in range(N):
        inwin = (k >= k0) & (k < k1)
        first = k == k0
        for sd in range(ns):
            rk, drk, nk, qk, iq, r = cm.side_at(ref, dref, noise, quant, res, rrow, sd, k)
            base = sd * BLOCK
            side(st, bc, base, rk, nk, qk, iq)
            for j in range(BLOCK):
                ln = base + j
                wj = w[ln]
                u, ok_u, ok_c = _lane(st, bc, step, ln, k, inwin, first, wj, nk, qk, iq, rk,
                                      drk, dt, u_max, measured, hb, ha, hzi)
                wn = cm.drive_next(st[cm.P_A, ln], st[cm.P_B, ln], st[cm.P_BD, ln], wj, u,
                                   u if k == 0 else st[cm.P_UP, ln], r)
                still = cm.mark(st, ln, ok_u, (abs(wn) <= omega_bound) & ok_c, k)
                reset(st, ln, still)
                st[cm.P_UP, ln] = u if still else 0.0
                w[ln] = wn if still else 0.0
        if record & (lo == 0):
            _record(st, tr, ref, ns, k, trace)


@njit(cache=True, inline="always", error_model="numpy")
def _coupled(st, bc, lo, rrow, C, x0, body, ref, dref, noise, quant, res, dt, u_max,  # type: ignore[no-untyped-def]  # pragma: no cover
             omega_bound, k0, k1, hb, ha, hzi, measured, record, tr, side, step, reset, trace):
    """One block on the coupled plant: the law over both sides' lanes, then the plant pass of
    `_common.coupled_step`, then the law's states of lanes that died reset."""
    cm.init_coupled(st, C, x0, lo)
    nsub = int(C[lo, mp.P_NSUB])
    mean = C[lo, mp.P_SENSE] > 0.0
    w, oku, okc, alive = st[cm.P_W], st[cm.X_OKU], st[cm.X_OKC], st[cm.H_ALIVE]
    wp, wt = st[cm.W_PREV], st[cm.W_TRUE]
    for k in range(ref.shape[1]):
        inwin = (k >= k0) & (k < k1)
        first = k == k0
        if mean:
            # a period-mean sensor: the laws see (in row P_W) the trapezoid of the last two
            # samples plus what the log's means hold beyond it (``body`` rows 8, 9; the engine
            # inverts the log's means onto the samples with the same arithmetic); the plant
            # gets its own ω back before it advances
            for sd in range(2):
                eps = body[rrow, 8 + sd, k]
                for j in range(BLOCK):
                    ln = sd * BLOCK + j
                    wt[ln] = w[ln]
                    w[ln] = 0.5 * (wp[ln] + w[ln]) + eps if k > 0 else w[ln]
                    wp[ln] = wt[ln]
        for sd in range(2):
            rk, drk, nk, qk, iq, _r = cm.side_at(ref, dref, noise, quant, res, rrow, sd, k)
            base = sd * BLOCK
            side(st, bc, base, rk, nk, qk, iq)
            for j in range(BLOCK):
                ln = base + j
                _u, ok_u, ok_c = _lane(st, bc, step, ln, k, inwin, first, w[ln], nk, qk, iq,
                                       rk, drk, dt, u_max, measured, hb, ha, hzi)
                oku[ln] = 1.0 if ok_u else 0.0
                okc[ln] = 1.0 if ok_c else 0.0
        if mean:
            for ln in range(cm.LANES):
                w[ln] = wt[ln]
        cm.coupled_step(st, nsub, k, body, rrow, omega_bound)
        for ln in range(cm.LANES):
            reset(st, ln, alive[ln] > 0.0)
        if record & (lo == 0):
            _record(st, tr, ref, 2, k, trace)


@njit(cache=True, inline="always", error_model="numpy")
def _start(st, G, lo, drive, plant, cfg, init):  # type: ignore[no-untyped-def]  # pragma: no cover
    """A block's states at the start: the plant rows, the gains, the law's (`init`); returns
    the block's residual row and what the law shares in it."""
    ref, _dref, noise, quant, omega0 = drive
    ns = ref.shape[0]
    cm.init_block(st, G, cm.R0, plant.P, omega0, lo, ns)
    return plant.ridx[lo], init(st, G, lo, ns, ref, noise, quant, omega0, cfg.dt, cfg.u_max)


@njit(cache=True, inline="always", error_model="numpy")
def replay_track(G, drive, plant, cfg, record, tr, out, rows, init, side, step, reset, trace):  # type: ignore[no-untyped-def]  # pragma: no cover
    """The body of a law's one-track ``run`` (module docstring): the blocks of G, in parallel
    when the law's function is compiled ``parallel=True``, else one after another."""
    # the typed inputs, unpacked once: NamedTuple field access inside the loops defeats
    # LLVM's vectorisation (measured: 3× slower)
    ref, dref, noise, quant, _omega0 = drive
    res = plant.res
    dt, u_max, omega_bound, k0, k1, hb, ha, hzi, measured = cfg
    for blk in prange(G.shape[0] // BLOCK):
        lo = blk * BLOCK
        st = np.zeros((rows, cm.LANES))
        rrow, bc = _start(st, G, lo, drive, plant, cfg, init)
        _one_track(st, bc, lo, rrow, ref, dref, noise, quant, res, dt, u_max, omega_bound,
                   k0, k1, hb, ha, hzi, measured, record, tr, side, step, reset, trace)
        cm.store_out(st, out, lo, ref.shape[0])


@njit(cache=True, inline="always", error_model="numpy")
def replay_coupled(G, drive, plant, cfg, record, tr, out, rows, init, side, step, reset, trace):  # type: ignore[no-untyped-def]  # pragma: no cover
    """The body of a law's ``run_coupled``: as `replay_track`, on the coupled plant."""
    ref, dref, noise, quant, _omega0 = drive
    res, C, body, x0 = plant.res, plant.C, plant.body, plant.x0
    dt, u_max, omega_bound, k0, k1, hb, ha, hzi, measured = cfg
    for blk in prange(G.shape[0] // BLOCK):
        lo = blk * BLOCK
        st = np.zeros((rows, cm.LANES))
        rrow, bc = _start(st, G, lo, drive, plant, cfg, init)
        _coupled(st, bc, lo, rrow, C, x0, body, ref, dref, noise, quant, res, dt, u_max,
                 omega_bound, k0, k1, hb, ha, hzi, measured, record, tr, side, step, reset,
                 trace)
        cm.store_out(st, out, lo, 2)
