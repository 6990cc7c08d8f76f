# mypy: disable-error-code="assignment"
"""MCAP in bulk: the records walked in a compiled pass, chunks inflated one at a time.

Record layout (the MCAP specification, as the ``mcap`` library reads it): ``opcode u8,
length u64, content``. With a readable summary (footer → summary section: schemas, channels,
statistics, chunk indexes) only the chunks whose message indexes list a mapped channel are read
and inflated; a chunk without message-index offsets is read to be safe. Without a summary (a
cut file) the data section is walked from the start in windows of `WINDOW` bytes. Each chunk
is checked against the reading budget before it is inflated (`trackan.io._limits`), inflated
with a cap at its declared size, and its CRC checked when it has one; a damaged chunk is
skipped with a warning and the rest read. Inside a chunk (or a window) one compiled walk
(`records`) keeps the Message records of the wanted channels and the positions of Schema and
Channel records; the messages go to a `RosSink` in batches, one per channel and chunk.
"""

from __future__ import annotations

import zlib
from collections.abc import Hashable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from trackan._numba import njit
from trackan.errors import LogReadError
from trackan.io._limits import Budget, clean_text, inflate
from trackan.io._rostypes import Channel

__all__ = ["MAGIC", "McapSummary", "read_mcap", "records", "summary"]

MAGIC = b"\x89MCAP0\r\n"
WINDOW = 64 << 20
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 1, 2, 3, 4, 5, 6
_OP_CHUNK_INDEX, _OP_STATISTICS, _OP_DATA_END = 8, 11, 15
_MAX_SUMMARY = 64 << 20
_KEEP = 2  # want[]: 0 = a known channel not wanted, 1 = wanted, 2 = not known yet (kept)


@njit(cache=True, inline="always")
def _u64(buf, p):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """A little-endian u64 as int64; 2^62 for anything ≥ 2^63 (never fits)."""
    if buf[p + 7] >= 0x80:
        return np.int64(1) << 62
    v = np.int64(0)
    for k in range(7, -1, -1):
        v = (v << 8) | np.int64(buf[p + k])
    return v


@njit(cache=True)
def records(buf, pos, hi, want, fill, m_start, m_len, m_log, m_ch, o_op, o_start, o_len):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """Walk the records in ``buf[pos:hi]``; keep Message records whose channel has
    ``want[id] != 0`` and the (opcode, start, length) of Schema, Channel, Chunk and Data End
    records (filled in when ``fill``). Returns (stop position, messages, others, damaged):
    the walk stops at the first record that does not fit, after a Data End record, or at a
    Message record too short to hold its own header (damaged = 1)."""
    km = 0
    ko = 0
    bad = 0
    while pos + 9 <= hi:
        op = buf[pos]
        ln = _u64(buf, pos + 1)
        body = pos + 9
        if ln > hi - body:
            break
        if op == 5:
            if ln < 22:
                bad = 1
                break
            cid = np.int64(buf[body]) | (np.int64(buf[body + 1]) << 8)
            if want[cid] != 0:
                if fill:
                    m_start[km] = body + 22
                    m_len[km] = ln - 22
                    m_log[km] = _u64(buf, body + 6)
                    m_ch[km] = cid
                km += 1
        elif op == 3 or op == 4 or op == 6 or op == 15:  # noqa: PLR1714 - compiled
            if fill:
                o_op[ko] = op
                o_start[ko] = body
                o_len[ko] = ln
            ko += 1
            if op == 15:
                pos = body + ln
                break
        pos = body + ln
    return pos, km, ko, bad


def _walk(buf: np.ndarray, want: np.ndarray) -> tuple[int, np.ndarray, np.ndarray, np.ndarray,
                                                      np.ndarray, list[tuple[int, int, int]],
                                                      bool]:
    z = np.zeros(0, dtype=np.int64)
    stop, km, ko, bad = records(buf, 0, buf.size, want, False, z, z, z, z, z, z, z)
    ms, ml, mt, mc = (np.zeros(km, dtype=np.int64) for _ in range(4))
    oo, os_, ol = (np.zeros(ko, dtype=np.int64) for _ in range(3))
    records(buf, 0, buf.size, want, True, ms, ml, mt, mc, oo, os_, ol)
    others = list(zip(oo.tolist(), os_.tolist(), ol.tolist(), strict=True))
    return int(stop), ms, ml, mt, mc, others, bool(bad)


