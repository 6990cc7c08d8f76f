"""Re-run the hostile-input defects D1–D20 of issue 17 against the current code.

Every input is built here, in a temporary folder, from the issue's descriptions (the bombs with
the builders of ``tests/faults/test_reader_limits.py``); each command runs as
``python -m trackan ...`` in a child process of its own session, under an address-space cap
(``RLIMIT_AS`` 3 GiB) and a 90 s timeout, one at a time (D8 runs two on purpose). Printed: a
markdown table, one row per case, with the exit code, the wall time, the peak RSS of the child
(``os.wait4``: the largest single process among it and the children it waited for) and the
peak of the sum over its process group (sampled from ``/proc``, for the worker pools), the
first line of stderr (stdout when stderr is empty), a note of what the case checks, and whether
the outcome meets the bar: ends within 60 s, under 1.5 GB peak RSS, exit 0 (plus a warning) or
a one-line error, no traceback, nothing at the output path lost.

    /work/venv/bin/python tools/hostile_probe.py > /tmp/hostile_probe.md
    /work/venv/bin/python tools/hostile_probe.py D13 D17     # only those cases
"""

from __future__ import annotations

import bz2
import contextlib
import json
import os
import re
import resource
import shutil
import signal
import sqlite3
import stat
import struct
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import zstandard

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from faults import test_reader_limits as trl  # noqa: E402

import trackan as ta  # noqa: E402
from trackan.analysis.simulate import simulate_field_run  # noqa: E402
from trackan.io.write import write_run  # noqa: E402

PY = sys.executable
SAMPLES = ROOT / "data_samples"
BENCH = SAMPLES / "bench_mixed_aitsm.parquet"
TLOG = SAMPLES / "field_U_sandy_loam_aitsm.tlog"
AS_CAP = 3 << 30  # address space of each child [B]
TIMEOUT_S = 90
BAR_WALL_S = 60
BAR_RSS_MB = 1536
PAGE = os.sysconf("SC_PAGE_SIZE")
FLOAT_MAP = '[signals]\n"sinkage" = { source = "/sinkage:data" }\n'


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# -- running a child ------------------------------------------------------------------------------


@dataclass
class Child:
    args: list[str]
    proc: subprocess.Popen[bytes]
    t0: float
    out_path: Path
    err_path: Path
    rc: int | None = None
    wall: float = 0.0
    rss_mb: float = 0.0
    tree_mb: float = 0.0
    timeout: bool = False
    out: str = ""
    err: str = ""
    out_bytes: int = 0


def _group_rss(pgid: int) -> int:
    """Resident bytes summed over every process of the process group ``pgid``."""
    total = 0
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            s = (d / "stat").read_bytes()
        except OSError:
            continue
        f = s[s.rfind(b")") + 2:].split()
        if int(f[2]) == pgid:
            total += int(f[21]) * PAGE
    return total


def start(args: list[str], tmp: Path, *, full_disk: bool = False,
          env: dict[str, str] | None = None) -> Child:
    def limits() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (AS_CAP, AS_CAP))
        if full_disk:  # files may not grow beyond 20 kB (EFBIG, as on a full disk)
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
            resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))

    fd, o = tempfile.mkstemp(prefix="out.", dir=tmp / ".io")
    os.close(fd)
    fd, e = tempfile.mkstemp(prefix="err.", dir=tmp / ".io")
    os.close(fd)
    with Path(o).open("wb") as fo, Path(e).open("wb") as fe:
        p = subprocess.Popen(  # noqa: S603
            [PY, "-m", "trackan", *args], stdout=fo, stderr=fe, stdin=subprocess.DEVNULL,
            preexec_fn=limits, start_new_session=True,  # noqa: PLW1509
            env={**os.environ, **(env or {})}, cwd=tmp)
    return Child(args, p, time.perf_counter(), Path(o), Path(e))


