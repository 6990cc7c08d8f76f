"""Scale: big logs in bounded memory, and a 1-hour run through the whole pipeline.

    python benchmarks/bench_scale.py [--dir DIR] [--mcap-gb 2] [--bin-gb 1]
                                     [--hours 1] [--keep]

Generates (not committed, removed afterwards unless ``--keep``):

* an MCAP (ros2 profile, CDR, uncompressed chunks) of ``--mcap-gb`` GB: the drive topics of the
  ``trackan`` preset at 100 Hz for ``--hours`` (``/joint_states``, ``/wheel_cmd``,
  ``/motor_voltage``; ``/odom`` at 10 Hz) plus a ``/camera/image_raw`` topic
  (sensor_msgs/Image) that fills the rest and is not mapped;
* a DataFlash ``.bin`` of ``--bin-gb`` GB: trackan's ``TRK`` record at 100 Hz for ``--hours``
  plus an unmapped 255-byte ``FILL`` record type that fills the rest.

Each step then runs in a child process, and the benchmark prints the child's wall time and
peak resident memory (``os.wait4``'s rusage): import of each file (only the drive signals
mapped), then, on the imported MCAP run, ``trackan identify``, ``trackan replay`` of the three
controllers and ``trackan report``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

CHILD_IMPORT = """
import sys
import trackan as ta
run = ta.open_run(sys.argv[1])
run.to_parquet(sys.argv[2])
print(len(run.data), "samples,", len(run.meta.import_report.warnings), "warning(s)")
"""


def _gen_mcap(path: Path, gb: float, hours: float) -> None:
    from mcap.writer import CompressionType, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    n = round(hours * 3600 * 100)
    img_every = 10  # 10 Hz
    n_img = n // img_every
    img_bytes = max(1024, int((gb * 1e9 - n * 3 * 120) / max(n_img, 1)))
    t = np.arange(n) * 0.01
    w = 3 + 2 * np.sin(0.5 * t)
    Header = T["std_msgs/msg/Header"]
    Time = T["builtin_interfaces/msg/Time"]
    Layout = T["std_msgs/msg/MultiArrayLayout"]
    js_t, fa_t, im_t = ("sensor_msgs/msg/JointState", "std_msgs/msg/Float64MultiArray",
                        "sensor_msgs/msg/Image")
    image = bytes(ts.serialize_cdr(T[im_t](
        header=Header(stamp=Time(sec=0, nanosec=0), frame_id="cam"), height=1,
        width=img_bytes // 3, encoding="rgb8", is_bigendian=0, step=img_bytes,
        data=np.frombuffer(os.urandom(img_bytes), dtype=np.uint8)), im_t))
    t0 = 1_777_636_800 * 10**9
    with path.open("wb") as fh:
        wr = Writer(fh, compression=CompressionType.NONE, chunk_size=4 << 20)
        wr.start(profile="ros2", library="trackan-bench")
        chans = {}
        for topic, typ in (("/joint_states", js_t), ("/wheel_cmd", fa_t),
                           ("/motor_voltage", fa_t), ("/camera/image_raw", im_t)):
            text, _ = ts.generate_msgdef(typ, ros_version=2)
            sid = wr.register_schema(name=typ, encoding="ros2msg", data=text.encode())
            chans[topic] = wr.register_channel(topic, message_encoding="cdr", schema_id=sid)
        layout = Layout(dim=[], data_offset=0)
        for k in range(n):
            ns = t0 + k * 10_000_000
            st = Time(sec=ns // 10**9, nanosec=ns % 10**9)
            js = T[js_t](header=Header(stamp=st, frame_id="base"),
                         name=["left_sprocket_joint", "right_sprocket_joint"],
                         position=np.zeros(2), velocity=np.array([w[k], 0.9 * w[k]]),
                         effort=np.zeros(2))
            wr.add_message(chans["/joint_states"], log_time=ns, publish_time=ns,
                           data=bytes(ts.serialize_cdr(js, js_t)))
            ref = T[fa_t](layout=layout, data=np.array([w[k], 0.9 * w[k]]))
            wr.add_message(chans["/wheel_cmd"], log_time=ns, publish_time=ns,
                           data=bytes(ts.serialize_cdr(ref, fa_t)))
            u = T[fa_t](layout=layout, data=np.array([1.025 * w[k] + 0.3, 0.92 * w[k] + 0.3]))
            wr.add_message(chans["/motor_voltage"], log_time=ns, publish_time=ns,
                           data=bytes(ts.serialize_cdr(u, fa_t)))
            if k % img_every == 0:
                wr.add_message(chans["/camera/image_raw"], log_time=ns, publish_time=ns,
                               data=image)
        wr.finish()  # type: ignore[no-untyped-call]


def _gen_bin(path: Path, gb: float, hours: float) -> None:
    import struct

    from trackan.io.mapping import TRACKAN_DF_LABELS

    n = round(hours * 3600 * 100)
    labels = ("TimeUS", *TRACKAN_DF_LABELS)
    trk = np.zeros(n, dtype=np.dtype([("h", "u1", 3), ("TimeUS", "<u8")]
                                      + [(lab, "<f4") for lab in TRACKAN_DF_LABELS]))
    trk["h"] = (0xA3, 0x95, 200)
    trk["TimeUS"] = np.arange(n, dtype=np.uint64) * 10_000
    t = np.arange(n) * 0.01
    w = (3 + 2 * np.sin(0.5 * t)).astype(np.float32)
    trk["WL"], trk["WR"], trk["WRL"], trk["WRR"] = w, 0.9 * w, w, 0.9 * w
    trk["UL"], trk["UR"] = 1.025 * w + 0.3, 0.92 * w + 0.3
    fill_n = max(0, int((gb * 1e9 - trk.nbytes) / 255))
    per = fill_n // n + 1
    fill_dt = np.dtype([("h", "u1", 3), ("TimeUS", "<u8"), ("pad", "u1", 244)])
    both = np.dtype([("trk", trk.dtype), ("fill", fill_dt, (per,))])

    def fmt(tid: int, name: str, f: str, lab: str, length: int) -> bytes:
        return b"\xa3\x95\x80" + struct.pack("<BB4s16s64s", tid, length, name.encode(),
                                             f.encode(), lab.encode())

    with path.open("wb") as fh:
        fh.write(fmt(128, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns", 89))
        fh.write(fmt(200, "TRK", "Q" + "f" * len(TRACKAN_DF_LABELS), ",".join(labels),
                     trk.dtype.itemsize))
        # FILL: 3 + 8 + 3·64 + 2·16 + 5·4 = 255 bytes, unmapped
        fh.write(fmt(201, "FILL", "QZZZNNnnnnn", "TimeUS,A,B,C,D,E,F,G,H,I,J", 255))
        block = 20_000
        for a in range(0, n, block):
            part = trk[a:a + block]
            rec = np.zeros(part.size, dtype=both)
            rec["trk"] = part
            rec["fill"]["h"] = (0xA3, 0x95, 201)
            rec["fill"]["TimeUS"] = part["TimeUS"][:, None]
            rec.tofile(fh)


def _child(code_or_args: list[str]) -> tuple[float, float, str]:
    """Run a child process: (wall [s], peak RSS [MB], last output line)."""
    t0 = time.perf_counter()
    p = subprocess.Popen(code_or_args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    _, status, ru = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t0
    out = p.stdout.read().decode(errors="replace").strip() if p.stdout else ""
    p.returncode = os.waitstatus_to_exitcode(status)
    if p.returncode != 0:
        raise SystemExit(f"child {code_or_args[:3]} failed ({p.returncode}):\n{out[-2000:]}")
    return wall, ru.ru_maxrss / 1024, out.splitlines()[-1] if out else ""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dir", type=Path,
                    default=Path(tempfile.gettempdir()) / "trackan-scale")
    ap.add_argument("--mcap-gb", type=float, default=2.0)
    ap.add_argument("--bin-gb", type=float, default=1.0)
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--keep", action="store_true")
    args = ap.parse_args()
    d = args.dir
    d.mkdir(parents=True, exist_ok=True)
    mcap, binf = d / "big.mcap", d / "big.bin"
    py = sys.executable
    try:
        t0 = time.perf_counter()
        _gen_mcap(mcap, args.mcap_gb, args.hours)
        t1 = time.perf_counter()
        _gen_bin(binf, args.bin_gb, args.hours)
        t2 = time.perf_counter()
        print(f"generated {mcap} ({mcap.stat().st_size / 1e9:.2f} GB) in {t1 - t0:.0f} s and "
              f"{binf} ({binf.stat().st_size / 1e9:.2f} GB) in {t2 - t1:.0f} s")
        rows = []
        run_pq = d / "run.parquet"
        for label, src, dst in (("import MCAP", mcap, run_pq), ("import DataFlash", binf,
                                                                 d / "bin.parquet")):
            rows.append((label, *_child([py, "-c", CHILD_IMPORT, str(src), str(dst)])))
        tk = [py, "-m", "trackan"]
        rows.append(("identify", *_child([*tk, "identify", str(run_pq), "-o",
                                          str(d / "params.toml")])))
        rows.append(("replay ×3", *_child([*tk, "replay", str(run_pq), "--params",
                                           str(d / "params.toml")])))
        rows.append(("report", *_child([*tk, "report", str(run_pq), "-o",
                                        str(d / "report.html")])))
        print(f"{'step':<18}{'wall [s]':>10}{'peak RSS [MB]':>15}  output")
        for label, wall, rss, out in rows:
            print(f"{label:<18}{wall:>10.1f}{rss:>15.0f}  {out[:90]}")
    finally:
        if not args.keep:
            shutil.rmtree(d, ignore_errors=True)


if __name__ == "__main__":
    main()
