"""ROS sources by what they are: message type names, and the ``ros-diff-drive`` preset's map
document built from a log's topics by message type and role (`ros_doc`).

Any ``nav_msgs/Odometry`` is a body-twist and pose source, any ``geometry_msgs/Twist`` or
``TwistStamped`` a command, any ``sensor_msgs/JointState`` whose joint names say a side
(``left``/``right``) a wheel source (``wheel``, ``track`` or ``sprocket`` in the name ranks
first), a ``Float64MultiArray`` or ``Float32MultiArray`` with ``volt`` in its topic a voltage
pair. Names only rank the candidates of one role; the next ones become alternatives used when
the first has no data. Used by `trackan.io.mapping.preset_map` and `trackan.io.detect`.
An odometry's twist is taken as the body's only after its frame is checked against its own
pose on import (`trackan.io._frames`: a world-frame twist is converted, a known world-frame
topic without a pose refused).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from trackan.run import SIDES

__all__ = ["JOINTS", "ODOM", "TWIST", "TWIST_ST", "norm_type", "ros_doc"]

ODOM = "nav_msgs/Odometry"
TWIST = "geometry_msgs/Twist"
TWIST_ST = "geometry_msgs/TwistStamped"
JOINTS = "sensor_msgs/JointState"
_MULTI = ("std_msgs/Float64MultiArray", "std_msgs/Float32MultiArray")
_WHEELISH = ("sprocket", "wheel", "track")
_MAX_ALTS = 4  # alternatives per signal (the map grammar nests five levels at most)


def norm_type(msgtype: str) -> str:
    """A ROS message type without the ``/msg/`` of ROS 2 (``nav_msgs/msg/Odometry`` →
    ``nav_msgs/Odometry``)."""
    return msgtype.replace("/msg/", "/")


def _odom_rank(name: str) -> tuple[int, int, str]:
    n = name.lower()
    score = 0
    if any(k in n for k in ("velocity_controller", "diff_drive", "wheel", "drive_controller")):
        score -= 3
    if n.endswith("/odom"):
        score -= 1
    if any(k in n for k in ("filtered", "gps", "global", "ekf", "fused")):
        score += 2
    return score, n.count("/"), n


def _cmd_rank(name: str) -> tuple[int, int, str]:
    n = name.lower()
    score = -2 if n.endswith("cmd_vel") else -1 if "cmd" in n else 0
    return score, n.count("/"), n


def _side_joint(names: Sequence[str], side: str) -> str | None:
    """The joint of one side: its name says the side; sprocket, then wheel or track, first."""
    best: tuple[int, int, str] | None = None
    for i, j in enumerate(names):
        lo = j.lower()
        if side not in lo:
            continue
        rank = 0 if "sprocket" in lo else 1 if any(w in lo for w in _WHEELISH) else 2
        if best is None or (rank, i) < best[:2]:
            best = (rank, i, j)
    return best[2] if best is not None else None


def _chain(specs: list[dict[str, Any]]) -> dict[str, Any] | None:
    specs = specs[:_MAX_ALTS + 1]
    for a, b in zip(reversed(specs[:-1]), reversed(specs[1:]), strict=True):
        a["or"] = b
    return specs[0] if specs else None


def ros_doc(topics: Mapping[str, tuple[str, tuple[str, ...]]]
            ) -> tuple[dict[str, Any], list[str], list[str]]:
    """The ``ros-diff-drive`` map document for a log's topics (topic → (type, joint names)),
    with notes (which topic serves which role) and warnings (module docstring)."""
    by_type: dict[str, list[str]] = {}
    for t, (ty, _) in topics.items():
        by_type.setdefault(norm_type(ty), []).append(t)
    odoms = sorted(by_type.get(ODOM, []), key=_odom_rank)
    cmds = sorted(by_type.get(TWIST, []) + by_type.get(TWIST_ST, []), key=_cmd_rank)
    volts = sorted((t for ty in _MULTI for t in by_type.get(ty, []) if "volt" in t.lower()),
                   key=lambda t: (0 if "motor" in t.lower() else 1, t))
    notes: list[str] = []
    warns: list[str] = []
    joints: list[tuple[str, str, str]] = []  # (topic, left joint, right joint)
    for t in by_type.get(JOINTS, []):
        names = topics[t][1]
        left, right = _side_joint(names, "left"), _side_joint(names, "right")
        if left and right:
            joints.append((t, left, right))
            if not any(w in f"{left}{right}".lower() for w in _WHEELISH):
                warns.append(f"{t}: joints {left!r}/{right!r} say a side but not wheel, "
                             "track or sprocket; taken as the drive wheels")
    sig: dict[str, Any] = {}
    for i, side in enumerate(SIDES):
        om: list[dict[str, Any]] = [{"source": f"{t}:velocity[{(lj, rj)[i]}]"}
                                    for t, lj, rj in joints]
        om += [{"source": f"{o}:twist.twist.linear.x", "derive": f"skid_{side}",
                "with": f"{o}:twist.twist.angular.z"} for o in odoms]
        ref = []
        for c in cmds:
            pre = "twist." if norm_type(topics[c][0]) == TWIST_ST else ""
            ref.append({"source": f"{c}:{pre}linear.x", "derive": f"skid_{side}",
                        "with": f"{c}:{pre}angular.z", "kind": "command"})
        for name, specs in ((f"{side}.omega", om), (f"{side}.omega_ref", ref),
                            (f"{side}.u", [{"source": f"{v}:data[{i}]"} for v in volts]),
                            (f"{side}.current", [{"source": f"{t}:effort[{(lj, rj)[i]}]"}
                                                 for t, lj, rj in joints])):
            top = _chain(specs)
            if top is not None:
                sig[name] = top
    for name, fld in (("v", "twist.twist.linear.x"), ("yaw_rate", "twist.twist.angular.z"),
                      ("x", "pose.pose.position.x"), ("y", "pose.pose.position.y")):
        top = _chain([{"source": f"{o}:{fld}"} for o in odoms])
        if top is not None:
            sig[name] = top
    for role, found in (("wheel joints", [f"{t} ({lj}, {rj})" for t, lj, rj in joints]),
                        ("odometry", odoms), ("command", cmds), ("voltage", volts)):
        if found:
            more = f" (then {', '.join(found[1:_MAX_ALTS + 1])})" if len(found) > 1 else ""
            notes.append(f"ros-diff-drive: {role} {found[0]}{more}")
    return {"signals": sig}, notes, warns
