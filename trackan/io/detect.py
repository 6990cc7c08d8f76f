"""Which preset reads a log: an inventory of its sources, presets matched by message type and
role, the automatic choice, and the starter signal map of ``trackan map``.

ROS sources are found by what they are, not by their names (`trackan.io._rosroles`): any
``nav_msgs/Odometry`` is a body-twist and pose source, any ``geometry_msgs/Twist`` or
``TwistStamped`` a command, any ``sensor_msgs/JointState`` whose joint names say a side
(``left``/``right``) a wheel source (``wheel``, ``track`` or ``sprocket`` in the name ranks
first), a ``Float64MultiArray`` or ``Float32MultiArray`` with ``volt`` in its topic a voltage
pair. Names only rank the candidates of one role (a ``<name>_velocity_controller/odom`` before
``/odom`` before a filtered or GPS odometry; a ``cmd_vel`` before other commands); the next
ones become alternatives used when the first has no data.

`choose` builds every preset that covers the log's family and keeps the one that finds the most
drive signals (ω, ω_ref, u per side; then the most signals in all; then the order of
`trackan.io.mapping.PRESET_NAMES`), and says which and the runner-up.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from trackan._text import clean, cut
from trackan.errors import ConfigError, LogReadError
from trackan.io._liberrors import library_errors
from trackan.io._limits import Budget
from trackan.io._rosbulk import RosSink
from trackan.io._rosread import read_ros
from trackan.io._rosroles import JOINTS, ODOM, TWIST, TWIST_ST, norm_type
from trackan.io.ardupilot import read_params
from trackan.io.mapping import (
    PARAM_PRESETS,
    PRESET_NAMES,
    PRESETS,
    SignalMap,
    SignalSpec,
    SourcePath,
    preset_map,
)
from trackan.io.mavlink import DFStats, _mav2, _scan_df
from trackan.run import DRIVE_SIGNALS, SIDES, SIGNAL_UNITS, VehicleGeometry

__all__ = ["DRIVE", "Choice", "Inventory", "choose", "found_signals", "hint", "no_drive_message",
           "starter_map"]

#: The drive signals a preset is judged by.
DRIVE = tuple(f"{s}.{g}" for s in SIDES for g in DRIVE_SIGNALS)

#: Fields worth mapping, by ROS message type (starter map and error text).
_ROS_FIELDS: Mapping[str, tuple[str, ...]] = {
    ODOM: ("twist.twist.linear.x", "twist.twist.angular.z", "pose.pose.position.x",
           "pose.pose.position.y"),
    TWIST: ("linear.x", "angular.z"),
    TWIST_ST: ("twist.linear.x", "twist.angular.z"),
    "std_msgs/Float64MultiArray": ("data[0]", "data[1]"),
    "std_msgs/Float32MultiArray": ("data[0]", "data[1]"),
    "std_msgs/Float64": ("data",),
    "std_msgs/Float32": ("data",),
    "sensor_msgs/Imu": ("angular_velocity.z",),
    "sensor_msgs/BatteryState": ("voltage", "current"),
    "sensor_msgs/NavSatFix": ("latitude", "longitude"),
    "geometry_msgs/PoseStamped": ("pose.position.x", "pose.position.y"),
    "geometry_msgs/PoseWithCovarianceStamped": ("pose.pose.position.x", "pose.pose.position.y"),
    "turtlesim/Pose": ("x", "y", "linear_velocity", "angular_velocity"),
}
#: MAVLink and DataFlash messages that can carry drive signals (listed first in the starter map).
_MAV_DRIVE = ("WENC", "WHEEL_DISTANCE", "RCOU", "SERVO_OUTPUT_RAW", "BAT", "SYS_STATUS",
              "BATTERY_STATUS", "THR", "STER", "PIDA", "PIDS", "PID_TUNING", "ESC",
              "ESC_TELEMETRY_1_TO_4", "RCIN", "RC_CHANNELS", "RC_CHANNELS_OVERRIDE",
              "NAV_CONTROLLER_OUTPUT", "VFR_HUD", "ATTITUDE", "GPS", "GPS_RAW_INT",
              "DEBUG_FLOAT_ARRAY", "TRK", "CTUN")


@dataclass(frozen=True)
class Inventory:
    """What a log holds: source name → type, count (None: not known), known fields (MAVLink
    and DataFlash), joint names of JointState topics, and the log's parameters (MAVLink,
    DataFlash)."""

    fmt: str
    types: Mapping[str, str]
    counts: Mapping[str, int | None]
    fields: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    joints: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    params: Mapping[str, float] | None = None

    def live(self) -> list[str]:
        """Sources with messages (or an unknown count), in the log's order."""
        return [n for n in self.types if self.counts.get(n) != 0]

    def topics(self) -> dict[str, tuple[str, tuple[str, ...]]]:
        """ROS topics with data → (type, joint names), for `preset_map`."""
        return {n: (self.types[n], self.joints.get(n, ())) for n in self.live()}

    def has(self, sp: SourcePath) -> bool:
        if sp.source not in self.types or self.counts.get(sp.source) == 0:
            return False
        known = self.fields.get(sp.source)
        if known and sp.fields[0] not in known:
            return False
        joints = self.joints.get(sp.source)
        return not (sp.name is not None and joints is not None and sp.name not in joints)


