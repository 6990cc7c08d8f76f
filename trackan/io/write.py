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

With ``preset="ardupilot-rover"`` (tlog and bin) the run is written the way an ArduPilot
skid-steer rover logs it (`RoverOutputs`): servo parameters, cumulative wheel distances, PWM
on the ThrottleLeft/Right channels, battery voltage, wheel-rate references, GPS. Quantisation
back: PWM 1 µs → u within V_bat/1000 (half a step of V_bat/500); ω is the 1-2-1 average of the
original (central difference of a trapezoid-integrated distance), distances float32 in
DataFlash; GPS 1e-7° (≈ 1 cm).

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
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from trackan.io.mapping import TRACKAN_ARRAY, TRACKAN_DF_LABELS
from trackan.run import FieldRun

__all__ = ["DEFAULT_START", "ROVER_HOME", "WRITE_FORMATS", "RoverOutputs", "write_run"]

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
    from rosbags.typesys import Stores, get_typestore  # lazy: start-up (rosbags)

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
    from rosbags.rosbag1 import Writer as Writer1  # lazy: start-up (rosbags)

    # lazy: start-up (rosbags)
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2  # lazy: start-up (rosbags)
    from rosbags.typesys import Stores, get_typestore  # lazy: start-up (rosbags)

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
    from mcap.writer import CompressionType, Writer  # lazy: start-up (mcap)
    from rosbags.typesys import Stores, get_typestore  # lazy: start-up (rosbags)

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
    from pymavlink.dialects.v20 import ardupilotmega as mav2  # lazy: start-up (pymavlink)

    mav = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    t0_us = _start_ns(run) // 1000
    with np.errstate(over="ignore"):  # beyond float32: inf, which the importer counts
        cols = np.stack([_col(run, c) for c in TRACKAN_ARRAY], axis=1).astype(np.float32)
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
    with np.errstate(over="ignore"):  # NaN stays NaN; beyond float32 becomes inf (counted)
        cols = np.stack([_col(run, c) for c in TRACKAN_ARRAY], axis=1).astype(np.float32)
    with path.open("wb") as fh:
        fh.write(_df_fmt(128, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns", 89))
        fh.write(_df_fmt(200, "TRK", fmt, labels, length))
        for k, tk in enumerate(run.t):
            fh.write(b"\xa3\x95\xc8" + rec.pack(round(tk * 1e6), *cols[k]))
    return path


# -- ArduPilot Rover conventions (the ``ardupilot-rover`` preset, `trackan.io.ardupilot`) -----

#: Where `write_run(..., preset="ardupilot-rover")` puts the rover's home (lat, lon) [deg].
ROVER_HOME = (47.3769, 8.5417)


@dataclass(frozen=True)
class RoverOutputs:
    """Servo outputs of a written ArduPilot rover log: channels of ThrottleLeft (73) and
    ThrottleRight (74), their PWM range, reversal, and the battery voltage [V] (None: the
    smallest whole voltage ≥ 12 V that keeps every |u| within full throttle); ``log_battery``
    False leaves the battery messages out (BAT, SYS_STATUS) and ``extra_params`` adds
    parameters (e.g. ``BATT_ARM_VOLT``), for logs without a battery monitor."""

    left: int = 1
    right: int = 3
    pwm: tuple[int, int, int] = (1000, 1500, 2000)
    reversed_right: bool = False
    battery_v: float | None = None
    log_battery: bool = True
    extra_params: tuple[tuple[str, float], ...] = ()
    #: the wheel-rate controller's terms per side (``target, actual`` [rad/s], ``ff, p, i,
    #: d`` [%], one value a sample): written as PID_TUNING axes 7/8 (tlog) and PIDW (DataFlash,
    #: the left wheel, as ArduPilot logs it)
    wheel_pid: Mapping[str, Mapping[str, np.ndarray]] | None = None

    def params(self) -> dict[str, float]:
        out: dict[str, float] = dict(self.extra_params)
        for ch, fn, rev in ((self.left, 73, False), (self.right, 74, self.reversed_right)):
            out[f"SERVO{ch}_FUNCTION"] = float(fn)
            out[f"SERVO{ch}_MIN"], out[f"SERVO{ch}_TRIM"], out[f"SERVO{ch}_MAX"] = map(
                float, self.pwm)
            out[f"SERVO{ch}_REVERSED"] = float(rev)
        return out


def _rover_signals(run: FieldRun, out: RoverOutputs) -> dict[str, np.ndarray]:
    """Per-sample values in ArduPilot's terms: wheel distances, PWM, battery, refs, GPS."""
    geo = run.meta.vehicle
    rs, gauge = geo.sprocket_radius, geo.track_gauge
    w = {s: np.nan_to_num(_col(run, f"{s}.omega")) for s in ("left", "right")}
    # cumulative distance by the trapezoid rule: its central difference is the 1-2-1 average
    # of ω·r_s (the round-trip tolerance of the rate derivation)
    dist = {s: np.concatenate([[0.0], np.cumsum((w[s][1:] + w[s][:-1]) / 2 * run.dt)]) * rs
            for s in w}
    u = {s: np.nan_to_num(_col(run, f"{s}.u")) for s in w}
    vbat = out.battery_v or max(12.0, float(np.ceil(max(np.abs(u["left"]).max(initial=0),
                                                        np.abs(u["right"]).max(initial=0)))))
    lo, mid, hi = out.pwm
    pwm = {}
    for s, rev in (("left", False), ("right", out.reversed_right)):
        thr = np.clip(u[s] / vbat, -1, 1) * (-1 if rev else 1)
        pwm[s] = np.rint(np.where(thr >= 0, mid + thr * (hi - mid), mid + thr * (mid - lo)))
    ref = {s: np.nan_to_num(_col(run, f"{s}.omega_ref")) for s in w}
    x, y = np.nan_to_num(_col(run, "x")), np.nan_to_num(_col(run, "y"))
    lat0, lon0 = np.radians(ROVER_HOME[0]), np.radians(ROVER_HOME[1])
    r_e = 6378137.0
    lat = np.degrees(lat0 + y / r_e)
    lon = np.degrees(lon0 + x / (r_e * np.cos(lat0)))
    return {"dist_l": dist["left"], "dist_r": dist["right"], "pwm_l": pwm["left"],
            "pwm_r": pwm["right"], "vbat": np.full(len(run.t), vbat),
            "ref_l": ref["left"], "ref_r": ref["right"],
            "w_l": w["left"], "w_r": w["right"],
            "des_speed": rs * (ref["left"] + ref["right"]) / 2,
            "des_turn": np.degrees(rs * (ref["right"] - ref["left"]) / gauge),
            "lat": lat, "lon": lon, "v": np.nan_to_num(_col(run, "v")),
            "yaw_rate": np.nan_to_num(_col(run, "yaw_rate")),
            "i_l": _col(run, "left.current"), "i_r": _col(run, "right.current")}


def _write_tlog_rover(run: FieldRun, path: Path, out: RoverOutputs, slow_every: int) -> Path:
    """MAVLink 2: PARAM_VALUE (servo functions and ranges) first; then per sample
    WHEEL_DISTANCE, SERVO_OUTPUT_RAW, SYS_STATUS, PID_TUNING (axes 7, 8); every
    ``slow_every``-th sample GPS_RAW_INT, VFR_HUD, ATTITUDE."""
    from pymavlink.dialects.v20 import ardupilotmega as m  # lazy: start-up (pymavlink)

    mav = m.MAVLink(None, srcSystem=1, srcComponent=1)
    t0 = _start_ns(run) // 1000
    sig = _rover_signals(run, out)
    params = out.params()
    with path.open("wb") as fh:
        def put(us: int, msg: Any) -> None:
            fh.write(struct.pack(">Q", us) + msg.pack(mav))

        for i, (name, val) in enumerate(params.items()):
            put(t0, m.MAVLink_param_value_message(name.encode(), val, 9, len(params), i))
        for k, tk in enumerate(run.t):
            us = t0 + round(tk * 1e6)
            boot = round(tk * 1e6)
            put(us, m.MAVLink_wheel_distance_message(
                boot, 2, [float(sig["dist_l"][k]), float(sig["dist_r"][k])] + [0.0] * 14))
            servos = [0] * 16
            servos[out.left - 1] = int(sig["pwm_l"][k])
            servos[out.right - 1] = int(sig["pwm_r"][k])
            put(us, m.MAVLink_servo_output_raw_message(boot & 0xFFFFFFFF, 0, *servos))
            if out.log_battery:
                put(us, m.MAVLink_sys_status_message(0, 0, 0, 0, round(sig["vbat"][k] * 1000),
                                                     -1, -1, 0, 0, 0, 0, 0, 0))
            for axis, side, ref_w in ((7, "left", ("ref_l", "w_l")),
                                      (8, "right", ("ref_r", "w_r"))):
                wp = (out.wheel_pid or {}).get(side)
                if wp is not None:
                    put(us, m.MAVLink_pid_tuning_message(
                        axis, *(float(wp[c][k]) for c in ("target", "actual", "ff", "p", "i",
                                                          "d"))))
                else:
                    put(us, m.MAVLink_pid_tuning_message(axis, float(sig[ref_w[0]][k]),
                                                         float(sig[ref_w[1]][k]), 0, 0, 0, 0))
            if k % slow_every == 0:
                put(us, m.MAVLink_gps_raw_int_message(
                    boot, 3, round(sig["lat"][k] * 1e7), round(sig["lon"][k] * 1e7), 0,
                    100, 100, 0, 0, 10))
                put(us, m.MAVLink_vfr_hud_message(0.0, float(sig["v"][k]), 0, 0, 0.0, 0.0))
                put(us, m.MAVLink_attitude_message(boot // 1000 & 0xFFFFFFFF, 0, 0, 0, 0, 0,
                                                   float(sig["yaw_rate"][k])))
    return path


_ROVER_DF = {  # type id, name, format, labels
    "PARM": (64, "QNf", "TimeUS,Name,Value"),
    "WENC": (201, "QfBfB", "TimeUS,Dist0,Qual0,Dist1,Qual1"),
    "RCOU": (202, "Q" + "H" * 14, "TimeUS," + ",".join(f"C{i}" for i in range(1, 15))),
    "BAT": (203, "QBff", "TimeUS,Inst,Volt,Curr"),
    "THR": (204, "Qhffff", "TimeUS,ThrIn,ThrOut,DesSpeed,Speed,AccX"),
    "STER": (205, "Qhfffff", "TimeUS,SteerIn,SteerOut,DesLatAcc,LatAcc,DesTurnRate,TurnRate"),
    "GPS": (206, "QBBLLf", "TimeUS,I,Status,Lat,Lng,Spd"),
    "ESC": (207, "QBf", "TimeUS,Instance,Curr"),
}
#: AP_Logger's Write_PID layout, written only when `RoverOutputs.wheel_pid` has the left wheel
_ROVER_PIDW = (208, "QffffffffffB", "TimeUS,Tar,Act,Err,P,I,D,FF,DFF,Dmod,SRate,Flags")


def _write_bin_rover(run: FieldRun, path: Path, out: RoverOutputs, slow_every: int) -> Path:
    """DataFlash: PARM first; per sample WENC, RCOU, BAT, THR, STER, ESC (when currents are
    logged); every ``slow_every``-th sample GPS."""
    sig = _rover_signals(run, out)
    pidw = (out.wheel_pid or {}).get("left")
    fmts = {**_ROVER_DF, "PIDW": _ROVER_PIDW} if pidw is not None else _ROVER_DF
    packers = {n: (tid, struct.Struct("<" + f.replace("N", "16s").replace("L", "i")))
               for n, (tid, f, _) in fmts.items()}
    has_i = bool(np.isfinite(sig["i_l"]).any() or np.isfinite(sig["i_r"]).any())

    def rec(name: str, *vals: Any) -> bytes:
        tid, st = packers[name]
        return b"\xa3\x95" + bytes([tid]) + st.pack(*vals)

    with path.open("wb") as fh:
        fh.write(_df_fmt(128, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns", 89))
        for name, (tid, f, labels) in fmts.items():
            fh.write(_df_fmt(tid, name, f, labels, 3 + packers[name][1].size))
        for name, val in out.params().items():
            fh.write(rec("PARM", 0, name.encode(), val))
        for k, tk in enumerate(run.t):
            us = round(tk * 1e6)
            fh.write(rec("WENC", us, sig["dist_l"][k], 100, sig["dist_r"][k], 100))
            ch = [0] * 14
            ch[out.left - 1] = int(sig["pwm_l"][k])
            ch[out.right - 1] = int(sig["pwm_r"][k])
            fh.write(rec("RCOU", us, *ch))
            if out.log_battery:
                fh.write(rec("BAT", us, 0, sig["vbat"][k], 0.0))
            fh.write(rec("THR", us, 0, 0.0, sig["des_speed"][k], sig["v"][k], 0.0))
            fh.write(rec("STER", us, 0, 0.0, 0.0, 0.0, sig["des_turn"][k],
                         np.degrees(sig["yaw_rate"][k])))
            if pidw is not None:
                tar, act = float(pidw["target"][k]), float(pidw["actual"][k])
                terms = [float(pidw[c][k]) for c in ("p", "i", "d", "ff")]
                lim = abs(sum(terms)) >= 100.0
                fh.write(rec("PIDW", us, tar, act, tar - act, *terms, 0.0, 1.0, 0.0, int(lim)))
            if has_i:
                fh.write(rec("ESC", us, out.left - 1, np.nan_to_num(sig["i_l"][k])))
                fh.write(rec("ESC", us, out.right - 1, np.nan_to_num(sig["i_r"][k])))
            if k % slow_every == 0:
                fh.write(rec("GPS", us, 0, 3, round(sig["lat"][k] * 1e7),
                             round(sig["lon"][k] * 1e7), sig["v"][k]))
    return path


def write_run(run: FieldRun, path: str | Path, fmt: str, *, odom_every: int = 10,
              compress: bool = False, preset: str = "trackan",
              rover: RoverOutputs | None = None) -> Path:
    """Write ``run`` to ``path`` in ``fmt`` (one of `WRITE_FORMATS`). Returns the path.

    ``compress``: LZ4 chunks for ROS1 bags, file zstd for ROS2 sqlite3 bags (MCAP files are
    always zstd-chunked). ``preset``: whose conventions — ``"trackan"`` (every format) or
    ``"ardupilot-rover"`` (``tlog`` and ``bin``: servo outputs per ``rover``, wheel distances,
    battery, references, GPS; slow messages every ``odom_every``-th sample).
    """
    p = Path(path)
    if fmt not in WRITE_FORMATS:
        raise ValueError(f"unknown format {fmt!r}; choose from {', '.join(WRITE_FORMATS)}")
    if preset == "ardupilot-rover":
        if fmt == "tlog":
            return _write_tlog_rover(run, p, rover or RoverOutputs(), odom_every)
        if fmt == "bin":
            return _write_bin_rover(run, p, rover or RoverOutputs(), odom_every)
        raise ValueError("the ardupilot-rover conventions exist for tlog and bin only")
    if preset != "trackan":
        raise ValueError(f"unknown writer preset {preset!r}; trackan or ardupilot-rover")
    if fmt == "parquet":
        return run.to_parquet(p)
    if fmt == "mcap":
        return _write_mcap(run, p, odom_every)
    if fmt in ("ros2", "ros2-mcap", "bag"):
        return _write_ros(run, p, fmt, odom_every, compress)
    if fmt == "tlog":
        return _write_tlog(run, p)
    return _write_bin(run, p)
