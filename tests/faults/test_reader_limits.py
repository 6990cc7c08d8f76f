"""Hostile and absurd inputs for the readers (issue 17: D1–D6, D11, D12, D16, D18, D19).

Every input ends within 60 s, under 1.5 GB peak RSS, with exit 0 and a warning or exit 2 and
one line. The bombs are written here, small, with the formats' own record layouts (or the
libraries' writers), and run in a child process under an address-space cap
(``RLIMIT_AS``), so that a reader that did inflate what a file claims would fail the test
instead of the machine.
"""

from __future__ import annotations

import bz2
import json
import os
import resource
import socket
import sqlite3
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import zstandard

import trackan as ta
from trackan.analysis.simulate import simulate_field_run
from trackan.io import check_regular_file, log_info, open_run
from trackan.io.write import write_run

AS_CAP = 3 << 30  # address space of the child [B]
RSS_MB = 1536
WALL_S = 60
MCAP = b"\x89MCAP0\r\n"


def _child(args: list[str], tmp: Path) -> tuple[int, float, float, str, str]:
    """``python -m trackan ARGS`` under the address-space cap: (exit code, wall [s], peak RSS
    [MB] from the child's own rusage, stdout, stderr)."""

    def cap() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (AS_CAP, AS_CAP))

    # pytest's PYTEST_CURRENT_TEST holds the test id; an id can exceed the kernel's limit on one
    # environment string (MAX_ARG_STRLEN, 128 KiB), and then exec fails with E2BIG
    env = {k: v for k, v in os.environ.items() if k != "PYTEST_CURRENT_TEST"}
    env["TMPDIR"] = str(tmp)
    o, e = tmp / ".child.out", tmp / ".child.err"
    with o.open("wb") as fo, e.open("wb") as fe:
        t0 = time.perf_counter()
        p = subprocess.Popen([sys.executable, "-m", "trackan", *args], stdout=fo, stderr=fe,
                             stdin=subprocess.DEVNULL, preexec_fn=cap, env=env)  # noqa: PLW1509
        deadline = t0 + WALL_S * 2
        while True:
            pid, status, ru = os.wait4(p.pid, os.WNOHANG)
            if pid:
                break
            if time.perf_counter() > deadline:
                p.kill()
                pid, status, ru = os.wait4(p.pid, 0)
                break
            time.sleep(0.02)
        wall = time.perf_counter() - t0
    p.returncode = os.waitstatus_to_exitcode(status)
    out = o.read_text(errors="replace")
    err = e.read_text(errors="replace")
    o.unlink()
    e.unlink()
    return p.returncode, wall, ru.ru_maxrss / 1024, out, err


def _bounded(args: list[str], tmp: Path, *, ok: bool | None = None) -> tuple[int, str, str]:
    """Run and check the limits; ``ok``: True = exit 0 expected, False = exit 2."""
    rc, wall, rss, out, err = _child(args, tmp)
    assert wall < WALL_S, (args, wall)
    assert rss < RSS_MB, (args, rss)
    assert rc in (0, 2), (rc, err[-2000:])
    if rc == 2:
        lines = [x for x in err.splitlines() if x.strip()]
        assert len(lines) == 1 and lines[0].startswith("trackan: error:"), err[-2000:]
        assert len(lines[0]) < 1200, lines[0][:300]
    if ok is not None:
        assert (rc == 0) == ok, (rc, err[-500:])
    assert "\x1b" not in out + err
    return rc, out, err


# -- writing MCAP by hand --------------------------------------------------------------------------


def _rec(op: int, body: bytes) -> bytes:
    return bytes([op]) + struct.pack("<Q", len(body)) + body


def _s(t: bytes) -> bytes:
    return struct.pack("<I", len(t)) + t


def _float64_schema() -> tuple[bytes, bytes]:
    """(schema + channel records of /sinkage as std_msgs/Float64, one CDR message)."""
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    text, _ = ts.generate_msgdef("std_msgs/msg/Float64", ros_version=2)
    head = (_rec(3, struct.pack("<H", 1) + _s(b"std_msgs/msg/Float64") + _s(b"ros2msg")
                 + _s(text.encode()))
            + _rec(4, struct.pack("<HH", 1, 1) + _s(b"/sinkage") + _s(b"cdr")
                   + struct.pack("<I", 0)))
    return head, bytes(ts.serialize_cdr(ts.types["std_msgs/msg/Float64"](data=0.25),
                                        "std_msgs/msg/Float64"))


