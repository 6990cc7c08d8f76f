"""Multi-rate sources onto one uniform control clock.

Every source keeps its own timestamps. The clock runs at ``rate_hz`` over the span that every
mapped signal covers (the import report says what was trimmed). Continuous signals are
interpolated linearly; commands (references, voltages) are held (zero-order hold). A source
interval longer than ``gap_periods`` control periods (and three of the source's own median
intervals) is a gap: the clock samples inside it are NaN and the gap is recorded, never
interpolated across silently. Non-finite samples are dropped and counted; samples whose time
goes backwards or repeats are put in order (repeats keep the last value) and counted; a source
whose clock jumps by more than an hour (a corrupted or reset timestamp) keeps its longest
continuous stretch, and the warning says how many samples were dropped. Values beyond any
physical meaning (`ABSURD`: e.g. |ω| > 1e4 rad/s, |u| > 1e4 V; positions 1e8 m, so UTM
coordinates pass) are dropped and counted like non-finite ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from trackan.run import ABSURD, ABSURD_DEFAULT

__all__ = ["GAP_PERIODS", "Aligned", "Series", "align"]

#: A source interval longer than this many control periods is a gap.
GAP_PERIODS = 5
#: A time step longer than this (and than 1000 median steps) is a clock jump, not a gap.
JUMP_S = 3600.0
#: The most control-clock samples one import makes (10 days at 100 Hz).
MAX_SAMPLES = 86_400_000
#: Default memory budget of the aligned frame [B] (`trackan.io._limits.MAX_MEMORY`).
MAX_BYTES = 1 << 30


@dataclass
class Series:
    """One canonical signal as read: absolute time [s], values, and how to resample."""

    t: np.ndarray
    v: np.ndarray
    kind: str = "continuous"


@dataclass
class Aligned:
    """The aligned frame (index t from 0) and what was done."""

    frame: pd.DataFrame
    t0: float
    gaps: list[tuple[str, float, float]]
    warnings: list[str]


def _clean_time(name: str, t: np.ndarray, warnings: list[str],
                medians: dict[int, float] | None = None) -> np.ndarray | None:
    """Indices into ``t`` that keep finite, increasing, unique times of the longest stretch
    without a clock jump (module docstring), or None when ``t`` is already clean; warnings
    say what was done. ``medians``: where the median step of a clean ``t`` is kept (by id)."""
    if t.size > 1 and np.isfinite(t[0]) and np.isfinite(t[-1]):
        steps = np.diff(t)
        if steps.size and steps.min() > 0:
            med = float(np.median(steps))
            if steps.max() <= max(1e3 * med, JUMP_S):
                if medians is not None:
                    medians[id(t)] = med
                return None  # the common case: nothing to repair
    idx = np.flatnonzero(np.isfinite(t))
    if idx.size < t.size:
        warnings.append(f"{name}: dropped {t.size - idx.size} sample(s) with non-finite time")
    tt = t[idx]
    if tt.size > 1:
        steps = np.diff(tt)
        back = int(np.count_nonzero(steps < 0))
        if back:
            warnings.append(f"{name}: {back} sample(s) with time going backwards, put in order")
            order = np.argsort(tt, kind="stable")
            idx, tt = idx[order], tt[order]
            steps = np.diff(tt)
        pos = steps[steps > 0]
        med = float(np.median(pos)) if pos.size else 0.0
        jumps = np.flatnonzero(steps > max(1e3 * med, JUMP_S))
        big = steps > max(1e3 * med, 10.0)
        lost = float(steps[big].sum()) if big.any() else 0.0
        if not jumps.size and lost > max(JUMP_S, 10.0 * (float(tt[-1] - tt[0]) - lost)):
            # many jumps each under JUMP_S: together they are the clock, not the data
            jumps = np.flatnonzero(big)
        if jumps.size:
            # corrupted or reset clocks: keep the longest stretch without a jump
            edges = np.concatenate([[0], jumps + 1, [tt.size]])
            k = int(np.argmax(np.diff(edges)))
            lo, hi = int(edges[k]), int(edges[k + 1])
            warnings.append(f"{name}: {jumps.size} time jump(s) of more than "
                            f"{min(JUMP_S, float(steps[jumps].min())):.4g} s (together "
                            f"{float(steps[jumps].sum()):.4g} s); kept the longest continuous "
                            f"stretch ({hi - lo} of {tt.size} samples)")
            idx, tt = idx[lo:hi], tt[lo:hi]
            steps = np.diff(tt)
        rep = np.flatnonzero(steps == 0)
        if rep.size:
            warnings.append(f"{name}: {rep.size} repeated timestamp(s), kept the last value")
            keep = np.ones(tt.size, dtype=bool)
            keep[rep] = False
            idx = idx[keep]
    return idx




def _clean(name: str, s: Series, idx: np.ndarray | None, warnings: list[str]) -> Series:
    t = np.asarray(s.t, dtype=np.float64)
    v = np.asarray(s.v, dtype=np.float64)
    if idx is not None:
        t, v = t[idx], v[idx]
    limit = ABSURD.get(name, ABSURD_DEFAULT)
    with np.errstate(invalid="ignore"):
        keep = np.abs(v) <= limit  # one pass: False for NaN, ±inf and absurd values alike
    if not keep.all():
        nonfinite = ~np.isfinite(v)
        n_nf = int(nonfinite.sum())
        n_abs = int((~keep).sum()) - n_nf
        if n_nf:
            warnings.append(f"{name}: dropped {n_nf} non-finite sample(s)")
        if n_abs:
            example = v[~keep & ~nonfinite][0]
            warnings.append(f"{name}: dropped {n_abs} absurd sample(s) (|value| > {limit:g}, "
                            f"e.g. {example:.3g})")
        t, v = t[keep], v[keep]
    return Series(t, v, s.kind)


def align(series: dict[str, Series], rate_hz: float, gap_periods: int = GAP_PERIODS,
          max_bytes: int = MAX_BYTES) -> Aligned:
    """Resample ``series`` onto a uniform clock (module docstring). A signal with fewer than 2
    usable samples is left out with a warning; raises ValueError when none is left, the
    signals share no time span, or the frame would take more than ``max_bytes``."""
    warnings: list[str] = []
    clean: dict[str, Series] = {}
    cleaned_t: dict[int, np.ndarray | None] = {}  # series sharing one time array: cleaned once
    medians: dict[int, float] = {}  # median step of a time array that needed no repair
    for name, s in series.items():
        t_arr = np.asarray(s.t, dtype=np.float64)
        key = id(s.t)
        if key not in cleaned_t:
            cleaned_t[key] = _clean_time(name, t_arr, warnings, medians)
        c = _clean(name, s, cleaned_t[key], warnings)
        if c.t.size < 2:
            warnings.append(f"{name}: {c.t.size} usable sample(s) after cleaning; left out "
                            "(listed as missing)")
            continue
        clean[name] = c
    if not clean:
        raise ValueError(f"no mapped signal has 2 usable samples ({', '.join(series)})")
    start = max(float(c.t[0]) for c in clean.values())
    end = min(float(c.t[-1]) for c in clean.values())
    first = min(float(c.t[0]) for c in clean.values())
    last = max(float(c.t[-1]) for c in clean.values())
    if not end > start:
        spans = ", ".join(f"{k} {c.t[0]:.3f}–{c.t[-1]:.3f} s" for k, c in clean.items())
        raise ValueError(f"the mapped signals share no time span ({spans})")
    if start - first > 1e-9 or last - end > 1e-9:
        warnings.append(f"clock trimmed to the span every signal covers: {start - first:.3f} s "
                        f"cut at the start, {last - end:.3f} s at the end")
    dt = 1.0 / rate_hz
    n = int(np.floor((end - start) / dt + 1e-9)) + 1
    if n < 2:
        raise ValueError(f"the mapped signals share only {end - start:.6g} s, less than two "
                         f"control periods at {rate_hz:g} Hz")
    if n > MAX_SAMPLES:
        raise ValueError(f"the mapped signals span {end - start:.6g} s, {n} control periods: "
                         "more than trackan aligns in one run (corrupted timestamps?)")
    if 2 * n * len(clean) * 8 > max_bytes:
        raise ValueError(f"the mapped signals span {end - start:.6g} s: {n} control periods × "
                         f"{len(clean)} signal(s) would take {2 * n * len(clean) * 8 / 1e9:.3g} "
                         f"GB, beyond the reading budget of {max_bytes / 1e9:.3g} GB "
                         "(max_memory; corrupted timestamps?)")
    grid = start + dt * np.arange(n)
    names = list(clean)
    block = np.empty((n, len(names)), order="F")  # one block, columns contiguous: no copy
    gaps: list[tuple[str, float, float]] = []
    on_clock: dict[int, bool] = {}
    gap_steps: dict[int, np.ndarray] = {}
    for name, c in clean.items():
        key = id(c.t)
        if key not in on_clock:
            # a source sampled on the control clock itself needs no resampling
            on_clock[key] = c.t.size >= n and bool(
                np.abs(c.t[:n] - grid).max() <= 1e-6 * dt)
        if on_clock[key]:
            out = c.v[:n]
        elif c.kind == "command":
            # hold: the last sample at or before each clock tick (1e-6·dt tolerance for
            # timestamps that round a hair past the tick)
            idx = np.searchsorted(c.t, grid + 1e-6 * dt, side="right") - 1
            idx = np.clip(idx, 0, c.t.size - 1)
            out = c.v[idx]
        else:
            out = np.interp(grid, c.t, c.v)
        if key not in gap_steps:
            steps = np.diff(c.t)
            med = medians.get(key)
            limit = max(gap_periods * dt, 3.0 * (med if med is not None else
                                                 float(np.median(steps))))
            gap_steps[key] = np.flatnonzero(steps > limit)
        for k in gap_steps[key]:  # gaps: few, so the loop is cheap
            a, b = float(c.t[k]), float(c.t[k + 1])
            inside = (grid > a) & (grid < b)
            out = np.where(inside, np.nan, out)
            gaps.append((name, a - start, b - start))
        block[:, names.index(name)] = out
    frame = pd.DataFrame(block, columns=names, index=pd.Index(grid - start, name="t"),
                         copy=False)
    if gaps:
        warnings.append(f"{len(gaps)} gap(s) longer than {gap_periods} periods left as gaps")
    return Aligned(frame, start, gaps, warnings)
