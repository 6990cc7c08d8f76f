"""The ArduPilot wheel-rate law (`trackan.control.ardupilot_wrc`) for the driver loops of
`_drive`, and its ``run``.

AC_PID's target, error and derivative filters, the integrator with IMAX and the limit flag,
FF + P + I + D in percent, the volts conversion, clipped at min(u_max, battery_v). Traces: ω,
u, e, then the terms ff_pct, p_pct, i_pct, d_pct [% of full throttle].
"""

from __future__ import annotations

import math

from trackan._numba import njit
from trackan.control.ardupilot_wrc import ArduPilotWRCGains
from trackan.engine.kernels import BLOCK
from trackan.engine.kernels import _common as cm
from trackan.engine.kernels._drive import (
    copy_trace,
    keep_or_zero,
    no_side,
    replay_coupled,
    replay_track,
)

__all__ = ["prun", "prun_coupled", "run", "run_coupled"]

_F = ArduPilotWRCGains.column
_FF, _KP, _KI, _IMAX, _KD = (_F("WRC_RATE_FF"), _F("WRC_RATE_P"), _F("WRC_RATE_I"),
                             _F("WRC_RATE_IMAX"), _F("WRC_RATE_D"))
_FT, _FE, _FD, _RMAX, _VB = (_F("WRC_RATE_FLTT"), _F("WRC_RATE_FLTE"), _F("WRC_RATE_FLTD"),
                             _F("WRC_RATE_MAX"), _F("battery_v"))
_G = cm.R0
# controller rows: target, error, derivative, integrator, limited (0/1), the three alphas,
# the command limit min(u_max, battery_v); trace rows: ff, p, i, d
(_T, _E, _D, _I, _LIM, _AT, _AE, _AD, _UL, _T_FF, _T_P, _T_I, _T_D) = range(
    _G + len(ArduPilotWRCGains.KERNEL_FIELDS), _G + len(ArduPilotWRCGains.KERNEL_FIELDS) + 13)
_ROWS = _T_D + 1


@njit(cache=True, inline="always", error_model="numpy")
def _alpha(dt: float, hz: float) -> float:  # pragma: no cover - compiled
    return dt / (dt + 1.0 / (2.0 * math.pi * hz)) if hz > 0.0 else 1.0


@njit(cache=True, inline="always", error_model="numpy")
def _init(st, G, lo, ns, ref, noise, quant, omega0, dt, u_max):  # type: ignore[no-untyped-def]  # pragma: no cover
    """The filters' α and the command limit per set; the states start at zero."""
    for sd in range(ns):
        for j in range(BLOCK):
            ln = sd * BLOCK + j
            st[_AT, ln] = _alpha(dt, G[lo + j, _FT])
            st[_AE, ln] = _alpha(dt, G[lo + j, _FE])
            st[_AD, ln] = _alpha(dt, G[lo + j, _FD])
            st[_UL, ln] = min(u_max, G[lo + j, _VB])
    return 0


@njit(cache=True, inline="always", error_model="numpy")
def _step(st, bc, ln, k, wj, wm, rk, drk, dt, u_max):  # type: ignore[no-untyped-def]  # pragma: no cover
    start = k == 0
    rm = st[_G + _RMAX, ln]
    des = cm.clip(rk, -rm, rm)
    t_old, e_old, d_old = st[_T, ln], st[_E, ln], st[_D, ln]
    t_new = t_old + st[_AT, ln] * (des - t_old)
    e_new = e_old + st[_AE, ln] * ((t_new - wm) - e_old)
    d_new = d_old + st[_AD, ln] * ((e_new - e_old) / dt - d_old)
    tk = des if start else t_new
    ek = des - wm if start else e_new
    dk = 0.0 if start else d_new
    i0 = st[_I, ln]
    free = (st[_LIM, ln] == 0.0) | ((i0 > 0.0) & (ek < 0.0)) | ((i0 < 0.0) & (ek > 0.0))
    im = st[_G + _IMAX, ln]
    ki = st[_G + _KI, ln]
    i_up = cm.clip(i0 + ek * ki * dt, -im, im) if free else i0
    ik = 0.0 if ki == 0.0 else i_up
    pk = ek * st[_G + _KP, ln]
    dterm = dk * st[_G + _KD, ln]
    ffk = tk * st[_G + _FF, ln]
    o = pk + ik + dterm + ffk
    ok = ((abs(tk) < math.inf) & (abs(ek) < math.inf) & (abs(dk) < math.inf)
          & (abs(ik) < math.inf))
    st[_T, ln] = tk
    st[_E, ln] = ek
    st[_D, ln] = dk
    st[_I, ln] = ik
    st[_LIM, ln] = 1.0 if ((o >= 100.0) | (o <= -100.0)) else 0.0
    st[_T_FF, ln] = ffk
    st[_T_P, ln] = pk
    st[_T_I, ln] = ik
    st[_T_D, ln] = dterm
    return o * (st[_G + _VB, ln] / 100.0), st[_UL, ln], False, ok


@njit(cache=True, inline="always", error_model="numpy")
def _reset(st, ln, still):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    keep_or_zero(st, ln, still, _T, _LIM + 1)  # target, error, derivative, integrator, limited


@njit(cache=True, inline="always", error_model="numpy")
def _trace(st, tr, sd, k, ln):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    copy_trace(st, tr, sd, k, ln, _T_FF)


@njit(cache=True, nogil=True, error_model="numpy")
def run(G, drive, plant, cfg, record, tr, out):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """The wheel-rate controller over the gain sets in the rows of G (columns as
    ArduPilotWRCGains.KERNEL_FIELDS), on the one-track plant, block after block
    (`trackan.engine.kernels._drive`)."""
    replay_track(G, drive, plant, cfg, record, tr, out, _ROWS,
                 _init, no_side, _step, _reset, _trace)


@njit(cache=True, nogil=True, error_model="numpy")
def run_coupled(G, drive, plant, cfg, record, tr, out):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """As `run`, on the coupled plant."""
    replay_coupled(G, drive, plant, cfg, record, tr, out, _ROWS,
                   _init, no_side, _step, _reset, _trace)


@njit(cache=True, parallel=True, error_model="numpy")
def prun(G, drive, plant, cfg, record, tr, out):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """As `run`, the blocks in parallel."""
    replay_track(G, drive, plant, cfg, record, tr, out, _ROWS,
                 _init, no_side, _step, _reset, _trace)


@njit(cache=True, parallel=True, error_model="numpy")
def prun_coupled(G, drive, plant, cfg, record, tr, out):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """As `run_coupled`, the blocks in parallel."""
    replay_coupled(G, drive, plant, cfg, record, tr, out, _ROWS,
                   _init, no_side, _step, _reset, _trace)
