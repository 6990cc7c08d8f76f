# mypy: disable-error-code="assignment"
"""ROS 1 bags (format 2.0) in bulk: the index read first, only the chunks that hold a mapped
connection inflated, their records walked in a compiled pass.

Record layout (ROS bag format 2.0, as rosbags' ``rosbag1.reader`` reads it): ``header_len u32,
header (fields: len u32, name=value), data_len u32, data``. The bag header record (op 0x03)
gives the index position; there the Connection records (op 0x07: conn, topic; data: the
connection header with type and message_definition) and Chunk Info records (op 0x06: chunk
position, and per connection its message count) say which chunks to read. A chunk (op 0x05,
compression none/bz2/lz4, declared uncompressed size) is checked against the reading budget,
inflated with a cap at its declared size, and walked: Message Data records (op 0x02: conn,
time) of the wanted connections go to the sink. A bag whose index cannot be read (cut, or
never written) is walked from the start instead, with a warning.
"""

from __future__ import annotations

import bz2
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from trackan._numba import njit
from trackan.errors import LogReadError
from trackan.io._limits import Budget, clean_text, inflate
from trackan.io._rostypes import Channel

__all__ = ["MAGIC", "bag_index", "read_bag", "walk_chunk"]

MAGIC = b"#ROSBAG V2.0\n"
_MAX_HEADER = 1 << 20
_MAX_CONN = 1 << 20
_KEEP = 2


def _fields(header: bytes | memoryview) -> dict[str, bytes]:
    """``name=value`` fields of a record header; raises ValueError when they do not fit."""
    out: dict[str, bytes] = {}
    h = memoryview(header)
    p = 0
    while p < len(h):
        if p + 4 > len(h):
            raise ValueError("header field cut")
        n = int.from_bytes(h[p:p + 4], "little")
        if p + 4 + n > len(h):
            raise ValueError("header field beyond the header")
        raw = bytes(h[p + 4:p + 4 + n])
        name, eq, value = raw.partition(b"=")
        if not eq:
            raise ValueError("header field without '='")
        out[name.decode("ascii", "replace")] = value
        p += 4 + n
    return out


def _u(b: bytes | None, n: int) -> int:
    if b is None or len(b) < n:
        raise ValueError("header field missing or short")
    return int.from_bytes(b[:n], "little")


@njit(cache=True, inline="always")
def _u32(buf, p):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    return (np.int64(buf[p]) | (np.int64(buf[p + 1]) << 8) | (np.int64(buf[p + 2]) << 16)
            | (np.int64(buf[p + 3]) << 24))


@njit(cache=True)
def walk_chunk(buf, want, fill, m_start, m_len, m_ns, m_conn, o_start, o_len):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """Walk the records of one inflated chunk. Message Data records (op 2) whose conn has
    ``want[conn] != 0`` (conn ids beyond ``want`` count as unknown, kept) are listed (data
    start, length, time [ns], conn); Connection records (op 7) by (start, total length).
    Returns (stop position, messages, connections, damaged)."""
    n = buf.shape[0]
    pos = 0
    km = 0
    ko = 0
    bad = 0
    nw = want.shape[0]
    while pos + 4 <= n:
        hl = _u32(buf, pos)
        if pos + 4 + hl + 4 > n:
            bad = 1
            break
        h = pos + 4
        he = h + hl
        op = -1
        conn = -1
        sec = -1
        nsec = -1
        p = h
        while p + 4 <= he:
            fl = _u32(buf, p)
            f = p + 4
            if f + fl > he:
                bad = 1
                break
            # field names: "op" (1 byte value), "conn" (u32), "time" (u32 sec, u32 nsec)
            if fl >= 3 and buf[f] == 111 and buf[f + 1] == 112 and buf[f + 2] == 61:
                if fl >= 4:
                    op = np.int64(buf[f + 3])
            elif fl >= 5 and buf[f] == 99 and buf[f + 1] == 111 and buf[f + 2] == 110 \
                    and buf[f + 3] == 110 and buf[f + 4] == 61:
                if fl >= 9:
                    conn = _u32(buf, f + 5)
            elif fl >= 13 and buf[f] == 116 and buf[f + 1] == 105 and buf[f + 2] == 109 \
                    and buf[f + 3] == 101 and buf[f + 4] == 61:
                sec = _u32(buf, f + 5)
                nsec = _u32(buf, f + 9)
            p = f + fl
        if bad:
            break
        dl = _u32(buf, he)
        d = he + 4
        if d + dl > n:
            bad = 1
            break
        if op == 2 and conn >= 0 and sec >= 0:
            w = want[conn] if conn < nw else _KEEP
            if w != 0:
                if fill:
                    m_start[km] = d
                    m_len[km] = dl
                    m_ns[km] = sec * 1_000_000_000 + nsec
                    m_conn[km] = conn
                km += 1
        elif op == 7:
            if fill:
                o_start[ko] = pos
                o_len[ko] = d + dl - pos
            ko += 1
        pos = d + dl
    return pos, km, ko, bad


