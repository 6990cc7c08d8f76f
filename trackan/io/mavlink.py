"""MAVLink telemetry logs (``.tlog``) and ArduPilot DataFlash logs (``.bin``).

No user path ever reaches ``pymavlink.mavutil.mavlink_connection`` (it runs files whose path
contains ``/bin/`` and opens sockets for some path shapes): both formats are framed here and
decoded with pymavlink's parsers only.

* tlog: records of an 8-byte big-endian µs timestamp and a MAVLink 1 (0xFE) or 2 (0xFD) frame.
  Frames are walked once; only the wanted message ids are decoded, with the MAVLink 2
  ardupilotmega dialect imported explicitly (WHEEL_DISTANCE exists only there), whose decoder
  checks the CRC. Bytes that do not frame are skipped until the next plausible record and
  counted.
* DataFlash: records ``A3 95 <type> <payload>``; FMT records (type 128) give each type's length,
  name, format characters and labels; wanted types are decoded in bulk with numpy structured
  dtypes built from the FMT format (scaled types c/C/e/E ×0.01, L ×1e-7). A declared length
  beyond the file is a stop, not an allocation.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from trackan.errors import LogReadError

__all__ = ["DFType", "dataflash_types", "iter_tlog", "read_dataflash", "tlog_types"]

_MAX_LOG = 16 << 30  # refuse absurd sizes rather than allocate


def _mav2() -> Any:
    from pymavlink.dialects.v20 import ardupilotmega

    return ardupilotmega


@dataclass
class TlogStats:
    """Counts for the import report."""

    frames: int = 0
    decoded: dict[str, int] = field(default_factory=dict)
    failed: dict[str, int] = field(default_factory=dict)
    skipped_bytes: int = 0
    counts: dict[str, int] = field(default_factory=dict)


def _frames(data: bytes | memoryview, stats: TlogStats) -> Iterator[tuple[int, int, int, int]]:
    """(timestamp_us, frame_start, frame_len, msgid) of every record."""
    n = len(data)
    pos = 0
    while pos + 8 + 8 <= n:
        magic = data[pos + 8]
        if magic == 0xFD:
            plen = data[pos + 9]
            flen = 12 + plen + (13 if data[pos + 10] & 0x01 else 0)
            msgid = data[pos + 15] | (data[pos + 16] << 8) | (data[pos + 17] << 16)
        elif magic == 0xFE:
            plen = data[pos + 9]
            flen = 8 + plen
            msgid = data[pos + 13]
        else:
            stats.skipped_bytes += 1
            pos += 1
            continue
        if pos + 8 + flen > n:
            stats.skipped_bytes += n - pos
            return
        ts = int.from_bytes(data[pos:pos + 8], "big")
        stats.frames += 1
        yield ts, pos + 8, flen, msgid
        pos += 8 + flen


def tlog_types(path: Path) -> tuple[dict[str, int], float]:
    """(message type → count, duration [s]) of a tlog (frames walked, nothing decoded)."""
    mav = _mav2()
    stats = TlogStats()
    data = _read(path)
    counts: dict[str, int] = {}
    lo = hi = None
    for ts, _, _, msgid in _frames(data, stats):
        name = mav.mavlink_map[msgid].msgname if msgid in mav.mavlink_map else f"ID{msgid}"
        counts[name] = counts.get(name, 0) + 1
        lo = ts if lo is None else min(lo, ts)
        hi = ts if hi is None else max(hi, ts)
    return counts, ((hi - lo) * 1e-6 if lo is not None and hi is not None else 0.0)


def _read(path: Path) -> bytes:
    size = path.stat().st_size
    if size > _MAX_LOG:
        raise LogReadError(path, f"{size} bytes is beyond what trackan reads in one piece")
    return path.read_bytes()


def iter_tlog(path: Path, wanted: set[str], stats: TlogStats) -> Iterator[tuple[int, Any]]:
    """(timestamp [µs], decoded message) for the wanted message types."""
    mav = _mav2()
    ids = {cls.id: cls.msgname for cls in mav.mavlink_map.values() if cls.msgname in wanted}
    unknown = wanted - set(ids.values())
    if unknown:
        raise LogReadError(path, f"message type(s) {', '.join(sorted(unknown))} are not in the "
                                 "MAVLink 2 ardupilotmega dialect")
    parser = mav.MAVLink(None)
    parser.robust_parsing = True
    data = _read(path)
    for ts, start, flen, msgid in _frames(data, stats):
        name = ids.get(msgid)
        if name is None:
            continue
        try:
            msg = parser.decode(bytearray(data[start:start + flen]))
        except Exception:  # pymavlink raises MAVError and struct errors on bad frames
            stats.failed[name] = stats.failed.get(name, 0) + 1
            continue
        stats.decoded[name] = stats.decoded.get(name, 0) + 1
        yield ts, msg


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


def _walk_df(data: bytes, stats: DFStats) -> tuple[dict[int, DFType], dict[int, list[int]]]:
    """FMT table and the offsets of every record, by type."""
    types: dict[int, DFType] = {128: DFType(128, "FMT", 89, "BBnNZ",
                                            ("Type", "Length", "Name", "Format", "Columns"))}
    offsets: dict[int, list[int]] = {}
    n = len(data)
    pos = 0
    while pos + 3 <= n:
        if data[pos] != 0xA3 or data[pos + 1] != 0x95:
            stats.skipped_bytes += 1
            pos += 1
            continue
        tid = data[pos + 2]
        t = types.get(tid)
        if t is None:
            stats.skipped_bytes += 1
            pos += 1
            continue
        if pos + t.length > n:
            stats.skipped_bytes += n - pos
            break
        if tid == 128:
            ftid, flen, name, fmt, labels = struct.unpack_from("<BB4s16s64s", data, pos + 3)
            nm = name.rstrip(b"\x00").decode("ascii", "replace")
            fm = fmt.rstrip(b"\x00").decode("ascii", "replace")
            lb = tuple(labels.rstrip(b"\x00").decode("ascii", "replace").split(","))
            if flen >= 3 and ftid != 128:
                types[ftid] = DFType(ftid, nm, flen, fm, lb)
        stats.records += 1
        offsets.setdefault(tid, []).append(pos)
        pos += t.length
    for tid, offs in offsets.items():
        types[tid].count = len(offs)
    return types, offsets


def dataflash_types(path: Path) -> tuple[dict[str, int], float]:
    """(message type → count, duration [s] from the TimeUS fields) of a DataFlash log."""
    data = _read(path)
    types, offsets = _walk_df(data, DFStats())
    lo, hi = np.inf, -np.inf
    buf = np.frombuffer(data, dtype=np.uint8)
    for t in types.values():
        if not t.count or not t.labels or t.labels[0] != "TimeUS" or t.fmt[:1] != "Q":
            continue
        offs = np.asarray(offsets[t.type_id], dtype=np.int64)
        us = buf[offs[:, None] + 3 + np.arange(8)[None, :]].copy().view("<u8").reshape(-1)
        us = us[us < 2**53]
        if us.size:
            lo, hi = min(lo, float(us.min())), max(hi, float(us.max()))
    counts = {t.name: t.count for t in types.values() if t.count}
    return counts, ((hi - lo) * 1e-6 if hi > lo else 0.0)


def read_dataflash(path: Path, wanted: set[str], stats: DFStats
                   ) -> dict[str, dict[str, np.ndarray]]:
    """Wanted type → field label → values (scaled), decoded in bulk."""
    data = _read(path)
    types, offsets = _walk_df(data, stats)
    by_name = {t.name: t for t in types.values()}
    out: dict[str, dict[str, np.ndarray]] = {}
    buf = np.frombuffer(data, dtype=np.uint8)
    for name in wanted:
        t = by_name.get(name)
        if t is None:
            continue
        try:
            dt = t.dtype()
        except ValueError as err:
            stats.bad_fmt.append(f"{name}: {err}")
            continue
        offs = np.asarray(offsets.get(t.type_id, []), dtype=np.int64)
        rows = buf[(offs[:, None] + 3 + np.arange(t.length - 3)[None, :])] if offs.size else (
            np.zeros((0, t.length - 3), dtype=np.uint8))
        rec = np.ascontiguousarray(rows).view(dt).reshape(-1)
        cols: dict[str, np.ndarray] = {}
        for ch, lab in zip(t.fmt, t.labels, strict=False):
            col = rec[lab]
            scale = _DF_CHARS[ch][1]
            cols[lab] = col.astype(np.float64) * scale if col.dtype.kind in "iuf" else col
        out[name] = cols
    return out
