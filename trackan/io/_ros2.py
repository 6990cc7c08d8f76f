"""ROS 2 bag folders: ``metadata.yaml`` read with limits, only the storage files it lists,
sqlite3 storage in a few queries, MCAP storage through `trackan.io._mcap`.

* ``metadata.yaml``: at most `MAX_METADATA` bytes, no YAML aliases or anchors (rosbag2 never
  writes them), at most `MAX_TOPICS` topics; counts that are not whole numbers ≥ 0 are flagged
  and not used.
* Storage files: exactly those in ``relative_file_paths`` (by file name, in the folder itself,
  as rosbags reads them); a link that leaves the folder is refused; other ``.db3``/``.mcap``
  files in the folder are named in a warning and left alone.
* sqlite3: opened read-only and immutable (no journal, no lock); the rows of the mapped topics
  are read by a compiled walk over the ``messages`` table's B-tree (`trackan.io._sqlite`)
  where it reads the file exactly as SQLite would, otherwise in windows of rows, each window
  one query whose aggregates hand back the topic ids, timestamps, lengths and concatenated
  data (no Python object per message).
* File compression (``.db3.zstd``/``.mcap.zstd``): inflated to a temporary file in a private
  temporary folder, size-checked against the free space and `MAX_TEMP` while it streams; an
  sqlite file is unlinked as soon as it is open, and the folder is removed on any exit. `info`
  never inflates. Message compression: each message inflated within the budget.
* The storage's topics are read from the storage itself; where metadata.yaml's QoS profiles
  differ from the storage's, readers that match the two (rosbags') find no messages: trackan
  reads the storage and says so.
"""

from __future__ import annotations

import shutil
import signal
import sqlite3
import tempfile
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import quote

import numpy as np

from trackan.errors import LogReadError
from trackan.io._limits import (
    MAX_RATIO,
    SMALL,
    Budget,
    check_regular_file,
    clean_text,
    inflate,
    inflate_file,
)
from trackan.io._rostypes import Channel

__all__ = ["BagMeta", "read_metadata", "read_ros2"]

MAX_METADATA = 4 << 20
MAX_TOPICS = 10_000
MAX_TEMP = 64 << 30
_WINDOW_BYTES = 128 << 20
_COUNT_LIMIT = 2**53


@dataclass
class BagMeta:
    """What metadata.yaml says, checked."""

    storage: str
    files: list[Path]
    topics: list[dict[str, Any]]  # name, type, serialization_format, qos, count (or None)
    compression: str = ""
    mode: str = ""
    start_ns: int | None = None
    duration_ns: int | None = None
    warnings: list[str] = field(default_factory=list)


def _safe_yaml(text: str, path: Path) -> Any:
    """YAML without anchors or aliases: the event stream is checked first (libyaml's parser
    where it is installed), then the document loaded with the safe loader."""
    # lazy: start-up (PyYAML)
    import yaml  # type: ignore[import-untyped]

    loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
    try:
        for ev in yaml.parse(text, Loader=loader):
            if isinstance(ev, yaml.AliasEvent) or getattr(ev, "anchor", None):
                raise yaml.YAMLError("YAML anchors and aliases are not allowed in a bag's "
                                     "metadata")
        return yaml.load(text, Loader=loader)  # noqa: S506 - a safe loader
    except yaml.YAMLError as err:
        first = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise LogReadError(path, f"metadata.yaml is not readable YAML ({clean_text(first)})",
                           detail=str(err)) from err
    except RecursionError as err:
        raise LogReadError(path, "metadata.yaml nests too deep") from err


def _count(v: Any, what: str, warnings: list[str]) -> int | None:
    if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v < _COUNT_LIMIT:
        warnings.append(f"metadata.yaml: {clean_text(what)} lists {clean_text(v, 40)!r} "
                        "messages, not a count; ignored")
        return None
    return v