class _Record:
    """One top-level record read from the file: header fields and where its data is."""

    def __init__(self, fh: BinaryIO, pos: int, size: int) -> None:
        fh.seek(pos)
        head = fh.read(4)
        if len(head) < 4:
            raise ValueError("the file ends in a record")
        hl = int.from_bytes(head, "little")
        if hl > _MAX_HEADER or pos + 8 + hl > size:
            raise ValueError(f"a record header of {hl} bytes at byte {pos}")
        self.fields = _fields(fh.read(hl))
        self.data_len = int.from_bytes(fh.read(4), "little")
        self.data_pos = pos + 8 + hl
        self.end = self.data_pos + self.data_len
        self.truncated = self.end > size
        op = self.fields.get("op")
        self.op = op[0] if op else -1


def _connection(fields: dict[str, bytes], data: bytes) -> tuple[int, Channel]:
    conn = _u(fields.get("conn"), 4)
    topic = fields.get("topic", b"").decode("utf-8", "replace")
    ch = _fields(data)
    msgtype = ch.get("type", b"").decode("utf-8", "replace")
    if "/msg/" not in msgtype and msgtype.count("/") == 1:
        msgtype = msgtype.replace("/", "/msg/")
    definition = ch.get("message_definition", b"").decode("utf-8", "replace")
    return conn, Channel(topic or ch.get("topic", b"").decode("utf-8", "replace"), msgtype,
                         "ros1", definition)


