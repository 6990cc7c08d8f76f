"""MAVLink telemetry logs (``.tlog``) and ArduPilot DataFlash logs (``.bin``).

No user path ever reaches ``pymavlink.mavutil.mavlink_connection`` (it runs files whose path
contains ``/bin/`` and opens sockets for some path shapes): both formats are framed here and
decoded with pymavlink's parsers only.

* tlog: records of an 8-byte big-endian µs timestamp and a MAVLink 1 (0xFE) or 2 (0xFD) frame.
  Frames are walked once in a compiled pass (`trackan.io._bulk`); the wanted message ids have
  their X.25 CRC checked (with the dialect's CRC extra) and are decoded in bulk with numpy
  dtypes built from pymavlink's own definitions (field order, types, array lengths) of the
  MAVLink 2 ardupilotmega dialect, imported explicitly (WHEEL_DISTANCE exists only there).
  MAVLink 2 trims trailing zero bytes: payloads are zero-padded to full length first. Bytes
  that do not frame are skipped until the next plausible record and counted.
* DataFlash: records ``A3 95 <type> <payload>``; FMT records (type 128) give each type's length,
  name, format characters and labels; wanted types are decoded in bulk with numpy structured
  dtypes built from the FMT format (scaled types c/C/e/E ×0.01, L ×1e-7). A declared length
  beyond the file is a stop, not an allocation.
"""

from __future__ import annotations

import re
import struct
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from trackan.errors import LogReadError

__all__ = ["DFType", "dataflash_types", "mavlink_dtype", "read_dataflash", "read_tlog",
           "tlog_types"]

_MAX_LOG = 16 << 30  # refuse absurd sizes rather than allocate
_LATEST_US = 10_413_792_000 * 10**6  # 2300-01-01 [µs since the epoch]


def _mav2() -> Any:
    from pymavlink.dialects.v20 import ardupilotmega  # lazy: start-up (pymavlink)

    return ardupilotmega


@dataclass
class TlogStats:
    """Counts for the import report."""

    frames: int = 0
    decoded: dict[str, int] = field(default_factory=dict)
    failed: dict[str, int] = field(default_factory=dict)
    skipped_bytes: int = 0


def _map(path: Path) -> np.ndarray:
    """The file as a read-only uint8 memory map (bounded memory for large logs)."""
    size = path.stat().st_size
    if size > _MAX_LOG:
        raise LogReadError(path, f"{size} bytes is beyond what trackan reads in one piece")
    if size == 0:
        return np.zeros(0, dtype=np.uint8)
    return np.memmap(path, dtype=np.uint8, mode="r")


_STRUCT_NP = {"B": "u1", "b": "i1", "H": "<u2", "h": "<i2", "I": "<u4", "i": "<i4",
              "Q": "<u8", "q": "<i8", "f": "<f4", "d": "<f8", "c": "S1"}


def mavlink_dtype(cls: Any) -> np.dtype[Any]:
    """A numpy dtype for a pymavlink message class, from its own wire format (field order,
    types and array lengths)."""
    fmt = cls.unpacker.format
    fmt = fmt.decode() if isinstance(fmt, bytes) else fmt
    tokens = re.findall(r"(\d*)([a-zA-Z])", fmt.lstrip("<"))
    if len(tokens) != len(cls.ordered_fieldnames):
        raise ValueError(f"{cls.msgname}: format {fmt} does not match its fields")
    fields: list[tuple[Any, ...]] = []
    for (count, ch), name in zip(tokens, cls.ordered_fieldnames, strict=True):
        if ch == "s":
            fields.append((name, f"S{count or 1}"))
        elif count:
            fields.append((name, _STRUCT_NP[ch], (int(count),)))
        else:
            fields.append((name, _STRUCT_NP[ch]))
    dt = np.dtype(fields)
    if dt.itemsize != cls.unpacker.size:
        raise ValueError(f"{cls.msgname}: dtype of {dt.itemsize} bytes vs {cls.unpacker.size}")
    return dt


def tlog_types(path: Path, warnings: list[str] | None = None) -> tuple[dict[str, int], float]:
    """(message type → count, duration [s]) of a tlog (frames walked, nothing decoded).
    Timestamps that are not times (negative as int64, i.e. ≥ 2^63 µs, or beyond the year
    2300) give a duration of 0 and a line in ``warnings``."""
    from trackan.io._bulk import tlog_scan  # lazy: start-up (numba kernels)

    mav = _mav2()
    counts, _, first, last = tlog_scan(_map(path))
    out: dict[str, int] = {}
    for msgid in np.flatnonzero(counts):
        cls = mav.mavlink_map.get(int(msgid))
        out[cls.msgname if cls else f"ID{msgid}"] = int(counts[msgid])
    dur = (last - first) * 1e-6 if first >= 0 and last >= first else 0.0
    if warnings is not None and out:
        if first < 0 or last < 0 or max(first, last) > _LATEST_US:
            warnings.append(f"the tlog's timestamps are not times (first {first}, last {last} "
                            "µs as int64); no duration given")
            dur = 0.0
        elif last < first:
            warnings.append("the tlog's last timestamp precedes its first; no duration given")
    return out, float(dur)