def wait(children: list[Child]) -> None:
    """Wait for every child (killing its whole process group past the timeout), sampling the
    group's resident memory meanwhile."""
    todo = list(children)
    while todo:
        for c in list(todo):
            c.tree_mb = max(c.tree_mb, _group_rss(c.proc.pid) / 2**20)
            pid, status, ru = os.wait4(c.proc.pid, os.WNOHANG)
            if not pid and time.perf_counter() - c.t0 > TIMEOUT_S:
                c.timeout = True
                os.killpg(c.proc.pid, signal.SIGKILL)
                pid, status, ru = os.wait4(c.proc.pid, 0)
            if pid:
                c.wall = time.perf_counter() - c.t0
                c.rc = os.waitstatus_to_exitcode(status)
                c.proc.returncode = c.rc
                c.rss_mb = ru.ru_maxrss / 1024
                # what it left behind in its session (worker pools): ours, by its id
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(c.proc.pid, signal.SIGKILL)
                raw = c.out_path.read_bytes()
                c.out_bytes = len(raw)
                c.out = raw.decode(errors="replace")
                c.err = c.err_path.read_text(errors="replace")
                c.out_path.unlink()
                c.err_path.unlink()
                todo.remove(c)
        time.sleep(0.05)


def run(args: list[str], tmp: Path, **kw: object) -> Child:
    log("  $ trackan " + " ".join(args)[:160])
    c = start(args, tmp, **kw)  # type: ignore[arg-type]
    wait([c])
    log(f"    -> {'TIMEOUT' if c.timeout else c.rc} in {c.wall:.1f} s, "
        f"{max(c.rss_mb, c.tree_mb):.0f} MB")
    return c


# -- the table ------------------------------------------------------------------------------------


def esc(text: str) -> str:
    """Control characters escaped (as repr does), ``|`` escaped for markdown."""
    return "".join(ch if ch.isprintable() else repr(ch)[1:-1] for ch in text).replace("|", "\\|")


def cut(text: str, n: int) -> str:
    return text if len(text) <= n else text[: n - 1] + "…"


@dataclass
class Row:
    case: str
    cmd: str
    child: Child | None
    note: str = ""
    problems: list[str] = field(default_factory=list)


ROWS: list[Row] = []
_SHORTEN: list[tuple[str, str]] = []


def shorten(text: str) -> str:
    for long_, s in _SHORTEN:
        text = text.replace(long_, s)
    return text


def short(args: list[str]) -> str:
    text = "trackan " + " ".join(a if a and " " not in a else repr(a) for a in args)
    return cut(esc(shorten(text)), 110)


def first_line(c: Child) -> str:
    for stream in (c.err, c.out):
        lines = [ln for ln in stream.splitlines() if ln.strip()]
        if lines:
            return cut(esc(shorten(lines[0].strip())), 120)
    return "(no output)"


def judge(c: Child, extra: list[str]) -> list[str]:
    """What breaks the bar."""
    if c.timeout:
        return [f"TIMEOUT ({TIMEOUT_S} s)", *extra]
    bad = []
    if c.wall > BAR_WALL_S:
        bad.append(f"wall {c.wall:.0f} s")
    rss = max(c.rss_mb, c.tree_mb)
    if rss > BAR_RSS_MB:
        bad.append(f"RSS {rss:.0f} MB")
    if "Traceback" in c.out + c.err:
        bad.append("traceback")
    if c.rc not in (0, 1, 2):
        bad.append(f"exit {c.rc}")
    errs = [ln for ln in c.err.splitlines() if ln.strip()]
    if c.rc == 2 and len(errs) != 1:
        bad.append(f"{len(errs)}-line error")
    if c.rc == 1 and any(not ln.startswith(("failed:", "done:", "trackan:", "skipped"))
                         for ln in errs):
        bad.append("batch stderr has lines other than per-file ones")
    return bad + extra


def add(case: str, c: Child | None, note: str = "", extra: list[str] | None = None,
        cmd: str | None = None) -> None:
    if c is None:
        ROWS.append(Row(case, cmd or "", None, note, ["not built"]))
        return
    ROWS.append(Row(case, cmd or short(c.args), c, note, judge(c, extra or [])))


