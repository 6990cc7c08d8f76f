"""The import report of a log read into a FieldRun: why a signal found no data
(`missing_why`), and the report itself (`import_report`: sources, gaps, derivations, missing
signals, warnings)."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

import numpy as np

from trackan.io._collect import Collected
from trackan.io._limits import clean_text
from trackan.io.align import Aligned
from trackan.io.mapping import SignalMap, SignalSpec
from trackan.run import ImportReport

__all__ = ["SLOW_PERIODS", "import_report", "median_interval", "missing_why", "slow_warnings"]

#: A signal whose source's median interval is longer than this many control periods is said to
#: be resampled from a much slower source (its fast changes are not in the data).
SLOW_PERIODS = 5.0


def median_interval(t: np.ndarray) -> float:
    """The median interval [s] between the increasing, finite sample times of ``t`` (0 when
    there are fewer than two)."""
    t = t[np.isfinite(t)]
    steps = np.diff(t)
    steps = steps[steps > 0]
    return float(np.median(steps)) if steps.size else 0.0


def slow_warnings(intervals: Mapping[str, float], used: Mapping[str, SignalSpec],
                  columns: Iterable[str], rate_hz: float) -> list[str]:
    """One warning per aligned signal whose source is `SLOW_PERIODS` times slower than the
    control clock, naming the source, its rate and what that hides."""
    out = []
    dt = 1.0 / rate_hz
    for sig in columns:
        iv = intervals.get(sig)
        if iv is None or iv <= SLOW_PERIODS * dt:
            continue
        spec = used[sig]
        src = str(spec.source.source) + (f" and {spec.with_.source}" if spec.with_ is not None
                                         and spec.with_.source != spec.source.source else "")
        out.append(clean_text(
            f"{sig} from {src} at {1.0 / iv:.3g} Hz (median interval {iv * 1e3:.4g} ms), "
            f"resampled to {rate_hz:g} Hz: what changes within {iv * 1e3:.4g} ms is not in "
            "the data, only an interpolation of it; a drive's time constant shorter than about "
            f"{2 * iv * 1e3:.4g} ms cannot be identified from it", 1000))
    return out


def missing_why(sig: str, top: SignalSpec, col: Collected, battery: float | None) -> str:
    """Why no level of a signal's spec found data, per level."""
    out: list[str] = []
    no_battery = False
    spec: SignalSpec | None = top
    level = 0
    while spec is not None:
        n = len(col.series.get(f"{sig}@{level}", ([], []))[0])
        part = f"{spec.source}: {n} sample(s)"
        if spec.with_ is not None and n >= 2:
            nw = len(col.series.get(f"{sig}@{level}#with", ([], []))[0])
            part += f" but {spec.with_}: {nw} sample(s)"
            no_battery |= spec.derive == "pwm" and battery is None and spec.with_fallback is None
        if part not in out:
            out.append(part)
        spec, level = spec.alt, level + 1
    if no_battery:
        out.append("no nominal battery voltage (battery_v in the vehicle file, or a positive "
                   "BATT_ARM_VOLT/BATT_LOW_VOLT in the log)")
    return "; ".join(out)



def import_report(smap: SignalMap, col: Collected, al: Aligned, derived: Sequence[str],
                  missing: list[str], why: Mapping[str, str], drive_missing: list[str]
                  ) -> ImportReport:
    """The import report: the sources read, the gaps of the alignment, the map's notes and the
    derivations, the missing signals (with the drive signals the frame lacks) and every
    warning (the map's, the reading's, the alignment's, then one per missing signal with its
    reason). A map note about a signal that found no data goes with the reason, not the
    derivations."""
    warnings = [clean_text(w, 1000) for w in (*smap.warnings, *col.warnings, *al.warnings)]
    # a map note about a signal that found no data goes with the reason, not the derivations
    unmet = {n: n.split(" ", 1)[0] for n in smap.notes if n.split(" ", 1)[0] in missing}
    for sig in missing:
        reason = why.get(sig) or "left out by the alignment: see its warnings"
        meant = "; ".join(n.split(" ", 1)[1] for n, s in unmet.items() if s == sig)
        warnings.append(clean_text(f"no data for {sig} ({f'meant {meant}: ' if meant else ''}"
                                   f"{reason})", 1000))
    return ImportReport(sources=tuple(col.sources), gaps=tuple(al.gaps),
                        derived=tuple(n for n in smap.notes if n not in unmet)
                        + tuple(derived),
                        missing=tuple(dict.fromkeys(missing + drive_missing)),
                        warnings=tuple(warnings))
