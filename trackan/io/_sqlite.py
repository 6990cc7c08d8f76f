# mypy: disable-error-code="assignment"
"""The ``messages`` table of a ROS 2 sqlite3 bag read straight from the database file: one
compiled walk over the table's B-tree (the SQLite file format: page header, cell pointers,
varint payload size and rowid, record header of serial types, overflow pages), keeping the rows
of the wanted topics. Rows come in rowid order (rosbag2's insertion order), as ``SELECT …
ORDER BY id`` would give them.

Used only where it is exactly what SQLite itself would read: a rowid table, a UTF-8 database,
no write-ahead log with content, the columns ``id, topic_id, timestamp, data`` in that order.
Otherwise (or when the walk meets a page it does not expect) `trackan.io._ros2` asks SQLite.
Every page number, cell offset, payload size and overflow chain is bounds-checked; a cycle in
the tree or an overflow chain cannot loop (the walk visits at most as many pages as the file
has).
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from trackan._numba import njit

__all__ = ["NotExact", "table_rows", "walk_table"]

_OK, _BAD, _WIDEN = 0, 1, 2
#: Rows a window holds at most: a window's rows are decoded while its pages are in the cache
#: (windows resume by descending the tree to the next rowid, not by walking past the others).
_WINDOW_ROWS = 1 << 16


@njit(cache=True, inline="always")
def _varint(buf, p, end):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """(value, next position); next = -1 when the varint runs past ``end``."""
    if p + 9 <= end:  # all nine bytes a varint can take are there: no bounds checks
        b = np.int64(buf[p])
        if b < 0x80:
            return b, p + 1
        v = b & 0x7F
        for k in range(1, 8):
            b = np.int64(buf[p + k])
            v = (v << 7) | (b & 0x7F)
            if b < 0x80:
                return v, p + k + 1
        return (v << 8) | np.int64(buf[p + 8]), p + 9
    v = np.int64(0)
    for k in range(9):
        if p + k >= end:
            return np.int64(0), np.int64(-1)
        b = np.int64(buf[p + k])
        if k == 8:
            return (v << 8) | b, p + 9
        v = (v << 7) | (b & 0x7F)
        if b < 0x80:
            return v, p + k + 1
    return v, np.int64(-1)


@njit(cache=True, inline="always")
def _be(buf, p, n):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    v = np.int64(0)
    for k in range(n):
        v = (v << 8) | np.int64(buf[p + k])
    return v


@njit(cache=True, inline="always")
def _int(buf, p, st):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """Value of an integer serial type at ``p`` (signed big-endian)."""
    if st == 8 or st == 0:  # noqa: PLR1714 - compiled
        return np.int64(0)
    if st == 9:
        return np.int64(1)
    n = st if st <= 4 else (6 if st == 5 else 8)
    v = _be(buf, p, n)
    if n < 8 and v >= (np.int64(1) << (8 * n - 1)):
        v -= np.int64(1) << (8 * n)
    return v


@njit(cache=True, inline="always")
def _size(st):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    if st >= 12:
        return (st - 12) // 2 if st % 2 == 0 else (st - 13) // 2
    if st <= 4:
        return st
    if st == 5:
        return np.int64(6)
    if st <= 7:
        return np.int64(8)
    return np.int64(0)


@njit(cache=True, error_model="numpy")
def walk_table(buf, page_size, usable, root, want, from_rowid, cap, out, m_start, m_len, m_ts,  # type: ignore[no-untyped-def]
               m_topic, m_src, fill):  # pragma: no cover - compiled
    """Walk the rowid table at page ``root``; rows (id, topic_id, timestamp, data) whose
    topic has ``want[topic] != 0`` and rowid ≥ ``from_rowid`` are listed (when ``fill``): data
    that lies whole in its page by its offset in ``buf`` (``m_src`` 0), data that continues on
    overflow pages copied into ``out`` (``m_src`` 1) until ``cap`` bytes. Returns (rows, bytes
    copied, next rowid or -1 when done, status 0 ok / 1 a page or record the walk does not
    expect)."""
    n = buf.shape[0]
    npages = n // page_size
    stack = np.zeros(64, dtype=np.int64)
    stack[0] = root
    sp = 1
    visited = 0
    km = 0
    used = 0
    nw = want.shape[0]
    x = usable - 35
    mm = ((usable - 12) * 32) // 255 - 23
    while sp > 0:
        sp -= 1
        pg = stack[sp]
        visited += 1
        if pg < 1 or pg > npages or visited > npages:
            return km, used, -1, _BAD
        base = (pg - 1) * page_size
        h = base + (100 if pg == 1 else 0)
        kind = buf[h]
        ncell = _be(buf, h + 3, 2)
        if kind == 5:  # interior table page: children right to left onto the stack
            if sp + ncell + 1 > stack.shape[0]:
                grown = np.zeros(2 * (sp + ncell + 1), dtype=np.int64)
                grown[:sp] = stack[:sp]
                stack = grown
            stack[sp] = _be(buf, h + 8, 4)
            sp += 1
            for c in range(ncell - 1, -1, -1):
                off = _be(buf, h + 12 + 2 * c, 2)
                if off + 4 > page_size:
                    return km, used, -1, _BAD
                key, q = _varint(buf, base + off + 4, base + page_size)
                if q < 0:
                    return km, used, -1, _BAD
                if key < from_rowid:  # every row under this child comes before the window
                    break
                stack[sp] = _be(buf, base + off, 4)
                sp += 1
            continue
        if kind != 13:
            return km, used, -1, _BAD
        pend = base + usable
        for c in range(ncell):
            off = _be(buf, h + 8 + 2 * c, 2)
            p = base + off
            if off < 8 or p >= pend:
                return km, used, -1, _BAD
            size, p = _varint(buf, p, pend)
            if p < 0:
                return km, used, -1, _BAD
            rowid, p = _varint(buf, p, pend)
            if p < 0 or size < 0:
                return km, used, -1, _BAD
            local = size
            if size > x:
                k = mm + (size - mm) % (usable - 4)
                local = k if k <= x else mm
            if p + local > pend or (local < size and p + local + 4 > pend):
                return km, used, -1, _BAD
            # record header: 4 serial types (id, topic_id, timestamp, data); the common case
            # (header size and the first three types one byte each) without the varint loop
            if local >= 5 and buf[p] < 0x80 and buf[p + 1] < 0x80 and buf[p + 2] < 0x80 \
                    and buf[p + 3] < 0x80:
                hs = np.int64(buf[p])
                st0 = np.int64(buf[p + 1])
                st1 = np.int64(buf[p + 2])
                st2 = np.int64(buf[p + 3])
                if hs > local or hs < 5:
                    return km, used, -1, _BAD
                st3, q = _varint(buf, p + 4, p + hs)
            else:
                hs, q = _varint(buf, p, p + local)
                if q < 0 or hs > local:
                    return km, used, -1, _BAD
                hend = p + hs
                st0, q = _varint(buf, q, hend)
                if q < 0:
                    return km, used, -1, _BAD
                st1, q = _varint(buf, q, hend)
                if q < 0:
                    return km, used, -1, _BAD
                st2, q = _varint(buf, q, hend)
                if q < 0:
                    return km, used, -1, _BAD
                st3, q = _varint(buf, q, hend)
            if q < 0 or st1 > 9 or st2 > 9 or st1 == 7 or st2 == 7 or st3 < 12 \
                    or st3 % 2 == 1 or st0 > 9 or st0 == 7:
                return km, used, -1, _BAD
            v = p + hs + _size(st0)
            if v + _size(st1) + _size(st2) > p + local:
                return km, used, -1, _BAD
            topic = _int(buf, v, st1)
            v += _size(st1)
            ts = _int(buf, v, st2)
            v += _size(st2)
            dlen = _size(st3)
            if v - p + dlen > size:
                return km, used, -1, _BAD
            if rowid < from_rowid or topic < 0 or topic >= nw or want[topic] == 0:
                continue
            spill = local < size
            if (spill and used + dlen > cap) or km >= m_len.shape[0]:
                if km == 0:  # one row larger than the window: the caller must widen it
                    return km, dlen, rowid, _WIDEN
                return km, used, rowid, _OK
            if fill and not spill:
                m_start[km] = v
                m_len[km] = dlen
                m_ts[km] = ts
                m_topic[km] = topic
                m_src[km] = 0
            elif fill:
                m_start[km] = used
                m_len[km] = dlen
                m_ts[km] = ts
                m_topic[km] = topic
                m_src[km] = 1
                # the data: its local part, then the overflow chain
                here = p + local - v if local < size else dlen
                here = min(here, dlen)
                out[used:used + here] = buf[v:v + here]
                got = here
                nxt = _be(buf, p + local, 4) if local < size else 0
                hops = 0
                while got < dlen:
                    hops += 1
                    if nxt < 1 or nxt > npages or hops > npages:
                        return km, used, -1, _BAD
                    ob = (nxt - 1) * page_size
                    take = min(usable - 4, dlen - got)
                    out[used + got:used + got + take] = buf[ob + 4:ob + 4 + take]
                    got += take
                    nxt = _be(buf, ob, 4)
                used += dlen
            km += 1
    return km, used, -1, _OK


def table_rows(buf: np.ndarray, root: int, want: np.ndarray, cap: int, limit: int = 1 << 30
               ) -> Iterator[tuple[np.ndarray, ...]]:
    """Windows of (file, copied data, starts, lengths, timestamps, topic ids, where: 0 = in
    the file, 1 = in the copied data) of the wanted rows, each with at most ``cap`` bytes of
    copied data. Raises `NotExact` before the first window when the file is not
    one the walk reads exactly (the caller then asks SQLite), ValueError at a damaged page
    after it."""
    if buf.size < 100 or bytes(buf[:16]) != b"SQLite format 3\x00":
        raise NotExact("not an SQLite file")
    ps = int(buf[16]) << 8 | int(buf[17])
    ps = 65536 if ps == 1 else ps
    if ps < 512 or ps & (ps - 1) or int(buf[56 + 3]) != 1 or buf.size % ps:
        raise NotExact("page size, encoding or file size the walk does not read")
    usable = ps - int(buf[20])
    buf = buf.view(np.ndarray)  # one compiled signature for memory maps and arrays
    # one pass: room for the most rows and bytes a window can hold (np.empty: only what the
    # walk writes becomes resident)
    cap = min(cap, buf.size)
    rows = max(1, min(buf.size // 6, cap // 8, _WINDOW_ROWS))
    start = -(2**62)
    first = True
    while True:
        data = np.empty(cap, dtype=np.uint8)
        ms, ml, mt, mc = (np.empty(rows, dtype=np.int64) for _ in range(4))
        src = np.empty(rows, dtype=np.uint8)
        km, used, nxt, status = walk_table(buf, ps, usable, root, want, start, cap, data, ms,
                                           ml, mt, mc, src, True)
        if status == _WIDEN:
            if used > limit:
                raise MemoryError(f"a message of {used} bytes, beyond the reading budget of "
                                  f"{limit} bytes")
            cap = int(used)
            continue
        if status != _OK:
            if first:
                raise NotExact("a page or record the walk does not expect")
            raise ValueError(f"a damaged page after rowid {start}")
        first = False
        yield buf, data[:used], ms[:km], ml[:km], mt[:km], mc[:km], src[:km]
        if nxt < 0:
            return
        start = nxt


class NotExact(Exception):  # noqa: N818 - a signal to the caller, never escapes trackan.io
    """The database is not one the compiled walk reads exactly as SQLite would."""
