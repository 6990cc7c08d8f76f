"""Tracking and chattering metrics (paper §4.3 eqs 37–38, Table 2; docs/controllers.md §6).

All functions are pure numpy on one side's arrays. The replay kernels accumulate the same
quantities in-loop; tests check them against these functions.

Definitions, over the samples in the window (``n`` samples, span ``T = n·dt``):

* ``rmse = sqrt(Σe²/n)``, ``maxe = max|e|`` [rad/s] (paper eqs 37–38), ``iae = Σ|e|·dt`` [rad];
* ``energy = Σu²·dt`` [V²·s] (∫u²dt);
* ``tv_rate = Σ|u[k]−u[k−1]| / T`` [V/s], over consecutive pairs inside the window;
* ``reversal_rate`` [1/s]: the number of sign reversals of Δu (a nonzero Δu whose sign differs
  from the previous nonzero Δu in the window) divided by T;
* ``hf_share`` [–]: the energy of u passed through a 2nd-order Butterworth high-pass at
  ``cutoff_hz`` (default 10 Hz; run causally from the first sample, started at steady state),
  divided by the energy of u about its window mean, capped at 1. A sine well above the cutoff
  gives ≈ 1, a slow signal ≈ 0, a u constant to round-off (energy about the mean below
  ``HF_FLOOR``·Σu², or below ``HF_TINY``) exactly 0;
* ``saturated_share`` [–]: share of samples with ``|u| >= u_max``.

Verdicts (`VerdictThresholds`): ``diverged`` when the replay blew up (|ω| beyond its bound or a
non-finite state); else ``chattering`` when ``hf_share > 0.1`` and ``reversal_rate > 0.1·fs``
(fs the replay rate: Δu reverses on more than one step in ten) — bang-bang at the limits counts
as chattering; else ``saturated`` when ``saturated_share > 0.5`` (pinned at the limit); else
``off-track`` when the RMSE exceeds a quarter of the reference's RMS over the window (a loop
that neither chatters nor saturates and still does not follow: an SMC 3.5 rad/s off a 3 rad/s
reference is not ``ok``); else ``ok``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import signal

from trackan.errors import ConfigError

__all__ = [
    "DEFAULT_THRESHOLDS",
    "HF_FLOOR",
    "HF_TINY",
    "METRIC_COLUMNS",
    "Metrics",
    "VerdictThresholds",
    "compute_metrics",
    "hf_share",
    "highpass_coeffs",
    "improvement",
    "maxe",
    "reversal_rate",
    "rmse",
    "tv_rate",
    "verdict",
    "verdicts",
    "window_slice",
]

#: Relative energy below which u counts as constant for `hf_share`.
HF_FLOOR = 1e-18
#: Absolute energy about the mean [V²·samples] below which u counts as constant: squares of
#: such u are subnormal floats, which carry too few digits for a share.
HF_TINY = 1e-280

METRIC_COLUMNS: tuple[str, ...] = (
    "rmse", "maxe", "iae", "energy", "tv_rate", "hf_share", "reversal_rate", "verdict",
    "diverged_at", "saturated_share",
)


@dataclass(frozen=True, slots=True)
class VerdictThresholds:
    """Thresholds of the verdicts (see module docstring)."""

    saturated_share: float = 0.5
    hf_share: float = 0.1
    reversal_share: float = 0.1  # reversal_rate / fs
    tracking: float = 0.25  # rmse / rms(ω_ref) above which a run is off-track


#: The thresholds the docs state.
DEFAULT_THRESHOLDS = VerdictThresholds()


@dataclass(frozen=True, slots=True)
class Metrics:
    """The metrics of one (controller, side) replay."""

    rmse: float
    maxe: float
    iae: float
    energy: float
    tv_rate: float
    hf_share: float
    reversal_rate: float
    verdict: str
    diverged_at: float | None
    saturated_share: float


def rmse(e: np.ndarray) -> float:
    """Root-mean-square error [unit of e] (paper eq 37)."""
    e = np.asarray(e, dtype=np.float64)
    return float(np.sqrt(np.mean(e * e))) if e.size else 0.0


def maxe(e: np.ndarray) -> float:
    """Maximum absolute error [unit of e] (paper eq 38)."""
    e = np.asarray(e, dtype=np.float64)
    return float(np.max(np.abs(e))) if e.size else 0.0


def tv_rate(u: np.ndarray, dt: float) -> float:
    """Total variation per second ``Σ|Δu| / (n·dt)`` [V/s]."""
    u = np.asarray(u, dtype=np.float64)
    return float(np.sum(np.abs(np.diff(u))) / (u.size * dt)) if u.size else 0.0


def reversal_rate(u: np.ndarray, dt: float) -> float:
    """Sign reversals of Δu per second [1/s] (zero steps are skipped)."""
    u = np.asarray(u, dtype=np.float64)
    if u.size < 3:
        return 0.0
    du = np.diff(u)
    sg = np.sign(du[du != 0.0])
    return float(np.count_nonzero(sg[1:] != sg[:-1]) / (u.size * dt))


def highpass_coeffs(
    dt: float, cutoff_hz: float = 10.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(b, a, zi_unit) of the 2nd-order Butterworth high-pass used by `hf_share`."""
    fs = 1.0 / dt
    if not 0.0 < cutoff_hz < fs / 2.0:
        raise ConfigError(
            f"hf cutoff {cutoff_hz} Hz must lie in (0, fs/2) = (0, {fs / 2:g}) Hz at dt = {dt:g} s"
        )
    b, a = signal.butter(2, cutoff_hz, btype="highpass", fs=fs)
    zi = signal.lfilter_zi(b, a)
    return np.asarray(b, np.float64), np.asarray(a, np.float64), np.asarray(zi, np.float64)


