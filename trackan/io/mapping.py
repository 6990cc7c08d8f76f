"""Signal maps: which source field becomes which canonical signal.

A map is TOML (docs/logs.md, "Signal maps")::

    [vehicle]                      # optional: sprocket_radius, track_gauge, track_length, ...
    sprocket_radius = 0.12
    battery_v = 24.0               # nominal pack voltage [V], for PWM commands without one

    [options]                      # optional
    time = "header"                # "header" (stamp/TimeUS when present) or "log"

    [signals]
    "left.omega" = { source = "/joint_states:velocity[left_sprocket_joint]" }
    "left.u" = { source = "/motor_voltage:data[0]", scale = 1.0, offset = 0.0 }
    "v" = { source = "/odom:twist.twist.linear.x", kind = "continuous" }

A source is ``TOPIC_OR_MESSAGE:FIELD.PATH[INDEX_OR_NAME]``: the part before the first ``:`` is
the topic (ROS) or message type (MAVLink, DataFlash); the field path is dotted attribute access;
a trailing ``[i]`` indexes an array, ``[name]`` picks the element whose parallel ``name`` entry
is ``name`` (JointState) or keeps only messages whose ``name`` field equals it (MAVLink
NAMED_VALUE_FLOAT). Per signal: ``scale`` and ``offset`` (value·scale + offset), ``per`` (divide
by a vehicle geometry value, e.g. ``"sprocket_radius"``), ``derive = "rate"`` (time derivative,
for cumulative distances), ``with_fallback`` (a constant [V] for a missing ``with`` battery
source, named by ``fallback_from``), ``kind`` (``"continuous"``: interpolated; ``"command"``:
held; default by signal: references and voltages are commands). Nothing in a map is
evaluated: the grammar is parsed, numbers must be numbers, names must be among those listed
here.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from trackan._toml import read_toml
from trackan.errors import ConfigError
from trackan.io._rosroles import ros_doc
from trackan.io.ardupilot import rover_doc
from trackan.run import SIGNAL_UNITS, VehicleGeometry

__all__ = [
    "PARAM_PRESETS",
    "PRESETS",
    "PRESET_NAMES",
    "SignalMap",
    "SignalSpec",
    "SourcePath",
    "load_battery_v",
    "load_map",
    "parse_source",
    "preset_map",
]

_SRC = re.compile(r"^(?P<src>[^:]+):(?P<path>[A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*)*)"
                  r"(?:\[(?P<idx>[^\[\]]+)\])?$")
_WHERE = re.compile(r"^(?P<f>[A-Za-z_][A-Za-z0-9_]*)\s*(?P<op>==|=|!=|>=|<=|>|<)\s*"
                    r"(?P<v>[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)$")
_KINDS = ("continuous", "command")
_DERIVE = (None, "rate", "skid_left", "skid_right", "pwm", "local_x", "local_y")
_NEEDS_WITH = {"skid_left": "a yaw-rate source", "skid_right": "a yaw-rate source",
               "local_x": "a longitude source", "local_y": "a longitude source"}
_PER = (None, "sprocket_radius", "track_gauge", "track_length", "track_width")
_COMMANDS = {"left.omega_ref", "right.omega_ref", "left.u", "right.u"}


@dataclass(frozen=True, slots=True)
class SourcePath:
    """A parsed ``TOPIC:FIELD.PATH[INDEX_OR_NAME]``."""

    source: str
    fields: tuple[str, ...]
    index: int | None = None
    name: str | None = None
    where: tuple[str, str, float] | None = None  # (field, operator, value): keep matching rows

    def __str__(self) -> str:
        tail = f"[{self.index}]" if self.index is not None else (
            f"[{self.name}]" if self.name is not None else "")
        if self.where is not None:
            tail = f"[{self.where[0]}{self.where[1]}{self.where[2]:g}]"
        return f"{self.source}:{'.'.join(self.fields)}{tail}"


def parse_source(text: str) -> SourcePath:
    """Parse a source string; raise `ConfigError` saying what is wrong."""
    if not isinstance(text, str):
        raise ConfigError(f"source must be a string like '/topic:field[0]', got {text!r}")
    m = _SRC.match(text.strip())
    if not m:
        raise ConfigError(
            f"source {text!r} is not TOPIC_OR_MESSAGE:FIELD.PATH[INDEX_OR_NAME] "
            "(e.g. '/joint_states:velocity[left_sprocket_joint]', 'WENC:Dist0')"
        )
    idx = m.group("idx")
    index: int | None = None
    name: str | None = None
    where: tuple[str, str, float] | None = None
    if idx is not None:
        idx = idx.strip()
        w = _WHERE.match(idx)
        if re.fullmatch(r"-?\d+", idx):
            index = int(idx)
        elif w:
            op = "==" if w.group("op") == "=" else w.group("op")
            where = (w.group("f"), op, float(w.group("v")))
        elif re.search(r"[=<>!]", idx):
            raise ConfigError(f"source {text!r}: a row filter is [FIELD=NUMBER] (or !=, >=, <=, "
                              f">, <), got [{idx}]")
        else:
            name = idx
    return SourcePath(m.group("src"), tuple(m.group("path").split(".")), index, name, where)


@dataclass(frozen=True, slots=True)
class SignalSpec:
    """How one canonical signal is made from a source.

    ``derive = "skid_left"|"skid_right"``: the source is a body speed v [m/s] and ``with_`` a
    yaw rate r [rad/s]; the signal is the track's sprocket speed ``(v ∓ r·B/2)/r_s`` [rad/s].
    ``derive = "pwm"``: the source is a servo PWM [µs], normalised with ``pwm = (min, trim,
    max)`` to a throttle in [-1, 1] (negated when ``reversed``) and, with ``with_`` (a battery
    voltage), multiplied by it [V]. ``derive = "local_x"|"local_y"``: the source is latitude
    and ``with_`` longitude [deg]; the signal is east/north [m] from the first fix
    (equirectangular, WGS-84 equatorial radius). ``with_scale`` scales the ``with_`` values.
    ``alt``: the spec to use when this one finds no data. ``with_fallback``: a constant for
    the ``with_`` values when the log has none (a nominal battery voltage [V]) and
    ``fallback_from`` where it comes from (the import report names it in a warning).
    """

    signal: str
    source: SourcePath
    scale: float = 1.0
    offset: float = 0.0
    per: str | None = None
    derive: str | None = None
    kind: str = "continuous"
    with_: SourcePath | None = None
    alt: SignalSpec | None = None
    with_scale: float = 1.0
    pwm: tuple[float, float, float] | None = None
    reversed: bool = False
    with_fallback: float | None = None
    fallback_from: str = ""

    def describe(self) -> str:
        parts = [str(self.source)]
        if self.with_ is not None:
            parts.append(f"with {self.with_}" + (f"×{self.with_scale:g}"
                                                 if self.with_scale != 1.0 else ""))
        if self.pwm is not None:
            lo, mid, hi = self.pwm
            parts.append(f"PWM {lo:g}/{mid:g}/{hi:g}{' reversed' if self.reversed else ''}")
        if self.scale != 1.0 or self.offset != 0.0:
            parts.append(f"×{self.scale:g}+{self.offset:g}")
        if self.per:
            parts.append(f"/{self.per}")
        if self.derive == "rate":
            parts.append("d/dt")
        elif self.derive:
            parts.append(f"({self.derive} kinematics)")
        return " ".join(parts)


@dataclass(frozen=True)
class SignalMap:
    """A parsed signal map: specs per canonical signal, vehicle geometry, time option."""

    signals: Mapping[str, SignalSpec]
    vehicle: VehicleGeometry = field(default_factory=VehicleGeometry)
    time: str = "header"
    name: str = "custom"
    notes: tuple[str, ...] = ()  # what building the map found (e.g. channels from parameters)
    warnings: tuple[str, ...] = ()  # and what it could not find
    battery_v: float | None = None  # nominal battery voltage [V] of the vehicle file, if any

    def sources(self) -> set[str]:
        """The topics or message types the map needs (alternatives included)."""
        out: set[str] = set()
        for spec in self.signals.values():
            sp: SignalSpec | None = spec
            while sp is not None:
                out.add(sp.source.source)
                if sp.with_ is not None:
                    out.add(sp.with_.source)
                sp = sp.alt
        return out

    def applied(self) -> tuple[tuple[str, str], ...]:
        """(signal, description) pairs for `RunMeta.signal_map`."""
        return tuple((k, f"{self.name}: {v.describe()}") for k, v in self.signals.items())


def _num(where: str, key: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ConfigError(f"{where}: {key} must be a number, got {v!r}")
    return float(v)


def _from_doc(doc: Mapping[str, Any], where: str, name: str,
              vehicle: VehicleGeometry | None = None) -> SignalMap:
    unknown = sorted(set(doc) - {"vehicle", "options", "signals"})
    if unknown:
        raise ConfigError(f"{where}: unknown table(s) {', '.join(unknown)}; "
                          "expected [vehicle], [options], [signals]")
    geo = vehicle or _vehicle(doc.get("vehicle", {}), where)
    battery = _battery(doc.get("vehicle", {}), where)
    opts = doc.get("options", {})
    if not isinstance(opts, Mapping):
        raise ConfigError(f"{where}: [options] must be a table")
    time = opts.get("time", "header")
    if time not in ("header", "log"):
        raise ConfigError(f"{where}: options.time must be 'header' or 'log', got {time!r}")
    sigs = doc.get("signals")
    if not isinstance(sigs, Mapping) or not sigs:
        raise ConfigError(f"{where}: [signals] table is missing or empty")
    specs: dict[str, SignalSpec] = {}
    for sig, raw_spec in sigs.items():
        if sig not in SIGNAL_UNITS:
            raise ConfigError(f"{where}: {sig!r} is not a canonical signal; known: "
                              f"{', '.join(SIGNAL_UNITS)}")
        specs[sig] = _spec(where, sig, raw_spec, depth=0)
    return SignalMap(specs, geo, time, name, battery_v=battery)


def _spec(where: str, sig: str, raw: Any, depth: int) -> SignalSpec:
    spec = {"source": raw} if isinstance(raw, str) else raw
    if not isinstance(spec, Mapping) or "source" not in spec:
        raise ConfigError(f"{where}: signals.{sig!r} needs a source")
    bad = sorted(set(spec) - {"source", "scale", "offset", "per", "derive", "kind", "with", "or",
                              "with_scale", "pwm", "reversed", "with_fallback",
                              "fallback_from"})
    if bad:
        raise ConfigError(f"{where}: signals.{sig!r}: unknown key(s) {', '.join(bad)}")
    per = spec.get("per")
    derive = spec.get("derive")
    kind = spec.get("kind", "command" if sig in _COMMANDS else "continuous")
    if per not in _PER:
        raise ConfigError(f"{where}: signals.{sig!r}: per must be one of "
                          f"{[p for p in _PER if p]}, got {per!r}")
    if derive not in _DERIVE:
        raise ConfigError(f"{where}: signals.{sig!r}: derive must be one of "
                          f"{[d for d in _DERIVE if d]}, got {derive!r}")
    if kind not in _KINDS:
        raise ConfigError(f"{where}: signals.{sig!r}: kind must be one of {_KINDS}")
    with_ = spec.get("with")
    if derive in _NEEDS_WITH and with_ is None:
        raise ConfigError(f"{where}: signals.{sig!r}: derive = {derive!r} needs with = "
                          f"<{_NEEDS_WITH[derive]}>")
    pwm = spec.get("pwm")
    if (derive == "pwm") != (pwm is not None):
        raise ConfigError(f"{where}: signals.{sig!r}: derive = 'pwm' and pwm = [min, trim, max] "
                          "go together")
    pwm_t: tuple[float, float, float] | None = None
    if pwm is not None:
        if not isinstance(pwm, list) or len(pwm) != 3:
            raise ConfigError(f"{where}: signals.{sig!r}: pwm must be [min, trim, max]")
        lo, mid, hi = (_num(where, f"signals.{sig}.pwm", x) for x in pwm)
        if not lo < hi or not lo <= mid <= hi:
            raise ConfigError(f"{where}: signals.{sig!r}: pwm needs min < max and min <= trim "
                              f"<= max, got {pwm}")
        pwm_t = (lo, mid, hi)
    rev = spec.get("reversed", False)
    if not isinstance(rev, bool):
        raise ConfigError(f"{where}: signals.{sig!r}: reversed must be true or false")
    fb = spec.get("with_fallback")
    if fb is not None and (_num(where, f"signals.{sig}.with_fallback", fb) <= 0
                           or spec.get("with") is None):
        raise ConfigError(f"{where}: signals.{sig!r}: with_fallback must be a number > 0 and "
                          "goes with a 'with' source")
    alt = spec.get("or")
    if alt is not None and depth > 3:
        raise ConfigError(f"{where}: signals.{sig!r}: alternatives nest too deep")
    return SignalSpec(
        sig, parse_source(spec["source"]),
        _num(where, f"signals.{sig}.scale", spec.get("scale", 1.0)),
        _num(where, f"signals.{sig}.offset", spec.get("offset", 0.0)),
        per, derive, kind,
        parse_source(with_) if with_ is not None else None,
        _spec(where, sig, alt, depth + 1) if alt is not None else None,
        _num(where, f"signals.{sig}.with_scale", spec.get("with_scale", 1.0)), pwm_t, rev,
        float(fb) if fb is not None else None,
        str(spec.get("fallback_from", "the signal map"))[:200] if fb is not None else "")


def _vehicle(tab: Any, where: str) -> VehicleGeometry:
    if not isinstance(tab, Mapping):
        raise ConfigError(f"{where}: [vehicle] must be a table")
    known = {"sprocket_radius", "track_gauge", "track_length", "track_width"}
    bad = sorted(set(tab) - known - {"battery_v"})
    if bad:
        raise ConfigError(f"{where}: [vehicle] unknown key(s) {', '.join(bad)}; known: "
                          f"{', '.join(sorted(known))}")
    try:
        return VehicleGeometry(**{k: _num(where, f"vehicle.{k}", v) for k, v in tab.items()
                                  if k != "battery_v"})
    except ValueError as err:
        raise ConfigError(f"{where}: {err}") from err


#: Plausible nominal battery voltages [V] (a single cell to a large traction pack).
_BATTERY_RANGE = (1.0, 1000.0)


def _battery(tab: Any, where: str) -> float | None:
    """``battery_v`` [V] of a ``[vehicle]`` table, if given."""
    if not isinstance(tab, Mapping) or "battery_v" not in tab:
        return None
    v = _num(where, "vehicle.battery_v", tab["battery_v"])
    lo, hi = _BATTERY_RANGE
    if not lo <= v <= hi:
        raise ConfigError(f"{where}: vehicle.battery_v = {v:g} V is outside {lo:g}–{hi:g} V")
    return v


def load_map(path: str | Path, vehicle: VehicleGeometry | None = None) -> SignalMap:
    """Read a signal-map TOML file."""
    p = Path(path)
    return _from_doc(read_toml(p, "signal map"), str(p), p.stem, vehicle)


def load_vehicle(path: str | Path) -> VehicleGeometry:
    """Read a vehicle TOML file (a ``[vehicle]`` table, or its keys at the top level)."""
    p = Path(path)
    doc = read_toml(p, "vehicle")
    return _vehicle(doc.get("vehicle", doc), str(p))


def load_battery_v(path: str | Path) -> float | None:
    """``battery_v`` [V] of a vehicle TOML file (the nominal pack voltage), if it gives one:
    the drive voltage of PWM-derived commands when the log records no battery voltage."""
    p = Path(path)
    doc = read_toml(p, "vehicle")
    return _battery(doc.get("vehicle", doc), str(p))


# -- presets ----------------------------------------------------------------------------------
# family → map document. "ros" serves MCAP and ROS1/ROS2 bags, "mavlink" tlogs, "dataflash" .bin.

_TRACKAN_ROS = {
    "signals": {
        "left.omega": "/joint_states:velocity[left_sprocket_joint]",
        "right.omega": "/joint_states:velocity[right_sprocket_joint]",
        "left.current": "/joint_states:effort[left_sprocket_joint]",
        "right.current": "/joint_states:effort[right_sprocket_joint]",
        "left.omega_ref": "/wheel_cmd:data[0]",
        "right.omega_ref": "/wheel_cmd:data[1]",
        "left.u": "/motor_voltage:data[0]",
        "right.u": "/motor_voltage:data[1]",
        "x": "/odom:pose.pose.position.x",
        "y": "/odom:pose.pose.position.y",
        "v": "/odom:twist.twist.linear.x",
        "yaw_rate": "/odom:twist.twist.angular.z",
        "sinkage": "/sinkage:data",
    },
}
#: Order of the values in trackan's DEBUG_FLOAT_ARRAY (tlog) and TRK record (DataFlash).
TRACKAN_ARRAY = ("left.omega", "left.omega_ref", "left.u", "left.current", "right.omega",
                 "right.omega_ref", "right.u", "right.current", "x", "y", "v", "yaw_rate",
                 "sinkage")
TRACKAN_DF_LABELS = ("WL", "WRL", "UL", "IL", "WR", "WRR", "UR", "IR", "X", "Y", "V", "YawR",
                     "Snk")
_TRACKAN_MAV = {"signals": {s: f"DEBUG_FLOAT_ARRAY:data[{i}]"
                            for i, s in enumerate(TRACKAN_ARRAY)}}
_TRACKAN_DF = {"signals": {s: f"TRK:{lab}" for s, lab in zip(TRACKAN_ARRAY, TRACKAN_DF_LABELS,
                                                             strict=True)}}

def _skid(side: str, v: str, r: str) -> dict[str, Any]:
    return {"source": v, "derive": f"skid_{side}", "with": r}


def _wheel(side: str) -> dict[str, Any]:
    odom = _skid(side, "/odom:twist.twist.linear.x", "/odom:twist.twist.angular.z")
    husky = _skid(side, "/husky_velocity_controller/odom:twist.twist.linear.x",
                  "/husky_velocity_controller/odom:twist.twist.angular.z")
    odom["or"] = husky
    return {"source": f"/joint_states:velocity[{side}_wheel_joint]",
            "or": {"source": f"/joint_states:velocity[{side}_sprocket_joint]", "or": odom}}


def _cmd(side: str) -> dict[str, Any]:
    plain = _skid(side, "/cmd_vel:linear.x", "/cmd_vel:angular.z")
    plain["kind"] = "command"
    stamped = _skid(side, "/cmd_vel:twist.linear.x", "/cmd_vel:twist.angular.z")
    stamped["kind"] = "command"
    plain["or"] = stamped
    return plain


_ROS_DIFF_DRIVE = {
    "signals": {
        "left.omega": _wheel("left"),
        "right.omega": _wheel("right"),
        "left.omega_ref": _cmd("left"),
        "right.omega_ref": _cmd("right"),
        "left.u": {"source": "/motor_voltage:data[0]"},
        "right.u": {"source": "/motor_voltage:data[1]"},
        "left.current": {"source": "/joint_states:effort[left_wheel_joint]"},
        "right.current": {"source": "/joint_states:effort[right_wheel_joint]"},
        "v": {"source": "/odom:twist.twist.linear.x",
              "or": {"source": "/husky_velocity_controller/odom:twist.twist.linear.x"}},
        "yaw_rate": {"source": "/odom:twist.twist.angular.z",
                     "or": {"source": "/husky_velocity_controller/odom:twist.twist.angular.z"}},
        "x": {"source": "/odom:pose.pose.position.x",
              "or": {"source": "/husky_velocity_controller/odom:pose.pose.position.x"}},
        "y": {"source": "/odom:pose.pose.position.y",
              "or": {"source": "/husky_velocity_controller/odom:pose.pose.position.y"}},
    },
}

#: preset → family → map document. ``ros-diff-drive``: JointState velocity/effort by joint
#: name (``<side>_wheel_joint``, then ``<side>_sprocket_joint``), else per-side speeds from
#: the Odometry body twist (flagged derived); ``cmd_vel`` (Twist or TwistStamped) → per-side
#: references through the track gauge and sprocket radius; Odometry → v, yaw_rate, x, y;
#: ``/motor_voltage`` (Float64MultiArray) → u.
PRESETS: dict[str, dict[str, dict[str, Any]]] = {
    "trackan": {"ros": _TRACKAN_ROS, "mavlink": _TRACKAN_MAV, "dataflash": _TRACKAN_DF},
    "ros-diff-drive": {"ros": _ROS_DIFF_DRIVE},
}
#: Presets whose map depends on the log's own parameters (`trackan.io.ardupilot`) → families.
PARAM_PRESETS: dict[str, tuple[str, ...]] = {"ardupilot-rover": ("mavlink", "dataflash")}
PRESET_NAMES = (*PRESETS, *PARAM_PRESETS)


def preset_map(preset: str, family: str, vehicle: VehicleGeometry | None = None,
               params: Mapping[str, float] | None = None,
               topics: Mapping[str, tuple[str, tuple[str, ...]]] | None = None) -> SignalMap:
    """The signal map of a built-in preset for a format family; ``params``: the log's
    parameters, for the presets that read them (`PARAM_PRESETS`); ``topics``: the log's
    topics with data → (message type, joint names of a JointState), for ``ros-diff-drive``,
    which then finds its sources by message type and role (`trackan.io._rosroles.ros_doc`)."""
    if preset not in PRESET_NAMES:
        raise ConfigError(f"unknown preset {preset!r}; built in: {', '.join(PRESET_NAMES)}")
    fams = PARAM_PRESETS.get(preset) or tuple(PRESETS[preset])
    if family not in fams:
        raise ConfigError(f"preset {preset!r} has no map for {family} logs "
                          f"(it covers {', '.join(fams)})")
    if preset in PARAM_PRESETS:
        doc, notes, warns = rover_doc(params or {}, family)
        smap = _from_doc(doc, f"preset {preset}", preset, vehicle)
        return dataclasses.replace(smap, notes=tuple(notes), warnings=tuple(warns))
    if preset == "ros-diff-drive" and topics is not None:
        doc, notes, warns = ros_doc(topics)
        if doc["signals"]:
            smap = _from_doc(doc, f"preset {preset}", preset, vehicle)
            return dataclasses.replace(smap, notes=tuple(notes), warnings=tuple(warns))
    return _from_doc(PRESETS[preset][family], f"preset {preset}", preset, vehicle)
