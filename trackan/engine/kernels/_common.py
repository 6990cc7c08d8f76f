"""What every replay kernel shares: the state matrix's row layout, the accumulators, the
sensor, the one-track and the coupled plant step, the divergence mark (`_drive` runs them).

A kernel runs the gain sets in the rows of ``G`` on one run, `BLOCK` sets per ``prange`` task,
time in the outer loop. Both sides of a set run together: a block's state is one local matrix
``st`` whose columns are *lanes*, ``sd·BLOCK + j`` for side ``sd`` and set ``j`` (so the plant
can couple the two tracks of a set), and whose rows are the accumulators, the plant state and
the controller's own state. One base pointer and constant strides let LLVM vectorise the loops
over a side's lanes; conditions are selects (``x if c else y`` on booleans combined with ``&``
and ``|``, never ``and``/``or``, which become branches); a lane that diverged keeps stepping on
a harmless reset state and stops accumulating (docs/architecture.md, the kernels).

Accumulator rows (copied to ``out[set, side, :]``): sample count, Σe², max|e|, Σ|e|, Σu², Σ|Δu|,
reversals, Σy² (high-passed u), Σ(u−c), Σ(u−c)² (c = first in-window u), saturated count,
projection-active count (AITSM), divergence sample (−1 = none).

The one-track plant of a lane (`drive_next`): the drive's exact ZOH step
``ω[k+1] = a·ω[k] + b·(u[k] − r[k]) − bd·(u[k] − u[k−1])`` (``bd`` the share of the period's
input that still comes from the previous command, for a motor lag; 0 in the plain drive) with
``r`` the residual load of the lane's side at k; a block shares its residual row, so that is one
load per side and step (a per-lane gather costs a quarter of the speed). `_drive` steps it in
the same loop as the law, accumulators and divergence check: separate passes over the lanes
cost 8 % (measured), and the state of one block (`LANES` × ~70 rows) stays in L1.

The coupled plant (`trackan.model.plant`, ``PlantInputs.coupled``): the two sides of a set
share the body, so a step first runs the law over every lane of both sides (commands,
accumulators, the controllers' next states), then one plant pass (`coupled_step`) advances,
for every set j at once, lane j (left), lane ``BLOCK + j`` (right) and the set's body (v, r)
by `trackan.model.plant.substep` — substeps outer, sets inner, branch-free, so the set loop
vectorises — and marks divergence for the pair, then `_drive` resets the law's states of
lanes that died. A set diverges as one plant: a side whose command is not finite at k diverges at
k, its partner at k + 1 (its sample k is valid, its next state is not); a non-finite state or
|ω| > bound on either side, or a non-finite body state, ends both at k + 1. The residuals
d_L, d_R, R, Mz (and the inversion's rounding per state, `trackan.model.plant.invert_exact`)
are shared by a block (its residual row), the plant parameters are per set
(one `trackan.model.plant.CoupledPlant.row` per gain row), the substep count per block.
"""

from __future__ import annotations

import math

from trackan._numba import njit
from trackan.engine.kernels import (
    ACC_DIV,
    ACC_HF,
    ACC_MAXE,
    ACC_N,
    ACC_REV,
    ACC_S1,
    ACC_S2,
    ACC_SAE,
    ACC_SAT,
    ACC_SE2,
    ACC_SU2,
    ACC_TV,
    BLOCK,
    N_ACC,
)
from trackan.model import plant as mp

#: lanes of a block's state matrix: both sides' slots, always (a compile-time width keeps the
#: row strides constant, so LLVM needs no runtime alias checks between rows)
LANES = 2 * BLOCK

# helper rows: alive mask; HP filter z1, z2; previous u; sign of last nonzero Δu; shift c
H_ALIVE, H_Z1, H_Z2, H_UPREV, H_LASTSG, H_C = range(13, 19)
# plant rows: ω, applied u, previous applied u, a, b, bd
P_W, P_U, P_UP, P_A, P_B, P_BD = range(19, 25)
# coupled-plant rows (`coupled_step`): per lane, the command was finite, the controller's
# states are; per set (lane j of set j): the body's v, r and the plant row's scalars
(X_OKU, X_OKC, X_V, X_R, X_TMAX, X_KAP, X_M, X_I, X_HALF, X_RS, X_VEPS, X_H,
 X_LAG) = range(25, 38)
#: trace row: ω at step k as the sensor reports it (the plant's before it advances, or on a
#: period-mean sensor the trapezoid of it and the previous sample's)
T_W = 38
#: the coupled plant's period-mean sensor: the plant's ω at the previous sample and at this
#: one (while the laws see the sensor's value in row ``P_W``)
W_PREV, W_TRUE = 39, 40
#: first controller-specific row
R0 = 41

@njit(cache=True, inline="always", error_model="numpy")
def sign(x):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    return (1.0 if x > 0.0 else 0.0) - (1.0 if x < 0.0 else 0.0)


@njit(cache=True, inline="always", error_model="numpy")
def clip(x, lo, hi):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    y = lo if x < lo else x
    return hi if y > hi else y