def table() -> str:
    head = ("| case | command | exit | wall [s] | RSS [MB] | group RSS [MB] | first line of "
            "stderr (else stdout) | note | bar |\n|---|---|---|---|---|---|---|---|---|\n")
    lines = []
    for r in ROWS:
        c = r.child
        if c is None:
            cells = [r.case, r.cmd, "-", "-", "-", "-", "-", esc(r.note), "not built"]
        else:
            cells = [r.case, r.cmd, "TIMEOUT" if c.timeout else str(c.rc), f"{c.wall:.1f}",
                     f"{c.rss_mb:.0f}", f"{c.tree_mb:.0f}", first_line(c), esc(shorten(r.note)),
                     "ok" if not r.problems else "**BREAKS: " + esc("; ".join(r.problems))
                     + "**"]
        lines.append("| " + " | ".join(cells) + " |")
    return head + "\n".join(lines) + "\n"


# -- builders -------------------------------------------------------------------------------------


def zeros_zstd_after(prefix: bytes, n: int) -> bytes:
    """One zstd frame of ``prefix`` then zeros, ``n`` bytes in all, streamed."""
    c = zstandard.ZstdCompressor(level=1).compressobj(size=n)
    parts = [c.compress(prefix)]
    left = n - len(prefix)
    block = b"\x00" * (1 << 20)
    while left > 0:
        k = min(left, len(block))
        parts.append(c.compress(block[:k]))
        left -= k
    parts.append(c.flush())
    return b"".join(parts)


def zeros_bz2(n: int) -> bytes:
    c = bz2.BZ2Compressor(9)
    block = b"\x00" * (1 << 20)
    parts = [c.compress(block) for _ in range(n >> 20)]
    return b"".join([*parts, c.flush()])


def mcap_3gb_chunk() -> bytes:
    """A chunk holding one /sinkage Message record of ~3 GB of zeros, declared honestly."""
    total = 3 << 30
    n = total - 31  # op (1) + length (8) + channel, sequence, log and publish time (22)
    head = bytes([5]) + struct.pack("<QHIQQ", 22 + n, 1, 0, 10**18, 10**18)
    return trl._chunk(b"", declared=total, comp=zeros_zstd_after(head, total))


def sim(duration: float = 1.0, path: str = "L", seed: int = 1) -> ta.FieldRun:
    return simulate_field_run(path, duration=duration, seed=seed)


def rows_of(p: Path) -> int | None:
    try:
        return pq.ParquetFile(p).metadata.num_rows
    except Exception:
        return None


def grep(text: str, pattern: str) -> str:
    m = re.search(pattern, text)
    return m.group(0) if m else ""


# -- the cases ------------------------------------------------------------------------------------


def d1(t: Path, fmap: Path) -> None:
    head, msg = trl._float64_schema()
    files: dict[str, Path] = {}
    log("D1: building the bombs")
    files["mcap-zstd-3GB"] = trl._mcap(t / "bomb3g.mcap", head, mcap_3gb_chunk())
    good = trl._messages(200, 10**18, 10**7, msg)
    files["mcap-zstd-lying"] = trl._mcap(
        t / "lying.mcap", head, trl._chunk(good),
        trl._chunk(good, declared=len(good), comp=zeros_zstd_after(good, 3 << 30)))
    per = 24_000
    chunks = [trl._chunk(trl._messages(per, 10**18 + k * 10**8, 0, msg)) for k in range(250)]
    files["mcap-6M-tiny"] = trl._mcap(t / "tiny.mcap", head,
                                      trl._chunk(trl._messages(10, 10**18, 10**7, msg)), *chunks)
    files["ros1-bz2"] = trl._bag(t / "bz2.bag", zeros_bz2(2 << 30), b"bz2", 2 << 30)
    files["ros2-msg-zstd"] = ros2_message_bomb(t)
    bag = write_run(sim(), t / "mcapbag", "ros2-mcap")
    trl._mcap(next(bag.glob("*.mcap")), head, mcap_3gb_chunk())
    files["ros2-mcap-chunk"] = bag
    for name, f in files.items():
        size = sum(x.stat().st_size for x in f.rglob("*")) if f.is_dir() else f.stat().st_size
        note = f"input {size / 1024:.0f} kB"
        add(f"D1 {name}", run(["info", str(f)], t), note)
        out = t / f"o_{name}"
        out.mkdir()
        add(f"D1 {name}", run(["import", str(f), "--map", str(fmap), "-o",
                               str(out / "x.parquet")], t), note)


