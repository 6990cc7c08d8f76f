"""Writers: a FieldRun into every format trackan reads, in the conventions of the ``trackan``
preset (`trackan.io.mapping.PRESETS`), so that samples and round-trip tests use real formats.

| format | what is written | quantisation on the way back |
|---|---|---|
| ``mcap`` | MCAP, ros2 profile, CDR, zstd chunks (mcap writer, rosbags schemas) | none |
| ``ros2`` | ROS2 bag folder, sqlite3 storage (``ros2-mcap``: MCAP storage) | none |
| ``bag`` | ROS1 bag v2.0 | none |
| ``tlog`` | MAVLink 2 telemetry log, one DEBUG_FLOAT_ARRAY a sample | float32 |
| ``bin`` | ArduPilot DataFlash, one FMT-described ``TRK`` record a sample | float32 |
| ``parquet`` | FieldRun Parquet | none |

ROS layout: ``/joint_states`` (sensor_msgs/JointState: ``left_sprocket_joint``,
``right_sprocket_joint``; velocity = ω [rad/s], position = ∫ω dt [rad], effort = motor current
[A]) and ``/wheel_cmd``, ``/motor_voltage`` (std_msgs/Float64MultiArray [left, right]) at the
control rate; ``/odom`` (nav_msgs/Odometry: position x, y, twist linear.x = v, angular.z =
yaw rate) and ``/sinkage`` (std_msgs/Float64) every ``odom_every``-th sample (10 Hz at 100 Hz).
Stamps: ``meta.start_time`` (default 2026-05-01T12:00:00Z) plus t, in the header and as log time.
"""

from __future__ import annotations

import shutil
import struct
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from trackan.io.mapping import TRACKAN_ARRAY, TRACKAN_DF_LABELS
from trackan.run import FieldRun

__all__ = ["DEFAULT_START", "WRITE_FORMATS", "write_run"]

DEFAULT_START = datetime(2026, 5, 1, 12, 0, 0, tzinfo=UTC)
WRITE_FORMATS = ("mcap", "ros2", "ros2-mcap", "bag", "tlog", "bin", "parquet")
_JOINTS = ["left_sprocket_joint", "right_sprocket_joint"]


def _start_ns(run: FieldRun) -> int:
    st = run.meta.start_time or DEFAULT_START
    return round(st.timestamp() * 1e9)


def _col(run: FieldRun, name: str) -> np.ndarray:
    if name in run.data.columns:
        return run.data[name].to_numpy(dtype=np.float64)
    return np.full(len(run.data), np.nan)