def inventory(path: Path, fmt: str, sources: Sequence[Mapping[str, Any]],
              family: str, *, max_memory: int) -> Inventory:
    """The inventory of a log from `trackan.io.log_info`'s source list, with the joint names of
    JointState topics (their first message; not for a ROS 2 bag whose storage files are
    compressed whole, which would be inflated for it) and, for MAVLink and DataFlash, field
    names and parameters."""
    types = {str(s["name"]): str(s["type"]) for s in sources}
    counts = {str(s["name"]): s["count"] for s in sources}
    fields: dict[str, tuple[str, ...]] = {}
    joints: dict[str, tuple[str, ...]] = {}
    params = None
    if family == "ros":
        js = [n for n in types if norm_type(types[n]) == JOINTS and counts.get(n) != 0]
        if js and not (fmt == "ros2" and _ros2_file_compressed(path)):
            joints = _joint_names(path, fmt, js, max_memory)
    else:
        params = read_params(path, family)
        fields = _mav_fields(path, family)
    return Inventory(fmt, types, counts, fields, joints, params)


class _DoneError(Exception):
    """Every wanted topic gave its first message: stop reading."""


def _joint_names(path: Path, fmt: str, topics: list[str], max_memory: int
                 ) -> dict[str, tuple[str, ...]]:
    """Joint names of the first message of each JointState topic, through the bulk readers
    (within the reading budget; reading stops once every topic gave one message). Names that
    cannot be read stay unknown: the import then says what it finds."""
    class First(RosSink):
        def __init__(self) -> None:
            super().__init__({f"{t}@name": SourcePath(t, ("name",)) for t in topics}, False)
            self.names: dict[str, tuple[str, ...]] = {}

        def batch(self, key: Any, buf: Any, starts: Any, lens: Any, log_ns: Any) -> None:
            ch = self.channels[key]
            if ch.topic not in self.topics or ch.topic in self.names or not starts.size:
                return
            names: tuple[str, ...] = ()
            if ch.encoding in ("cdr", "ros1"):
                kind = "ros1" if ch.encoding == "ros1" else "ros2"
                ts = self._store(kind)
                if self._register(ts, kind, ch) is None:
                    raw = bytes(buf[int(starts[0]):int(starts[0]) + int(lens[0])])
                    try:
                        msg = (ts.deserialize_ros1(raw, ch.msgtype) if kind == "ros1" else
                               ts.deserialize_cdr(raw, ch.msgtype))
                        names = tuple(str(n) for n in getattr(msg, "name", ()) or ())
                    except Exception:  # any decode error of a bad first message: names unknown
                        names = ()
            self.names[ch.topic] = names
            if set(self.names) >= self.topics:
                raise _DoneError

    sink = First()
    budget = Budget(max_memory)
    damage: tuple[type[BaseException], ...] = (LogReadError, *library_errors())
    try:
        read_ros(fmt, path, sink, budget)
    except _DoneError:
        pass
    except damage:  # the import itself reports the damage
        pass
    return sink.names


def _ros2_file_compressed(path: Path) -> bool:
    """A ROS 2 bag whose storage files are compressed whole (info does not inflate them)."""
    from trackan.io._ros2 import read_metadata  # lazy: start-up (sqlite3, ROS 2 reader)

    try:
        meta = read_metadata(path)
    except LogReadError:
        return True
    return bool(meta.compression) and meta.mode != "MESSAGE"


def _mav_fields(path: Path, family: str) -> dict[str, tuple[str, ...]]:
    if family == "dataflash":
        return {t.name: tuple(t.labels) for t in _scan_df(path, DFStats()).values() if t.count}
    return {cls.msgname: tuple(cls.fieldnames) for cls in _mav2().mavlink_map.values()}


