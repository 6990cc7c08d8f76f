"""Signals derived from other sources on import: servo PWM × battery voltage → drive voltage
(`pwm_volts`), latitude/longitude → east/north of the first fix (`local_xy`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from trackan.io.mapping import SignalSpec

__all__ = ["local_xy", "pwm_volts"]

_EARTH_R = 6378137.0  # WGS-84 equatorial radius [m]
_PWM_VALID = (500.0, 2500.0)  # µs; 0 means "output off", beyond is not a servo pulse


def local_xy(lat: np.ndarray, lon: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """East, north [m] of (lat, lon) [deg] from the first point (equirectangular: metres-
    accurate over a field of a few km)."""
    lat0, lon0 = np.radians(lat[0]), np.radians(lon[0])
    east = _EARTH_R * np.cos(lat0) * (np.radians(lon) - lon0)
    north = _EARTH_R * (np.radians(lat) - lat0)
    return east, north


def pwm_volts(sig: str, spec: SignalSpec, tt: np.ndarray, pwm: np.ndarray, tw: Any, vw: Any,
               derived: list[str], warnings: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Servo PWM → throttle in [-1, 1] (piecewise about trim) → × battery voltage."""
    lo, mid, hi = spec.pwm or (1100.0, 1500.0, 1900.0)
    ok = (pwm >= _PWM_VALID[0]) & (pwm <= _PWM_VALID[1])
    if not ok.all():
        warnings.append(f"{sig}: {int((~ok).sum())} of {ok.size} PWM sample(s) of "
                        f"{spec.source} outside {_PWM_VALID[0]:g}–{_PWM_VALID[1]:g} µs (output "
                        "off) were dropped")
        tt, pwm = tt[ok], pwm[ok]
    p = np.clip(pwm, lo, hi)
    up = (p - mid) / (hi - mid) if hi > mid else np.zeros_like(p)
    down = (p - mid) / (mid - lo) if mid > lo else np.zeros_like(p)
    thr = np.where(p >= mid, up, down)
    if spec.reversed:
        thr = -thr
    volts = np.interp(tt, np.asarray(tw, dtype=np.float64),
                      np.asarray(vw, dtype=np.float64)) * spec.with_scale
    derived.append(f"{sig} = throttle from {spec.source} (PWM {lo:g}/{mid:g}/{hi:g}"
                   f"{', reversed' if spec.reversed else ''}) × battery {spec.with_}")
    return tt, thr * volts