def read_metadata(folder: Path) -> BagMeta:
    """metadata.yaml of a bag folder, within the limits of the module docstring."""
    meta_p = folder / "metadata.yaml"
    st = check_regular_file(meta_p, allow_dir=False)
    if st.st_size > MAX_METADATA:
        raise LogReadError(folder, f"metadata.yaml is {st.st_size} bytes, more than the "
                                   f"{MAX_METADATA} trackan reads (a bag's metadata is small)")
    doc = _safe_yaml(meta_p.read_text(encoding="utf-8", errors="replace"), folder)
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        raise LogReadError(folder, "metadata.yaml has no rosbag2_bagfile_information")
    warnings: list[str] = []
    storage = str(info.get("storage_identifier", ""))
    rel = info.get("relative_file_paths") or []
    if not isinstance(rel, list) or not all(isinstance(r, str) for r in rel):
        raise LogReadError(folder, "metadata.yaml: relative_file_paths is not a list of paths")
    root = folder.resolve()
    files: list[Path] = []
    for r in rel:
        # old rosbag2 versions prefixed the bag's name; the file is read from the folder itself
        # (as rosbags does), so a listed path cannot point elsewhere; a link still can
        p = folder / Path(r).name
        try:
            real = p.resolve()
            real.relative_to(root)
        except (ValueError, OSError) as err:
            raise LogReadError(folder, f"storage file {clean_text(r)!r} lies outside the bag "
                                       "folder (a path or link that leaves it); refused") from err
        if not p.exists():
            warnings.append(f"{clean_text(r)}: listed in metadata.yaml but not in the folder")
            continue
        check_regular_file(p, allow_dir=False)
        files.append(p)
    listed = {Path(r).name for r in rel}
    stray = sorted(f.name for f in folder.iterdir()
                   if f.name not in listed and f.suffix in (".db3", ".mcap", ".zstd"))
    if stray:
        warnings.append(f"{len(stray)} storage file(s) in the folder that metadata.yaml does "
                        f"not list, left alone: {clean_text(', '.join(stray))}")
    tops = info.get("topics_with_message_count") or []
    if not isinstance(tops, list):
        raise LogReadError(folder, "metadata.yaml: topics_with_message_count is not a list")
    if len(tops) > MAX_TOPICS:
        raise LogReadError(folder, f"metadata.yaml lists {len(tops)} topics, more than the "
                                   f"{MAX_TOPICS} trackan reads")
    topics = []
    for t in tops:
        tm = t.get("topic_metadata") if isinstance(t, dict) else None
        if not isinstance(tm, dict):
            warnings.append("metadata.yaml: a topic entry without topic_metadata; ignored")
            continue
        name = str(tm.get("name", ""))
        topics.append({"name": name, "type": str(tm.get("type", "")),
                       "serialization_format": str(tm.get("serialization_format", "cdr")),
                       "qos": tm.get("offered_qos_profiles", ""),
                       "count": _count(t.get("message_count"), name, warnings)})
    start = (info.get("starting_time") or {}).get("nanoseconds_since_epoch") \
        if isinstance(info.get("starting_time"), dict) else None
    dur = (info.get("duration") or {}).get("nanoseconds") \
        if isinstance(info.get("duration"), dict) else None
    start_ns = start if isinstance(start, int) and 0 <= start < 2**63 else None
    dur_ns = dur if isinstance(dur, int) and 0 <= dur < 2**63 else None
    if (start is not None and start_ns is None) or (dur is not None and dur_ns is None):
        warnings.append("metadata.yaml: its start time or duration is not a time; ignored")
    return BagMeta(storage, files, topics, str(info.get("compression_format") or ""),
                   str(info.get("compression_mode") or "").upper(), start_ns, dur_ns,
                   warnings)


class _Storage:
    """A sink wrapper for MCAP storage: the counts come from metadata.yaml, and the QoS the
    storage holds is compared with metadata.yaml's."""

    def __init__(self, sink: Any, qos: dict[str, Any]) -> None:
        self._sink = sink
        self._qos = qos

    def expect(self, topic: str, n: int) -> None:
        pass

    def add_channel(self, key: Any, ch: Any) -> None:
        _qos_check(self._sink, ch.topic, self._qos, ch.qos)
        self._sink.add_channel(key, ch)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._sink, name)