def ros2_message_bomb(t: Path) -> Path:
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    bag = t / "msgbag"
    w = Writer(bag, version=8)
    w.set_compression(CompressionMode.MESSAGE, CompressionFormat.ZSTD)
    with w:
        c = w.add_connection("/sinkage", "std_msgs/msg/Float64", typestore=ts)
        for k in range(50):
            w.write(c, 10**18 + k * 10**7, ts.serialize_cdr(
                ts.types["std_msgs/msg/Float64"](data=float(k)), "std_msgs/msg/Float64"))
    con = sqlite3.connect(next(bag.glob("*.db3")))
    con.execute("UPDATE messages SET data = ? WHERE id = 3",
                (trl._zstd_header_claiming(3 << 30),))
    con.execute("UPDATE messages SET data = ? WHERE id = 4", (trl._zeros_zstd(2 << 30),))
    con.commit()
    con.close()
    return bag


def d2(t: Path) -> None:
    bag = write_run(sim(), t / "cbag", "ros2", compress=True)
    f = next(bag.glob("*.zstd"))
    f.write_bytes(trl._zeros_zstd(2 << 30))
    tmpd = t / "tmpd"
    tmpd.mkdir()
    for args in (["info", str(bag)], ["import", str(bag), "-o", str(t / "d2.parquet")]):
        c = run(args, t, env={"TMPDIR": str(tmpd)})
        left = list(tmpd.iterdir())
        add("D2 db3.zstd 2 GB", c, f"{f.name} {f.stat().st_size / 1024:.0f} kB; "
            f"{len(left)} file(s) left in TMPDIR",
            [f"{len(left)} temp file(s) left"] if left else [])
        for x in left:
            shutil.rmtree(x) if x.is_dir() else x.unlink()


def d3(t: Path) -> None:
    bag = write_run(sim(), t / "bag3", "ros2")
    other = write_run(sim(2.0, "U", 5), t / "other3", "ros2")
    (bag / "stray_0.db3").write_bytes(next(other.glob("*.db3")).read_bytes())
    c = run(["import", str(bag), "-o", str(t / "d3.parquet")], t)
    seen = grep(c.out, r"/joint_states[^\n]*")
    said = "stray_0.db3" in c.out + c.err
    add("D3 stray .db3", c, f"stray named: {said}; {cut(' '.join(seen.split()), 70)}",
        [] if said else ["stray file not named"])
    listed = next(f for f in bag.glob("*.db3") if f.name != "stray_0.db3")
    (bag / "stray_0.db3").unlink()
    outside = t / "outside.db3"
    listed.rename(outside)
    listed.symlink_to(outside)
    add("D3 link out of bag", run(["import", str(bag), "-o", str(t / "d3b.parquet")], t))


def d4(t: Path) -> None:
    bag = write_run(sim(), t / "bag4", "ros2")
    good = (bag / "metadata.yaml").read_text()
    head = good.split("  topics_with_message_count:")[0]
    topics = "".join(f"  - topic_metadata: {{name: /t{i}, type: std_msgs/msg/Float64, "
                     f"serialization_format: cdr}}\n    message_count: 1\n"
                     for i in range(100_000))
    (bag / "metadata.yaml").write_text(head + "  topics_with_message_count:\n" + topics)
    add("D4 10^5 topics", run(["info", str(bag)], t),
        f"metadata.yaml {(bag / 'metadata.yaml').stat().st_size / 1e6:.1f} MB")
    aliases = "a: &x [1, 2]\n" + "".join(f"b{i}: *x\n" for i in range(200_000))
    (bag / "metadata.yaml").write_text(aliases)
    add("D4 200k aliases", run(["info", str(bag)], t),
        f"metadata.yaml {len(aliases) / 1e6:.1f} MB")


