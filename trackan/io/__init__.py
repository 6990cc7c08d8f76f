"""Reading field logs into a FieldRun: `open_run`, `sniff_format`, `log_info`; writers in
`trackan.io.write`.

Formats are recognised by content, never by suffix: Parquet (``PAR1``), MCAP (``\\x89MCAP0``),
ROS1 bag (``#ROSBAG V2.0``), ROS2 bag folder (``metadata.yaml``), DataFlash (``A3 95`` and an
FMT record), MAVLink tlog (8-byte timestamp then a MAVLink 1/2 frame, twice in a row).
"""

from __future__ import annotations

import dataclasses
import stat
from collections.abc import Callable, Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from trackan._text import cut
from trackan.errors import ConfigError, FieldRunError, LogReadError
from trackan.io._limits import MAX_MEMORY, Budget, check_regular_file, clean_text, cut_error
from trackan.io.align import GAP_PERIODS, Series, align
from trackan.io.mapping import (
    PARAM_PRESETS,
    PRESET_NAMES,
    PRESETS,
    SignalMap,
    SignalSpec,
    SourcePath,
    load_battery_v,
    load_map,
    load_vehicle,
    preset_map,
)
from trackan.run import (
    DRIVE_SIGNALS,
    SIDES,
    FieldRun,
    ImportReport,
    RunMeta,
    SourceReport,
    VehicleGeometry,
)

__all__ = ["FAMILY", "FORMATS", "MAX_MEMORY", "PRESETS", "PRESET_NAMES", "check_regular_file",
           "library_errors", "log_info", "open_run", "sniff_format", "starter_map"]

#: format → family of signal maps.
FAMILY: Mapping[str, str] = {"mcap": "ros", "bag": "ros", "ros2": "ros", "tlog": "mavlink",
                             "bin": "dataflash"}
FORMATS = ("parquet", *FAMILY)

_MCAP_MAGIC = b"\x89MCAP0\r\n"
_BAG_MAGIC = b"#ROSBAG V2.0\n"
_SQLITE = b"SQLite format 3\x00"


def library_errors() -> tuple[type[BaseException], ...]:
    """The error types the reading libraries raise on bad input (mcap, rosbags, struct,
    zstd, lz4, bz2, sqlite3, YAML, pyarrow, OS errors), for the importer boundary: anything
    else escaping an importer is a bug and stays a traceback."""
    import sqlite3
    import struct

    import zstandard
    from mcap.exceptions import McapError
    from rosbags.highlevel import AnyReaderError
    from rosbags.rosbag1 import ReaderError as Bag1Error
    from rosbags.rosbag2 import ReaderError as Bag2Error
    from rosbags.serde import SerdeError
    from rosbags.typesys.base import TypesysError

    out: list[type[BaseException]] = [OSError, EOFError, struct.error, zstandard.ZstdError,
                                      sqlite3.DatabaseError, McapError, AnyReaderError,
                                      Bag1Error, Bag2Error, SerdeError, TypesysError]
    try:
        import yaml  # type: ignore[import-untyped]

        out.append(yaml.YAMLError)
    except ImportError:  # pragma: no cover - PyYAML comes with rosbags' dependencies
        pass
    import pyarrow as pa

    out.append(pa.ArrowException)
    return tuple(out)


def _looks_tlog(head: bytes) -> bool:
    def frame_len(off: int) -> int | None:
        if len(head) < off + 11:
            return None
        m = head[off + 8]
        if m == 0xFD:
            return 8 + 12 + head[off + 9] + (13 if head[off + 10] & 1 else 0)
        if m == 0xFE:
            return 8 + 8 + head[off + 9]
        return None

    first = frame_len(0)
    if first is None:
        return False
    if len(head) <= first or frame_len(first) is not None:
        return True
    # the next record does not frame (a damaged tail): trust the first frame only if its CRC
    # checks under the MAVLink 2 dialect
    from pymavlink.dialects.v20 import ardupilotmega as mav2

    try:
        mav2.MAVLink(None).decode(bytearray(head[8:first]))
    except Exception:  # any pymavlink decode error: not a tlog
        return False
    return True