# -- what a map finds and the choice ---------------------------------------------------------


def _first_found(spec: SignalSpec, inv: Inventory) -> SignalSpec | None:
    sp: SignalSpec | None = spec
    while sp is not None:
        if inv.has(sp.source) and (sp.with_ is None or inv.has(sp.with_)
                                   or sp.with_fallback is not None):
            return sp
        sp = sp.alt
    return None


def found_signals(smap: SignalMap, inv: Inventory) -> dict[str, SignalSpec]:
    """Signals of ``smap`` whose sources the log holds → the spec that would serve them."""
    out = {}
    for sig, spec in smap.signals.items():
        sp = _first_found(spec, inv)
        if sp is not None:
            out[sig] = sp
    return out


@dataclass(frozen=True)
class Choice:
    """One preset as built for a log: its map, what it finds, and its drive signals."""

    preset: str
    smap: SignalMap
    found: Mapping[str, SignalSpec]

    @property
    def drive(self) -> list[str]:
        return [s for s in DRIVE if s in self.found]

    def line(self) -> str:
        d = self.drive
        return (f"{self.preset} (drive signal(s) {', '.join(d)}" if d else
                f"{self.preset} (no drive signal") + f"; {len(self.found)} signal(s) in all)"


def build(inv: Inventory, family: str, vehicle: VehicleGeometry | None) -> list[Choice]:
    """Every preset that covers ``family``, built for this log, ranked best first."""
    out = []
    for pr in PRESET_NAMES:
        fams = PARAM_PRESETS.get(pr) or tuple(PRESETS[pr])
        if family not in fams:
            continue
        try:
            m = preset_map(pr, family, vehicle, inv.params,
                           inv.topics() if family == "ros" else None)
        except ConfigError:
            continue
        out.append(Choice(pr, m, found_signals(m, inv)))
    order = {c.preset: i for i, c in enumerate(out)}
    return sorted(out, key=lambda c: (-len(c.drive), -len(c.found), order[c.preset]))


def choose(inv: Inventory, family: str, vehicle: VehicleGeometry | None
           ) -> tuple[SignalMap, list[Choice]]:
    """The automatic preset: the best of `build`, its map noting the choice and the
    runner-up."""
    ranked = build(inv, family, vehicle)
    best = ranked[0]
    note = f"preset auto: {best.line()}"
    if len(ranked) > 1:
        note += f"; runner-up {ranked[1].line()}"

    smap = dataclasses.replace(best.smap, notes=(note, *best.smap.notes))
    return smap, ranked


def candidates(inv: Inventory, limit: int = 8) -> list[str]:
    """Sources with data that could carry signals, as ``name (type): fields``, cleaned."""
    out = []
    live = inv.live()
    if inv.fmt in ("mcap", "bag", "ros2"):
        for n in live:
            ty = norm_type(inv.types[n])
            flds: list[str] = list(_ROS_FIELDS.get(ty, ()))
            if ty == JOINTS:
                names = inv.joints.get(n, ())
                flds = [f"velocity[{j}]" for j in names[:4]] + (["…"] if len(names) > 4 else [])
            if flds:
                out.append(f"{clean(n, 80)} ({clean(ty, 60)}: {', '.join(flds)})")
    else:
        first = [n for n in _MAV_DRIVE if n in live]
        for n in first:
            mf = inv.fields.get(n, ())
            out.append(f"{clean(n, 40)} ({', '.join(clean(f, 32) for f in mf[:6])}"
                       + (", …" if len(mf) > 6 else "") + ")")
    if not out:
        out = [f"{clean(n, 80)} ({clean(inv.types[n], 60)})" for n in live]
    return out[:limit] + ([f"… {len(out) - limit} more"] if len(out) > limit else [])


def hint(inv: Inventory) -> str:
    """What the log has and where to go from there: candidate sources and ``trackan map``."""
    if not inv.live():
        have = "the file has no messages"
    else:
        cand = candidates(inv)
        have = ("candidate sources: " + "; ".join(cand)) if cand else "no candidate sources"
    return (f"{have}; write a starter signal map with `trackan map LOG -o map.toml`, edit it "
            "and pass it with --map")


def no_drive_message(inv: Inventory, ranked: Sequence[Choice]) -> str:
    """The one line of an import that no preset maps the drive of."""
    tried = "; ".join(c.line() for c in ranked) or "no preset covers this format"
    return cut(f"no preset maps the drive signals (ω, ω_ref or u of a side): {tried}; "
               f"{hint(inv)}", 1500)


