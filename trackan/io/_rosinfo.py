"""`trackan info` for ROS logs: topics, types, counts and what cannot be decoded, from the
files' own summaries and indexes (MCAP summary, bag index, metadata.yaml), scanning only where
there is none, and never inflating a ROS 2 bag's compressed storage."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from trackan.errors import LogReadError
from trackan.io._limits import Budget, clean_text
from trackan.io._rosbulk import RosSink
from trackan.io._rostypes import Channel

__all__ = ["ros_info"]

_MAX_SPAN_S = 10 * 365.25 * 86400


def _size(path: Path) -> int:
    return sum(f.stat().st_size for f in path.iterdir() if f.is_file()) if path.is_dir() \
        else path.stat().st_size


def _skipped(sink: RosSink, ch: Channel) -> str | None:
    """Why a channel would be skipped on import (None: it decodes)."""
    if ch.encoding == "json":
        return None
    if ch.encoding not in ("cdr", "ros1"):
        return f"message encoding {clean_text(ch.encoding, 40)!r} is not supported"
    kind = "ros1" if ch.encoding == "ros1" else "ros2"
    return sink._register(sink._store(kind), kind, ch)


def ros_info(path: Path, fmt: str, budget: Budget
             ) -> tuple[list[dict[str, Any]], float | None, list[str]]:
    """(sources as name/type/count/rate_hz dicts, duration [s] or None, warnings)."""
    judge = RosSink({}, use_header=False)
    warnings: list[str] = []
    rows: list[tuple[str, str, int | None, Channel | None]] = []
    lo = hi = None
    if fmt == "mcap":
        from trackan.io._mcap import channel_counts, summary  # lazy: start-up (numba kernels)

        chans, lo, hi, warnings = channel_counts(path, budget)
        with path.open("rb") as fh:
            summ = summary(fh, path.stat().st_size)
        schemas = summ.schemas if summ is not None else {}
        chan_meta = summ.channels if summ is not None else {}
        for cid, (topic, typ, enc, count) in sorted(chans.items()):
            sid = chan_meta.get(cid, ("", "", 0, ""))[2]
            name, senc, data = schemas.get(sid, (typ, "", b""))
            definition = data.decode("utf-8", "replace") if senc in ("ros2msg", "ros1msg") \
                else None
            rows.append((topic, typ, count, Channel(topic, name, enc, definition)))
    elif fmt == "bag":
        from trackan.io._bag import MAGIC, bag_index  # lazy: start-up (numba kernels)

        size = path.stat().st_size
        with path.open("rb") as fh:
            if fh.read(len(MAGIC)) != MAGIC:
                raise LogReadError(path, "not a ROS1 bag (no '#ROSBAG V2.0' line)")
            try:
                conns, chunks = bag_index(fh, size)
            except ValueError as err:
                conns, chunks = {}, []
                warnings.append(f"{clean_text(path.name)}: no readable index ({err}); counted "
                                "by a scan")
                conns, counts, lo, hi = _bag_scan(path, budget)
            else:
                counts = {cid: sum(per.get(cid, 0) for _, per, _, _ in chunks) for cid in conns}
                if chunks:
                    lo = min(c[2] for c in chunks)
                    hi = max(c[3] for c in chunks)
        for cid, ch in sorted(conns.items()):
            rows.append((ch.topic, ch.msgtype, counts.get(cid, 0), ch))
    else:
        from trackan.io._ros2 import ros2_topics  # lazy: start-up (the ROS 2 reader, sqlite3)

        topics, dur, warnings = ros2_topics(path)
        for t in topics:
            ch = Channel(t["name"], t["type"], t["serialization_format"])
            rows.append((t["name"], t["type"], t["count"], ch))
        dur_s = dur if dur is None or dur <= _MAX_SPAN_S else None
        if dur is not None and dur_s is None:
            warnings.append(f"metadata.yaml gives a duration of {dur:.4g} s (more than ten "
                            "years): not a log's duration; not given")
        merged = _merge(rows, judge, dur_s)
        return merged[0], dur_s, warnings + merged[1]
    duration = (hi - lo) * 1e-9 if lo is not None and hi is not None and hi >= lo else None
    if lo is not None and hi is not None and hi < lo:
        warnings.append("the file's first and last message times are out of order; no "
                        "duration given")
    if duration is not None and duration > _MAX_SPAN_S:
        warnings.append(f"the file's message times span {duration:.4g} s (more than ten "
                        "years): not a log's duration; not given")
        duration = None
    size = _size(path)
    for i, row in enumerate(rows):
        if row[2] is not None and row[2] > size // 30:
            warnings.append(f"{clean_text(row[0])}: the file lists {row[2]} messages, more "
                            f"than {size} bytes can hold; not given")
            rows[i] = (row[0], row[1], None, row[3])
    merged = _merge(rows, judge, duration)
    return merged[0], duration, warnings + merged[1]


def _merge(rows: list[tuple[str, str, int | None, Channel | None]], judge: RosSink,
           duration: float | None) -> tuple[list[dict[str, Any]], list[str]]:
    out: dict[str, dict[str, Any]] = {}
    notes: list[str] = []
    for topic, typ, count, ch in rows:
        enc = ch.encoding if ch is not None and ch.encoding else "unknown"
        shown = typ or f"no schema ({enc} encoding)"  # never an empty type
        d = out.setdefault(topic, {"name": clean_text(topic, 120), "type": clean_text(shown, 60),
                                   "count": 0, "rate_hz": None})
        if count is None or d["count"] is None:
            d["count"] = None
        else:
            d["count"] += count
        if ch is not None:
            why = _skipped(judge, ch)
            if why is not None:
                d["skipped"] = why
                notes.append(f"{clean_text(topic)}: {why}; skipped on import")
    for d in out.values():
        if d["count"] is not None and duration:
            d["rate_hz"] = d["count"] / duration
    return list(out.values()), list(dict.fromkeys(notes))


def _bag_scan(path: Path, budget: Budget) -> tuple[dict[int, Channel], dict[int, int],
                                                  int | None, int | None]:
    from trackan.io._bag import read_bag  # lazy: start-up (numba kernels)
    from trackan.io._mcap import _Counter  # lazy: start-up (numba kernels)

    class _BagCounter(_Counter):
        def batch(self, key: Any, buf: Any, starts: Any, lens: Any, log_ns: Any) -> None:
            super().batch((0, key), buf, starts, lens, log_ns)

        def add_channel(self, key: Any, ch: Channel) -> None:
            self.channels[(0, key)] = ch

    sink = _BagCounter()
    read_bag(path, sink, budget)
    conns = {k[1]: ch for k, ch in sink.channels.items()}
    return conns, dict(sink.count), sink.lo, sink.hi