def hf_share(u_full: np.ndarray, dt: float, cutoff_hz: float = 10.0,
             sl: slice = slice(None)) -> float:
    """Share of u's energy above ``cutoff_hz`` over the samples ``sl`` (see module docstring)."""
    u_full = np.asarray(u_full, dtype=np.float64)
    if u_full.size == 0:
        return 0.0
    b, a, zi = highpass_coeffs(dt, cutoff_hz)
    y, _ = signal.lfilter(b, a, u_full, zi=zi * u_full[0])
    uw, yw = u_full[sl], y[sl]
    dev = uw - uw.mean() if uw.size else uw
    den = float(np.sum(dev * dev))
    if den <= HF_FLOOR * float(np.sum(uw * uw)) or den <= HF_TINY:
        return 0.0  # u constant to round-off: nothing above the cutoff
    return min(1.0, float(np.sum(yw * yw) / den))


def window_slice(t: np.ndarray, window: tuple[float, float] | None) -> slice:
    """Index slice of the samples with ``t0 <= t <= t1``."""
    if window is None:
        return slice(0, len(t))
    t0, t1 = window
    k0 = int(np.searchsorted(t, t0, side="left"))
    k1 = int(np.searchsorted(t, t1, side="right"))
    return slice(k0, max(k0, k1))


def verdicts(diverged: np.ndarray, saturated_share: np.ndarray, hf_share: np.ndarray,
             reversal_rate: np.ndarray, dt: float,
             thresholds: VerdictThresholds = DEFAULT_THRESHOLDS,
             rmse: np.ndarray | None = None, ref_rms: float = 0.0) -> np.ndarray:
    """`verdict` on arrays (one per gain set): the one verdict rule, as an object array.
    ``off-track`` needs ``rmse`` and the reference's RMS ``ref_rms`` (0: not judged)."""
    th = thresholds
    off = (np.zeros_like(np.asarray(diverged, dtype=bool)) if rmse is None or not ref_rms > 0
           else np.asarray(rmse) > th.tracking * ref_rms)
    out = np.where(
        diverged, "diverged",
        np.where((hf_share > th.hf_share) & (reversal_rate * dt > th.reversal_share),
                 "chattering",
                 np.where(saturated_share > th.saturated_share, "saturated",
                          np.where(off, "off-track", "ok"))),
    )
    return out.astype(object)