class _Cursor:
    """Little-endian fields out of one record's content; raises ValueError past its end."""

    def __init__(self, data: bytes | memoryview) -> None:
        self.d = memoryview(data)
        self.p = 0

    def take(self, n: int) -> memoryview:
        if n < 0 or self.p + n > len(self.d):
            raise ValueError("record ends early")
        out = self.d[self.p:self.p + n]
        self.p += n
        return out

    def u(self, n: int) -> int:
        return int.from_bytes(self.take(n), "little")

    def text(self) -> str:
        return bytes(self.take(self.u(4))).decode("utf-8", "replace")

    def blob(self) -> bytes:
        return bytes(self.take(self.u(4)))


@dataclass
class McapSummary:
    """What the summary section says (empty when the file has none)."""

    schemas: dict[int, tuple[str, str, bytes]] = field(default_factory=dict)
    channels: dict[int, tuple[str, str, int, str]] = field(default_factory=dict)
    counts: dict[int, int] | None = None
    start_ns: int | None = None
    end_ns: int | None = None
    chunks: list[tuple[int, int, tuple[int, ...]]] = field(default_factory=list)
    message_count: int | None = None


def _schema(c: _Cursor) -> tuple[int, tuple[str, str, bytes]]:
    sid = c.u(2)
    return sid, (c.text(), c.text(), c.blob())


def _channel(c: _Cursor) -> tuple[int, tuple[str, str, int, str]]:
    """(id, (topic, message encoding, schema id, offered_qos_profiles metadata))."""
    cid = c.u(2)
    sid = c.u(2)
    topic = c.text()
    enc = c.text()
    qos = ""
    try:
        m = _Cursor(c.take(c.u(4)))
        while m.p < len(m.d):
            k, v = m.text(), m.text()
            if k == "offered_qos_profiles":
                qos = v
    except ValueError:
        pass
    return cid, (topic, enc, sid, qos)


def summary(fh: BinaryIO, size: int) -> McapSummary | None:
    """The summary section via the footer, or None (no summary, or not readable)."""
    if size < 8 + 9 + 20 + 8 + 8:
        return None
    fh.seek(size - 8 - 29)
    tail = fh.read(37)
    if tail[-8:] != MAGIC or tail[0] != _OP_FOOTER or int.from_bytes(tail[1:9], "little") != 20:
        return None
    start = int.from_bytes(tail[9:17], "little")
    end = size - 8 - 29
    if start == 0:
        return McapSummary()
    if not 8 <= start <= end or end - start > _MAX_SUMMARY:
        return None
    fh.seek(start)
    data = memoryview(fh.read(end - start))
    out = McapSummary()
    p = 0
    while p + 9 <= len(data):
        op = data[p]
        ln = int.from_bytes(data[p + 1:p + 9], "little")
        if p + 9 + ln > len(data):
            return None
        c = _Cursor(data[p + 9:p + 9 + ln])
        if op == _OP_SCHEMA:
            k, v = _schema(c)
            out.schemas[k] = v
        elif op == _OP_CHANNEL:
            k2, v2 = _channel(c)
            out.channels[k2] = v2
        elif op == _OP_STATISTICS:
            out.message_count = c.u(8)
            c.take(2 + 4 + 4 + 4 + 4)
            out.start_ns, out.end_ns = c.u(8), c.u(8)
            m = _Cursor(c.take(c.u(4)))
            counts: dict[int, int] = {}
            while m.p < len(m.d):
                cid = m.u(2)
                counts[cid] = m.u(8)
            out.counts = counts
        elif op == _OP_CHUNK_INDEX:
            c.take(16)
            off, length = c.u(8), c.u(8)
            m = _Cursor(c.take(c.u(4)))
            ids = []
            while m.p < len(m.d):
                ids.append(m.u(2))
                m.u(8)
            out.chunks.append((off, length, tuple(ids)))
        p += 9 + ln
    return out


