"""The SMC law (`trackan.control.smc`) for the driver loops of `_drive`, and its ``run``.

Stateless: the sliding variable is the measured error, the switching term a sign or, with a
boundary layer φ > 0, its clipped ratio; the variant (feed-forward) is uniform over a block.
Traces: ω, u, e.
"""

from __future__ import annotations

from trackan._numba import njit
from trackan.control.smc import SMCGains
from trackan.engine.kernels import _common as cm
from trackan.engine.kernels._drive import no_reset, no_side, no_trace, replay_coupled, replay_track

__all__ = ["prun", "prun_coupled", "run", "run_coupled"]

_F = SMCGains.column
_K, _ETA, _VAR, _PHI, _M0, _N0 = (_F("k"), _F("eta"), _F("variant"), _F("boundary"), _F("m0"),
                                  _F("n0"))
_PAPER = float(SMCGains.VARIANTS.index("paper"))
_G = cm.R0
_ROWS = _G + len(SMCGains.KERNEL_FIELDS)


@njit(cache=True, inline="always", error_model="numpy")
def _init(st, G, lo, ns, ref, noise, quant, omega0, dt, u_max):  # type: ignore[no-untyped-def]  # pragma: no cover
    """No state; a block shares the variant (True: the paper's feed-forward)."""
    return G[lo, _VAR] == _PAPER


@njit(cache=True, inline="always", error_model="numpy")
def _step(st, paper, ln, k, wj, wm, rk, drk, dt, u_max):  # type: ignore[no-untyped-def]  # pragma: no cover
    s = wm - rk
    phi = st[_G + _PHI, ln]
    pos = phi > 0.0
    bl = cm.clip(s / (phi if pos else 1.0), -1.0, 1.0)
    sw = bl if pos else cm.sign(s)
    ff = rk if paper else st[_G + _N0, ln] * rk + st[_G + _M0, ln] * drk
    return ff - st[_G + _K, ln] * s - st[_G + _ETA, ln] * sw, u_max, False, True


@njit(cache=True, nogil=True, error_model="numpy")
def run(G, drive, plant, cfg, record, tr, out):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """SMC over the gain sets in the rows of G (columns as SMCGains.KERNEL_FIELDS), on the
    one-track plant, block after block (`trackan.engine.kernels._drive`)."""
    replay_track(G, drive, plant, cfg, record, tr, out, _ROWS,
                 _init, no_side, _step, no_reset, no_trace)


@njit(cache=True, nogil=True, error_model="numpy")
def run_coupled(G, drive, plant, cfg, record, tr, out):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """As `run`, on the coupled plant."""
    replay_coupled(G, drive, plant, cfg, record, tr, out, _ROWS,
                   _init, no_side, _step, no_reset, no_trace)


@njit(cache=True, parallel=True, error_model="numpy")
def prun(G, drive, plant, cfg, record, tr, out):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """As `run`, the blocks in parallel."""
    replay_track(G, drive, plant, cfg, record, tr, out, _ROWS,
                 _init, no_side, _step, no_reset, no_trace)


@njit(cache=True, parallel=True, error_model="numpy")
def prun_coupled(G, drive, plant, cfg, record, tr, out):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """As `run_coupled`, the blocks in parallel."""
    replay_coupled(G, drive, plant, cfg, record, tr, out, _ROWS,
                   _init, no_side, _step, no_reset, no_trace)
