"""Import speed, side by side in one run, on generated files of about 10^6 messages each.

    python benchmarks/bench_import.py [--messages 1000000] [--dir /tmp/trackan-bench]

For each format: trackan's whole import (`trackan.open_run`: frame/decode, map, align onto
100 Hz) against the underlying library's bare loop over the same messages:

* MCAP (ros2): ``mcap`` reader ``iter_messages`` + rosbags ``deserialize_cdr``;
* ROS1 bag, ROS2 bag (sqlite3): rosbags ``AnyReader.messages`` + ``deserialize``;
* tlog: pymavlink ``mavlogfile.recv_match(type=[...])`` over the kept type;
* DataFlash: pymavlink ``DFReader_binary.recv_match(type=[...])`` over the kept type.

Messages/s count the messages of the file that the import decodes. Files are not committed.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
from _timing import timed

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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--messages", type=int, default=1_000_000)
    ap.add_argument("--dir", type=Path, default=Path(tempfile.gettempdir()) / "trackan-bench")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--formats", default="mcap,bag,ros2,tlog,bin", help="comma-separated")
    args = ap.parse_args()
    args.dir.mkdir(parents=True, exist_ok=True)
    n = args.messages
    # ROS layout: 3 messages a sample (+ odom and sinkage every 10th): 3.2 a sample
    plans = {
        "mcap": (round(n / 3.2), "bench.mcap", bare_mcap),
        "bag": (round(n / 3.2), "bench.bag", bare_bag),
        "ros2": (round(n / 3.2), "bench_ros2", bare_bag),
        "tlog": (n, "bench.tlog", bare_tlog),
        "bin": (n, "bench.bin", bare_bin),
    }
    print(f"{n:.0e} messages per file; medians of {args.repeat}")
    print(f"{'format':<6} {'MB':>7} {'bare msg/s':>12} {'trackan msg/s':>14} {'MB/s':>8} "
          f"{'trackan/bare time':>18}")
    for fmt, (samples, name, bare) in plans.items():
        if fmt not in args.formats.split(","):
            continue
        p = args.dir / name
        if not p.exists():
            write_run(_run(samples), p, fmt)
        mb = _size(p) / 1e6
        count = bare(p)  # also warms caches and the numba kernels' first call
        ta.open_run(p)
        t_bare = timed(lambda p=p, bare=bare: bare(p), args.repeat)
        t_ours = timed(lambda p=p: ta.open_run(p), args.repeat)
        print(f"{fmt:<6} {mb:7.1f} {count / t_bare:12.3e} {count / t_ours:14.3e} "
              f"{mb / t_ours:8.1f} {t_ours / t_bare:18.3f}")


if __name__ == "__main__":
    main()
