"""ROS logs through the libraries, message by message: the reference the bulk readers are
checked against (``tests/io/test_ros_bulk.py``) and the "library way" of the benchmarks.
`trackan.open_run` reads ROS logs in bulk (`trackan.io._mcap`, `_bag`, `_ros2`, `_cdr`) and
does not call this module.

MCAP is read with the ``mcap`` library and CDR decoded with rosbags' typestore (about twice as
fast as mcap-ros2-support's decoder, measured by ``benchmarks/bench_import.py``); ROS1-encoded MCAP
channels with ``typestore.deserialize_ros1``; JSON channels with `json.loads` (data only). Bags
go through rosbags' `AnyReader`. Only the topics a signal map needs are decoded. Decoded counts
are cross-checked against the file's own summary (MCAP statistics, ROS2 metadata): a reader that
silently yields fewer messages than the file says it holds is not trusted — for a ROS2 bag with
MCAP storage the MCAP files are read directly instead, otherwise the import fails loudly.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from trackan.errors import LogReadError

__all__ = ["RESET", "RosMessage", "TopicInfo", "iter_ros", "ros_topics"]


@dataclass
class TopicInfo:
    """What a file holds on one topic."""

    name: str
    type: str
    count: int = 0
    first_ns: int | None = None
    last_ns: int | None = None


@dataclass
class RosMessage:
    """One decoded message."""

    topic: str
    log_ns: int
    msg: Any


#: Yielded by `iter_ros` before it re-reads a bag another way: drop what was kept so far.
RESET = RosMessage("", -1, None)


@dataclass
class RosStats:
    """Counts for the import report."""

    seen: dict[str, int] = field(default_factory=dict)
    failed: dict[str, int] = field(default_factory=dict)
    expected: dict[str, int] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)


def _typestore(kind: str) -> Any:
    from rosbags.typesys import Stores, get_typestore  # lazy: start-up (rosbags)

    return get_typestore(Stores.ROS1_NOETIC if kind == "ros1" else Stores.ROS2_HUMBLE)


def _register(ts: Any, name: str, text: str) -> None:
    """Register a message definition carried in the log (rosbags' parser; never evaluated)."""
    from rosbags.typesys import get_types_from_msg  # lazy: start-up (rosbags)

    types: dict[str, Any] = {}
    parts = text.split("\n" + "=" * 80 + "\n")
    types.update(get_types_from_msg(parts[0], name))
    for part in parts[1:]:
        head, _, body = part.partition("\n")
        if head.startswith("MSG: "):
            sub = head[5:].strip()
            if "/msg/" not in sub and sub.count("/") == 1:
                sub = sub.replace("/", "/msg/")
            types.update(get_types_from_msg(body, sub))
    ts.register(types)


def _open_mcap(path: Path) -> Any:
    from mcap.reader import make_reader  # lazy: start-up (mcap)

    fh = path.open("rb")
    return fh, make_reader(fh)


def mcap_topics(path: Path) -> list[TopicInfo]:
    """Channels of an MCAP file with counts (from its summary, else by a scan)."""
    fh, reader = _open_mcap(path)
    try:
        try:
            summ = reader.get_summary()
        except Exception:  # any reader error on a damaged summary: scan instead
            summ = None
        out: dict[int, TopicInfo] = {}
        if summ is not None and summ.channels:
            stats = summ.statistics
            for cid, ch in summ.channels.items():
                sc = summ.schemas.get(ch.schema_id)
                out[cid] = TopicInfo(ch.topic, sc.name if sc else ch.message_encoding,
                                     stats.channel_message_counts.get(cid, 0) if stats else 0)
            if stats is not None:
                for ti in out.values():
                    ti.first_ns, ti.last_ns = stats.message_start_time, stats.message_end_time
                return list(out.values())
        fh.seek(0)
        for sc, ch, msg in reader.iter_messages():
            ti = out.setdefault(ch.id, TopicInfo(ch.topic, sc.name if sc else ""))
            ti.count += 1
            ti.first_ns = msg.log_time if ti.first_ns is None else ti.first_ns
            ti.last_ns = msg.log_time
        return list(out.values())
    except Exception as err:  # damaged data: name the file and the library's reason
        raise LogReadError(path, f"not a readable MCAP file ({type(err).__name__}: {err})"
                           ) from err
    finally:
        fh.close()


def _no_schema(data: bytes) -> Any:
    raise ValueError("no usable schema")


def _decoder(ch: Any, sc: Any, stores: dict[str, Any], bad_schema: set[int],
             stats: RosStats) -> Any:
    """bytes → decoded message for one MCAP channel (its schema registered once)."""
    enc = ch.message_encoding
    if enc == "json":
        return json.loads
    if enc not in ("cdr", "ros1"):
        stats.warnings.append(f"{ch.topic}: message encoding {enc!r} is not supported; skipped")
        return _no_schema
    if sc is None or sc.id in bad_schema:
        return _no_schema
    kind = "ros1" if enc == "ros1" else "ros2"
    ts = stores.get(kind) or stores.setdefault(kind, _typestore(kind))
    if sc.name not in ts.types:
        try:
            _register(ts, sc.name, sc.data.decode())
        except Exception as err:  # rosbags raises several parser errors
            bad_schema.add(sc.id)
            stats.warnings.append(f"{ch.topic}: schema {sc.name} cannot be parsed "
                                  f"({type(err).__name__}); skipped")
            return _no_schema
    name = sc.name
    if kind == "ros1":
        return lambda data: ts.deserialize_ros1(data, name)
    return lambda data: ts.deserialize_cdr(data, name)


def iter_mcap(path: Path, topics: set[str], stats: RosStats) -> Iterator[RosMessage]:
    """Decoded messages of the wanted topics of one MCAP file."""
    fh, reader = _open_mcap(path)
    stores: dict[str, Any] = {}
    bad_schema: set[int] = set()
    decoders: dict[int, Any] = {}  # channel id → bytes → message, resolved once per channel
    seen = stats.seen
    try:
        try:
            summ = reader.get_summary()
        except Exception:  # any reader error on a damaged summary: scan instead
            summ = None
            stats.warnings.append(f"{path.name}: no readable summary (truncated?); scanning")
        if summ is not None and summ.statistics is not None:
            for cid, ch in summ.channels.items():
                if ch.topic in topics:
                    stats.expected[ch.topic] = stats.expected.get(ch.topic, 0) + (
                        summ.statistics.channel_message_counts.get(cid, 0))
        fh.seek(0)
        it = reader.iter_messages(topics=sorted(topics))
        while True:
            try:
                sc, ch, m = next(it)
            except StopIteration:
                break
            except Exception as err:  # the mcap reader raises McapError, zstd/lz4, struct errors
                stats.warnings.append(f"{path.name}: stopped at damaged data "
                                      f"({type(err).__name__}: {err}); kept what was read "
                                      "before it")
                break
            topic = ch.topic
            seen[topic] = seen.get(topic, 0) + 1
            dec = decoders.get(ch.id)
            if dec is None:
                dec = decoders[ch.id] = _decoder(ch, sc, stores, bad_schema, stats)
            try:
                msg = dec(m.data)
            except Exception:  # a malformed message: count it, keep going
                stats.failed[topic] = stats.failed.get(topic, 0) + 1
                continue
            yield RosMessage(ch.topic, m.log_time, msg)
    finally:
        fh.close()


def bag_topics(path: Path) -> list[TopicInfo]:
    """Connections of a ROS1 bag or ROS2 bag folder, with counts."""
    reader = _any_reader(path)
    try:
        out: dict[str, TopicInfo] = {}
        for c in reader.connections:
            ti = out.setdefault(c.topic, TopicInfo(c.topic, c.msgtype))
            ti.count += c.msgcount
        for ti in out.values():
            ti.first_ns, ti.last_ns = reader.start_time, reader.end_time
        return list(out.values())
    finally:
        reader.close()


def _any_reader(path: Path) -> Any:
    from rosbags.highlevel import AnyReader  # lazy: start-up (rosbags)

    try:
        reader = AnyReader([path], default_typestore=_typestore("ros2"))
        reader.open()
    except Exception as err:  # rosbags raises its own error types per storage
        raise LogReadError(path, f"not a readable ROS bag ({type(err).__name__}: {err})") from err
    return reader


def iter_bag(path: Path, topics: set[str], stats: RosStats) -> Iterator[RosMessage]:
    """Decoded messages of the wanted topics of a ROS1 bag or ROS2 bag folder."""
    reader = _any_reader(path)
    try:
        conns = [c for c in reader.connections if c.topic in topics]
        for c in conns:
            stats.expected[c.topic] = stats.expected.get(c.topic, 0) + c.msgcount
        it = reader.messages(connections=conns)
        while True:
            try:
                conn, ns, raw = next(it)
            except StopIteration:
                break
            except Exception as err:  # rosbags raises ReaderError, AssertionError, lz4/bz2 errors
                stats.warnings.append(f"{path.name}: stopped at damaged data "
                                      f"({type(err).__name__}: {err}); kept what was read "
                                      "before it")
                break
            stats.seen[conn.topic] = stats.seen.get(conn.topic, 0) + 1
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except Exception:  # malformed message: count and go on
                stats.failed[conn.topic] = stats.failed.get(conn.topic, 0) + 1
                continue
            yield RosMessage(conn.topic, ns, msg)
    finally:
        reader.close()


def iter_sqlite_direct(path: Path, topics: set[str], stats: RosStats) -> Iterator[RosMessage]:
    """Messages of a ROS2 sqlite3 bag read straight from its ``messages`` table (read-only),
    for bags whose reader yields fewer messages than the metadata lists."""
    import sqlite3  # lazy: start-up (sqlite3)

    ts = _typestore("ros2")
    for db in sorted(path.glob("*.db3")):
        con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
        try:
            rows = con.execute("SELECT id, name, type FROM topics").fetchall()
            tmap = {tid: (name, typ) for tid, name, typ in rows if name in topics}
            for tid, (name, typ) in tmap.items():
                for ns, data in con.execute(
                        "SELECT timestamp, data FROM messages WHERE topic_id = ? "
                        "ORDER BY timestamp", (tid,)):
                    stats.seen[name] = stats.seen.get(name, 0) + 1
                    try:
                        msg = ts.deserialize_cdr(bytes(data), typ)
                    except Exception:  # malformed message or unknown type: count it
                        stats.failed[name] = stats.failed.get(name, 0) + 1
                        continue
                    yield RosMessage(name, int(ns), msg)
        except sqlite3.DatabaseError as err:
            stats.warnings.append(f"{db.name}: sqlite storage unreadable ({err})")
        finally:
            con.close()


def ros_topics(path: Path, fmt: str) -> list[TopicInfo]:
    """Topics of a ROS-family log."""
    return mcap_topics(path) if fmt == "mcap" else bag_topics(path)


def iter_ros(path: Path, fmt: str, topics: set[str], stats: RosStats) -> Iterator[RosMessage]:
    """Decoded messages of a ROS-family log, streamed. For a ROS2 bag whose reader yielded
    fewer messages than its metadata lists, yields `RESET` and then reads the storage files
    directly (MCAP reader, or the sqlite3 tables)."""
    if fmt == "mcap":
        yield from iter_mcap(path, topics, stats)
        return
    yield from iter_bag(path, topics, stats)
    short = {t: n for t, n in stats.expected.items() if stats.seen.get(t, 0) < n}
    direct = fmt == "ros2" and (sorted(path.glob("*.mcap")) or sorted(path.glob("*.db3")))
    if short and direct:
        expected = dict(stats.expected)
        stats.warnings.append(
            f"{path}: the bag reader yielded fewer messages than metadata.yaml lists "
            f"({', '.join(f'{t}: {stats.seen.get(t, 0)}/{n}' for t, n in short.items())}); "
            "read the storage files directly instead")
        stats.seen.clear()
        stats.failed.clear()
        yield RESET
        if sorted(path.glob("*.mcap")):
            for f in sorted(path.glob("*.mcap")):
                yield from iter_mcap(f, topics, stats)
        else:
            yield from iter_sqlite_direct(path, topics, stats)
        stats.expected = expected