def verdict(
    *, diverged: bool, saturated_share: float, hf_share: float, reversal_rate: float, dt: float,
    thresholds: VerdictThresholds = DEFAULT_THRESHOLDS, rmse: float | None = None,
    ref_rms: float = 0.0,
) -> str:
    """``diverged`` > ``chattering`` > ``saturated`` > ``off-track`` > ``ok`` (see module
    docstring)."""
    return str(verdicts(np.asarray([diverged]), np.asarray([saturated_share]),
                        np.asarray([hf_share]), np.asarray([reversal_rate]), dt,
                        thresholds, None if rmse is None else np.asarray([rmse]),
                        ref_rms)[0])


def compute_metrics(
    t: np.ndarray,
    e: np.ndarray,
    u: np.ndarray,
    *,
    dt: float,
    u_max: float,
    window: tuple[float, float] | None = None,
    diverged_at: float | None = None,
    cutoff_hz: float = 10.0,
    thresholds: VerdictThresholds = DEFAULT_THRESHOLDS,
    ref: np.ndarray | None = None,
) -> Metrics:
    """All metrics of one side's trace (``t, e, u`` as long as the replay ran; ``ref``, the
    reference on the same samples, lets the verdict judge tracking: ``off-track``).

    If the window holds no sample that ran (the replay diverged before it), the metrics are
    taken over everything that ran instead, so they are never NaN.
    """
    t = np.asarray(t, dtype=np.float64)
    sl = window_slice(t, window)
    if sl.stop - sl.start == 0:
        sl = slice(0, len(t))
    ew = np.asarray(e, np.float64)[sl]
    uw = np.asarray(u, np.float64)[sl]
    sat = float(np.mean(np.abs(uw) >= u_max)) if uw.size else 0.0
    hf = hf_share(u, dt, cutoff_hz, sl)
    rr = reversal_rate(uw, dt)
    rw = None if ref is None else np.asarray(ref, np.float64)[sl]
    ref_rms = float(np.sqrt(np.mean(rw * rw))) if rw is not None and rw.size else 0.0
    return Metrics(
        rmse=rmse(ew),
        maxe=maxe(ew),
        iae=float(np.sum(np.abs(ew)) * dt),
        energy=float(np.sum(uw * uw) * dt),
        tv_rate=tv_rate(uw, dt),
        hf_share=hf,
        reversal_rate=rr,
        verdict=verdict(diverged=diverged_at is not None, saturated_share=sat, hf_share=hf,
                        reversal_rate=rr, dt=dt, thresholds=thresholds, rmse=rmse(ew),
                        ref_rms=ref_rms),
        diverged_at=diverged_at,
        saturated_share=sat,
    )


def improvement(baseline: float | pd.DataFrame | Mapping[str, float],
                proposed: float | pd.DataFrame | Mapping[str, float]) -> float | pd.DataFrame:
    """The paper's Table 2 improvement ``(baseline − proposed) / baseline`` (a fraction).

    Works on numbers, or on metrics DataFrames indexed alike (numeric columns only). A zero
    baseline gives 0 when the proposed value is 0 too and −inf otherwise.
    """
    if isinstance(baseline, pd.DataFrame) and isinstance(proposed, pd.DataFrame):
        num = baseline.select_dtypes("number")
        pro = proposed[num.columns].astype(np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            out = (num - pro) / num
        return out.where(~((num == 0) & (pro == 0)), 0.0)
    if isinstance(baseline, Mapping) and isinstance(proposed, Mapping):
        return pd.DataFrame([{k: improvement(float(baseline[k]), float(proposed[k]))
                              for k in baseline if k in proposed}])
    bb, pp = float(baseline), float(proposed)  # type: ignore[arg-type]
    if bb == 0.0:
        return 0.0 if pp == 0.0 else -np.inf
    return (bb - pp) / bb
