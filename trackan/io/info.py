"""What a log holds, without importing it: `log_info` (``trackan info``: format, duration,
sources, what each preset would find, the automatic choice), `starter_map` (``trackan map``),
and the sources and inventory of a raw log they and `trackan.io.open.open_run` start from."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from trackan.errors import ConfigError, LogReadError
from trackan.io._liberrors import library_errors
from trackan.io._limits import MAX_MEMORY, Budget, clean_text, cut_error
from trackan.io._rosinfo import ros_info
from trackan.io.detect import Inventory, build, inventory, no_drive_message
from trackan.io.detect import starter_map as _starter
from trackan.io.mapping import PRESET_NAMES
from trackan.io.mavlink import dataflash_types, tlog_types
from trackan.io.sniff import FAMILY, sniff_format
from trackan.run import RunMeta

__all__ = ["log_info", "log_sources", "raw_inventory", "starter_map"]


def _parquet_info(p: Path, max_memory: int) -> tuple[list[dict[str, Any]], float | None,
                                                     list[str]]:
    """Columns, row count and duration of a Parquet run from its footer alone (row-group
    statistics of ``t``): nothing of the table is read."""
    import pyarrow as pa  # lazy: start-up (pyarrow)
    import pyarrow.parquet as pq  # lazy: start-up (pyarrow)

    try:
        pf = pq.ParquetFile(p)
        md = pf.metadata
        names = [n for n in pf.schema_arrow.names if not n.startswith("__index_level")]
    except (pa.ArrowException, OSError, UnicodeDecodeError) as err:  # a damaged footer
        line, full = cut_error(err)
        raise LogReadError(p, f"not a readable Parquet file ({line})", detail=full) from err
    meta_raw = (pf.schema_arrow.metadata or {}).get(b"trackan.meta")
    warnings: list[str] = []
    dt = None
    if meta_raw is not None:
        try:
            dt = RunMeta.from_json(meta_raw.decode()).dt
        except (ValueError, UnicodeDecodeError) as err:
            raise LogReadError(p, f"trackan metadata is malformed ({clean_text(err)})",
                               detail=str(err)) from err
    rows = md.num_rows
    lo = hi = None
    if "t" in pf.schema_arrow.names:
        j = pf.schema_arrow.names.index("t")
        for rg in range(md.num_row_groups):
            col = md.row_group(rg).column(j)
            stt = col.statistics
            if stt is None or not stt.has_min_max:
                lo = hi = None
                break
            a, b = stt.min, stt.max
            if hasattr(a, "timestamp"):
                a, b = a.timestamp(), b.timestamp()
            lo = a if lo is None else min(lo, a)
            hi = b if hi is None else max(hi, b)
    duration = float(hi - lo) if lo is not None and hi is not None else None
    if duration is None:
        warnings.append("the footer holds no statistics of t; duration not given (the table "
                        "is not read for info)")
    rate = 1.0 / dt if dt else (rows - 1) / duration if duration else None
    cols = [n for n in names if n != "t"]
    return ([{"name": clean_text(c), "type": "column", "count": rows, "rate_hz": rate}
             for c in cols], duration, warnings)


def log_sources(p: Path, fmt: str, budget: Budget
             ) -> tuple[list[dict[str, Any]], float | None, list[str]]:
    """(sources as name/type/count/rate_hz dicts, duration [s] or None, warnings) of a log."""
    sources: list[dict[str, Any]] = []
    warnings: list[str] = []
    duration: float | None = 0.0
    try:
        if fmt == "parquet":
            sources, duration, warnings = _parquet_info(p, budget.max_memory)
        elif FAMILY[fmt] == "ros":
            sources, duration, warnings = ros_info(p, fmt, budget)
        else:
            if fmt == "tlog":
                counts, duration = tlog_types(p, warnings)
            else:
                counts, duration = dataflash_types(p)
            duration = duration if duration or not warnings else None
            sources = [{"name": clean_text(k), "type": "MAVLink" if fmt == "tlog" else
                        "DataFlash", "count": v,
                        "rate_hz": v / duration if duration else None}
                       for k, v in sorted(counts.items())]
    except (LogReadError, ConfigError):
        raise
    except library_errors() as err:
        line, full = cut_error(err)
        raise LogReadError(p, f"cannot be read as {fmt} ({line})", detail=full) from err
    return sources, duration, warnings


def raw_inventory(path: Path, fmt: str, max_memory: int = MAX_MEMORY) -> Inventory:
    """`trackan.io.detect.Inventory` of a raw log."""
    sources, _, _ = log_sources(path, fmt, Budget(max_memory))
    return inventory(path, fmt, sources, FAMILY[fmt], max_memory=max_memory)



def log_info(path: str | Path, *, max_memory: int = MAX_MEMORY) -> dict[str, Any]:
    """Format, duration, sources (name, type, count, rate), what each preset would find
    (signals found and missing, warnings), the automatic choice (``auto``: preset and
    runner-up), and warnings (channels that would be skipped, counts or times that are not
    plausible). Read from the files' summaries, indexes and footers wherever they have them;
    ROS JointState topics give their joint names from their first message."""
    p = Path(path)
    fmt = sniff_format(p)
    sources, duration, warnings = log_sources(p, fmt, Budget(max_memory))
    presets: dict[str, Any] = {}
    auto: dict[str, Any] | None = None
    if fmt != "parquet":
        try:
            inv = inventory(p, fmt, sources, FAMILY[fmt], max_memory=max_memory)
        except library_errors() as err:
            line, full = cut_error(err)
            raise LogReadError(p, f"cannot be read as {fmt} ({line})", detail=full) from err
        ranked = build(inv, FAMILY[fmt], None)
        for c in sorted(ranked, key=lambda c: PRESET_NAMES.index(c.preset)):
            found = sorted(c.found)
            presets[c.preset] = {"found": found,
                                 "missing": sorted(set(c.smap.signals) - set(found))}
            warns = list(c.smap.warnings)
            twist = sorted(s for s, sp in c.found.items()
                           if sp.derive in ("skid_left", "skid_right"))
            if twist:
                warns.append(f"{', '.join(twist)} would be derived from a body twist with the "
                             "default TR400 geometry; pass --vehicle with your robot's "
                             "track_gauge and sprocket_radius")
            if warns:
                presets[c.preset]["warnings"] = [clean_text(w, 400) for w in warns]
            if c.smap.notes:
                presets[c.preset]["notes"] = [clean_text(w, 400) for w in c.smap.notes]
        if ranked:
            auto = {"preset": ranked[0].preset if ranked[0].drive else None,
                    "best": ranked[0].preset,
                    "runner_up": ranked[1].preset if len(ranked) > 1 else None,
                    "drive": ranked[0].drive}
            if not ranked[0].drive:
                auto["reason"] = clean_text(no_drive_message(inv, ranked), 1500)
    return {"format": fmt, "duration_s": duration, "sources": sources, "presets": presets,
            "auto": auto, "warnings": [clean_text(w, 400) for w in warnings]}


def starter_map(path: str | Path, *, max_memory: int = MAX_MEMORY) -> tuple[str, int]:
    """A starter signal-map TOML for a raw log (`trackan.io.detect.starter_map`): what the
    best preset finds, and every source of the log, commented. Returns (text, signals
    mapped)."""
    p = Path(path)
    fmt = sniff_format(p)
    if fmt == "parquet":
        raise ConfigError(f"{p}: a FieldRun Parquet needs no signal map")
    try:
        inv = raw_inventory(p, fmt, max_memory)
    except library_errors() as err:
        line, full = cut_error(err)
        raise LogReadError(p, f"cannot be read as {fmt} ({line})", detail=full) from err
    return _starter(p, inv, build(inv, FAMILY[fmt], None))