def _messages(n: int, t0: int, step: int, data: bytes, cid: int = 1) -> bytes:
    """``n`` Message records of one channel, built in one go (numpy)."""
    ln = 22 + len(data)
    dt = np.dtype([("op", "u1"), ("len", "<u8"), ("cid", "<u2"), ("seq", "<u4"),
                   ("log", "<u8"), ("pub", "<u8"), ("data", "u1", (len(data),))])
    a = np.zeros(n, dtype=dt)
    a["op"], a["len"], a["cid"] = 5, ln, cid
    a["seq"] = 0
    a["log"] = a["pub"] = t0 + step * np.arange(n, dtype=np.uint64)
    a["data"] = np.frombuffer(data, dtype=np.uint8)
    return a.tobytes()


def _chunk(records: bytes, *, declared: int | None = None, comp: bytes | None = None) -> bytes:
    comp = zstandard.ZstdCompressor().compress(records) if comp is None else comp
    body = (struct.pack("<QQQI", 0, 0, len(records) if declared is None else declared, 0)
            + _s(b"zstd") + struct.pack("<Q", len(comp)) + comp)
    return _rec(6, body)


def _mcap(path: Path, *parts: bytes) -> Path:
    with path.open("wb") as fh:
        fh.write(MCAP + _rec(1, _s(b"ros2") + _s(b"trackan-test")))
        for part in parts:
            fh.write(part)
        fh.write(_rec(15, b"\x00" * 4) + _rec(2, b"\x00" * 20) + MCAP)
    return path


def _zeros_zstd(n: int) -> bytes:
    """A zstd frame of ``n`` zero bytes, streamed (never ``n`` bytes in memory)."""
    c = zstandard.ZstdCompressor(level=1).compressobj(size=n)
    block = b"\x00" * (1 << 20)
    out = [c.compress(block) for _ in range(n >> 20)]
    return b"".join([*out, c.flush()])


