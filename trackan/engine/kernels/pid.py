"""The PID law (`trackan.control.pid`) for the driver loops of `_drive`, and its ``run``.

Backward-difference derivative (optionally low-passed), clamping anti-windup.
Traces: ω, u, e.
"""

from __future__ import annotations

from trackan._numba import njit
from trackan.control.pid import PIDGains
from trackan.engine.kernels import BLOCK
from trackan.engine.kernels import _common as cm
from trackan.engine.kernels._drive import no_side, no_trace, replay_coupled, replay_track

__all__ = ["prun", "prun_coupled", "run", "run_coupled"]

_F = PIDGains.column
_KP, _KI, _KD, _AW, _TAU = _F("kp"), _F("ki"), _F("kd"), _F("anti_windup"), _F("d_filter_tau")
_G = cm.R0
# states: integral, previous error, filtered derivative; the filter's α per set
_I, _EP, _DF, _AL = range(_G + len(PIDGains.KERNEL_FIELDS), _G + len(PIDGains.KERNEL_FIELDS) + 4)
_ROWS = _AL + 1


@njit(cache=True, inline="always", error_model="numpy")
def _init(st, G, lo, ns, ref, noise, quant, omega0, dt, u_max):  # type: ignore[no-untyped-def]  # pragma: no cover
    """The previous error is the first sample's; α from the filter's time constant."""
    for sd in range(ns):
        ep0 = -cm.first_error(ref, noise, quant, omega0, sd)
        for j in range(BLOCK):
            st[_EP, sd * BLOCK + j] = ep0
            st[_AL, sd * BLOCK + j] = G[lo + j, _TAU] / (G[lo + j, _TAU] + dt)
    return 0


@njit(cache=True, inline="always", error_model="numpy")
def _step(st, bc, ln, k, wj, wm, rk, drk, dt, u_max):  # type: ignore[no-untyped-def]  # pragma: no cover
    ep = rk - wm
    al = st[_AL, ln]
    df = al * st[_DF, ln] + (1.0 - al) * ((ep - st[_EP, ln]) / dt)
    integ = st[_I, ln]
    u_raw = st[_G + _KP, ln] * ep + st[_G + _KI, ln] * integ + st[_G + _KD, ln] * df
    clamp = (st[_G + _AW, ln] != 0.0) & (
        ((u_raw > u_max) & (ep > 0.0)) | ((u_raw < -u_max) & (ep < 0.0))
    )
    st[_I, ln] = integ if clamp else integ + dt * ep
    st[_DF, ln] = df
    st[_EP, ln] = ep
    return u_raw, u_max, False, True


@njit(cache=True, inline="always", error_model="numpy")
def _reset(st, ln, still):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    st[_I, ln] = st[_I, ln] if still else 0.0
    st[_DF, ln] = st[_DF, ln] if still else 0.0
    st[_EP, ln] = st[_EP, ln] if still else 0.0


@njit(cache=True, nogil=True, error_model="numpy")
def run(G, drive, plant, cfg, record, tr, out):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """PID over the gain sets in the rows of G (columns as PIDGains.KERNEL_FIELDS), on the
    one-track plant, block after block (`trackan.engine.kernels._drive`)."""
    replay_track(G, drive, plant, cfg, record, tr, out, _ROWS,
                 _init, no_side, _step, _reset, no_trace)


@njit(cache=True, nogil=True, error_model="numpy")
def run_coupled(G, drive, plant, cfg, record, tr, out):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """As `run`, on the coupled plant."""
    replay_coupled(G, drive, plant, cfg, record, tr, out, _ROWS,
                   _init, no_side, _step, _reset, no_trace)


@njit(cache=True, parallel=True, error_model="numpy")
def prun(G, drive, plant, cfg, record, tr, out):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """As `run`, the blocks in parallel."""
    replay_track(G, drive, plant, cfg, record, tr, out, _ROWS,
                 _init, no_side, _step, _reset, no_trace)


@njit(cache=True, parallel=True, error_model="numpy")
def prun_coupled(G, drive, plant, cfg, record, tr, out):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """As `run_coupled`, the blocks in parallel."""
    replay_coupled(G, drive, plant, cfg, record, tr, out, _ROWS,
                   _init, no_side, _step, _reset, no_trace)
