"""The compiled walk over a ROS 2 bag's sqlite B-tree (`trackan.io._sqlite`) against SQLite
itself: the same rows, in id order, with the same bytes — small rows, rows that continue on
overflow pages, in one window or many; damaged pages refused, never looped on."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
import pytest

from trackan.io._sqlite import NotExact, table_rows


def _bag_db(path: Path, sizes: list[int], seed: int = 0) -> Path:
    rng = np.random.default_rng(seed)
    con = sqlite3.connect(path)
    con.execute("CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL)")
    con.execute("CREATE TABLE messages(id INTEGER PRIMARY KEY,topic_id INTEGER NOT NULL,"
                "timestamp INTEGER NOT NULL, data BLOB NOT NULL)")
    con.executemany("INSERT INTO topics VALUES (?, ?)", [(1, "/a"), (2, "/b"), (3, "/c")])
    rows = [(int(rng.integers(1, 4)), 10**18 + k * 10**7 - (k % 7) * 10**9,
             rng.integers(0, 256, size=n, dtype=np.uint8).tobytes())
            for k, n in enumerate(sizes)]
    con.executemany("INSERT INTO messages(topic_id, timestamp, data) VALUES (?, ?, ?)", rows)
    con.commit()
    con.close()
    return path


def _ours(db: Path, want_ids: list[int], cap: int) -> list[tuple[int, int, bytes]]:
    con = sqlite3.connect(db)
    root = con.execute("SELECT rootpage FROM sqlite_master WHERE name='messages'").fetchone()[0]
    con.close()
    want = np.zeros(8, dtype=np.uint8)
    want[want_ids] = 1
    out = []
    for fbuf, data, starts, lens, ns, tids, src in table_rows(
            np.memmap(db, dtype=np.uint8, mode="r"), root, want, cap):
        for s, n, t, tid, w in zip(starts, lens, ns, tids, src, strict=True):
            buf = data if w else fbuf
            out.append((int(tid), int(t), bytes(buf[s:s + n])))
    return out


@pytest.mark.parametrize("cap", [1 << 30, 20_000])
def test_the_walk_reads_what_sqlite_reads(tmp_path: Path, cap: int) -> None:
    rng = np.random.default_rng(1)
    sizes = [int(x) for x in rng.choice([0, 1, 17, 100, 3000, 4061, 4062, 9000, 70_000],
                                        size=3000)]
    db = _bag_db(tmp_path / "b.db3", sizes)
    con = sqlite3.connect(db)
    ref = [(t, ts, bytes(d)) for t, ts, d in con.execute(
        "SELECT topic_id, timestamp, data FROM messages WHERE topic_id IN (1, 3) ORDER BY id")]
    con.close()
    assert _ours(db, [1, 3], cap) == ref


def test_damaged_pages_are_refused_not_looped(tmp_path: Path) -> None:
    db = _bag_db(tmp_path / "b.db3", [50] * 5000)
    raw = bytearray(db.read_bytes())
    ps = int.from_bytes(raw[16:18], "big")
    con = sqlite3.connect(db)
    root = con.execute("SELECT rootpage FROM sqlite_master WHERE name='messages'").fetchone()[0]
    con.close()
    base = (root - 1) * ps
    assert raw[base] == 5  # an interior page: point its right-most child back at itself
    raw[base + 8:base + 12] = root.to_bytes(4, "big")
    bad = tmp_path / "loop.db3"
    bad.write_bytes(bytes(raw))
    with pytest.raises(NotExact):
        list(table_rows(np.memmap(bad, dtype=np.uint8, mode="r"), root,
                        np.ones(8, dtype=np.uint8), 1 << 30))