@pytest.fixture(scope="module")
def float_map(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("map") / "sinkage.toml"
    p.write_text('[signals]\n"sinkage" = { source = "/sinkage:data" }\n')
    return p


# -- D1: decompression bombs -----------------------------------------------------------------------


def test_mcap_chunk_that_declares_3gb_is_refused_before_inflating(tmp_path: Path,
                                                                  float_map: Path) -> None:
    head, _msg = _float64_schema()
    p = _mcap(tmp_path / "declares.mcap", head,
              _chunk(b"", declared=3 << 30, comp=_zeros_zstd(1 << 20)))
    _rc, _, err = _bounded(["import", str(p), "--map", str(float_map), "-o",
                           str(tmp_path / "o.parquet")], tmp_path, ok=False)
    assert p.name in err and "chunk at byte" in err and "ratio" in err, err


def test_mcap_chunk_with_a_bomb_ratio_is_refused(tmp_path: Path, float_map: Path) -> None:
    head, _msg = _float64_schema()
    p = _mcap(tmp_path / "ratio.mcap", head,
              _chunk(b"", declared=900 << 20, comp=_zeros_zstd(1 << 20)))
    _, _, err = _bounded(["import", str(p), "--map", str(float_map), "-o",
                          str(tmp_path / "o.parquet")], tmp_path, ok=False)
    assert "decompression bomb" in err and "ratio" in err, err


def test_mcap_chunk_that_inflates_beyond_its_declared_size_is_cut_and_skipped(
        tmp_path: Path, float_map: Path) -> None:
    head, msg = _float64_schema()
    good = _messages(200, 10**18, 10**7, msg)
    lying = _chunk(good, declared=len(good), comp=zstandard.ZstdCompressor().compress(
        good + b"\x00" * (256 << 20)))
    p = _mcap(tmp_path / "lying.mcap", head, _chunk(good), lying)
    _rc, out, _err = _bounded(["import", str(p), "--map", str(float_map), "-o",
                             str(tmp_path / "o.parquet")], tmp_path, ok=True)
    assert "inflates beyond its declared" in out, out
    assert "seen 200, decoded 200" in out, out


@pytest.mark.parametrize("mapped", [True, False])
def test_mcap_of_six_million_tiny_messages(tmp_path: Path, float_map: Path, mapped: bool
                                           ) -> None:
    head, msg = _float64_schema()
    per = 24_000
    chunks = [_chunk(_messages(per, 10**18 + k * 10**8, 0, msg, 1 if mapped else 2))
              for k in range(250)]
    extra = _rec(4, struct.pack("<HH", 2, 1) + _s(b"/other") + _s(b"cdr") + struct.pack("<I", 0))
    p = _mcap(tmp_path / "tiny.mcap", head, extra, _chunk(_messages(10, 10**18, 10**7, msg)),
              *chunks)
    assert p.stat().st_size < 1 << 20
    _rc, out, _err = _bounded(["import", str(p), "--map", str(float_map), "-o",
                             str(tmp_path / "o.parquet")], tmp_path, ok=True)
    assert f"seen {250 * per + 10 if mapped else 10}" in out, out


def _bag(path: Path, chunk_data: bytes, compression: bytes, declared: int) -> Path:
    """A ROS 1 bag by hand: one chunk, no index (the reader walks it from the start)."""
    def field(name: bytes, value: bytes) -> bytes:
        return struct.pack("<I", len(name) + 1 + len(value)) + name + b"=" + value

    def record(fields: bytes, data: bytes) -> bytes:
        return struct.pack("<I", len(fields)) + fields + struct.pack("<I", len(data)) + data

    hdr = record(field(b"op", b"\x03") + field(b"index_pos", struct.pack("<Q", 0))
                 + field(b"conn_count", struct.pack("<I", 0))
                 + field(b"chunk_count", struct.pack("<I", 0)), b" " * 4000)
    chunk = record(field(b"op", b"\x05") + field(b"compression", compression)
                   + field(b"size", struct.pack("<I", declared)), chunk_data)
    path.write_bytes(b"#ROSBAG V2.0\n" + hdr + chunk)
    return path


def test_bag_bz2_chunk_bombs(tmp_path: Path, float_map: Path) -> None:
    small = bz2.compress(b"\x00" * (64 << 20))
    p = _bag(tmp_path / "declares.bag", small, b"bz2", 0xFFFFFFFF)
    _, _, err = _bounded(["import", str(p), "--map", str(float_map), "-o",
                          str(tmp_path / "o.parquet")], tmp_path, ok=False)
    assert "declares" in err and "ratio" in err, err
    p = _bag(tmp_path / "lying.bag", small, b"bz2", 1000)
    _, _, err = _bounded(["import", str(p), "--map", str(float_map), "-o",
                          str(tmp_path / "o.parquet")], tmp_path, ok=False)
    assert "no data for any mapped signal" in err, err
    _bounded(["info", str(p)], tmp_path)


def _zstd_header_claiming(n: int) -> bytes:
    """A zstd frame whose header declares ``n`` content bytes and holds one RLE block."""
    fhd = 0b11000000  # 8-byte frame content size, no single-segment, no checksum
    block = (1 | (1 << 1) | (1000 << 3)).to_bytes(3, "little") + b"\x00"  # last, RLE, 1000
    return struct.pack("<I", 0xFD2FB528) + bytes([fhd, 0x50]) + struct.pack("<Q", n) + block


def test_ros2_message_compression_bombs(tmp_path: Path) -> None:
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    bag = tmp_path / "msgbag"
    w = Writer(bag, version=8)
    w.set_compression(CompressionMode.MESSAGE, CompressionFormat.ZSTD)
    with w:
        c = w.add_connection("/sinkage", "std_msgs/msg/Float64", typestore=ts)
        for k in range(50):
            w.write(c, 10**18 + k * 10**7, ts.serialize_cdr(
                ts.types["std_msgs/msg/Float64"](data=float(k)), "std_msgs/msg/Float64"))
    m = tmp_path / "m.toml"
    m.write_text('[signals]\n"sinkage" = { source = "/sinkage:data" }\n')
    _rc, out, _ = _bounded(["import", str(bag), "--map", str(m), "-o", str(tmp_path / "o.pq")],
                          tmp_path, ok=True)
    assert "seen 50, decoded 50" in out
    db = next(bag.glob("*.db3"))
    con = sqlite3.connect(db)
    con.execute("UPDATE messages SET data = ? WHERE id = 3", (_zstd_header_claiming(3 << 30),))
    con.execute("UPDATE messages SET data = ? WHERE id = 4", (_zeros_zstd(256 << 20),))
    con.commit()
    con.close()
    _, _, err = _bounded(["import", str(bag), "--map", str(m), "-o", str(tmp_path / "o.pq")],
                         tmp_path, ok=False)
    assert "budget" in err or "bomb" in err, err


def test_ros2_mcap_storage_with_a_chunk_bomb(tmp_path: Path, float_map: Path) -> None:
    run = simulate_field_run("L", duration=1.0, seed=1)
    bag = write_run(run, tmp_path / "bag", "ros2-mcap")
    f = next(bag.glob("*.mcap"))
    head, _ = _float64_schema()
    _mcap(f, head, _chunk(b"", declared=900 << 20, comp=_zeros_zstd(1 << 20)))
    _, _, err = _bounded(["import", str(bag), "--map", str(float_map), "-o",
                          str(tmp_path / "o.pq")], tmp_path, ok=False)
    assert "bomb" in err, err


# -- D2: file-compressed ROS 2 storage -------------------------------------------------------------


def test_db3_zstd_bomb_is_size_checked_and_leaves_no_temp_files(tmp_path: Path) -> None:
    run = simulate_field_run("L", duration=1.0, seed=1)
    bag = write_run(run, tmp_path / "cbag", "ros2", compress=True)
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    _, out, _ = _bounded(["import", str(bag), "-o", str(tmp_path / "o.pq")], tmp, ok=True)
    assert "seen 100, decoded 100" in out
    assert list(tmp.iterdir()) == []
    f = next(bag.glob("*.zstd"))
    f.write_bytes(_zeros_zstd(2 << 30))
    _, _, err = _bounded(["import", str(bag), "-o", str(tmp_path / "o.pq")], tmp, ok=False)
    assert "bomb" in err, err
    assert list(tmp.iterdir()) == []  # cleaned on the error path too
    _rc, out, _ = _bounded(["info", str(bag)], tmp, ok=True)  # info never inflates
    assert "/joint_states" in out
    assert list(tmp.iterdir()) == []


# -- D3: only what metadata.yaml lists -------------------------------------------------------------


def test_ros2_reads_only_listed_files_and_refuses_links_out(tmp_path: Path) -> None:
    run = simulate_field_run("L", duration=1.0, seed=1)
    bag = write_run(run, tmp_path / "bag", "ros2")
    other = write_run(simulate_field_run("U", duration=2.0, seed=5), tmp_path / "other", "ros2")
    stray = bag / "stray_0.db3"
    stray.write_bytes(next(other.glob("*.db3")).read_bytes())
    out = open_run(bag)
    js = next(s for s in out.meta.import_report.sources if s.name == "/joint_states")
    assert js.seen == 100
    assert any("stray_0.db3" in w and "left alone" in w for w in out.meta.import_report.warnings)
    listed = next(f for f in bag.glob("*.db3") if f.name != "stray_0.db3")
    outside = tmp_path / "outside.db3"
    listed.rename(outside)
    listed.symlink_to(outside)
    with pytest.raises(ta.LogReadError, match="outside the bag folder"):
        open_run(bag)


# -- D4: metadata.yaml limits ----------------------------------------------------------------------


def _meta(bag: Path, text: str) -> None:
    (bag / "metadata.yaml").write_text(text)


def test_metadata_yaml_size_topics_and_aliases_are_limited(tmp_path: Path) -> None:
    bag = write_run(simulate_field_run("L", duration=1.0, seed=1), tmp_path / "bag", "ros2")
    good = (bag / "metadata.yaml").read_text()
    lines = [f"  - topic_metadata: {{name: /t{i}, type: std_msgs/msg/Float64, "
             f"serialization_format: cdr}}\n    message_count: 1\n" for i in range(100_000)]
    topics = "".join(lines)
    head = good.split("  topics_with_message_count:")[0]
    _meta(bag, head + "  topics_with_message_count:\n" + topics)
    t0 = time.perf_counter()
    with pytest.raises(ta.LogReadError, match=r"metadata.yaml is .* bytes, more than"):
        log_info(bag)
    assert time.perf_counter() - t0 < 5
    _meta(bag, head + "  topics_with_message_count:\n" + "".join(lines[:12_000]))
    with pytest.raises(ta.LogReadError, match="topics, more than"):
        open_run(bag)
    aliases = "a: &x [1, 2]\n" + "".join(f"b{i}: *x\n" for i in range(200_000))
    _meta(bag, aliases[:3_000_000])
    t0 = time.perf_counter()
    with pytest.raises(ta.LogReadError, match=r"anchors and aliases are not allowed"):
        log_info(bag)
    assert time.perf_counter() - t0 < 5
    _meta(bag, good.replace("nanoseconds_since_epoch", "nanoseconds_since_epoch", 1))
    assert len(open_run(bag).data) > 50


# -- D5/D6: FIFOs, devices, sockets ----------------------------------------------------------------


def test_fifos_devices_and_sockets_are_refused_up_front(tmp_path: Path) -> None:
    fifo = tmp_path / "log.mcap"
    os.mkfifo(fifo)
    for p, what in ((fifo, "named pipe"), (Path("/dev/zero"), "character device"),
                    (Path("/dev/urandom"), "character device")):
        for args in (["info", str(p)], ["import", str(p), "-o", str(tmp_path / "o.pq")]):
            _, _, err = _bounded(args, tmp_path, ok=False)
            assert what in err and "empty file" not in err, err
        with pytest.raises(ta.LogReadError, match=what):
            check_regular_file(p)
    bag = write_run(simulate_field_run("L", duration=1.0, seed=1), tmp_path / "bag", "ros2")
    db = next(bag.glob("*.db3"))
    db.unlink()
    os.mkfifo(db)
    _, _, err = _bounded(["info", str(bag)], tmp_path)
    _, _, err = _bounded(["import", str(bag), "-o", str(tmp_path / "o.pq")], tmp_path, ok=False)
    assert "named pipe" in err, err
    sock_path = tmp_path / "s.sock"
    s = socket.socket(socket.AF_UNIX)
    s.bind(str(sock_path))
    try:
        with pytest.raises(ta.LogReadError, match="socket"):
            open_run(sock_path)
    finally:
        s.close()
    assert check_regular_file(tmp_path).st_size >= 0  # a folder passes
    with pytest.raises(ta.LogReadError, match=r"not a regular file|folder"):
        check_regular_file(tmp_path, allow_dir=False)


# -- D11/D12/D19: Parquet --------------------------------------------------------------------------


def _pq_with_meta(tmp_path: Path, meta: bytes) -> Path:
    import pyarrow as pa
    import pyarrow.parquet as pq

    t = pa.table({"t": np.arange(10) * 0.01, "left.omega": np.ones(10)})
    t = t.replace_schema_metadata({b"trackan.meta": meta})
    p = tmp_path / "m.parquet"
    pq.write_table(t, p)
    return p


@pytest.mark.parametrize("meta", [
    b"[" * 100_000 + b"]" * 100_000,
    json.dumps({"dt": 0.01, "import_report": {"gaps": [["a"]]}}).encode(),
    json.dumps({"dt": 0.01, "import_report": {"sources": [{"name": "x", "seen": "many"}]}}
               ).encode(),
    json.dumps({"dt": "fast"}).encode(),
    json.dumps({"dt": 0.01, "vehicle": {"sprocket_radius": -1}}).encode(),
    json.dumps({"dt": 0.01, "signal_map": [[1, 2, 3]]}).encode(),
    b"\xff\xfe not json",
], ids=["nested-1e5", "gaps", "seen", "dt-str", "vehicle", "signal-map", "not-utf8"])
def test_malformed_parquet_metadata_is_one_line(tmp_path: Path, meta: bytes) -> None:
    p = _pq_with_meta(tmp_path, meta)
    for fn in (open_run, log_info):
        with pytest.raises(ta.LogReadError, match="trackan metadata is malformed") as ei:
            fn(p)
        assert "\n" not in str(ei.value) and len(str(ei.value)) < 600
    _bounded(["info", str(p)], tmp_path, ok=False)


def test_a_parquet_of_1e8_rows_is_not_read_for_info(tmp_path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    p = tmp_path / "big.parquet"
    n = 1_000_000
    part = pa.table({"t": np.zeros(n), "left.omega": np.zeros(n)})
    with pq.ParquetWriter(p, part.schema, compression="zstd") as w:
        for k in range(100):
            w.write_table(pa.table({"t": np.full(n, float(k)), "left.omega": np.zeros(n)}))
    assert p.stat().st_size < 8 << 20
    _rc, out, err = _bounded(["info", str(p), "--json"], tmp_path, ok=True)
    doc = json.loads(out)
    assert doc["sources"][0]["count"] == 100 * n and doc["duration_s"] == 99.0
    _, _, err = _bounded(["import", str(p), "-o", str(tmp_path / "o.pq")], tmp_path, ok=False)
    assert "beyond the reading budget" in err, err


def test_datetime_and_shuffled_parquet_indexes(tmp_path: Path) -> None:
    import pandas as pd

    t = pd.date_range("2026-05-01T12:00:00", periods=500, freq="10ms", tz="UTC")
    df = pd.DataFrame({"left.omega": np.arange(500.0)}, index=pd.Index(t, name="t"))
    p = tmp_path / "dt.parquet"
    df.to_parquet(p)
    run = open_run(p)
    assert run.duration == pytest.approx(4.99) and run.t[0] == 0.0
    assert any("datetimes" in w for w in run.meta.import_report.warnings)
    shuffled = df.reset_index(drop=True)
    shuffled.index = pd.Index(np.arange(500) * 0.01, name="t")
    shuffled = shuffled.sample(frac=1.0, random_state=1)
    q = tmp_path / "shuffled.parquet"
    shuffled.to_parquet(q)
    info = log_info(q)
    assert info["duration_s"] == pytest.approx(4.99)
    run = open_run(q)
    assert run.duration == pytest.approx(4.99)
    np.testing.assert_array_equal(run.data["left.omega"].to_numpy(), np.arange(500.0))
    assert any("out of order" in w for w in run.meta.import_report.warnings)


# -- D16: clock jumps bounded in total span --------------------------------------------------------


def test_many_clock_jumps_under_the_limit_are_bounded_in_total(tmp_path: Path) -> None:
    import pandas as pd

    base = simulate_field_run("L", duration=32.0, seed=1)
    t = base.t.copy()
    for k in range(240):
        t[(k + 1) * 13:] += 3500.0
    df = base.data.copy()
    df.index = pd.Index(t, name="t")
    p = write_run(ta.FieldRun(df, base.meta), tmp_path / "jumps.tlog", "tlog")
    rc, out, err = _bounded(["import", str(p), "-o", str(tmp_path / "o.pq")], tmp_path)
    assert rc == 2 or "time jump" in out, (out, err)


# -- D18: log text is untrusted text ---------------------------------------------------------------


def test_control_characters_and_huge_names_are_cut_and_escaped(tmp_path: Path) -> None:
    from mcap.writer import Writer

    p = tmp_path / "text.mcap"
    with p.open("wb") as fh:
        w = Writer(fh)
        w.start(profile="ros2", library="x")
        sid = w.register_schema(name="pkg/msg/" + "X" * 6_000_000, encoding="ros2msg",
                                data=b"float64 data\n")
        cid = w.register_channel("/\x1b[31mred\x1b[0m", message_encoding="cdr", schema_id=sid)
        cid2 = w.register_channel("/sinkage", message_encoding="cdr", schema_id=sid)
        for k in range(20):
            for c in (cid, cid2):
                w.add_message(c, log_time=10**18 + k * 10**7, publish_time=0,
                              data=b"\x00\x01\x00\x00" + struct.pack("<d", k))
        w.finish()  # type: ignore[no-untyped-call]
    _, out, _ = _bounded(["info", str(p)], tmp_path, ok=True)
    assert max(len(x) for x in out.splitlines()) < 2000
    assert "\\x1b[31mred" in out
    m = tmp_path / "m.toml"
    m.write_text('[signals]\n"sinkage" = { source = "/sinkage:data" }\n'
                 '"v" = { source = "/\\u001b[31mred\\u001b[0m:data" }\n')
    _rc, out, err = _bounded(["import", str(p), "--map", str(m), "-o", str(tmp_path / "o.pq")],
                            tmp_path)
    assert max(len(x) for x in (out + err).splitlines()) < 2000


# -- D19: absurd counts and stamps flagged, not printed as facts -----------------------------------


def test_negative_counts_and_stamps_are_flagged(tmp_path: Path) -> None:
    bag = write_run(simulate_field_run("L", duration=1.0, seed=1), tmp_path / "bag", "ros2")
    meta = (bag / "metadata.yaml").read_text()
    (bag / "metadata.yaml").write_text(meta.replace("message_count: 100", "message_count: -5",
                                                    1))
    run = open_run(bag)
    assert all(s.seen >= 0 for s in run.meta.import_report.sources)
    assert any("-5" in w and "not a count" in w for w in run.meta.import_report.warnings)
    info = log_info(bag)
    assert any("not a count" in w for w in info["warnings"])
    assert all(s["count"] is None or s["count"] >= 0 for s in info["sources"])
    t = write_run(simulate_field_run("L", duration=1.0, seed=1), tmp_path / "r.tlog", "tlog")
    raw = bytearray(t.read_bytes())
    pos = 0
    while pos + 10 < len(raw):  # every record's timestamp ≥ 2^63: negative as int64
        raw[pos] |= 0x80
        pos += 8 + 12 + raw[pos + 9] + (13 if raw[pos + 10] & 1 else 0)
    t.write_bytes(bytes(raw))
    info = log_info(t)
    assert info["duration_s"] is None
    assert any("not times" in w for w in info["warnings"])