@njit(cache=True, inline="always", error_model="numpy")
def measure(w: float, nk: float, q: float, iq: float) -> float:  # pragma: no cover - compiled
    """What the controller sees of ω: plus the noise sample, on the quantisation grid q
    (0: none; ``iq`` = 1/q, precomputed: a division per lane and step costs 10 %)."""
    x = w + nk
    return math.floor(x * iq + 0.5) * q if q > 0.0 else x


@njit(cache=True, inline="always", error_model="numpy")
def init_block(st, G, g_row, P, omega0, lo, ns):  # type: ignore[no-untyped-def]  # pragma: no cover
    """A block's lanes at the start: alive, ω from the run's start, the plant parameters, and
    the gain sets ``G[lo:lo+BLOCK]`` copied into rows ``g_row…`` of both sides' lanes."""
    for sd in range(ns):
        pa = 0 if sd == 0 else 3
        for j in range(BLOCK):
            ln = sd * BLOCK + j
            st[H_ALIVE, ln] = 1.0
            st[ACC_DIV, ln] = -1.0
            st[P_W, ln] = omega0[sd]
            st[P_A, ln] = P[lo + j, pa]
            st[P_B, ln] = P[lo + j, pa + 1]
            st[P_BD, ln] = P[lo + j, pa + 2]
            for q in range(G.shape[1]):
                st[g_row + q, ln] = G[lo + j, q]


@njit(cache=True, inline="always", error_model="numpy")
def side_at(ref, dref, noise, quant, res, rrow, sd, k):  # type: ignore[no-untyped-def]  # pragma: no cover
    """What side ``sd`` shares across a block at step k: reference, its derivative, the noise
    sample, the quantisation step and its inverse, the residual load."""
    q = quant[sd]
    return (ref[sd, k], dref[sd, k], noise[sd, k], q, 1.0 / q if q > 0.0 else 0.0,
            res[rrow, sd, k])


@njit(cache=True, inline="always", error_model="numpy")
def first_error(ref, noise, quant, omega0, sd):  # type: ignore[no-untyped-def]  # pragma: no cover
    """The measured error ``e = ωm − ω_ref`` at the first sample of side sd."""
    q = quant[sd]
    return measure(omega0[sd], noise[sd, 0], q, 1.0 / q if q > 0.0 else 0.0) - ref[sd, 0]


@njit(cache=True, inline="always", error_model="numpy")
def acc_step(st, ln, k, inwin, first, valid, e, u, u_max, hb, ha, hzi):  # type: ignore[no-untyped-def]  # pragma: no cover
    """Accumulate sample k of lane ln; ``valid``: the lane is alive and its command finite."""
    z1 = hzi[0] * u if k == 0 else st[H_Z1, ln]
    z2 = hzi[1] * u if k == 0 else st[H_Z2, ln]
    y = hb[0] * u + z1
    st[H_Z1, ln] = hb[1] * u - ha[1] * y + z2
    st[H_Z2, ln] = hb[2] * u - ha[2] * y
    on = inwin & valid
    ae = abs(e)
    st[ACC_N, ln] += 1.0 if on else 0.0
    st[ACC_SE2, ln] += e * e if on else 0.0
    m = st[ACC_MAXE, ln]
    st[ACC_MAXE, ln] = ae if (on & (ae > m)) else m
    st[ACC_SAE, ln] += ae if on else 0.0
    st[ACC_SU2, ln] += u * u if on else 0.0
    st[ACC_HF, ln] += y * y if on else 0.0
    st[ACC_SAT, ln] += 1.0 if (on & (abs(u) >= u_max)) else 0.0
    c = u if first else st[H_C, ln]
    st[H_C, ln] = c
    pair = on & (not first)
    du = u - st[H_UPREV, ln]
    st[ACC_TV, ln] += abs(du) if pair else 0.0
    sg = sign(du)
    last = st[H_LASTSG, ln]
    st[ACC_REV, ln] += 1.0 if (pair & (sg * last < 0.0)) else 0.0
    st[H_LASTSG, ln] = sg if (pair & (sg != 0.0)) else last
    dc = u - c
    st[ACC_S1, ln] += dc if on else 0.0
    st[ACC_S2, ln] += dc * dc if on else 0.0
    st[H_UPREV, ln] = u


@njit(cache=True, inline="always", error_model="numpy")
def drive_next(a: float, b: float, bd: float, w: float, u: float, up: float,
               r: float) -> float:  # pragma: no cover - compiled
    """One drive step: ``a·ω + b·(u − r) − bd·(u − u_prev)`` (module docstring)."""
    return a * w + b * (u - r) - bd * (u - up)


@njit(cache=True, inline="always", error_model="numpy")
def mark(st, ln, ok_u, ok_state, k):  # type: ignore[no-untyped-def]  # pragma: no cover
    """Record the first divergence of lane ln: at k if its command was not finite, at k+1 if
    its state went bad after step k. Returns whether the lane is still alive after step k."""
    live = st[H_ALIVE, ln] > 0.0
    d = st[ACC_DIV, ln]
    d = float(k) if (live & (not ok_u)) else d
    d = float(k + 1) if (live & ok_u & (not ok_state)) else d
    st[ACC_DIV, ln] = d
    still = live & ok_u & ok_state
    st[H_ALIVE, ln] = 1.0 if still else 0.0
    return still