def bag_index(fh: BinaryIO, size: int) -> tuple[dict[int, Channel],
                                                list[tuple[int, dict[int, int], int, int]]]:
    """(conn → Channel, chunks as (position, conn → count, start ns, end ns)) from the bag's
    index; raises ValueError when the index is missing or damaged."""
    fh.seek(len(MAGIC))
    hdr = _Record(fh, len(MAGIC), size)
    if hdr.op != 3:
        raise ValueError("no bag header record")
    index_pos = _u(hdr.fields.get("index_pos"), 8)
    n_conn = _u(hdr.fields.get("conn_count"), 4)
    n_chunk = _u(hdr.fields.get("chunk_count"), 4)
    if not len(MAGIC) < index_pos < size or n_conn > _MAX_CONN or n_chunk > _MAX_CONN:
        raise ValueError("the bag header points outside the file (unindexed?)")
    conns: dict[int, Channel] = {}
    chunks: list[tuple[int, dict[int, int], int, int]] = []
    pos = index_pos
    while pos < size:
        rec = _Record(fh, pos, size)
        if rec.truncated or rec.data_len > _MAX_HEADER * 64:
            raise ValueError("the index is cut short")
        fh.seek(rec.data_pos)
        data = fh.read(rec.data_len)
        if rec.op == 7:
            cid, ch = _connection(rec.fields, data)
            conns[cid] = ch
        elif rec.op == 6:
            cpos = _u(rec.fields.get("chunk_pos"), 8)
            count = _u(rec.fields.get("count"), 4)
            t0, t1 = rec.fields.get("start_time", b""), rec.fields.get("end_time", b"")
            per: dict[int, int] = {}
            for k in range(min(count, len(data) // 8)):
                per[int.from_bytes(data[8 * k:8 * k + 4], "little")] = int.from_bytes(
                    data[8 * k + 4:8 * k + 8], "little")
            chunks.append((cpos, per, _ns(t0), _ns(t1)))
        pos = rec.end
    if len(conns) < n_conn or len(chunks) < n_chunk:
        raise ValueError("the index lists fewer records than the bag header says")
    return conns, chunks


def _ns(t: bytes) -> int:
    return (int.from_bytes(t[:4], "little") * 10**9 + int.from_bytes(t[4:8], "little")
            if len(t) >= 8 else 0)


class _Reader:
    def __init__(self, path: Path, fh: BinaryIO, size: int, sink: Any, budget: Budget) -> None:
        self.path, self.fh, self.size, self.sink, self.budget = path, fh, size, sink, budget
        self.known: dict[int, Channel] = {}
        self.want = np.zeros(0, dtype=np.uint8)

    def add(self, cid: int, ch: Channel) -> None:
        if cid in self.known:
            return
        self.known[cid] = ch
        if self.sink.wants(ch.topic):
            self.sink.add_channel(cid, ch)
        if cid < _MAX_CONN:
            if cid >= self.want.size:
                grown = np.full(max(cid + 1, 2 * self.want.size), _KEEP, dtype=np.uint8)
                grown[:self.want.size] = self.want
                self.want = grown
            self.want[cid] = 1 if self.sink.wants(ch.topic) else 0

    def chunk(self, pos: int) -> None:
        what = f"chunk at byte {pos} of {self.path.name}"
        try:
            rec = _Record(self.fh, pos, self.size)
        except ValueError as err:
            self.sink.warn(f"{what}: {err}; skipped")
            return
        if rec.op != 5:
            self.sink.warn(f"{what}: not a chunk record; skipped")
            return
        compression = rec.fields.get("compression", b"none").decode("ascii", "replace")
        try:
            declared = _u(rec.fields.get("size"), 4)
        except ValueError:
            self.sink.warn(f"{what}: no size field; skipped")
            return
        avail = min(rec.data_len, self.size - rec.data_pos)
        self.budget.check(self.path, what, declared, avail)
        if avail > self.budget.max_memory:
            raise LogReadError(self.path, f"{what} is {avail} bytes, beyond the reading budget "
                                          f"of {self.budget.max_memory} bytes")
        self.fh.seek(rec.data_pos)
        data = self.fh.read(avail)
        if rec.truncated:
            out = _partial(data, compression, declared)
            self.sink.warn(f"{what} is cut short by the end of the file; kept the records "
                           "that were whole")
        else:
            try:
                out = inflate(self.path, what, data, compression, declared, self.budget)
            except LogReadError as err:
                self.sink.warn(f"{clean_text(err.reason)}; skipped")
                return
        self.walk(np.frombuffer(out, dtype=np.uint8), what, rec.truncated)

    def walk(self, buf: np.ndarray, what: str, cut: bool) -> None:
        z = np.zeros(0, dtype=np.int64)
        want = self.want if self.want.size else np.zeros(1, dtype=np.uint8)
        _, km, ko, _ = walk_chunk(buf, want, False, z, z, z, z, z, z)
        ms, ml, mt, mc = (np.zeros(km, dtype=np.int64) for _ in range(4))
        os_, ol = np.zeros(ko, dtype=np.int64), np.zeros(ko, dtype=np.int64)
        stop, _, _, bad = walk_chunk(buf, want, True, ms, ml, mt, mc, os_, ol)
        raw = buf.tobytes() if ko else b""
        for s, ln in zip(os_.tolist(), ol.tolist(), strict=True):
            try:
                hl = int.from_bytes(raw[s:s + 4], "little")
                f = _fields(raw[s + 4:s + 4 + hl])
                self.add(*_connection(f, raw[s + 8 + hl:s + ln]))
            except ValueError:
                self.sink.warn(f"{what}: a damaged connection record; skipped")
        if bad and not cut:
            self.sink.warn(f"{what} holds a damaged record at byte {stop} of its {buf.size}; "
                           f"kept the {km} message(s) before it")
        if not km:
            return
        w = np.array([self.want[c] if c < self.want.size else _KEEP for c in mc.tolist()]) \
            if mc.max() >= self.want.size else self.want[mc]
        keep = w == 1
        for cid in np.unique(mc[keep]):
            sel = keep & (mc == cid)
            self.sink.batch(int(cid), buf, ms[sel], ml[sel], mt[sel])

    def scan(self) -> None:
        """No usable index: every top-level record from the start."""
        pos = len(MAGIC)
        while pos < self.size:
            try:
                rec = _Record(self.fh, pos, self.size)
            except ValueError as err:
                self.sink.warn(f"{self.path.name}: stopped at byte {pos} ({err}); kept what "
                               "was read before it")
                return
            if rec.op == 5:
                self.chunk(pos)
            elif rec.op == 7 and not rec.truncated and rec.data_len <= _MAX_HEADER * 64:
                self.fh.seek(rec.data_pos)
                try:
                    self.add(*_connection(rec.fields, self.fh.read(rec.data_len)))
                except ValueError:
                    self.sink.warn(f"{self.path.name}: a damaged connection record at byte "
                                   f"{pos}; skipped")
            if rec.truncated:
                return
            pos = rec.end


def _partial(data: bytes, compression: str, declared: int) -> bytes:
    """What a cut chunk still inflates to (never more than it declares)."""
    try:
        if compression == "bz2":
            return bz2.BZ2Decompressor().decompress(data, max_length=declared)
        if compression == "lz4":
            # lazy: start-up (lz4, for lz4-compressed data only)
            import lz4.frame  # type: ignore[import-untyped]

            return bytes(lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=declared))
    except Exception:
        return b""
    return data[:declared]


def read_bag(path: Path, sink: Any, budget: Budget) -> None:
    """Hand the wanted connections' messages of a ROS 1 bag to ``sink``."""
    size = path.stat().st_size
    with path.open("rb") as fh:
        if fh.read(len(MAGIC)) != MAGIC:
            raise LogReadError(path, "not a ROS1 bag (no '#ROSBAG V2.0' line)")
        rd = _Reader(path, fh, size, sink, budget)
        try:
            conns, chunks = bag_index(fh, size)
        except ValueError as err:
            sink.warn(f"{clean_text(path.name)}: no readable index ({err}); read from the "
                      "start")
            rd.scan()
            return
        for cid, ch in conns.items():
            rd.add(cid, ch)
        for cid, ch in conns.items():
            if sink.wants(ch.topic):
                n = sum(per.get(cid, 0) for _, per, _, _ in chunks)
                if n > size // 30:  # a Message Data record takes 30 bytes at least
                    sink.warn(f"{clean_text(ch.topic)}: the index lists {n} messages, more than "
                              f"a file of {size} bytes can hold; not used")
                    continue
                sink.expect(ch.topic, n)
        for cpos, per, _, _ in sorted(chunks):
            if per and not any(c < rd.want.size and rd.want[c] == 1 for c in per):
                continue
            rd.chunk(cpos)
