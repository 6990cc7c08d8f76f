# mypy: disable-error-code="assignment"
"""Compiled framing passes over MAVLink tlogs and DataFlash logs (numba), for bulk decoding.

Both formats are framed in one compiled pass over the bytes; only the records of the wanted
types are then gathered into zero-padded rows and viewed through numpy structured dtypes
(`trackan.io.mavlink`). Memory is the file (memory-mapped) plus the kept rows.
"""

from __future__ import annotations

import numpy as np

from trackan._numba import njit

__all__ = ["df_gather", "df_scan", "gather_rows", "tlog_collect", "tlog_scan"]

N_IDS = 65536  # MAVLink message ids counted (WHEEL_DISTANCE is 9000); larger ids go to the last


@njit(cache=True)
def _x25(buf, start, stop, extra):  # type: ignore[no-untyped-def]  # pragma: no cover
    crc = 0xFFFF
    for i in range(start, stop):
        tmp = (np.int64(buf[i]) ^ (crc & 0xFF)) & 0xFF
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    tmp = (extra ^ (crc & 0xFF)) & 0xFF
    tmp = (tmp ^ (tmp << 4)) & 0xFF
    crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return crc


@njit(cache=True, inline="always")
def _frame(buf, pos):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """(frame length, msgid, header length, payload length) of the record at ``pos``, or
    flen = -1 when its byte 8 is not a MAVLink magic."""
    magic = np.int64(buf[pos + 8])
    if magic == 0xFD:
        plen = np.int64(buf[pos + 9])
        flen = 12 + plen + (13 if (np.int64(buf[pos + 10]) & 1) else 0)
        msgid = (np.int64(buf[pos + 15]) | (np.int64(buf[pos + 16]) << 8)
                 | (np.int64(buf[pos + 17]) << 16))
        return flen, msgid, np.int64(10), plen
    if magic == 0xFE:
        plen = np.int64(buf[pos + 9])
        return 8 + plen, np.int64(buf[pos + 13]), np.int64(6), plen
    return np.int64(-1), np.int64(0), np.int64(0), np.int64(0)


@njit(cache=True, inline="always")
def _ts(buf, pos):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    t = np.int64(0)
    for i in range(8):
        t = (t << 8) | np.int64(buf[pos + i])
    return t


@njit(cache=True)
def tlog_scan(buf):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """Count frames per message id; return (counts, skipped_bytes, first_ts, last_ts)."""
    n = buf.shape[0]
    counts = np.zeros(N_IDS, dtype=np.int64)
    pos = 0
    skipped = 0
    first = -1
    last = -1
    seen = False  # (a stamp may be negative as int64: -1 is no sentinel)
    while pos + 16 <= n:
        flen, msgid, _, _ = _frame(buf, pos)
        if flen < 0:
            skipped += 1
            pos += 1
            continue
        if pos + 8 + flen > n:
            skipped += n - pos
            break
        ts = _ts(buf, pos)
        if not seen:
            first = ts
            seen = True
        last = ts
        idx = msgid if msgid < N_IDS else N_IDS - 1
        counts[idx] += 1
        pos += 8 + flen
    return counts, skipped, first, last


@njit(cache=True)
def tlog_collect(buf, crc_extra, total):  # type: ignore[no-untyped-def]  # pragma: no cover
    """Offsets of the wanted frames (``crc_extra[id] >= 0``), CRC-checked.

    Returns (ts, payload_start, payload_len, msgid, ok) arrays of length ``total``; ``ok`` is
    False where the CRC does not match.
    """
    n = buf.shape[0]
    ts_out = np.zeros(total, dtype=np.int64)
    start = np.zeros(total, dtype=np.int64)
    plens = np.zeros(total, dtype=np.int64)
    ids = np.zeros(total, dtype=np.int64)
    ok = np.zeros(total, dtype=np.bool_)
    k = 0
    pos = 0
    while pos + 16 <= n and k < total:
        flen, msgid, hdr, plen = _frame(buf, pos)
        if flen < 0:
            pos += 1
            continue
        if pos + 8 + flen > n:
            break
        if msgid < N_IDS and crc_extra[msgid] >= 0:
            f = pos + 8
            crc = _x25(buf, f + 1, f + hdr + plen, crc_extra[msgid])
            got = np.int64(buf[f + hdr + plen]) | (np.int64(buf[f + hdr + plen + 1]) << 8)
            ts_out[k] = _ts(buf, pos)
            start[k] = f + hdr
            plens[k] = plen
            ids[k] = msgid
            ok[k] = crc == got
            k += 1
        pos += 8 + flen
    return ts_out[:k], start[:k], plens[:k], ids[:k], ok[:k]