def d5(t: Path) -> None:
    bag = write_run(sim(), t / "bag5", "ros2")
    db = next(bag.glob("*.db3"))
    db.unlink()
    os.mkfifo(db)
    add("D5 FIFO as bag storage", run(["info", str(bag)], t))
    add("D5 FIFO as bag storage", run(["import", str(bag), "-o", str(t / "d5.parquet")], t))
    add("D5 FIFO as bag storage", run(["batch", str(bag), "-o", str(t / "o5a")], t))
    fifo = t / "stuck.bag"
    os.mkfifo(fifo)
    add("D6 FIFO file", run(["info", str(fifo)], t))
    add("D6 FIFO file", run(["batch", str(fifo), "-o", str(t / "o6a")], t))
    add("D6 /dev/zero", run(["batch", "/dev/zero", "-o", str(t / "o6b")], t))
    add("D6 /dev/urandom", run(["batch", "/dev/urandom", "-o", str(t / "o6c")], t))
    for dev in ("/dev/zero", "/dev/urandom"):
        c = run(["info", dev], t)
        empty = "empty file" in c.out + c.err
        add(f"D6 {dev}", c, f"says 'empty file': {empty}", ["called empty"] if empty else [])


#: results.parquet rows of one file with the default steps: 2 sides × (logged + 3 controllers)
ROWS_PER_FILE = 2 * (1 + 3)


def d7(t: Path, shortlog: Path) -> None:
    d = t / "d"
    (d / "sub").mkdir(parents=True)
    shutil.copy(shortlog, d / "sub" / "a.parquet")
    (d / "loop1").symlink_to(".")
    (d / "sub" / "loop2").symlink_to("..")
    c = run(["batch", f"{d}/**", "-o", str(t / "o7")], t)
    n = rows_of(t / "o7" / "results.parquet")
    add("D7 glob d/** with 2 loops", c, f"results.parquet rows {n} (one file: {ROWS_PER_FILE})",
        [] if n == ROWS_PER_FILE else [f"rows {n} != {ROWS_PER_FILE}"])


def d8(t: Path) -> None:
    run0 = ta.FieldRun.read_parquet(BENCH)
    logs = [run0.window(3.0 * k, 3.0 * k + 3.0).to_parquet(t / f"w{k}.parquet")
            for k in range(6)]
    out = t / "o8"
    log("D8: two batches into one OUT")
    a = start(["batch", *map(str, logs[:3]), "-o", str(out), "--lock-wait", "60"], t)
    b = start(["batch", *map(str, logs[3:]), "-o", str(out), "--lock-wait", "60"], t)
    wait([a, b])
    n = rows_of(out / "results.parquet")
    ok = [c for c in (a, b) if c.rc in (0, 1)]
    expected = 3 * ROWS_PER_FILE * len(ok)
    note = f"results.parquet rows {n}, expected {expected} ({len(ok)} of 2 batches ran)"
    lost = [] if n == expected else [f"rows {n} != {expected}"]
    add("D8 batch A (3 files)", a, note, lost)
    add("D8 batch B (3 files)", b, note, lost)


def d9(t: Path, shortlog: Path) -> None:
    folder = t / "a-folder"
    folder.mkdir()
    add("D9 -o a folder", run(["import", str(shortlog), "-o", str(folder)], t),
        f"folder still empty: {list(folder.iterdir()) == []}")
    add("D9 -o missing folder", run(["import", str(shortlog), "-o",
                                     str(t / "missing" / "x.parquet")], t))
    c = run(["import", str(shortlog), "-o", "/dev/null"], t)
    dev = stat.S_ISCHR(Path("/dev/null").stat().st_mode)
    add("D9 -o /dev/null", c, f"/dev/null still a device: {dev}", [] if dev else ["device lost"])
    for name, args in (("import", ["import", str(shortlog)]),
                       ("sweep", ["sweep", str(shortlog), "--grid", "k1=0.5,1", "--grid",
                                  "k2=0.5:4:200"])):
        d = t / f"full_{name}"
        d.mkdir()
        target = d / "old.parquet"
        target.write_text("the old result\n")
        c = run([*args, "-o", str(target)], t, full_disk=True)
        kept = target.is_file() and target.read_text(errors="replace") == "the old result\n"
        others = sorted(p.name for p in d.iterdir() if p.name != "old.parquet")
        add(f"D9 full disk ({name})", c,
            f"RLIMIT_FSIZE 20 kB; old file kept: {kept}; other files: {others or 'none'}",
            ([] if kept else ["old output file lost"])
            + ([f"temporaries left: {others}"] if others else []))