class _State:
    """Schemas and channels seen so far in one file, and the want table."""

    def __init__(self, path: Path, sink: Any, fkey: Hashable, budget: Budget) -> None:
        self.path = path
        self.sink = sink
        self.fkey = fkey
        self.budget = budget
        self.schemas: dict[int, tuple[str, str, bytes]] = {}
        self.channels: dict[int, tuple[str, str, int, str]] = {}
        self.want = np.full(65536, _KEEP, dtype=np.uint8)
        self.orphans = 0
        self.chunks_read = 0
        self.chunks_skipped = 0

    def add_schema(self, sid: int, v: tuple[str, str, bytes]) -> None:
        self.schemas.setdefault(sid, v)

    def add_channel(self, cid: int, v: tuple[str, str, int, str]) -> None:
        if cid in self.channels:
            return
        self.channels[cid] = v
        topic, enc, sid, qos = v
        self.want[cid] = 1 if self.sink.wants(topic) else 0
        if self.want[cid]:
            name, senc, data = self.schemas.get(sid, ("", "", b""))
            definition = data.decode("utf-8", "replace") if senc in ("ros2msg", "ros1msg") \
                else None
            if sid and sid not in self.schemas:
                enc = enc if enc == "json" else f"{enc} (schema {sid} missing)"
            self.sink.add_channel((self.fkey, cid), Channel(topic, name, enc, definition,
                                                            qos=qos))

    def others(self, buf: bytes | memoryview, others: list[tuple[int, int, int]],
               chunk_base: int | None) -> None:
        for op, s, ln in others:
            c = _Cursor(buf[s:s + ln])
            try:
                if op == _OP_SCHEMA:
                    self.add_schema(*_schema(c))
                elif op == _OP_CHANNEL:
                    self.add_channel(*_channel(c))
                elif op == _OP_CHUNK and chunk_base is not None:
                    self.chunk(buf[s:s + ln], chunk_base + s - 9)
            except ValueError:
                self.sink.warn(f"{self.path.name}: a damaged record at byte "
                               f"{(chunk_base or 0) + s - 9}; skipped")

    def messages(self, buf: np.ndarray, ms: np.ndarray, ml: np.ndarray, mt: np.ndarray,
                 mc: np.ndarray) -> None:
        if not ms.size:
            return
        keep = self.want[mc] == 1
        self.orphans += int(np.count_nonzero(self.want[mc] == _KEEP))
        if not keep.all():
            ms, ml, mt, mc = ms[keep], ml[keep], mt[keep], mc[keep]
        for cid in np.unique(mc):
            sel = mc == cid
            self.sink.batch((self.fkey, int(cid)), buf, ms[sel], ml[sel], mt[sel])

    def chunk(self, rec: bytes | memoryview, offset: int) -> None:
        """One Chunk record's content: budget check, inflate, CRC, walk."""
        what = f"chunk at byte {offset} of {self.path.name}"
        try:
            c = _Cursor(rec)
            c.take(16)
            declared, crc = c.u(8), c.u(4)
            compression = c.text()
            n = c.u(8)
            data = c.take(n)
        except ValueError:
            self.sink.warn(f"{what} is cut short; skipped")
            return
        self.budget.check(self.path, what, declared, len(data))
        try:
            out = inflate(self.path, what, data, compression, declared, self.budget)
        except LogReadError as err:
            self.sink.warn(f"{err.reason}; skipped")
            return
        if crc and zlib.crc32(out) != crc:
            self.sink.warn(f"{what} fails its CRC check; its messages were skipped")
            return
        self.chunks_read += 1
        buf = np.frombuffer(out, dtype=np.uint8)
        stop, ms, ml, mt, mc, others, bad = _walk(buf, self.want)
        self.others(out, others, None)
        if bad or stop != buf.size:
            self.sink.warn(f"{what} holds a damaged record at byte {stop} of its "
                           f"{buf.size}; kept the {ms.size} message(s) before it")
        self.messages(buf, ms, ml, mt, mc)


def read_mcap(path: Path, sink: Any, budget: Budget, fkey: Hashable = 0) -> McapSummary | None:
    """Hand the wanted channels' messages of one MCAP file to ``sink`` (a `RosSink` or
    anything with its methods). Returns the summary when the file has a readable one."""
    size = path.stat().st_size
    with path.open("rb") as fh:
        if fh.read(8) != MAGIC:
            raise LogReadError(path, "not an MCAP file (no magic)")
        try:
            summ = summary(fh, size)
        except ValueError:
            summ = None
        st = _State(path, sink, fkey, budget)
        if summ is None:
            sink.warn(f"{clean_text(path.name)}: no readable summary (truncated?); scanning")
        else:
            for sid, v in summ.schemas.items():
                st.add_schema(sid, v)
            for cid, v2 in summ.channels.items():
                st.add_channel(cid, v2)
            if summ.counts is not None:
                most = size // 31  # the shortest Message record is 31 bytes
                for cid, n in summ.counts.items():
                    if cid not in summ.channels:
                        continue
                    topic = summ.channels[cid][0]
                    if n > most:
                        sink.warn(f"{clean_text(topic)}: the summary lists {n} messages, more "
                                  f"than a file of {size} bytes can hold; not used")
                        continue
                    sink.expect(topic, n)
        if summ is not None and summ.chunks:
            for off, length, ids in sorted(summ.chunks):
                if ids and not any(st.want[i] == 1 for i in ids):
                    st.chunks_skipped += 1
                    continue
                _read_chunk_at(fh, size, off, length, st)
        else:
            _scan(fh, size, st)
    if st.orphans:
        sink.warn(f"{clean_text(path.name)}: {st.orphans} message(s) on channels without a "
                  "Channel record were skipped")
    return summ