def sniff_format(path: str | Path) -> str:
    """The format of ``path`` by its content; raises `LogReadError` saying why not."""
    p = Path(path)
    st = check_regular_file(p)
    if stat.S_ISDIR(st.st_mode):
        meta = p / "metadata.yaml"
        if meta.exists():
            check_regular_file(meta, allow_dir=False)
            return "ros2"
        raise LogReadError(p, "a folder without metadata.yaml is not a ROS2 bag")
    size = st.st_size
    if size == 0:
        raise LogReadError(p, "empty file (0 bytes)")
    with p.open("rb") as fh:
        head = fh.read(4096)
    if head.startswith(b"PAR1"):
        return "parquet"
    if head.startswith(_MCAP_MAGIC):
        return "mcap"
    if head.startswith(_BAG_MAGIC):
        return "bag"
    if head.startswith(_SQLITE):
        raise LogReadError(p, "an SQLite file: a ROS2 .db3 storage file is read through its "
                              "bag folder (the folder holding metadata.yaml)")
    if head.startswith(b"\xa3\x95\x80"):
        return "bin"
    if _looks_tlog(head):
        return "tlog"
    if head[:1].isascii() and b"FMT," in head[:400]:
        raise LogReadError(p, "a text DataFlash log; trackan reads binary DataFlash (.bin)")
    raise LogReadError(p, "unrecognised content (not Parquet, MCAP, a ROS bag, a MAVLink tlog "
                          "or a DataFlash log)")


# -- reading the mapped sources ----------------------------------------------------------------


@dataclasses.dataclass
class _Collected:
    """Series times are relative to ``base`` [s]; ``base`` is an epoch time when absolute."""

    series: dict[str, tuple[Any, Any]]  # (times, values): lists or arrays
    sources: list[SourceReport]
    warnings: list[str]
    absolute: bool
    base: float = 0.0


def _leaves(smap: SignalMap) -> dict[str, SourcePath]:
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


def _collect_ros(path: Path, fmt: str, smap: SignalMap, budget: Budget) -> _Collected:
    """The mapped topics of a ROS-family log, read in bulk (`trackan.io._rosbulk`)."""
    from trackan.io._rosbulk import RosSink, read_ros

    leaves = _leaves(smap)
    for sp in leaves.values():
        if sp.where is not None:
            raise ConfigError(f"{sp}: row filters [FIELD=VALUE] apply to MAVLink and DataFlash "
                              "sources; ROS sources pick array elements by index or name")
    sink = RosSink(leaves, smap.time == "header")
    read_ros(fmt, path, sink, budget)
    series, per_topic, base_ns = sink.finish()
    warnings = list(sink.warnings)
    for key, f in sink.missing.items():
        if not len(series[key][0]):
            warnings.append(f"{key.split('@')[0]}: messages on {leaves[key].source} have no "
                            f"field {f!r} ({leaves[key]})")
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
    return _Collected(dict(series), sources, warnings, absolute=True, base=base_ns * 1e-9)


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


def _collect_tlog(path: Path, smap: SignalMap) -> _Collected:
    from trackan.io.mavlink import TlogStats, read_tlog

    stats = TlogStats()
    wanted = smap.sources()
    tables = read_tlog(path, wanted, stats)
    base_us = min((int(ts[0]) for ts, _ in tables.values() if ts.size), default=0)
    acc: dict[str, tuple[Any, Any]] = {}
    warnings: list[str] = []
    rel_t: dict[str, np.ndarray] = {}
    for key, sp in _leaves(smap).items():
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
    return _Collected(acc, sources, warnings, absolute=True, base=base_us * 1e-6)


def _collect_dataflash(path: Path, smap: SignalMap) -> _Collected:
    from trackan.io.mavlink import DFStats, read_dataflash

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
    for key, sp in _leaves(smap).items():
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
    return _Collected(acc, sources, warnings, absolute=False)