def d10(t: Path) -> None:
    deep = t / "deep.toml"
    deep.write_text("a = " + "[" * 600 + "]" * 600 + "\n")
    for option in ("--gains", "--params", "--map", "--vehicle"):
        log_ = TLOG if option in ("--map", "--vehicle") else BENCH
        add(f"D10 {option} 600 deep", run(["replay", str(log_), option, str(deep)], t))
    add("D10 --space 600 deep", run(["sweep", str(BENCH), "--space", str(deep)], t))


def d11(t: Path) -> None:
    base = ta.FieldRun.read_parquet(BENCH).to_parquet(t / "valid.parquet")
    table_ = pq.read_table(base)
    meta = dict(table_.schema.metadata or {})
    doc = json.loads(meta[b"trackan.meta"])
    doc.setdefault("import_report", {})
    if not isinstance(doc["import_report"], dict):
        doc["import_report"] = {}
    doc["import_report"]["gaps"] = [["a"]]
    variants = {"nested JSON": b"[" * 100_000 + b"]" * 100_000,
                "gaps [[a]]": json.dumps(doc).encode()}
    for name, raw in variants.items():
        p = t / f"meta_{name.split()[0]}.parquet"
        pq.write_table(table_.replace_schema_metadata({**meta, b"trackan.meta": raw}), p)
        add(f"D11 {name}", run(["info", str(p)], t))
        add(f"D11 {name}", run(["replay", str(p)], t))
        add(f"D11 {name}", run(["report", str(p), "-o", str(t / f"r_{p.stem}.html")], t))


def d12(t: Path) -> None:
    p = t / "big.parquet"
    n = 1_000_000
    schema = pa.schema([("t", pa.float64()), ("left.omega", pa.float64())])
    zeros = pa.array(np.zeros(n))
    with pq.ParquetWriter(p, schema, compression="zstd") as w:
        for k in range(100):
            w.write_table(pa.table({"t": pa.array(np.full(n, float(k))), "left.omega": zeros},
                                   schema=schema))
    note = f"{p.stat().st_size / 1e6:.2f} MB on disk, 10^8 rows"
    add("D12 10^8 rows", run(["info", str(p)], t), note)
    add("D12 10^8 rows", run(["import", str(p), "-o", str(t / "d12.parquet")], t), note)


def d13(t: Path) -> None:
    for rate in ("1e9", "1e6", "15"):
        add(f"D13 rate {rate}", run(["replay", str(BENCH), "--rate-hz", rate], t))


def d14(t: Path) -> None:
    add("D14 grid 1e9", run(["sweep", str(BENCH), "--grid", "k1=0.1:2:1000000000"], t))
    add("D14 lhs 1e12", run(["sweep", str(BENCH), "--method", "lhs", "--samples",
                             "1000000000000", "--grid", "k1=0.1:2:3"], t))


def d15(t: Path) -> None:
    add("D15 tcp://127.0.0.1:1", run(["batch", str(BENCH), "-o", str(t / "o15a"),
                                      "--scheduler", "tcp://127.0.0.1:1"], t))
    add("D15 'not a url'", run(["batch", str(BENCH), "-o", str(t / "o15b"), "--scheduler",
                                "not a url"], t))


