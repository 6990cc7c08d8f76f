"""The load d(t) a replay applies to the plant: reconstructed from the log, or none.

Reconstruction inverts the drive model of CONTROLLERS.md §1 on the logged signals::

    d = S[u] − m·S'[ω] − n·S[ω]

where S and S' are one Savitzky–Golay filter and its derivative, applied alike to every term (the
filter is linear, so this estimates the smoothed load; filtering u too matters: the raw command
of a closed loop changes every period in ways the smoothed ω̇ cannot follow, and leaving it
unfiltered puts that high-frequency content into d — on the bundled bench sample it made the
load error five times larger). The filter is `scipy.signal.savgol_filter` (polynomial order
``SG_ORDER`` = 2, window ``SG_WINDOW_S`` = 0.11 s, i.e. 11 samples at 100 Hz, rounded to an odd
count of at least 5; ``mode="interp"`` fits the ends). The window trades noise for bandwidth: on
white speed noise of σ rad/s the estimate carries ``σ·sqrt((m·g_d)² + (n·g_s)²)`` of noise, with
the derivative gain ``g_d = sqrt(12/(N(N²−1)))/dt`` and the smoothing gain
``g_s = sqrt(3(3N²−7)/(4N(N²−4)))`` (the two terms are uncorrelated): 0.62·σ V for the nominal
plant at 100 Hz. Loads faster than about 1/window are smoothed.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import savgol_filter

from trackan.model.drive import DriveParams

__all__ = ["SG_ORDER", "SG_WINDOW_S", "reconstruct_load", "sg_window_samples"]

SG_ORDER = 2
SG_WINDOW_S = 0.11


def sg_window_samples(dt: float, window_s: float = SG_WINDOW_S, order: int = SG_ORDER) -> int:
    """Odd sample count of the Savitzky–Golay window for period ``dt`` [s]."""
    n = round(window_s / dt)
    n = max(n, order + 3)
    return n if n % 2 == 1 else n + 1


def reconstruct_load(
    omega: np.ndarray,
    u: np.ndarray,
    dt: float,
    plant: DriveParams,
    *,
    window_s: float = SG_WINDOW_S,
    order: int = SG_ORDER,
) -> np.ndarray:
    """The lumped load d [V] per sample from logged ω [rad/s] and u [V] (module docstring)."""
    omega = np.asarray(omega, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    if omega.shape != u.shape or omega.ndim != 1:
        raise ValueError(f"omega and u must be 1-D of equal length, got {omega.shape}, {u.shape}")
    n = sg_window_samples(dt, window_s, order)
    if omega.size < n:
        raise ValueError(
            f"the run has {omega.size} samples, fewer than the {n}-sample derivative window"
        )
    w = savgol_filter(omega, n, order, deriv=0, mode="interp")
    dw = savgol_filter(omega, n, order, deriv=1, delta=dt, mode="interp")
    us = savgol_filter(u, n, order, deriv=0, mode="interp")
    return np.asarray(us - plant.m * dw - plant.n * w, dtype=np.float64)