# -- the starter map ---------------------------------------------------------------------------


def _toml_str(s: str) -> str:
    """A TOML basic string: JSON escapes quotes, backslashes and C0 controls as TOML does;
    DEL is escaped too (TOML forbids it raw); other characters stay as they are."""
    return json.dumps(s, ensure_ascii=False).replace("\x7f", "\\u007f")


def _toml_spec(sp: SignalSpec) -> str:
    parts = [f"source = {_toml_str(str(sp.source))}"]
    if sp.scale != 1.0:
        parts.append(f"scale = {sp.scale!r}")
    if sp.offset != 0.0:
        parts.append(f"offset = {sp.offset!r}")
    if sp.per:
        parts.append(f"per = {_toml_str(sp.per)}")
    if sp.derive:
        parts.append(f"derive = {_toml_str(sp.derive)}")
    parts.append(f"kind = {_toml_str(sp.kind)}")
    if sp.with_ is not None:
        parts.append(f"with = {_toml_str(str(sp.with_))}")
    if sp.with_scale != 1.0:
        parts.append(f"with_scale = {sp.with_scale!r}")
    if sp.pwm is not None:
        parts.append(f"pwm = [{', '.join(repr(x) for x in sp.pwm)}]")
    if sp.reversed:
        parts.append("reversed = true")
    if sp.with_fallback is not None:
        parts.append(f"with_fallback = {sp.with_fallback!r}")
        parts.append(f"fallback_from = {_toml_str(sp.fallback_from)}")
    return "{ " + ", ".join(parts) + " }"


def starter_map(path: Path, inv: Inventory, ranked: Sequence[Choice]) -> tuple[str, int]:
    """A signal-map TOML for ``path``: what the best preset finds, uncommented; every other
    canonical signal and every candidate source of the log, commented. Returns (text, number
    of signals mapped)."""
    best = ranked[0] if ranked else None
    lines = [f"# Starter signal map for {clean(path, 300)} ({inv.fmt}), written by trackan map.",
             "# Uncommented signals are what "
             + (f"preset {best.preset} finds" if best else "no preset found") + "; edit, then:",
             "#   trackan import LOG --map THIS.toml -o run.parquet",
             "# A source is TOPIC_OR_MESSAGE:FIELD.PATH[INDEX_OR_NAME] (docs/logs.md, maps).",
             "", "[vehicle]",
             "# sprocket_radius = 0.12   # [m] drive sprocket (or wheel) radius",
             "# track_gauge = 0.55       # [m] centre-to-centre distance of the tracks",
             "# battery_v = 24.0         # [V] nominal pack voltage, for PWM commands", "",
             "[signals]"]
    mapped = 0
    for sig in SIGNAL_UNITS:
        sp = best.found.get(sig) if best else None
        if sp is not None:
            lines.append(f"{_toml_str(sig)} = {_toml_spec(_no_alt(sp))}"
                         f"  # [{SIGNAL_UNITS[sig]}]")
            mapped += 1
        elif best is not None and sig in best.smap.signals:
            lines.append(f"# {_toml_str(sig)} = "
                         f"{_toml_spec(_no_alt(best.smap.signals[sig]))}"
                         "  # not in this log")
        else:
            lines.append(f"# {_toml_str(sig)} = {{ source = \"SOURCE:FIELD\" }}"
                         f"  # [{SIGNAL_UNITS[sig]}]")
    lines += ["", "# Every source of the log (name, type, messages: fields):"]
    ros = inv.fmt in ("mcap", "bag", "ros2")
    for n in inv.types:
        cnt = inv.counts.get(n)
        ty = norm_type(inv.types[n])
        if ros:
            flds: Sequence[str] = _ROS_FIELDS.get(ty, ())
            if ty == JOINTS:
                flds = [f"{k}[{j}]" for j in inv.joints.get(n, ())[:16]
                        for k in ("velocity", "effort")]
        else:
            flds = inv.fields.get(n, ())[:32] if n in inv.fields and (
                inv.fmt == "bin" or n in _MAV_DRIVE) else ()
        lines.append(f"# {clean(n, 120)} ({clean(ty, 60)}, "
                     f"{'?' if cnt is None else cnt} messages)"
                     + (": " + " ".join(clean(f, 40) for f in flds) if flds else ""))
    return "\n".join(lines) + "\n", mapped


def _no_alt(sp: SignalSpec) -> SignalSpec:
    """``sp`` without its alternatives (the starter map writes the one that applies)."""
    return dataclasses.replace(sp, alt=None)
