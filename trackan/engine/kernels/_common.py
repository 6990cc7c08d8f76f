"""What every replay kernel shares: the lane layout, accumulators, the sensor, the plant step.

A kernel runs the gain sets in the rows of ``G`` on one run, `BLOCK` sets per ``prange`` task,
time in the outer loop. Both sides of a set run together: a block's state is one local matrix
``st`` whose columns are *lanes*, ``sd·BLOCK + j`` for side ``sd`` and set ``j`` (so the plant
can couple the two tracks of a set), and whose rows are the accumulators, the plant state and
the controller's own state. One base pointer and constant strides let LLVM vectorise the loops
over a side's lanes; conditions are selects (``x if c else y`` on booleans combined with ``&``
and ``|``, never ``and``/``or``, which become branches); a lane that diverged keeps stepping on
a harmless reset state and stops accumulating (see ../shared/design/PERFORMANCE.md).

Accumulator rows (copied to ``out[set, side, :]``): sample count, Σe², max|e|, Σ|e|, Σu², Σ|Δu|,
reversals, Σy² (high-passed u), Σ(u−c), Σ(u−c)² (c = first in-window u), saturated count,
projection-active count (AITSM), divergence sample (−1 = none).

The plant of a lane (`drive_next`): the drive's exact ZOH step
``ω[k+1] = a·ω[k] + b·(u[k] − r[k]) − bd·(u[k] − u[k−1])`` (``bd`` the share of the period's
input that still comes from the previous command, for a motor lag; 0 in the plain drive) with
``r`` the residual load of the lane's side at k; a block shares its residual row, so that is one
load per side and step (a per-lane gather costs a quarter of the speed). The kernels step it in
the same loop as the law, accumulators and divergence check: separate passes over the lanes
cost 8 % (measured), and the state of one block (`LANES` × ~70 rows) stays in L1.
"""

from __future__ import annotations

import math

from trackan._numba import njit

BLOCK = 32
#: lanes of a block's state matrix: both sides' slots, always (a compile-time width keeps the
#: row strides constant, so LLVM needs no runtime alias checks between rows)
LANES = 2 * BLOCK

(ACC_N, ACC_SE2, ACC_MAXE, ACC_SAE, ACC_SU2, ACC_TV, ACC_REV, ACC_HF, ACC_S1, ACC_S2, ACC_SAT,
 ACC_PROJ, ACC_DIV) = range(13)
N_ACC = 13
# helper rows: alive mask; HP filter z1, z2; previous u; sign of last nonzero Δu; shift c
H_ALIVE, H_Z1, H_Z2, H_UPREV, H_LASTSG, H_C = range(13, 19)
# plant rows: ω, applied u, previous applied u, a, b, bd
P_W, P_U, P_UP, P_A, P_B, P_BD = range(19, 25)
#: first controller-specific row
R0 = 25

#: Per-row plant parameters (columns of ``PlantInputs.P``).
PLANT_FIELDS: tuple[str, ...] = ("a_left", "b_left", "bd_left", "a_right", "b_right",
                                 "bd_right")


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