def read_ros2(folder: Path, sink: Any, budget: Budget) -> BagMeta:
    """Hand the wanted topics' messages of a ROS 2 bag folder to ``sink``."""
    from trackan.io._mcap import read_mcap  # lazy: start-up (numba kernels)

    meta = read_metadata(folder)
    for w in meta.warnings:
        sink.warn(w)
    for t in meta.topics:
        if t["count"] is not None:
            sink.expect(t["name"], t["count"])
    qos = {t["name"]: t["qos"] for t in meta.topics}
    if meta.compression and meta.compression != "zstd":
        raise LogReadError(folder, f"compression {clean_text(meta.compression)!r} is not "
                                   "supported (zstd)")
    tmp = Path(tempfile.mkdtemp(prefix="trackan-bag-")) if meta.mode == "FILE" else None
    old = _on_term() if tmp is not None else None
    try:
        for fi, f in enumerate(meta.files):
            src = f
            if tmp is not None:
                src = _inflate_file(folder, f, tmp, budget)
            with src.open("rb") as fh:
                head = fh.read(16)
            if head.startswith(b"\x89MCAP"):
                read_mcap(src, _Storage(sink, qos), budget, fkey=fi)
            elif head.startswith(b"SQLite format 3\x00"):
                _read_sqlite(folder, src, fi, sink, budget, qos, meta.mode == "MESSAGE",
                             unlink=tmp is not None)
            else:
                sink.warn(f"{clean_text(f.name)}: neither sqlite3 nor MCAP storage; skipped")
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
        if old is not None:
            signal.signal(signal.SIGTERM, old)
    return meta


def _on_term() -> Any:
    """While a temporary file exists, SIGTERM exits through the ``finally`` that removes it
    (the main thread only; elsewhere the handler cannot be set and nothing changes)."""
    if threading.current_thread() is not threading.main_thread():
        return None

    def stop(signum: int, frame: object) -> None:
        raise SystemExit(128 + signum)

    try:
        return signal.signal(signal.SIGTERM, stop)
    except ValueError:  # pragma: no cover - not the main interpreter
        return None


def _qos_check(sink: Any, topic: str, qos: dict[str, Any], stored: str) -> None:
    if qos.get(topic) not in (None, "") and stored and qos[topic] != stored:
        sink.warn(f"{clean_text(topic)}: metadata.yaml and the storage disagree on its QoS "
                  "profiles (readers that match the two, such as rosbags', find no messages); "
                  "read the storage files directly")


def _inflate_file(folder: Path, f: Path, tmp: Path, budget: Budget) -> Path:
    free = shutil.disk_usage(tmp).free
    limit = min(MAX_TEMP, max(free - (256 << 20), 0))
    dst = tmp / f.name.removesuffix(".zstd")
    inflate_file(folder, f, dst, budget, limit)
    return dst