def _ros_messages(run: FieldRun, ros1: bool, odom_every: int):  # type: ignore[no-untyped-def]
    """Yield (topic, msgtype, timestamp_ns, message) in time order; and the typestore."""
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    T = ts.types
    sfx = "msg/"  # rosbags names ROS1 types the ROS2 way too
    js_t, fa_t, f_t, od_t = (f"sensor_msgs/{sfx}JointState", f"std_msgs/{sfx}Float64MultiArray",
                             f"std_msgs/{sfx}Float64", f"nav_msgs/{sfx}Odometry")
    Header = T[f"std_msgs/{sfx}Header"]
    Time = T["builtin_interfaces/msg/Time"]
    Layout = T[f"std_msgs/{sfx}MultiArrayLayout"]
    Pose = T[f"geometry_msgs/{sfx}Pose"]
    PoseCov = T[f"geometry_msgs/{sfx}PoseWithCovariance"]
    Twist = T[f"geometry_msgs/{sfx}Twist"]
    TwistCov = T[f"geometry_msgs/{sfx}TwistWithCovariance"]
    Point = T[f"geometry_msgs/{sfx}Point"]
    Quat = T[f"geometry_msgs/{sfx}Quaternion"]
    Vec = T[f"geometry_msgs/{sfx}Vector3"]
    t = run.t
    t0 = _start_ns(run)
    w = np.stack([_col(run, "left.omega"), _col(run, "right.omega")], axis=1)
    pos = np.nan_to_num(np.cumsum(w, axis=0) * run.dt)
    cur = np.stack([_col(run, "left.current"), _col(run, "right.current")], axis=1)
    has_cur = bool(np.isfinite(cur).any())
    ref = np.stack([_col(run, "left.omega_ref"), _col(run, "right.omega_ref")], axis=1)
    u = np.stack([_col(run, "left.u"), _col(run, "right.u")], axis=1)
    odom_cols = ("x", "y", "v", "yaw_rate")
    has_odom = all(c in run.data.columns for c in odom_cols)
    has_sink = "sinkage" in run.data.columns
    x, y, v, r = (_col(run, c) for c in odom_cols)
    snk = _col(run, "sinkage")
    psi = np.cumsum(np.nan_to_num(r)) * run.dt
    layout = Layout(dim=[], data_offset=0)
    seq = 0

    def header(ns: int, frame: str) -> Any:
        nonlocal seq
        seq += 1
        stamp = Time(sec=ns // 10**9, nanosec=ns % 10**9)
        if ros1:
            return Header(seq=seq, stamp=stamp, frame_id=frame)
        return Header(stamp=stamp, frame_id=frame)

    for k in range(len(t)):
        ns = t0 + round(t[k] * 1e9)
        yield "/joint_states", js_t, ns, T[js_t](
            header=header(ns, "base_link"), name=list(_JOINTS), position=pos[k].copy(),
            velocity=w[k].copy(), effort=cur[k].copy() if has_cur else np.zeros(0))
        yield "/wheel_cmd", fa_t, ns, T[fa_t](layout=layout, data=ref[k].copy())
        yield "/motor_voltage", fa_t, ns, T[fa_t](layout=layout, data=u[k].copy())
        if k % odom_every == 0:
            if has_odom:
                q = Quat(x=0.0, y=0.0, z=float(np.sin(psi[k] / 2)), w=float(np.cos(psi[k] / 2)))
                yield "/odom", od_t, ns, T[od_t](
                    header=header(ns, "odom"), child_frame_id="base_link",
                    pose=PoseCov(pose=Pose(position=Point(x=float(x[k]), y=float(y[k]), z=0.0),
                                           orientation=q), covariance=np.zeros(36)),
                    twist=TwistCov(twist=Twist(linear=Vec(x=float(v[k]), y=0.0, z=0.0),
                                               angular=Vec(x=0.0, y=0.0, z=float(r[k]))),
                                   covariance=np.zeros(36)))
            if has_sink:
                yield "/sinkage", f_t, ns, T[f_t](data=float(snk[k]))
    return ts


def _write_ros(run: FieldRun, path: Path, kind: str, odom_every: int, compress: bool) -> Path:
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2
    from rosbags.typesys import Stores, get_typestore

    ros1 = kind == "bag"
    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    writer: Any
    if ros1:
        if path.exists():
            path.unlink()
        writer = Writer1(path)
        if compress:
            writer.set_compression(Writer1.CompressionFormat.LZ4)
    else:
        target = path
        if path.exists():
            shutil.rmtree(path)
        plugin = StoragePlugin.SQLITE3 if kind == "ros2" else StoragePlugin.MCAP
        writer = Writer2(target, version=8, storage_plugin=plugin)
        if compress and kind == "ros2":
            writer.set_compression(CompressionMode.FILE, CompressionFormat.ZSTD)
    conns: dict[str, object] = {}
    with writer:
        for topic, msgtype, ns, msg in _ros_messages(run, ros1, odom_every):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=ts)
            raw = ts.serialize_ros1(msg, msgtype) if ros1 else ts.serialize_cdr(msg, msgtype)
            writer.write(conns[topic], ns, raw)
    return path