def d16(t: Path) -> None:
    base = sim(32.0)
    tt = base.t.copy()
    for k in range(240):
        tt[(k + 1) * 13:] += 3500.0
    df = base.data.copy()
    df.index = pd.Index(tt, name="t")
    p = write_run(ta.FieldRun(df, base.meta), t / "jumps.tlog", "tlog")
    add("D16 240 jumps of 3500 s", run(["info", str(p)], t))
    c = run(["import", str(p), "-o", str(t / "d16.parquet")], t)
    add("D16 240 jumps of 3500 s", c, cut(" ".join(grep(c.out + c.err,
                                                         r"[^\n]*time jump[^\n]*").split()), 90))


def d17(t: Path) -> None:
    c = run(["replay", str(BENCH), "--u-max", "inf"], t)
    smc = [" ".join(ln.replace("│", " ").split()) for ln in c.out.splitlines() if "smc" in ln]
    add("D17 --u-max inf", c, "smc rows: " + cut(" / ".join(smc), 150),
        ["shows nan"] if "nan" in c.out else [])
    c = run(["replay", str(BENCH), "--u-max", "inf", "--json"], t)
    note = ""
    try:
        doc = json.loads(c.out)
        smc = [f"{m['side']}: verdict {m.get('verdict')!r}, diverged_at {m.get('diverged_at')}"
               for m in doc["metrics"] if m["controller"] == "smc"]
        note = "smc " + "; ".join(smc)
    except (ValueError, KeyError, TypeError) as err:
        note = f"JSON not parsed: {err}"
    add("D17 --u-max inf --json", c, note)


def d18(t: Path) -> None:
    from mcap.writer import Writer

    for name, schema_name, topic in (
            ("6 MB schema name + ANSI topic", "pkg/msg/" + "X" * 6_000_000,
             "/\x1b[31mred\x1b[0m"),
            ("6 MB topic name", "std_msgs/msg/Float64", "/" + "T" * 6_000_000)):
        p = t / f"text{len(ROWS)}.mcap"
        with p.open("wb") as fh:
            w = Writer(fh)
            w.start(profile="ros2", library="x")
            sid = w.register_schema(name=schema_name, encoding="ros2msg",
                                    data=b"float64 data\n")
            cids = [w.register_channel(topic, message_encoding="cdr", schema_id=sid),
                    w.register_channel("/sinkage", message_encoding="cdr", schema_id=sid)]
            for k in range(20):
                for cid in cids:
                    w.add_message(cid, log_time=10**18 + k * 10**7, publish_time=0,
                                  data=b"\x00\x01\x00\x00" + struct.pack("<d", k))
            w.finish()  # type: ignore[no-untyped-call]
        c = run(["info", str(p)], t)
        raw = "\x1b" in c.out + c.err
        longest = max((len(x) for x in (c.out + c.err).splitlines()), default=0)
        add(f"D18 {name}", c, f"stdout {c.out_bytes:,} B; longest line {longest:,}; "
            f"raw ESC: {raw}", (["raw ESC"] if raw else [])
            + ([f"a {longest:,}-char line"] if longest > 5000 else []))


def d19(t: Path) -> None:
    bag = write_run(sim(), t / "bag19", "ros2")
    meta = (bag / "metadata.yaml").read_text()
    (bag / "metadata.yaml").write_text(meta.replace("message_count: 100", "message_count: -5",
                                                    1))
    c = run(["info", str(bag)], t)
    counts = [" ".join(ln.replace("│", " ").split()) for ln in c.out.splitlines()
              if ln.startswith("│")]
    add("D19 message_count -5", c, "rows: " + cut(" / ".join(counts), 140),
        ["-5 printed as a count"] if any(" -5 " in f" {x} " for x in counts) else [])
    ts = pd.date_range("2026-05-01T12:00:00", periods=500, freq="10ms", tz="UTC")
    df = pd.DataFrame({"left.omega": np.arange(500.0)}, index=pd.Index(ts, name="t"))
    p = t / "dt.parquet"
    df.to_parquet(p)
    c = run(["info", str(p)], t)
    add("D19 datetime index (4.99 s)", c, "", [] if "4.99" in first_line(c) else
        ["duration is not 4.99 s"])
    sh = df.reset_index(drop=True)
    sh.index = pd.Index(np.arange(500) * 0.01, name="t")
    q = t / "shuffled.parquet"
    sh.sample(frac=1.0, random_state=1).to_parquet(q)
    c = run(["info", str(q)], t)
    add("D19 shuffled index (4.99 s)", c, "", [] if "4.99" in first_line(c) else
        ["duration is not 4.99 s"])
    tl = write_run(sim(), t / "neg.tlog", "tlog")
    raw = bytearray(tl.read_bytes())
    pos = 0
    while pos + 10 < len(raw):  # every record's timestamp >= 2^63: negative as int64
        raw[pos] |= 0x80
        pos += 8 + 12 + raw[pos + 9] + (13 if raw[pos + 10] & 1 else 0)
    tl.write_bytes(bytes(raw))
    c = run(["info", str(tl)], t)
    flagged = "not times" in c.out + c.err or "negative" in c.out + c.err
    add("D19 tlog negative int64 stamps", c, f"flagged: {flagged}",
        [] if flagged else ["stamps not flagged"])


