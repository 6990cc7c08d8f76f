"""Numba replay kernels: time in the outer loop, a block of gain sets in the inner loop.

Each kernel runs the gain sets in the rows of ``G`` for one controller on one side (one
reference, one load, one noise realisation shared by every set), `BLOCK` sets per `prange` task.
``G`` comes arranged by the caller (``engine._arrange``): its row count is a multiple of `BLOCK`
and every block shares its exponent modes and variant, so those are loop-invariant scalars.
Traces are written for the first ``tr.shape[0]`` rows only (the rest is padding).

Why the code looks the way it does (see ../shared/design/PERFORMANCE.md): the inner loop over
the sets of a block is auto-vectorised by LLVM only when it has no data-dependent branch and few
distinct arrays. So all per-set state, gains and accumulators of a block live in one local matrix
``st`` of fixed width `BLOCK` (one base pointer, constant strides: no runtime alias checks);
conditions are selects (``x if c else y`` on booleans combined with ``&``/``|``, never
``and``/``or``, which become branches); divergence is a float mask — a set that diverged keeps
stepping on a reset, harmless state and stops accumulating. ``error_model="numpy"`` drops the
ZeroDivisionError branch numba puts on every float division (none here can divide by zero:
dt > 0, λ̂(0) >= λ_min > 0, the boundary layer divides only when φ > 0). The general fractional
power is computed in its own tight scalar pass (libm exp/log calls cannot be vectorised).

The step is the one of `_reference.py` (see its docstring), which the tests compare against on
random gains, references and loads.

Accumulator rows ``st[ACC_*]`` (copied to ``out`` columns): sample count, Σe², max|e|, Σ|e|,
Σu², Σ|Δu|, reversals, Σy² (high-passed u), Σ(u−c), Σ(u−c)² (c = first in-window u), saturated
count, projection-active count (AITSM), divergence sample (−1 = none).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

__all__ = ["BLOCK", "N_ACC", "aitsm_kernel", "pid_kernel", "smc_kernel"]

#: Gain sets per prange task (their state stays in L1).
BLOCK = 64

(ACC_N, ACC_SE2, ACC_MAXE, ACC_SAE, ACC_SU2, ACC_TV, ACC_REV, ACC_HF, ACC_S1, ACC_S2, ACC_SAT,
 ACC_PROJ, ACC_DIV) = range(13)
N_ACC = 13
# helper rows: alive mask; HP filter z1, z2; previous u; sign of last nonzero Δu; shift c
H_ALIVE, H_Z1, H_Z2, H_UPREV, H_LASTSG, H_C = range(13, 19)
_R0 = 19  # first controller-specific row


@njit(cache=True, inline="always", error_model="numpy")
def _mode(mu):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    if mu == 1.0:
        return 1
    if mu == 2.0:
        return 2
    if mu == 0.5:
        return 3
    if mu == 0.25:
        return 4
    if mu == 2.5:
        return 5
    if mu == 1.5:
        return 6
    if mu == 0.75:
        return 7
    if mu == 3.0:
        return 8
    return 0


@njit(cache=True, inline="always", error_model="numpy")
def _pw(x, mu, mode):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """x**mu for x >= 0 by mode (same formulas as `_pow.pow_ref`); mode is block-invariant."""
    if mode == 1:
        return x
    if mode == 2:
        return x * x
    if mode == 3:
        return math.sqrt(x)
    if mode == 4:
        return math.sqrt(math.sqrt(x))
    if mode == 5:
        return x * x * math.sqrt(x)
    if mode == 6:
        return x * math.sqrt(x)
    if mode == 7:
        return math.sqrt(x) * math.sqrt(math.sqrt(x))
    if mode == 8:
        return x * x * x
    r = math.exp(mu * math.log(x))
    return r if x > 0.0 else 0.0


@njit(cache=True, inline="always", error_model="numpy")
def _pw_cheap(x, mode, pre):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """The cheap forms of `_pw` (no libm call, so the loop vectorises); mode 0 returns ``pre``,
    the general power computed in a separate pass."""
    if mode == 1:
        return x
    if mode == 2:
        return x * x
    if mode == 3:
        return math.sqrt(x)
    if mode == 4:
        return math.sqrt(math.sqrt(x))
    if mode == 5:
        return x * x * math.sqrt(x)
    if mode == 6:
        return x * math.sqrt(x)
    if mode == 7:
        return math.sqrt(x) * math.sqrt(math.sqrt(x))
    if mode == 8:
        return x * x * x
    return pre


@njit(cache=True, inline="always", error_model="numpy")
def _sign(x):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    return (1.0 if x > 0.0 else 0.0) - (1.0 if x < 0.0 else 0.0)


@njit(cache=True, inline="always", error_model="numpy")
def _clip(x, lo, hi):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    y = lo if x < lo else x
    return hi if y > hi else y


@njit(cache=True, inline="always", error_model="numpy")
def _init_common(st):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    for j in range(BLOCK):
        st[H_ALIVE, j] = 1.0
        st[ACC_DIV, j] = -1.0


@njit(cache=True, inline="always", error_model="numpy")
def _acc_step(st, j, k, inwin, first, valid, e, u, u_max, hb, ha, hzi):  # type: ignore[no-untyped-def]  # pragma: no cover
    """Accumulate sample k of set j; ``valid``: the set is alive and its command finite."""
    z1 = hzi[0] * u if k == 0 else st[H_Z1, j]
    z2 = hzi[1] * u if k == 0 else st[H_Z2, j]
    y = hb[0] * u + z1
    st[H_Z1, j] = hb[1] * u - ha[1] * y + z2
    st[H_Z2, j] = hb[2] * u - ha[2] * y
    on = inwin & valid
    ae = abs(e)
    st[ACC_N, j] += 1.0 if on else 0.0
    st[ACC_SE2, j] += e * e if on else 0.0
    m = st[ACC_MAXE, j]
    st[ACC_MAXE, j] = ae if (on & (ae > m)) else m
    st[ACC_SAE, j] += ae if on else 0.0
    st[ACC_SU2, j] += u * u if on else 0.0
    st[ACC_HF, j] += y * y if on else 0.0
    st[ACC_SAT, j] += 1.0 if (on & (abs(u) >= u_max)) else 0.0
    c = u if first else st[H_C, j]
    st[H_C, j] = c
    pair = on & (not first)
    du = u - st[H_UPREV, j]
    st[ACC_TV, j] += abs(du) if pair else 0.0
    sg = _sign(du)
    last = st[H_LASTSG, j]
    st[ACC_REV, j] += 1.0 if (pair & (sg * last < 0.0)) else 0.0
    st[H_LASTSG, j] = sg if (pair & (sg != 0.0)) else last
    dc = u - c
    st[ACC_S1, j] += dc if on else 0.0
    st[ACC_S2, j] += dc * dc if on else 0.0
    st[H_UPREV, j] = u


@njit(cache=True, inline="always", error_model="numpy")
def _mark(st, j, ok_u, ok_state, k):  # type: ignore[no-untyped-def]  # pragma: no cover
    """Record the first divergence of set j: at k if its command was not finite, at k+1 if its
    state went bad after step k. Returns whether the set is still alive after step k."""
    live = st[H_ALIVE, j] > 0.0
    d = st[ACC_DIV, j]
    d = float(k) if (live & (not ok_u)) else d
    d = float(k + 1) if (live & ok_u & (not ok_state)) else d
    st[ACC_DIV, j] = d
    still = live & ok_u & ok_state
    st[H_ALIVE, j] = 1.0 if still else 0.0
    return still


@njit(cache=True, inline="always", error_model="numpy")
def _store_out(st, out, lo):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    for j in range(BLOCK):
        for q in range(N_ACC):
            out[lo + j, q] = st[q, j]


# AITSM rows: gains (G columns 0..17), states, per-step temporaries
_A_G = _R0
_A_W, _A_EI, _A_LAM, _A_D0, _A_D1 = range(_R0 + 18, _R0 + 23)
(_T_AE, _T_AS, _T_P1, _T_P2, _T_P3, _T_W, _T_U, _T_S, _T_LAM, _T_D0,
 _T_D1) = range(_R0 + 23, _R0 + 34)
_A_ROWS = _R0 + 34


@njit(cache=True, parallel=True, error_model="numpy")
def aitsm_kernel(G, ref, dref, dist, noise, a, b, dt, u_max, omega0, omega_bound, k0, k1,  # type: ignore[no-untyped-def]
                 hb, ha, hzi, record, tr, out):  # pragma: no cover - compiled
    """AITSM over the gain sets in the rows of G (columns as AITSMGains.NUMERIC).

    Each time step makes passes over the block: (1) |e| and |s| (vectorised); (2) the general
    powers ``exp(μ·log x)`` in a tight scalar loop, only for exponents without a cheap form;
    (3) the law, adaptation, plant and accumulators (vectorised); (4) traces when ``record``.
    tr: (S, 7, N) traces omega, u, e, s, lambda_hat, d0_hat, d1_hat. out: (S, N_ACC).
    """
    N = ref.shape[0]
    for blk in prange(G.shape[0] // BLOCK):
        lo = blk * BLOCK
        st = np.zeros((_A_ROWS, BLOCK))
        _init_common(st)
        for j in range(BLOCK):
            for q in range(18):
                st[_A_G + q, j] = G[lo + j, q]
            st[_A_W, j] = omega0
            st[_A_LAM, j] = G[lo + j, 2]
            st[_A_EI, j] = -(omega0 + noise[0] - ref[0]) / G[lo + j, 2]
        mu1 = G[lo, 6]
        mu2 = G[lo, 7]
        mu3 = G[lo, 8]
        m1 = _mode(mu1)
        m2 = _mode(mu2)
        m3 = _mode(mu3)
        corrected = G[lo, 18] == 0.0
        gk1 = st[_A_G + 0]
        gk2 = st[_A_G + 1]
        geta0 = st[_A_G + 3]
        geta1 = st[_A_G + 4]
        geta2 = st[_A_G + 5]
        gxi1 = st[_A_G + 9]
        gxi2 = st[_A_G + 10]
        geps1 = st[_A_G + 11]
        geps2 = st[_A_G + 12]
        gm0 = st[_A_G + 13]
        gn0 = st[_A_G + 14]
        glmin = st[_A_G + 15]
        glmax = st[_A_G + 16]
        gdmax = st[_A_G + 17]
        w = st[_A_W]
        ei = st[_A_EI]
        lam = st[_A_LAM]
        d0 = st[_A_D0]
        d1 = st[_A_D1]
        tae = st[_T_AE]
        tas = st[_T_AS]
        tp2 = st[_T_P2]
        tp3 = st[_T_P3]
        tp1 = st[_T_P1]
        for k in range(N):
            rk = ref[k]
            drk = dref[k]
            dk = dist[k]
            nk = noise[k]
            inwin = (k >= k0) & (k < k1)
            first = k == k0
            for j in range(BLOCK):
                e = w[j] + nk - rk
                tae[j] = abs(e)
                tas[j] = abs(e + lam[j] * ei[j])
            # general powers: per-set exponents (a block shares modes, not values)
            if m1 == 0:
                for j in range(BLOCK):
                    tp1[j] = _pw(tae[j], st[_A_G + 6, j], 0)
            if m2 == 0:
                for j in range(BLOCK):
                    tp2[j] = _pw(tae[j], st[_A_G + 7, j], 0)
            if m3 == 0:
                for j in range(BLOCK):
                    tp3[j] = _pw(tas[j], st[_A_G + 8, j], 0)
            for j in range(BLOCK):
                wj = w[j]
                wm = wj + nk
                e = wm - rk
                ae = tae[j]
                sg = _sign(e)
                p1 = _pw_cheap(ae, m1, tp1[j])
                p2 = _pw_cheap(ae, m2, tp2[j])
                eid = (gk1[j] * p1 + gk2[j] * p2) * sg
                lj = lam[j]
                eij = ei[j]
                s = e + lj * eij
                a_s = tas[j]
                ss = _sign(s)
                p3 = _pw_cheap(a_s, m3, tp3[j])
                rs = gxi1[j] * s + gxi2[j] * p3 * ss
                awm = abs(wm)
                d0j = d0[j]
                d1j = d1[j]
                dh = d0j + d1j * awm
                m0 = gm0[j]
                uc = gn0[j] * wm + m0 * (drk - lj * eid - dh * ss - rs)
                up = gn0[j] * wm + m0 * rk - m0 * lj * eid + dh * sg - rs
                u_raw = uc if corrected else up
                ok_u = abs(u_raw) < math.inf
                u = _clip(u_raw, -u_max, u_max) if ok_u else 0.0
                valid = (st[H_ALIVE, j] > 0.0) & ok_u
                _acc_step(st, j, k, inwin, first, valid, wj - rk, u, u_max, hb, ha, hzi)
                # dead zones and projections as selects
                z1 = a_s if a_s >= geps1[j] else 0.0
                nd0 = d0j + dt * geta0[j] * z1
                nd1 = d1j + dt * geta1[j] * z1 * awm
                z2 = s if a_s >= geps2[j] else 0.0
                nl = lj - dt * geta2[j] * eij * z2
                nei = eij + dt * eid
                cl = _clip(nl, glmin[j], glmax[j])
                c0 = _clip(nd0, 0.0, gdmax[j])
                c1 = _clip(nd1, 0.0, gdmax[j])
                proj = (cl != nl) | (c0 != nd0) | (c1 != nd1)
                st[ACC_PROJ, j] += 1.0 if (inwin & valid & proj) else 0.0
                wn = a * wj + b * (u - dk)
                ok_state = (abs(wn) <= omega_bound) & (abs(nei) < math.inf)
                still = _mark(st, j, ok_u, ok_state, k)
                lam[j] = cl if still else glmin[j]
                d0[j] = c0 if still else 0.0
                d1[j] = c1 if still else 0.0
                ei[j] = nei if still else 0.0
                w[j] = wn if still else 0.0
                st[_T_U, j] = u
                st[_T_S, j] = s
                st[_T_LAM, j] = lj
                st[_T_D0, j] = d0j
                st[_T_D1, j] = d1j
                st[_T_W, j] = wj
            if record:
                for j in range(min(BLOCK, tr.shape[0] - lo)):
                    tr[lo + j, 0, k] = st[_T_W, j]
                    tr[lo + j, 1, k] = st[_T_U, j]
                    tr[lo + j, 2, k] = st[_T_W, j] - rk
                    tr[lo + j, 1, k] = st[_T_U, j]
                    tr[lo + j, 3, k] = st[_T_S, j]
                    tr[lo + j, 4, k] = st[_T_LAM, j]
                    tr[lo + j, 5, k] = st[_T_D0, j]
                    tr[lo + j, 6, k] = st[_T_D1, j]
        _store_out(st, out, lo)


_S_K, _S_ETA, _S_VAR, _S_PHI, _S_W, _S_TW, _S_TU = range(_R0, _R0 + 7)
_S_ROWS = _R0 + 7


@njit(cache=True, parallel=True, error_model="numpy")
def smc_kernel(G, ref, dref, dist, noise, a, b, dt, u_max, omega0, omega_bound, k0, k1,  # type: ignore[no-untyped-def]
               hb, ha, hzi, ff_m0, ff_n0, record, tr, out):  # pragma: no cover - compiled
    """SMC over the gain sets in the rows of G (k, eta, variant, boundary).

    ``ff_m0, ff_n0``: the nominal model of the ``"model"`` feed-forward. The variant is uniform
    over a block. tr: (S, 3, N) traces omega, u, e when ``record``.
    """
    N = ref.shape[0]
    for blk in prange(G.shape[0] // BLOCK):
        lo = blk * BLOCK
        st = np.zeros((_S_ROWS, BLOCK))
        _init_common(st)
        for j in range(BLOCK):
            for q in range(4):
                st[_S_K + q, j] = G[lo + j, q]
            st[_S_W, j] = omega0
        paper = G[lo, 2] == 0.0
        gk = st[_S_K]
        geta = st[_S_ETA]
        gphi = st[_S_PHI]
        w = st[_S_W]
        for k in range(N):
            rk = ref[k]
            drk = dref[k]
            dk = dist[k]
            nk = noise[k]
            inwin = (k >= k0) & (k < k1)
            first = k == k0
            ff = rk if paper else ff_n0 * rk + ff_m0 * drk
            for j in range(BLOCK):
                wj = w[j]
                wm = wj + nk
                s = wm - rk
                phi = gphi[j]
                pos = phi > 0.0
                bl = _clip(s / (phi if pos else 1.0), -1.0, 1.0)
                sw = bl if pos else _sign(s)
                u_raw = ff - gk[j] * s - geta[j] * sw
                ok_u = abs(u_raw) < math.inf
                u = _clip(u_raw, -u_max, u_max) if ok_u else 0.0
                valid = (st[H_ALIVE, j] > 0.0) & ok_u
                _acc_step(st, j, k, inwin, first, valid, wj - rk, u, u_max, hb, ha, hzi)
                wn = a * wj + b * (u - dk)
                still = _mark(st, j, ok_u, abs(wn) <= omega_bound, k)
                w[j] = wn if still else 0.0
                st[_S_TW, j] = wj
                st[_S_TU, j] = u
            if record:
                for j in range(min(BLOCK, tr.shape[0] - lo)):
                    tr[lo + j, 0, k] = st[_S_TW, j]
                    tr[lo + j, 1, k] = st[_S_TU, j]
                    tr[lo + j, 2, k] = st[_S_TW, j] - rk
        _store_out(st, out, lo)


_P_KP, _P_KI, _P_KD, _P_AW, _P_TAU, _P_W, _P_I, _P_EP, _P_DF, _P_AL, _P_TW, _P_TU = range(
    _R0, _R0 + 12
)
_P_ROWS = _R0 + 12


@njit(cache=True, parallel=True, error_model="numpy")
def pid_kernel(G, ref, dref, dist, noise, a, b, dt, u_max, omega0, omega_bound, k0, k1,  # type: ignore[no-untyped-def]
               hb, ha, hzi, record, tr, out):  # pragma: no cover - compiled
    """PID over the gain sets in the rows of G (kp, ki, kd, anti_windup, d_filter_tau).

    tr: (S, 3, N) traces omega, u, e when ``record``.
    """
    N = ref.shape[0]
    for blk in prange(G.shape[0] // BLOCK):
        lo = blk * BLOCK
        st = np.zeros((_P_ROWS, BLOCK))
        _init_common(st)
        for j in range(BLOCK):
            for q in range(5):
                st[_P_KP + q, j] = G[lo + j, q]
            st[_P_W, j] = omega0
            st[_P_EP, j] = ref[0] - (omega0 + noise[0])
            st[_P_AL, j] = G[lo + j, 4] / (G[lo + j, 4] + dt)
        gkp = st[_P_KP]
        gki = st[_P_KI]
        gkd = st[_P_KD]
        gaw = st[_P_AW]
        w = st[_P_W]
        integ = st[_P_I]
        eprev = st[_P_EP]
        dfilt = st[_P_DF]
        alpha = st[_P_AL]
        for k in range(N):
            rk = ref[k]
            dk = dist[k]
            nk = noise[k]
            inwin = (k >= k0) & (k < k1)
            first = k == k0
            for j in range(BLOCK):
                wj = w[j]
                wm = wj + nk
                ep = rk - wm
                al = alpha[j]
                df = al * dfilt[j] + (1.0 - al) * ((ep - eprev[j]) / dt)
                u_raw = gkp[j] * ep + gki[j] * integ[j] + gkd[j] * df
                ok_u = abs(u_raw) < math.inf
                u = _clip(u_raw, -u_max, u_max) if ok_u else 0.0
                valid = (st[H_ALIVE, j] > 0.0) & ok_u
                _acc_step(st, j, k, inwin, first, valid, wj - rk, u, u_max, hb, ha, hzi)
                clamp = (gaw[j] != 0.0) & (
                    ((u_raw > u_max) & (ep > 0.0)) | ((u_raw < -u_max) & (ep < 0.0))
                )
                ni = integ[j] if clamp else integ[j] + dt * ep
                wn = a * wj + b * (u - dk)
                still = _mark(st, j, ok_u, abs(wn) <= omega_bound, k)
                integ[j] = ni if still else 0.0
                dfilt[j] = df if still else 0.0
                eprev[j] = ep if still else 0.0
                w[j] = wn if still else 0.0
                st[_P_TW, j] = wj
                st[_P_TU, j] = u
            if record:
                for j in range(min(BLOCK, tr.shape[0] - lo)):
                    tr[lo + j, 0, k] = st[_P_TW, j]
                    tr[lo + j, 1, k] = st[_P_TU, j]
                    tr[lo + j, 2, k] = st[_P_TW, j] - rk
        _store_out(st, out, lo)