_COLLECT: dict[str, Callable[[Path, str, SignalMap, Budget], _Collected]] = {
    "ros": _collect_ros,
    "mavlink": lambda p, f, m, b: _collect_tlog(p, m),
    "dataflash": lambda p, f, m, b: _collect_dataflash(p, m),
}


_EARTH_R = 6378137.0  # WGS-84 equatorial radius [m]
_PWM_VALID = (500.0, 2500.0)  # µs; 0 means "output off", beyond is not a servo pulse


def _local_xy(lat: np.ndarray, lon: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """East, north [m] of (lat, lon) [deg] from the first point (equirectangular: metres-
    accurate over a field of a few km)."""
    lat0, lon0 = np.radians(lat[0]), np.radians(lon[0])
    east = _EARTH_R * np.cos(lat0) * (np.radians(lon) - lon0)
    north = _EARTH_R * (np.radians(lat) - lat0)
    return east, north


def _pwm_volts(sig: str, spec: SignalSpec, tt: np.ndarray, pwm: np.ndarray, tw: Any, vw: Any,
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


#: ``preset`` values that mean "choose by what the log holds" (`trackan.io.detect`).
AUTO = (None, "auto")


def _resolve_map(path: Path, fmt: str, signal_map: str | Path | SignalMap | None,
                 preset: str | None, vehicle: str | Path | None,
                 inv: Any = None) -> tuple[SignalMap, list[Any] | None]:
    """The signal map to read ``path`` with, and (automatic choice only) the ranked presets
    (`trackan.io.detect.Choice`); an explicit map wins over the automatic preset."""
    geo = load_vehicle(vehicle) if vehicle is not None else None
    battery = load_battery_v(vehicle) if vehicle is not None else None
    if signal_map is not None and preset not in AUTO:
        raise ConfigError("give a signal map or a preset, not both")
    if isinstance(signal_map, SignalMap):
        smap = signal_map
        smap = dataclasses.replace(smap, vehicle=geo) if geo else smap
    elif signal_map is not None:
        smap = load_map(signal_map, geo)
    elif preset in AUTO:
        from trackan.io.detect import choose

        smap, ranked = choose(inv if inv is not None else _inventory(path, fmt), FAMILY[fmt],
                              geo)
        return (dataclasses.replace(smap, battery_v=battery) if battery else smap), ranked
    else:
        name = str(preset)
        params = None
        topics = None
        if name in PARAM_PRESETS and FAMILY[fmt] in PARAM_PRESETS[name]:
            from trackan.io.ardupilot import read_params

            params = inv.params if inv is not None else read_params(path, FAMILY[fmt])
        if name == "ros-diff-drive" and FAMILY[fmt] == "ros":
            topics = (inv if inv is not None else _inventory(path, fmt)).topics()
        smap = preset_map(name, FAMILY[fmt], geo, params, topics)
    return (dataclasses.replace(smap, battery_v=battery) if battery else smap), None


def _inventory(path: Path, fmt: str, max_memory: int = MAX_MEMORY) -> Any:
    """`trackan.io.detect.Inventory` of a raw log."""
    from trackan.io.detect import inventory

    sources, _, _ = _sources(path, fmt, Budget(max_memory))
    return inventory(path, fmt, sources, FAMILY[fmt], max_memory=max_memory)


def _missing_why(sig: str, top: SignalSpec, col: _Collected, battery: float | None) -> str:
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


def open_run(
    path: str | Path,
    *,
    signal_map: str | Path | SignalMap | None = None,
    preset: str | None = None,
    vehicle: str | Path | None = None,
    rate_hz: float = 100.0,
    gap_periods: int = GAP_PERIODS,
    max_memory: int = MAX_MEMORY,
) -> FieldRun:
    """Read any supported log into a FieldRun on a ``rate_hz`` control clock.

    The format is sniffed from the content. ``signal_map`` (a TOML path or `SignalMap`) or
    ``preset`` (default ``"trackan"``) says which sources become which signals; ``vehicle`` is
    a TOML file with the geometry used by derivations. ``max_memory`` [bytes] bounds the
    decoded data in flight (`trackan.io._limits`): a chunk or file that would inflate beyond it,
    or like a decompression bomb, stops the import with one line. Raises `LogReadError` naming
    the file and the problem; damage that leaves data is reported in ``meta.import_report``.
    """
    p = Path(path)
    budget = Budget(max_memory)
    fmt = sniff_format(p)
    if fmt == "parquet":
        return FieldRun.read_parquet(p, max_memory=max_memory)
    if not (rate_hz > 0 and np.isfinite(rate_hz)):
        raise ConfigError(f"rate_hz must be finite and > 0, got {rate_hz!r}")
    from trackan.io.detect import DRIVE, no_drive_message

    inv = None
    try:
        if signal_map is None and preset in AUTO:
            inv = _inventory(p, fmt, max_memory)
        smap, ranked = _resolve_map(p, fmt, signal_map, preset, vehicle, inv)
        if ranked is not None and inv is not None and not ranked[0].drive:
            raise LogReadError(p, no_drive_message(inv, ranked))
        col = _COLLECT[FAMILY[fmt]](p, fmt, smap, budget)
    except (LogReadError, ConfigError):
        raise
    except library_errors() as err:
        line, full = cut_error(err)
        raise LogReadError(p, f"cannot be read as {fmt} ({line})", detail=full) from err
    series: dict[str, Series] = {}
    missing: list[str] = []
    why: dict[str, str] = {}
    derived: list[str] = []
    used: dict[str, SignalSpec] = {}
    geo = smap.vehicle
    default_geo = geo == VehicleGeometry()
    twist: list[str] = []  # signals derived from a body twist with the default geometry
    for sig, top in smap.signals.items():
        spec: SignalSpec | None = top
        level = 0
        fallback: tuple[float, str] | None = None
        while spec is not None:
            t, v = col.series.get(f"{sig}@{level}", ([], []))
            tw, vw = col.series.get(f"{sig}@{level}#with", ([], []))
            if len(t) >= 2 and (spec.with_ is None or len(tw) >= 2):
                break
            spec, level = spec.alt, level + 1
        if spec is None:  # a battery source without data: a nominal voltage, if one is known
            spec, level = top, 0
            while spec is not None:
                t, v = col.series.get(f"{sig}@{level}", ([], []))
                nominal = ((smap.battery_v, "battery_v of the vehicle file")
                           if smap.battery_v is not None else
                           (spec.with_fallback, spec.fallback_from)
                           if spec.with_fallback is not None else None)
                if len(t) >= 2 and spec.derive == "pwm" and nominal is not None:
                    fallback = (float(nominal[0]), nominal[1])
                    tw, vw = np.array([0.0, 1.0]), np.full(2, fallback[0] / spec.with_scale)
                    break
                spec, level = spec.alt, level + 1
        if spec is None:
            missing.append(sig)
            why[sig] = _missing_why(sig, top, col, smap.battery_v)
            continue
        if fallback is not None:
            col.warnings.append(f"{sig}: the log has no battery voltage ({spec.with_}); "
                                f"{fallback[0]:g} V from {fallback[1]} used as the battery "
                                "voltage throughout")
        used[sig] = spec
        tt = np.asarray(t, dtype=np.float64)  # an array stays the same object: shared times
        vv = np.asarray(v, dtype=np.float64)
        if spec.scale != 1.0 or spec.offset != 0.0:
            with np.errstate(invalid="ignore", over="ignore"):  # damaged values: align counts
                vv = vv * spec.scale + spec.offset
        if spec.per:
            vv = vv / getattr(geo, spec.per)
        if spec.derive == "rate":
            vv = np.gradient(vv, tt)
            derived.append(f"{sig} = d/dt of {spec.describe()}")
        elif spec.derive in ("skid_left", "skid_right"):
            r = np.interp(tt, np.asarray(tw, dtype=np.float64),
                          np.asarray(vw, dtype=np.float64)) * spec.with_scale
            sgn = -1.0 if spec.derive == "skid_left" else 1.0
            vv = (vv + sgn * r * geo.track_gauge / 2) / geo.sprocket_radius
            ws = f"×{spec.with_scale:g}" if spec.with_scale != 1.0 else ""
            derived.append(f"{sig} = ({spec.source} {'−' if sgn < 0 else '+'} "
                           f"{spec.with_}{ws}·B/2)/r_s with B = {geo.track_gauge:g} m, "
                           f"r_s = {geo.sprocket_radius:g} m (derived from a body speed and "
                           "yaw rate)")
            if default_geo:
                twist.append(sig)
        elif spec.derive == "pwm" and spec.pwm is not None:
            tt, vv = _pwm_volts(sig, spec, tt, vv, tw, vw, derived, col.warnings)
        elif spec.derive in ("local_x", "local_y"):
            lon = np.interp(tt, np.asarray(tw, dtype=np.float64),
                            np.asarray(vw, dtype=np.float64)) * spec.with_scale
            vv = _local_xy(vv, lon)[0 if spec.derive == "local_x" else 1]
            derived.append(f"{sig} = {'east' if spec.derive == 'local_x' else 'north'} of the "
                           f"first fix from {spec.source} and {spec.with_} (equirectangular)")
        if level > 0:
            derived.append(f"{sig}: primary source had no data; used alternative "
                           f"{spec.describe()}")
        series[sig] = Series(tt, vv, spec.kind)
    if not series:
        listed = {s.name: s.seen for s in col.sources if s.seen}
        lost = [f"{s.name} lists {s.seen}, {s.decoded} decoded" for s in col.sources
                if s.seen and not s.decoded]
        why_all = (f"; the file lists messages that could not be read ({'; '.join(lost)})"
                   if lost else "" if listed else "; the file has no messages on them")
        from trackan.io.detect import hint

        more = f"; {hint(inv)}" if inv is not None else ""
        raise LogReadError(p, cut(f"no data for any mapped signal; the map ({smap.name}) needs "
                                  f"{', '.join(sorted(smap.sources()))}{why_all}{more}", 1500))
    try:
        al = align(series, rate_hz, gap_periods, max_bytes=max_memory)
    except ValueError as err:
        raise LogReadError(p, str(err)) from err
    missing += [sig for sig in series if sig not in al.frame.columns]  # left out by align
    drive_missing = [f"{s}.{g}" for s in SIDES for g in DRIVE_SIGNALS
                     if f"{s}.{g}" not in al.frame.columns]
    if twist:
        col.warnings.append(
            f"{', '.join(twist)} derived from a body twist with the default TR400 geometry "
            f"(B = {geo.track_gauge:g} m, r_s = {geo.sprocket_radius:g} m); pass --vehicle "
            "VEHICLE.toml with your robot's track_gauge and sprocket_radius")
    warnings = [clean_text(w, 1000) for w in (*smap.warnings, *col.warnings, *al.warnings)]
    # a map note about a signal that found no data goes with the reason, not the derivations
    unmet = {n: n.split(" ", 1)[0] for n in smap.notes if n.split(" ", 1)[0] in missing}
    for sig in missing:
        reason = why.get(sig) or "left out by the alignment: see its warnings"
        meant = "; ".join(n.split(" ", 1)[1] for n, s in unmet.items() if s == sig)
        warnings.append(clean_text(f"no data for {sig} ({f'meant {meant}: ' if meant else ''}"
                                   f"{reason})", 1000))
    if ranked is not None and not any(c in al.frame.columns for c in DRIVE):
        raise LogReadError(p, cut(f"the drive signals of preset {smap.name} have no data ("
                                  + "; ".join(f"{s}: {why.get(s, 'left out by the alignment')}"
                                              for s in DRIVE if s in smap.signals)
                                  + "); write a starter signal map with `trackan map LOG -o "
                                    "map.toml`, edit it and pass it with --map", 1500))
    t_abs = col.base + al.t0
    start = datetime.fromtimestamp(t_abs, tz=UTC) if col.absolute and t_abs > 1e8 else None
    report = ImportReport(sources=tuple(col.sources), gaps=tuple(al.gaps),
                          derived=tuple(n for n in smap.notes if n not in unmet)
                          + tuple(derived),
                          missing=tuple(dict.fromkeys(missing + drive_missing)),
                          warnings=tuple(warnings))
    applied = tuple((k, f"{smap.name}: {v.describe()}") for k, v in used.items())
    meta = RunMeta(source=str(p), format=fmt, start_time=start, dt=1.0 / rate_hz, vehicle=geo,
                   signal_map=applied, import_report=report)
    try:
        return FieldRun.from_frame(al.frame, dt=1.0 / rate_hz, source=str(p), meta=meta,
                                   _owned=True)
    except FieldRunError as err:
        raise LogReadError(p, str(err).removeprefix(f"{p}: ")) from err


def _parquet_info(p: Path, max_memory: int) -> tuple[list[dict[str, Any]], float | None,
                                                     list[str]]:
    """Columns, row count and duration of a Parquet run from its footer alone (row-group
    statistics of ``t``): nothing of the table is read."""
    import pyarrow as pa
    import pyarrow.parquet as pq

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


def _sources(p: Path, fmt: str, budget: Budget
             ) -> tuple[list[dict[str, Any]], float | None, list[str]]:
    """(sources as name/type/count/rate_hz dicts, duration [s] or None, warnings) of a log."""
    sources: list[dict[str, Any]] = []
    warnings: list[str] = []
    duration: float | None = 0.0
    try:
        if fmt == "parquet":
            sources, duration, warnings = _parquet_info(p, budget.max_memory)
        elif FAMILY[fmt] == "ros":
            from trackan.io._rosinfo import ros_info

            sources, duration, warnings = ros_info(p, fmt, budget)
        else:
            from trackan.io.mavlink import dataflash_types, tlog_types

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


def log_info(path: str | Path, *, max_memory: int = MAX_MEMORY) -> dict[str, Any]:
    """Format, duration, sources (name, type, count, rate), what each preset would find
    (signals found and missing, warnings), the automatic choice (``auto``: preset and
    runner-up), and warnings (channels that would be skipped, counts or times that are not
    plausible). Read from the files' summaries, indexes and footers wherever they have them;
    ROS JointState topics give their joint names from their first message."""
    p = Path(path)
    fmt = sniff_format(p)
    sources, duration, warnings = _sources(p, fmt, Budget(max_memory))
    presets: dict[str, Any] = {}
    auto: dict[str, Any] | None = None
    if fmt != "parquet":
        from trackan.io.detect import build, inventory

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
                from trackan.io.detect import no_drive_message

                auto["reason"] = clean_text(no_drive_message(inv, ranked), 1500)
    return {"format": fmt, "duration_s": duration, "sources": sources, "presets": presets,
            "auto": auto, "warnings": [clean_text(w, 400) for w in warnings]}


def starter_map(path: str | Path, *, max_memory: int = MAX_MEMORY) -> tuple[str, int]:
    """A starter signal-map TOML for a raw log (`trackan.io.detect.starter_map`): what the
    best preset finds, and every source of the log, commented. Returns (text, signals
    mapped)."""
    from trackan.io.detect import build
    from trackan.io.detect import starter_map as _starter

    p = Path(path)
    fmt = sniff_format(p)
    if fmt == "parquet":
        raise ConfigError(f"{p}: a FieldRun Parquet needs no signal map")
    try:
        inv = _inventory(p, fmt, max_memory)
    except library_errors() as err:
        line, full = cut_error(err)
        raise LogReadError(p, f"cannot be read as {fmt} ({line})", detail=full) from err
    return _starter(p, inv, build(inv, FAMILY[fmt], None))