def d20(t: Path) -> None:
    c = run(["batch", str(BENCH), "-o", str(t / "o20"), "--workers", "8"], t)
    add("D20 --workers 8, one file", c, grep(c.out + c.err, r"--workers 8[^\n]*")
        or "no note on workers")


def main() -> None:
    t0 = time.perf_counter()
    commit = subprocess.run(  # noqa: S603
        ["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],  # noqa: S607
        capture_output=True, text=True, check=False).stdout.strip()
    with tempfile.TemporaryDirectory(prefix="hostile_probe.") as td:
        t = Path(td)
        (t / ".io").mkdir()
        _SHORTEN.extend([(str(t) + "/", "T/"), (str(ROOT) + "/", "")])
        fmap = t / "sinkage.toml"
        fmap.write_text(FLOAT_MAP)
        shortlog = ta.FieldRun.read_parquet(BENCH).window(0.0, 3.0).to_parquet(
            t / "short.parquet")
        cases: list[tuple[str, Callable[[], None]]] = [
            ("D1", lambda: d1(t, fmap)), ("D2", lambda: d2(t)), ("D3", lambda: d3(t)),
            ("D4", lambda: d4(t)), ("D5/D6", lambda: d5(t)),
            ("D7", lambda: d7(t, shortlog)), ("D8", lambda: d8(t)),
            ("D9", lambda: d9(t, shortlog)), ("D10", lambda: d10(t)), ("D11", lambda: d11(t)),
            ("D12", lambda: d12(t)), ("D13", lambda: d13(t)), ("D14", lambda: d14(t)),
            ("D15", lambda: d15(t)), ("D16", lambda: d16(t)), ("D17", lambda: d17(t)),
            ("D18", lambda: d18(t)), ("D19", lambda: d19(t)), ("D20", lambda: d20(t))]
        only = set(sys.argv[1:])  # e.g. D13 D17: only those (all by default)
        for name, fn in cases:
            if only and name not in only:
                continue
            log(f"{name} ({time.perf_counter() - t0:.0f} s)")
            try:
                fn()
            except Exception as err:  # a case that cannot be built is a row
                add(name, None, f"not built: {type(err).__name__}: {cut(str(err), 100)}")
    broken = [r for r in ROWS if r.problems]
    print(f"# Hostile-input probe (issue 17, D1–D20) at {commit}\n")
    print(f"Each child: `python -m trackan ...`, RLIMIT_AS {AS_CAP >> 30} GiB, timeout "
          f"{TIMEOUT_S} s. Bar: within {BAR_WALL_S} s, under {BAR_RSS_MB} MB peak RSS "
          "(the larger of the child's wait4 maxrss and its process group's sampled sum), exit 0 "
          "or a one-line error (batch: per-file lines, exit 1), no traceback, nothing at the "
          f"output path lost. {len(ROWS)} rows, {len(broken)} break the bar; "
          f"probe took {time.perf_counter() - t0:.0f} s.\n")
    print(table())


if __name__ == "__main__":
    main()