def _read_sqlite(folder: Path, db: Path, fi: int, sink: Any, budget: Budget,
                 qos: dict[str, Any], per_message: bool, unlink: bool) -> None:
    uri = f"file:{quote(str(db.resolve()))}?mode=ro&immutable=1"
    try:
        con = sqlite3.connect(uri, uri=True)
    except sqlite3.DatabaseError as err:
        sink.warn(f"{clean_text(db.name)}: sqlite storage unreadable ({clean_text(err)})")
        return
    mapped = np.memmap(db, dtype=np.uint8, mode="r") if db.stat().st_size else None
    if unlink:
        db.unlink()  # the open handles keep it readable; nothing is left behind on any exit
    try:
        tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        cols = [r[1] for r in con.execute("PRAGMA table_info(topics)")]
        qcol = "offered_qos_profiles" if "offered_qos_profiles" in cols else "''"
        rows = con.execute(f"SELECT id, name, type, serialization_format, {qcol} "  # noqa: S608
                           "FROM topics").fetchall()
        defs: dict[str, tuple[str, str]] = {}
        if "message_definitions" in tables:
            for typ, enc, text in con.execute("SELECT topic_type, encoding, "
                                              "encoded_message_definition FROM "
                                              "message_definitions"):
                defs[str(typ)] = (str(enc), str(text))
        ids = []
        for tid, name, typ, fmt, q in rows:
            if not sink.wants(name):
                continue
            enc, text = defs.get(typ, ("", ""))
            sink.add_channel((fi, tid), Channel(name, typ, fmt, text if enc == "ros2msg" and
                                                text else None))
            ids.append(int(tid))
            _qos_check(sink, name, qos, q)
        if ids:
            _read_messages(con, db, mapped, fi, ids, sink, budget, per_message)
    except sqlite3.DatabaseError as err:
        sink.warn(f"{clean_text(db.name)}: sqlite storage unreadable ({clean_text(err)})")
    finally:
        con.close()


