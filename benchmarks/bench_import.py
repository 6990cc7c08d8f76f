"""Import speed, side by side in one run, on generated files of about 10^6 messages each.

    python benchmarks/bench_import.py [--messages 1000000] [--dir /tmp/trackan-bench]

For each format: trackan's whole import (`trackan.open_run`: frame/decode, map, align onto
100 Hz) against the underlying library's bare loop over the same messages ("bare", the
"rosbags raw + deserialize" way for ROS logs):

* MCAP (ros2): ``mcap`` reader ``iter_messages`` + rosbags ``deserialize_cdr``;
* ROS1 bag, ROS2 bag (sqlite3): rosbags ``AnyReader.messages`` + ``deserialize``;
* tlog: pymavlink ``mavlogfile.recv_match(type=[...])`` over the kept type;
* DataFlash: pymavlink ``DFReader_binary.recv_match(type=[...])`` over the kept type;

and, for ROS logs, the raw record loop alone ("raw": ``mcap`` ``iter_messages`` for MCAP
("mcap raw iterate"), rosbags ``AnyReader.messages`` for bags ("rosbags raw"), nothing
decoded), the floor any per-message Python reader stands on. MB/s is the file size over
trackan's time.

Messages/s count the messages of the file that the import decodes. Files are not committed.

Each timed call runs in a child process of its own (bare and trackan alternating, ``--repeat``
pairs; trackan's child makes one untimed call first, for numba's cache and the imports). In
one shared process the bare pymavlink loops leave gigabytes of freed objects behind, and on
this VM the next allocations then fault pages several times slower (measured: trackan's
DataFlash import 0.21 s alone, 1.0 s right after the bare loop even after ``gc.collect()``),
which would bill the library's memory churn to whatever is timed after it.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

import trackan as ta
from trackan.io.write import write_run


def _run(samples: int) -> ta.FieldRun:
    rng = np.random.default_rng(0)
    t = np.arange(samples) * 0.01
    cols = ["left.omega", "left.omega_ref", "left.u", "left.current", "right.omega",
            "right.omega_ref", "right.u", "right.current", "x", "y", "v", "yaw_rate", "sinkage"]
    df = pd.DataFrame({c: rng.standard_normal(samples) for c in cols},
                      index=pd.Index(t, name="t"))
    return ta.FieldRun.from_frame(df, dt=0.01)


def _size(p: Path) -> int:
    return sum(f.stat().st_size for f in p.rglob("*")) if p.is_dir() else p.stat().st_size


def bare_mcap(p: Path) -> int:
    from mcap.reader import make_reader
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    n = 0
    with p.open("rb") as fh:
        for sc, _ch, m in make_reader(fh).iter_messages(
                topics=["/joint_states", "/wheel_cmd", "/motor_voltage", "/odom", "/sinkage"]):
            ts.deserialize_cdr(m.data, sc.name)
            n += 1
    return n


def bare_bag(p: Path) -> int:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    n = 0
    with AnyReader([p], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as r:
        for conn, _t, raw in r.messages():
            r.deserialize(raw, conn.msgtype)
            n += 1
    return n


def bare_tlog(p: Path) -> int:
    from pymavlink import mavutil

    mlog = mavutil.mavlogfile(str(p))  # a path we generated, not a user's
    n = 0
    while mlog.recv_match(type=["DEBUG_FLOAT_ARRAY"]) is not None:
        n += 1
    return n


def bare_bin(p: Path) -> int:
    from pymavlink import DFReader

    df = DFReader.DFReader_binary(str(p))
    n = 0
    while df.recv_match(type=["TRK"]) is not None:
        n += 1
    return n


def raw_mcap(p: Path) -> int:
    from mcap.reader import make_reader

    n = 0
    with p.open("rb") as fh:
        for _ in make_reader(fh).iter_messages(
                topics=["/joint_states", "/wheel_cmd", "/motor_voltage", "/odom", "/sinkage"]):
            n += 1
    return n


def raw_bag(p: Path) -> int:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    n = 0
    with AnyReader([p], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as r:
        for _ in r.messages():
            n += 1
    return n


RAW = {"mcap": raw_mcap, "bag": raw_bag, "ros2": raw_bag}
BARE = {"mcap": bare_mcap, "bag": bare_bag, "ros2": bare_bag, "tlog": bare_tlog,
        "bin": bare_bin}


def child(which: str, fmt: str, path: str) -> None:
    """Time one call in this fresh process; print (messages, seconds) as JSON."""
    p = Path(path)
    if which == "trackan":
        ta.open_run(p)  # untimed: numba cache load, first-call imports
        t0 = time.perf_counter()
        ta.open_run(p)
        print(json.dumps([0, time.perf_counter() - t0]))
        return
    t0 = time.perf_counter()
    n = (RAW if which == "raw" else BARE)[fmt](p)
    print(json.dumps([n, time.perf_counter() - t0]))


def _timed_child(which: str, fmt: str, p: Path) -> tuple[int, float]:
    out = subprocess.run([sys.executable, __file__, "--child", which, fmt, str(p)],
                         capture_output=True, text=True, check=True)
    n, sec = json.loads(out.stdout.strip().splitlines()[-1])
    return int(n), float(sec)


def main() -> None:
    if len(sys.argv) == 5 and sys.argv[1] == "--child":
        child(*sys.argv[2:])
        return
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--messages", type=int, default=1_000_000)
    ap.add_argument("--dir", type=Path, default=Path(tempfile.gettempdir()) / "trackan-bench")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--formats", default="mcap,bag,ros2,tlog,bin")
    args = ap.parse_args()
    args.dir.mkdir(parents=True, exist_ok=True)
    n = args.messages
    plans = {
        "mcap": (round(n / 3.2), "bench.mcap"),
        "bag": (round(n / 3.2), "bench.bag"),
        "ros2": (round(n / 3.2), "bench_ros2"),
        "tlog": (n, "bench.tlog"),
        "bin": (n, "bench.bin"),
    }
    print(f"{n:.0e} messages per file; each call in its own process, bare and trackan "
          f"alternating; medians of {args.repeat} (ratio: median of the per-pair ratios)")
    print(f"{'format':<6} {'MB':>7} {'raw msg/s':>11} {'bare msg/s':>12} {'trackan msg/s':>14} "
          f"{'MB/s':>8} {'bare/trackan':>13}")
    for fmt, (samples, name) in plans.items():
        if fmt not in args.formats.split(","):
            continue
        p = args.dir / name
        if not p.exists():
            write_run(_run(samples), p, fmt)
        mb = _size(p) / 1e6
        bare_t, ours_t, raw_t, ratios = [], [], [], []
        count = 0
        for _ in range(args.repeat):
            if fmt in RAW:
                raw_t.append(_timed_child("raw", fmt, p)[1])
            count, tb = _timed_child("bare", fmt, p)
            _, to = _timed_child("trackan", fmt, p)
            bare_t.append(tb)
            ours_t.append(to)
            ratios.append(tb / to)
        t_bare, t_ours = statistics.median(bare_t), statistics.median(ours_t)
        raw = f"{count / statistics.median(raw_t):11.3e}" if raw_t else f"{'–':>11}"
        print(f"{fmt:<6} {mb:7.1f} {raw} {count / t_bare:12.3e} {count / t_ours:14.3e} "
              f"{mb / t_ours:8.1f} {statistics.median(ratios):12.1f}×", flush=True)


if __name__ == "__main__":
    main()
