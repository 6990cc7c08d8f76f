"""Reading a log's mapped sources, per family of formats (`COLLECT`): ROS topics through the
bulk readers, MAVLink messages of a tlog, DataFlash records; each gives a `Collected` (the
series of every leaf of the map, the per-source rows of the import report, warnings).

A leaf (`leaves`) is one source a map may read: key ``sig@level`` (and ``sig@level#with``) for
every level of a signal's chain of alternatives.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from trackan.errors import ConfigError
from trackan.io._frames import fix_frames, frame_leaves, is_frame_key
from trackan.io._limits import Budget, clean_text
from trackan.io._rosbulk import RosSink
from trackan.io._rosread import read_ros
from trackan.io.mapping import SignalMap, SignalSpec, SourcePath
from trackan.io.mavlink import DFStats, TlogStats, read_dataflash, read_tlog
from trackan.run import SourceReport

__all__ = ["COLLECT", "Collected", "leaves"]


@dataclass
class Collected:
    """What was read of a log's mapped sources: leaf key (`leaves`) → (times, values), the
    import report's per-source rows, warnings. Series times are relative to ``base`` [s];
    ``base`` is an epoch time when absolute."""

    series: dict[str, tuple[Any, Any]]  # (times, values): lists or arrays
    sources: list[SourceReport]
    warnings: list[str]
    absolute: bool
    base: float = 0.0


def leaves(smap: SignalMap) -> dict[str, SourcePath]:
    """Every source a map may read: key ``sig@level`` (and ``sig@level#with``)."""
    out: dict[str, SourcePath] = {}
    for sig, spec in smap.signals.items():
        level = 0
        sp: SignalSpec | None = spec
        while sp is not None:
            out[f"{sig}@{level}"] = sp.source
            if sp.with_ is not None:
                out[f"{sig}@{level}#with"] = sp.with_
            sp, level = sp.alt, level + 1
    return out


def _collect_ros(path: Path, fmt: str, smap: SignalMap, budget: Budget) -> Collected:
    """The mapped topics of a ROS-family log, read in bulk (`trackan.io._rosbulk`)."""
    wanted = leaves(smap)
    for sp in wanted.values():
        if sp.where is not None:
            raise ConfigError(f"{sp}: row filters [FIELD=VALUE] apply to MAVLink and DataFlash "
                              "sources; ROS sources pick array elements by index or name")
    wanted.update(frame_leaves(wanted))  # the pose an odometry's twist frame is told by
    sink = RosSink(wanted, smap.time == "header")
    read_ros(fmt, path, sink, budget)
    series, per_topic, base_ns = sink.finish()
    warnings = list(sink.warnings)
    for key, f in sink.missing.items():
        if not len(series[key][0]) and not is_frame_key(key):
            warnings.append(f"{key.split('@')[0]}: messages on {wanted[key].source} have no "
                            f"field {f!r} ({wanted[key]})")
    sources = []
    types = {ch.topic: ch.msgtype or ch.encoding or "no schema" for ch in sink.channels.values()}
    for tp in sorted(sink.topics):
        seen, failed, f0, f1 = per_topic.get(tp, (0, 0, None, None))
        exp = sink.expected.get(tp)
        if exp is not None and seen < exp:
            warnings.append(f"{tp}: the file lists {exp} message(s), {seen} could be read")
        rate = (seen - failed - 1) / (f1 - f0) if f0 is not None and f1 and f1 > f0 else None
        sources.append(SourceReport(tp, clean_text(types.get(tp) or "not in the file", 120),
                                    exp if exp is not None else seen, seen - failed, failed,
                                    f0, f1, rate))
    out = dict(series)
    warnings += fix_frames(out, wanted)
    return Collected(out, sources, warnings, absolute=True, base=base_ns * 1e-9)


_OPS: dict[str, Callable[[Any, float], Any]] = {
    "==": np.equal, "!=": np.not_equal, ">=": np.greater_equal, "<=": np.less_equal,
    ">": np.greater, "<": np.less}


def _where(cols: Any, where: tuple[str, str, float]) -> np.ndarray | None:
    """Rows of a structured array (or a field → column mapping) that pass a row filter."""
    f, op, val = where
    names = cols.dtype.names if isinstance(cols, np.ndarray) else tuple(cols)
    if not names or f not in names or np.asarray(cols[f]).ndim != 1:
        return None
    c = np.asarray(cols[f])
    if c.dtype.kind not in "iuf":
        return None
    return np.asarray(_OPS[op](c.astype(np.float64), val))


def _column(rec: np.ndarray, sp: SourcePath) -> np.ndarray | None:
    """Values of ``sp`` from structured MAVLink records (None: no such field); a ``[name]``
    filter on a scalar ``name`` field gives NaN where the name does not match."""
    f = sp.fields[0]
    if len(sp.fields) != 1 or rec.dtype.names is None or f not in rec.dtype.names:
        return None
    col = rec[f]
    if sp.where is not None:
        keep = _where(rec, sp.where)
        if keep is None or col.ndim != 1:
            return None
        return np.where(keep, col.astype(np.float64), np.nan)
    if sp.index is not None:
        if col.ndim != 2 or not -col.shape[1] <= sp.index < col.shape[1]:
            return None
        return col[:, sp.index].astype(np.float64)
    if sp.name is not None:
        if "name" not in rec.dtype.names:
            return None
        # char arrays are NUL-terminated (what follows the first NUL is padding)
        names = np.array([b.split(b"\x00", 1)[0] for b in rec["name"]], dtype=object)
        return np.where(names == sp.name.encode(), col.astype(np.float64), np.nan)
    return col.astype(np.float64) if col.ndim == 1 else None


def _collect_tlog(path: Path, smap: SignalMap) -> Collected:
    stats = TlogStats()
    wanted = smap.sources()
    tables = read_tlog(path, wanted, stats)
    base_us = min((int(ts[0]) for ts, _ in tables.values() if ts.size), default=0)
    acc: dict[str, tuple[Any, Any]] = {}
    warnings: list[str] = []
    rel_t: dict[str, np.ndarray] = {}
    for key, sp in leaves(smap).items():
        ts, rec = tables.get(sp.source, (np.zeros(0, np.int64), np.zeros(0)))
        if not ts.size:
            acc[key] = ([], [])
            continue
        col = _column(rec, sp)
        if col is None:
            warnings.append(f"{key.split('@')[0]}: {sp.source} has no field {sp}")
            acc[key] = ([], [])
            continue
        if sp.name is not None or sp.where is not None:
            keep = np.isfinite(col)
            acc[key] = ((ts[keep] - base_us) * 1e-6, col[keep])
        else:
            if sp.source not in rel_t:
                rel_t[sp.source] = (ts - base_us) * 1e-6
            acc[key] = (rel_t[sp.source], col)
    if stats.skipped_bytes:
        warnings.append(f"{stats.skipped_bytes} byte(s) did not frame as MAVLink and were "
                        "skipped")
    sources = []
    for name in sorted(wanted):
        ok = stats.decoded.get(name, 0)
        bad_n = stats.failed.get(name, 0)
        if bad_n:
            warnings.append(f"{name}: {bad_n} frame(s) failed the CRC check and were dropped")
        ts, _ = tables.get(name, (np.zeros(0, np.int64), None))
        f0 = (int(ts[0]) - base_us) * 1e-6 if ts.size else None
        f1 = (int(ts[-1]) - base_us) * 1e-6 if ts.size else None
        rate = (ok - 1) / (f1 - f0) if f0 is not None and f1 is not None and f1 > f0 else None
        sources.append(SourceReport(name, "MAVLink", ok + bad_n, ok, bad_n, f0, f1, rate))
    return Collected(acc, sources, warnings, absolute=True, base=base_us * 1e-6)


def _collect_dataflash(path: Path, smap: SignalMap) -> Collected:
    stats = DFStats()
    wanted = smap.sources()
    tables = read_dataflash(path, wanted, stats)
    acc: dict[str, tuple[Any, Any]] = {}
    warnings: list[str] = [f"FMT {b}" for b in stats.bad_fmt]
    if stats.skipped_bytes:
        warnings.append(f"{stats.skipped_bytes} byte(s) did not frame as DataFlash records and "
                        "were skipped")
    sources = []
    times = {n: np.asarray(tab["TimeUS"], dtype=np.float64) * 1e-6
             for n, tab in tables.items() if "TimeUS" in tab}
    for key, sp in leaves(smap).items():
        tab = tables.get(sp.source)
        field_name = sp.fields[0]
        if tab is None:
            acc[key] = ([], [])
            continue
        if field_name not in tab or "TimeUS" not in tab:
            warnings.append(f"{key.split('@')[0]}: {sp.source} has no field {field_name!r} "
                            "(or no TimeUS)")
            acc[key] = ([], [])
            continue
        vals = np.asarray(tab[field_name], dtype=np.float64)
        if sp.index is not None:
            warnings.append(f"{key.split('@')[0]}: DataFlash fields are scalars; index ignored")
        if sp.where is not None:
            keep = _where(tab, sp.where)
            if keep is None:
                warnings.append(f"{key.split('@')[0]}: {sp.source} has no numeric field "
                                f"{sp.where[0]!r} to filter on ({sp})")
                acc[key] = ([], [])
                continue
            acc[key] = (times[sp.source][keep], vals[keep])
            continue
        acc[key] = (times[sp.source], vals)
    for name in sorted(wanted):
        tab = tables.get(name)
        tus = tab["TimeUS"] * 1e-6 if tab is not None and "TimeUS" in tab else np.zeros(0)
        n = int(tus.size)
        span = float(tus[-1] - tus[0]) if n > 1 else 0.0
        sources.append(SourceReport(name, "DataFlash", n, n, 0,
                                    float(tus[0]) if n else None,
                                    float(tus[-1]) if n else None,
                                    (n - 1) / span if span > 0 else None))
    return Collected(acc, sources, warnings, absolute=False)


COLLECT: dict[str, Callable[[Path, str, SignalMap, Budget], Collected]] = {
    "ros": _collect_ros,
    "mavlink": lambda p, f, m, b: _collect_tlog(p, m),
    "dataflash": lambda p, f, m, b: _collect_dataflash(p, m),
}