@njit(cache=True, inline="always", error_model="numpy")
def store_out(st, out, lo, ns):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    for sd in range(ns):
        for j in range(BLOCK):
            for q in range(N_ACC):
                out[lo + j, sd, q] = st[q, sd * BLOCK + j]


@njit(cache=True, inline="always", error_model="numpy")
def init_coupled(st, C, x0, lo):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """A block's coupled plant: the drives' substep coefficients per lane, the other plant
    parameters and the body's start state (v, r) per set, from the rows ``C[lo:lo+BLOCK]``."""
    for j in range(BLOCK):
        row = C[lo + j]
        st[P_A, j] = row[mp.P_AL]
        st[P_B, j] = row[mp.P_BL]
        st[P_A, BLOCK + j] = row[mp.P_AR]
        st[P_B, BLOCK + j] = row[mp.P_BR]
        st[P_BD, j] = 0.0
        st[P_BD, BLOCK + j] = 0.0
        st[X_TMAX, j] = row[mp.P_TMAX]
        st[X_KAP, j] = row[mp.P_KAPPA]
        st[X_M, j] = row[mp.P_M]
        st[X_I, j] = row[mp.P_I]
        st[X_HALF, j] = row[mp.P_HALF]
        st[X_RS, j] = row[mp.P_RS]
        st[X_VEPS, j] = row[mp.P_VEPS]
        st[X_H, j] = row[mp.P_H]
        st[X_LAG, j] = row[mp.P_LAG]
        st[X_V, j] = x0[0]
        st[X_R, j] = x0[1]


@njit(cache=True, inline="always", error_model="numpy")
def coupled_step(st, nsub, k, body, rrow, omega_bound):  # type: ignore[no-untyped-def]  # pragma: no cover
    """The plant pass of step k (module docstring): every set's period of
    `trackan.model.plant.coupled_period` (the same arithmetic, substeps outer so that the set
    loop vectorises) from the applied commands in row ``P_U`` (``P_UP`` the previous ones),
    under the block's residuals (``body[rrow, :, k]``: d_L, d_R, R, Mz, then the inversion's
    rounding per state, added after the period); then divergence per pair, and the plant
    states of lanes that died reset. The controllers' own resets are the law's."""
    dl, dr, rb, mz = body[rrow, 0, k], body[rrow, 1, k], body[rrow, 2, k], body[rrow, 3, k]
    el, er, ev, eyaw = body[rrow, 4, k], body[rrow, 5, k], body[rrow, 6, k], body[rrow, 7, k]
    w, u, up = st[P_W], st[P_U], st[P_UP]
    a, b = st[P_A], st[P_B]
    vv, rr = st[X_V], st[X_R]
    tmax, kap, mass, inertia = st[X_TMAX], st[X_KAP], st[X_M], st[X_I]
    half, rs, veps, h, lag = st[X_HALF], st[X_RS], st[X_VEPS], st[X_H], st[X_LAG]
    start = k == 0
    for q in range(nsub):
        for j in range(BLOCK):
            f = min(max(lag[j] - q, 0.0), 1.0)
            ul = u[j]
            ur = u[BLOCK + j]
            upl = ul if start else up[j]
            upr = ur if start else up[BLOCK + j]
            wl, wr, v, r = mp.substep(w[j], w[BLOCK + j], vv[j], rr[j], ul - f * (ul - upl),
                                      ur - f * (ur - upr), dl, dr, rb, mz, a[j], b[j],
                                      a[BLOCK + j], b[BLOCK + j], tmax[j], kap[j], mass[j],
                                      inertia[j], half[j], rs[j], veps[j], h[j])
            w[j] = wl
            w[BLOCK + j] = wr
            vv[j] = v
            rr[j] = r
    oku, okc = st[X_OKU], st[X_OKC]
    for j in range(BLOCK):
        w[j] += el
        w[BLOCK + j] += er
        vv[j] += ev
        rr[j] += eyaw
    for j in range(BLOCK):
        jr = BLOCK + j
        ul_ok = oku[j] > 0.0
        ur_ok = oku[jr] > 0.0
        ok = (ul_ok & ur_ok & (okc[j] > 0.0) & (okc[jr] > 0.0) & (abs(w[j]) <= omega_bound)
              & (abs(w[jr]) <= omega_bound) & (abs(vv[j]) < math.inf) & (abs(rr[j]) < math.inf))
        still = mark(st, j, ul_ok, ok, k)
        mark(st, jr, ur_ok, ok, k)
        w[j] = w[j] if still else 0.0
        w[jr] = w[jr] if still else 0.0
        vv[j] = vv[j] if still else 0.0
        rr[j] = rr[j] if still else 0.0
        up[j] = u[j] if still else 0.0
        up[jr] = u[jr] if still else 0.0