@njit(cache=True)
def gather_rows(buf, start, lens, width):  # type: ignore[no-untyped-def]  # pragma: no cover
    """Rows of ``width`` bytes: each record's bytes, zero-padded (MAVLink 2 trims zeros)."""
    m = start.shape[0]
    out = np.zeros((m, width), dtype=np.uint8)
    for i in range(m):
        ln = min(lens[i], width)
        s = start[i]
        out[i, :ln] = buf[s:s + ln]
    return out


# The DataFlash record walk is written out in `df_scan` and `df_gather` alike on purpose: a
# shared inline helper returning (type, length) measured 2-6x slower on the scan and 25 %
# slower on the gather (10^6 records), so the duplication stays.


@njit(cache=True)
def df_scan(buf, limit, eof, lengths, counts, fmts, nf, base):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """Walk one window of a DataFlash log by its FMT lengths (`lengths`, `counts` and `fmts`
    are updated in place; FMT offsets are ``base`` + position).

    Records that start before ``limit`` are walked (the window holds up to 255 bytes past it,
    so each can finish); ``eof``: the window ends the file. Returns (the position where the
    walk stopped — the next window starts there —, FMT offsets now held, skipped bytes).
    """
    n = buf.shape[0]
    skipped = 0
    pos = 0
    while pos < limit and pos + 3 <= n:
        if np.int64(buf[pos]) != 0xA3 or np.int64(buf[pos + 1]) != 0x95:
            skipped += 1
            pos += 1
            continue
        t = np.int64(buf[pos + 2])
        ln = lengths[t]
        if ln == 0:
            skipped += 1
            pos += 1
            continue
        if pos + ln > n:
            if eof:
                skipped += n - pos
                pos = n
            break
        if t == 128:
            ft = np.int64(buf[pos + 3])
            fl = np.int64(buf[pos + 4])
            if ft != 128 and fl >= 3:
                lengths[ft] = fl
            if nf < fmts.shape[0]:
                fmts[nf] = base + pos
                nf += 1
        counts[t] += 1
        pos += ln
    return pos, nf, skipped


@njit(cache=True)
def df_gather(buf, limit, eof, widths, bases, counts, lens, flat, got):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """One window of the gather pass: copy the payload of every record of a wanted type
    (``widths[t] > 0``) into ``flat``, type t's k-th record at ``bases[t] + k·widths[t]``
    (``lens``, ``got`` updated in place). Returns the position where the walk stopped."""
    n = buf.shape[0]
    pos = 0
    while pos < limit and pos + 3 <= n:
        if buf[pos] != 0xA3 or buf[pos + 1] != 0x95:
            pos += 1
            continue
        t = np.int64(buf[pos + 2])
        ln = lens[t]
        if ln == 0:
            pos += 1
            continue
        if pos + ln > n:
            if eof:
                pos = n
            break
        if t == 128:
            ft = np.int64(buf[pos + 3])
            fl = np.int64(buf[pos + 4])
            if ft != 128 and fl >= 3:
                lens[ft] = fl
        w = widths[t]
        if w > 0 and got[t] < counts[t]:
            dst = bases[t] + got[t] * w
            flat[dst:dst + w] = buf[pos + 3:pos + 3 + w]
            got[t] += 1
        pos += ln
    return pos


@njit(cache=True)
def widen_f32(words, stride, offs, out):  # type: ignore[no-untyped-def]  # pragma: no cover
    """float32 fields of fixed-width records (``words``: the records as float32, ``stride``
    words a record, field j at word ``offs[j]``) into float64 rows ``out[j, :]`` — one pass
    over the records instead of one strided cast per field."""
    m = out.shape[1]
    k = offs.shape[0]
    for i in range(m):
        base = i * stride
        for j in range(k):
            out[j, i] = words[base + offs[j]]
    return out