def _read_messages(con: sqlite3.Connection, db: Path, mapped: np.ndarray | None, fi: int,
                   ids: list[int], sink: Any, budget: Budget, per_message: bool) -> None:
    """The wanted topics' rows: by the compiled B-tree walk where it reads the file exactly
    (`trackan.io._sqlite`), else by windowed aggregate queries."""
    from trackan.io._sqlite import NotExact, table_rows  # lazy: start-up (numba kernels)

    row = con.execute("SELECT rootpage, sql FROM sqlite_master WHERE type='table' AND "
                      "name='messages'").fetchone()
    cols = [r[1] for r in con.execute("PRAGMA table_info(messages)")]
    enc = con.execute("PRAGMA encoding").fetchone()
    wal = db.with_name(db.name + "-wal")
    exact = (row is not None and cols == ["id", "topic_id", "timestamp", "data"]
             and "WITHOUT ROWID" not in str(row[1]).upper() and enc == ("UTF-8",)
             and (not wal.exists() or wal.stat().st_size == 0) and max(ids) < 1 << 20
             and mapped is not None)
    if exact and mapped is not None:
        want = np.zeros(max(ids) + 1, dtype=np.uint8)
        want[ids] = 1
        cap = max(1 << 20, min(_WINDOW_BYTES, budget.max_memory // 4))
        try:
            for fbuf, data, starts, lens, ns, tids, src in table_rows(
                    mapped, int(row[0]), want, cap, budget.max_memory):
                for tid, sel in _groups(tids):
                    for where, whole in ((0, fbuf), (1, data)):
                        part = sel[src[sel] == where] if src.any() else sel
                        if not part.size or (where and not src.any()):
                            continue
                        d, s, ln = whole, starts[part], lens[part]
                        if per_message:
                            raw, s, ln = _inflate_messages(db, d, s, ln, budget)
                            d = np.frombuffer(raw, dtype=np.uint8)
                        sink.batch((fi, tid), d, s, ln, ns[part])
            return
        except NotExact:
            pass
        except MemoryError as err:
            raise LogReadError(db, str(err)) from err
        except ValueError as err:
            sink.warn(f"{clean_text(db.name)}: stopped at {err}; kept the rows before it")
            return
    _query_messages(con, db, fi, ids, sink, budget, per_message)


def _groups(tids: np.ndarray) -> list[tuple[int, np.ndarray]]:
    """(topic id, row indices in order) per topic of a window."""
    if not tids.size:
        return []
    small = tids.astype(np.uint16) if tids.max() < 1 << 16 else tids
    order = np.argsort(small, kind="stable")  # a radix sort for small ints
    srt = small[order]
    cuts = np.flatnonzero(srt[1:] != srt[:-1]) + 1
    return [(int(srt[a]), order[a:b]) for a, b in zip(np.r_[0, cuts], np.r_[cuts, srt.size],
                                                      strict=True)]


def _query_messages(con: sqlite3.Connection, db: Path, fi: int, ids: list[int], sink: Any,
                    budget: Budget, per_message: bool) -> None:
    marks = ",".join("?" * len(ids))
    big = con.execute(f"SELECT count(*), max(length(data)) FROM messages "  # noqa: S608
                      f"WHERE topic_id IN ({marks})", ids).fetchone()
    total, longest = int(big[0] or 0), int(big[1] or 0)
    if not total:
        return
    if longest > budget.max_memory:
        raise LogReadError(db, f"a message of {longest} bytes, beyond the reading budget of "
                               f"{budget.max_memory} bytes")
    rows = max(1, min(1_000_000, _WINDOW_BYTES // max(longest, 1)))
    q = (f"SELECT max(id), group_concat(topic_id), group_concat(timestamp), "  # noqa: S608
         "group_concat(length(data)), CAST(group_concat(data, '') AS BLOB) FROM (SELECT id, "
         f"topic_id, timestamp, data FROM messages WHERE topic_id IN ({marks}) AND id > ? "
         "ORDER BY id LIMIT ?)")
    last = -(2**63)
    while True:
        mx, tids_s, stamps, lens_s, blob = con.execute(q, [*ids, last, rows]).fetchone()
        if mx is None:
            return
        last = int(mx)
        tids = np.array(str(tids_s).split(","), dtype=np.int64)
        ns = np.array(str(stamps).split(","), dtype=np.int64)
        lens = np.array(str(lens_s).split(","), dtype=np.int64)
        data = bytes(blob or b"")
        if int(lens.sum()) != len(data) or not tids.size == ns.size == lens.size:
            raise LogReadError(db, "the sqlite storage hands back message data that does "
                                   "not add up (not a UTF-8 database?)")
        starts = np.concatenate([[0], np.cumsum(lens)[:-1]]).astype(np.int64)
        for tid, sel in _groups(tids):
            d, s, ln = data, starts[sel], lens[sel]
            if per_message:
                d, s, ln = _inflate_messages(db, data, s, ln, budget)
            sink.batch((fi, tid), np.frombuffer(d, dtype=np.uint8), s, ln, ns[sel])


def _inflate_messages(db: Path, data: bytes | np.ndarray, starts: np.ndarray, lens: np.ndarray,
                      budget: Budget) -> tuple[bytes, np.ndarray, np.ndarray]:
    """Message-mode compression: each message a zstd frame, inflated within the budget."""
    import zstandard  # lazy: start-up (zstandard)

    out: list[bytes] = []
    total = 0
    new_lens = np.zeros(lens.size, dtype=np.int64)
    for i, (s, n) in enumerate(zip(starts.tolist(), lens.tolist(), strict=True)):
        raw = bytes(data[s:s + n])
        try:
            declared = zstandard.frame_content_size(raw)
        except zstandard.ZstdError:
            declared = -1
        exact = declared >= 0
        if not exact:
            declared = min(budget.max_memory - total, max(SMALL, n * MAX_RATIO))
        try:
            msg = inflate(db, f"message {i} of a window", raw, "zstd", declared, budget,
                          exact=exact)
        except LogReadError as err:
            if "budget" in err.reason or "bomb" in err.reason:
                raise
            msg = b""
        total += len(msg)
        if total > budget.max_memory:
            raise LogReadError(db, f"messages inflate beyond the reading budget of "
                                   f"{budget.max_memory} bytes in one window")
        out.append(msg)
        new_lens[i] = len(msg)
    st = np.concatenate([[0], np.cumsum(new_lens)[:-1]]).astype(np.int64)
    return b"".join(out), st, new_lens


def ros2_topics(folder: Path) -> tuple[list[dict[str, Any]], float | None, list[str]]:
    """Topics of a bag folder for `log_info`, from metadata.yaml alone (nothing inflated),
    with the counts of an uncompressed sqlite storage where metadata.yaml gives none."""
    meta = read_metadata(folder)
    dur = meta.duration_ns * 1e-9 if meta.duration_ns is not None else None
    return meta.topics, dur, meta.warnings