def _write_mcap(run: FieldRun, path: Path, odom_every: int) -> Path:
    """MCAP, ros2 profile: ros2msg schemas from rosbags' typestore, CDR data, zstd chunks."""
    from mcap.writer import CompressionType, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    with path.open("wb") as fh:
        w = Writer(fh, compression=CompressionType.ZSTD)
        w.start(profile="ros2", library="trackan")
        chans: dict[str, int] = {}
        seqs: dict[str, int] = {}
        for topic, msgtype, ns, msg in _ros_messages(run, False, odom_every):
            if topic not in chans:
                text, _ = ts.generate_msgdef(msgtype, ros_version=2)
                sid = w.register_schema(name=msgtype, encoding="ros2msg", data=text.encode())
                chans[topic] = w.register_channel(topic, message_encoding="cdr", schema_id=sid)
                seqs[topic] = 0
            seqs[topic] += 1
            w.add_message(chans[topic], log_time=ns, data=bytes(ts.serialize_cdr(msg, msgtype)),
                          publish_time=ns, sequence=seqs[topic])
        w.finish()  # type: ignore[no-untyped-call]
    return path


def _write_tlog(run: FieldRun, path: Path) -> Path:
    from pymavlink.dialects.v20 import ardupilotmega as mav2

    mav = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    t0_us = _start_ns(run) // 1000
    cols = np.stack([_col(run, c) for c in TRACKAN_ARRAY], axis=1).astype(np.float32)
    cols = np.nan_to_num(cols, nan=0.0)
    with path.open("wb") as fh:
        for k, tk in enumerate(run.t):
            us = t0_us + round(tk * 1e6)
            data = [float(v) for v in cols[k]] + [0.0] * (58 - cols.shape[1])
            msg = mav2.MAVLink_debug_float_array_message(round(tk * 1e6), b"trackan", 0,
                                                         data)
            fh.write(struct.pack(">Q", us) + msg.pack(mav))
    return path


def _df_fmt(type_id: int, name: str, fmt: str, labels: str, length: int) -> bytes:
    return (b"\xa3\x95\x80" + struct.pack("<BB4s16s64s", type_id, length, name.encode(),
                                          fmt.encode(), labels.encode()))


def _write_bin(run: FieldRun, path: Path) -> Path:
    fmt = "Q" + "f" * len(TRACKAN_DF_LABELS)
    labels = "TimeUS," + ",".join(TRACKAN_DF_LABELS)
    rec = struct.Struct("<" + fmt)
    length = 3 + rec.size
    cols = np.stack([_col(run, c) for c in TRACKAN_ARRAY], axis=1)
    cols = np.nan_to_num(cols, nan=0.0)
    with path.open("wb") as fh:
        fh.write(_df_fmt(128, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns", 89))
        fh.write(_df_fmt(200, "TRK", fmt, labels, length))
        for k, tk in enumerate(run.t):
            fh.write(b"\xa3\x95\xc8" + rec.pack(round(tk * 1e6), *cols[k]))
    return path


def write_run(run: FieldRun, path: str | Path, fmt: str, *, odom_every: int = 10,
              compress: bool = False) -> Path:
    """Write ``run`` to ``path`` in ``fmt`` (one of `WRITE_FORMATS`). Returns the path.

    ``compress``: LZ4 chunks for ROS1 bags, file zstd for ROS2 sqlite3 bags (MCAP files are
    always zstd-chunked).
    """
    p = Path(path)
    if fmt not in WRITE_FORMATS:
        raise ValueError(f"unknown format {fmt!r}; choose from {', '.join(WRITE_FORMATS)}")
    if fmt == "parquet":
        return run.to_parquet(p)
    if fmt == "mcap":
        return _write_mcap(run, p, odom_every)
    if fmt in ("ros2", "ros2-mcap", "bag"):
        return _write_ros(run, p, fmt, odom_every, compress)
    if fmt == "tlog":
        return _write_tlog(run, p)
    return _write_bin(run, p)