def _read_chunk_at(fh: BinaryIO, size: int, off: int, length: int, st: _State) -> None:
    if not 8 <= off < size - 9:
        st.sink.warn(f"{st.path.name}: the summary points at a chunk at byte {off}, outside "
                     "the file; skipped")
        return
    fh.seek(off)
    head = fh.read(9)
    ln = int.from_bytes(head[1:9], "little")
    if head[0] != _OP_CHUNK or off + 9 + ln > size:
        st.sink.warn(f"{st.path.name}: no chunk where the summary says (byte {off}); skipped")
        return
    if ln > st.budget.max_memory:
        raise LogReadError(st.path, f"chunk at byte {off} is {ln} bytes compressed, beyond "
                                    f"the reading budget of {st.budget.max_memory} bytes")
    st.chunk(fh.read(ln), off)


def _scan(fh: BinaryIO, size: int, st: _State) -> None:
    """Walk the data section from the start, window by window."""
    pos = 8
    while pos + 9 <= size:
        fh.seek(pos)
        win = fh.read(min(WINDOW, size - pos))
        buf = np.frombuffer(win, dtype=np.uint8)
        stop, ms, ml, mt, mc, others, bad = _walk(buf, st.want)
        st.others(win, others, pos)
        st.messages(buf, ms, ml, mt, mc)
        if others and others[-1][0] == _OP_DATA_END:
            return
        if bad:
            st.sink.warn(f"{st.path.name}: a damaged record at byte {pos + stop}; stopped "
                         "there, kept what was read before it")
            return
        if stop > 0:
            pos += stop
            continue
        # a record longer than the window (or cut short by the end of the file)
        op, ln = win[0], int.from_bytes(win[1:9], "little")
        if pos + 9 + ln > size:
            st.sink.warn(f"{st.path.name}: the file ends inside a record at byte {pos} "
                         f"(truncated?); kept what was read before it")
            return
        if ln > st.budget.max_memory:
            raise LogReadError(st.path, f"record at byte {pos} is {ln} bytes, beyond the "
                                        f"reading budget of {st.budget.max_memory} bytes")
        fh.seek(pos)
        whole = fh.read(9 + ln)
        if op == _OP_CHUNK:
            st.chunk(memoryview(whole)[9:], pos)
        elif op in (_OP_MESSAGE, _OP_SCHEMA, _OP_CHANNEL):
            b = np.frombuffer(whole, dtype=np.uint8)
            _, ms, ml, mt, mc, others, _ = _walk(b, st.want)
            st.others(whole, others, pos)
            st.messages(b, ms, ml, mt, mc)
        pos += 9 + ln


def channel_counts(path: Path, budget: Budget) -> tuple[dict[int, tuple[str, str, str, int]],
                                                        int | None, int | None, list[str]]:
    """Channels of an MCAP file: id → (topic, type, message encoding, count), the first and
    last log time [ns], and warnings — from the summary, else by a scan that decodes
    nothing."""
    sink = _Counter()
    with path.open("rb") as fh:
        if fh.read(8) != MAGIC:
            raise LogReadError(path, "not an MCAP file (no magic)")
        size = path.stat().st_size
        try:
            summ = summary(fh, size)
        except ValueError:
            summ = None
    if summ is not None and summ.counts is not None and summ.channels:
        out = {cid: (t, summ.schemas.get(sid, ("", "", b""))[0] or enc, enc,
                     summ.counts.get(cid, 0)) for cid, (t, enc, sid, _) in summ.channels.items()}
        return out, summ.start_ns, summ.end_ns, []
    read_mcap(path, sink, budget, fkey=0)
    out = {}
    for (_, cid), ch in sink.channels.items():
        out[cid] = (ch.topic, ch.msgtype or ch.encoding, ch.encoding, sink.count.get(cid, 0))
    return out, sink.lo, sink.hi, sink.warnings


class _Counter:
    """A sink that wants every topic and only counts."""

    def __init__(self) -> None:
        self.channels: dict[Any, Channel] = {}
        self.count: dict[int, int] = {}
        self.lo: int | None = None
        self.hi: int | None = None
        self.warnings: list[str] = []

    def wants(self, topic: str) -> bool:
        return True

    def add_channel(self, key: Hashable, ch: Channel) -> None:
        self.channels[key] = ch

    def expect(self, topic: str, n: int) -> None:
        pass

    def warn(self, text: str) -> None:
        self.warnings.append(text)

    def batch(self, key: Any, buf: np.ndarray, starts: np.ndarray, lens: np.ndarray,
              log_ns: np.ndarray) -> None:
        cid = key[1]
        self.count[cid] = self.count.get(cid, 0) + int(starts.size)
        lo, hi = int(log_ns.min()), int(log_ns.max())
        self.lo = lo if self.lo is None else min(self.lo, lo)
        self.hi = hi if self.hi is None else max(self.hi, hi)