def read_tlog(path: Path, wanted: set[str], stats: TlogStats
              ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Wanted type → (timestamps [µs], structured records), decoded in bulk; frames whose CRC
    fails are counted and dropped."""
    # lazy: start-up (numba kernels)
    from trackan.io._bulk import N_IDS, gather_rows, tlog_collect, tlog_scan

    mav = _mav2()
    classes = {cls.msgname: cls for cls in mav.mavlink_map.values()}
    unknown = wanted - set(classes)
    if unknown:
        raise LogReadError(path, f"message type(s) {', '.join(sorted(unknown))} are not in the "
                                 "MAVLink 2 ardupilotmega dialect")
    buf = _map(path)
    counts, skipped, _, _ = tlog_scan(buf)
    stats.frames = int(counts.sum())
    stats.skipped_bytes = int(skipped)
    extra = np.full(N_IDS, -1, dtype=np.int64)
    total = 0
    for name in wanted:
        cls = classes[name]
        if cls.id < N_IDS:
            extra[cls.id] = cls.crc_extra
            total += int(counts[cls.id])
    ts, start, plen, ids, ok = tlog_collect(buf, extra, total)
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for name in wanted:
        cls = classes[name]
        sel = ids == cls.id
        good = sel & ok
        stats.failed[name] = int(np.count_nonzero(sel & ~ok))
        stats.decoded[name] = int(np.count_nonzero(good))
        dt = mavlink_dtype(cls)
        rows = gather_rows(buf, start[good], plen[good], dt.itemsize)
        out[name] = (ts[good], rows.view(dt).reshape(-1))
    return out


# -- DataFlash --------------------------------------------------------------------------------

_DF_CHARS: dict[str, tuple[str, float]] = {
    "a": ("(32,)<i2", 1.0), "b": ("i1", 1.0), "B": ("u1", 1.0), "h": ("<i2", 1.0),
    "H": ("<u2", 1.0), "i": ("<i4", 1.0), "I": ("<u4", 1.0), "f": ("<f4", 1.0),
    "d": ("<f8", 1.0), "n": ("S4", 1.0), "N": ("S16", 1.0), "Z": ("S64", 1.0),
    "c": ("<i2", 0.01), "C": ("<u2", 0.01), "e": ("<i4", 0.01), "E": ("<u4", 0.01),
    "L": ("<i4", 1e-7), "M": ("u1", 1.0), "q": ("<i8", 1.0), "Q": ("<u8", 1.0),
}


@dataclass
class DFType:
    """A DataFlash message type from its FMT record."""

    type_id: int
    name: str
    length: int
    fmt: str
    labels: tuple[str, ...]
    count: int = 0

    def dtype(self) -> np.dtype[Any]:
        fields = []
        for ch, lab in zip(self.fmt, self.labels, strict=False):
            if ch not in _DF_CHARS:
                raise ValueError(f"format character {ch!r}")
            fields.append((lab, _DF_CHARS[ch][0]))
        dt = np.dtype(fields)
        if dt.itemsize != self.length - 3:
            raise ValueError(f"format {self.fmt!r} gives {dt.itemsize} bytes, FMT says "
                             f"{self.length - 3}")
        return dt


@dataclass
class DFStats:
    """Counts for the import report."""

    records: int = 0
    skipped_bytes: int = 0
    bad_fmt: list[str] = field(default_factory=list)


def _fmt_table(path: Path, fmts: np.ndarray) -> dict[int, DFType]:
    types: dict[int, DFType] = {128: DFType(128, "FMT", 89, "BBnNZ",
                                            ("Type", "Length", "Name", "Format", "Columns"))}
    with path.open("rb") as fh:
        raws = []
        for off in fmts:
            fh.seek(int(off) + 3)
            raws.append(fh.read(86))
    for raw in raws:
        ftid, flen, name, fmt, labels = struct.unpack("<BB4s16s64s", raw)
        if ftid == 128 or flen < 3:
            continue
        types[ftid] = DFType(ftid, name.rstrip(b"\x00").decode("ascii", "replace"), flen,
                             fmt.rstrip(b"\x00").decode("ascii", "replace"),
                             tuple(labels.rstrip(b"\x00").decode("ascii", "replace").split(",")))
    return types


#: DataFlash logs are walked in windows of this many bytes (plus the longest record), read into
#: memory one at a time: memory stays bounded by the window and the kept records, not the file.
DF_WINDOW = 64 << 20
_DF_OVERLAP = 256


def _df_walk(path: Path, step: Any) -> None:
    """Call ``step(window, limit, eof, offset) -> stop position`` over the file; each window
    starts where the previous walk stopped (a record is never split)."""
    total = path.stat().st_size
    if total > _MAX_LOG:
        raise LogReadError(path, f"{total} bytes is beyond what trackan reads")
    off = 0
    with path.open("rb") as fh:
        while off < total:
            fh.seek(off)
            want = min(DF_WINDOW + _DF_OVERLAP, total - off)
            buf = np.fromfile(fh, dtype=np.uint8, count=want)
            eof = off + want >= total
            pos = int(step(buf, want if eof else DF_WINDOW, eof, off))
            if eof:
                break
            off += max(pos, 1)


def _scan_df(path: Path, stats: DFStats) -> dict[int, DFType]:
    from trackan.io._bulk import df_scan  # lazy: start-up (numba kernels)

    lengths = np.zeros(256, dtype=np.int64)
    lengths[128] = 89
    counts = np.zeros(256, dtype=np.int64)
    fmts = np.zeros(65536, dtype=np.int64)
    state = {"nf": 0, "skipped": 0}

    def step(buf: np.ndarray, limit: int, eof: bool, off: int) -> int:
        pos, nf, skipped = df_scan(buf, limit, eof, lengths, counts, fmts, state["nf"], off)
        state["nf"] = int(nf)
        state["skipped"] += int(skipped)
        return int(pos)

    _df_walk(path, step)
    stats.records = int(counts.sum())
    stats.skipped_bytes = state["skipped"]
    types = _fmt_table(path, fmts[:state["nf"]])
    for tid, t in types.items():
        t.count = int(counts[tid])
    return types


def dataflash_types(path: Path) -> tuple[dict[str, int], float]:
    """(message type → count, duration [s] from the TimeUS fields) of a DataFlash log."""
    types = _scan_df(path, DFStats())
    tables = _decode_df(path, types, {t.name for t in types.values()
                                      if t.count and t.labels[:1] == ("TimeUS",)
                                      and t.fmt[:1] == "Q"}, DFStats())
    lo, hi = np.inf, -np.inf
    for cols in tables.values():
        us = cols["TimeUS"]
        us = us[us < 2**53]
        if us.size:
            lo, hi = min(lo, float(us.min())), max(hi, float(us.max()))
    counts = {t.name: t.count for t in types.values() if t.count}
    return counts, ((hi - lo) * 1e-6 if hi > lo else 0.0)


def _decode_df(path: Path, types: dict[int, DFType], wanted: set[str], stats: DFStats
               ) -> dict[str, dict[str, np.ndarray]]:
    from trackan.io._bulk import df_gather  # lazy: start-up (numba kernels)

    by_name = {t.name: t for t in types.values()}
    widths = np.zeros(256, dtype=np.int64)
    bases = np.zeros(256, dtype=np.int64)
    counts = np.zeros(256, dtype=np.int64)
    dtypes: dict[int, np.dtype[Any]] = {}
    base = 0
    for name in sorted(wanted):
        t = by_name.get(name)
        if t is None or not t.count:
            continue
        try:
            dtypes[t.type_id] = t.dtype()
        except ValueError as err:
            stats.bad_fmt.append(f"{name}: {err}")
            continue
        widths[t.type_id] = t.length - 3
        bases[t.type_id] = base
        counts[t.type_id] = t.count
        base += t.count * (t.length - 3)
        base = (base + 7) // 8 * 8  # each type's block starts 8-byte aligned
    flat = np.zeros(base, dtype=np.uint8)
    got = np.zeros(256, dtype=np.int64)
    lens = np.zeros(256, dtype=np.int64)
    lens[128] = 89
    if base:
        _df_walk(path, lambda buf, limit, eof, off: df_gather(buf, limit, eof, widths, bases,
                                                               counts, lens, flat, got))
    out: dict[str, dict[str, np.ndarray]] = {}
    for tid, dt in dtypes.items():
        t = types[tid]
        w = int(widths[tid])
        b = int(bases[tid])
        m = int(got[tid])
        raw = flat[b:b + m * w]
        rec = raw.view(dt)
        cols: dict[str, np.ndarray] = {}
        fields: Mapping[str, Any] = dt.fields or {}
        f32 = [lab for ch, lab in zip(t.fmt, t.labels, strict=False)
               if ch == "f" and lab in fields and fields[lab][1] % 4 == 0]
        if f32 and w % 4 == 0 and b % 4 == 0 and m:
            from trackan.io._bulk import widen_f32  # lazy: start-up (numba kernels)

            offs = np.array([fields[lab][1] // 4 for lab in f32], dtype=np.int64)
            wide = widen_f32(raw.view(np.float32), w // 4, offs, np.empty((len(f32), m)))
            cols.update(zip(f32, wide, strict=True))
        for ch, lab in zip(t.fmt, t.labels, strict=False):
            if lab in cols:
                continue
            col = rec[lab]
            scale = _DF_CHARS[ch][1]
            if col.dtype.kind in "iuf":
                col = col.astype(np.float64)
                cols[lab] = col * scale if scale != 1.0 else col
            else:
                cols[lab] = col
        out[t.name] = {lab: cols[lab] for lab in t.labels if lab in cols}
    return out


def read_dataflash(path: Path, wanted: set[str], stats: DFStats
                   ) -> dict[str, dict[str, np.ndarray]]:
    """Wanted type → field label → values (scaled), decoded in bulk, window by window."""
    types = _scan_df(path, stats)
    return _decode_df(path, types, wanted, stats)
