"""The frame of an odometry's twist, told from the data (`frame_leaves`, `fix_frames`).

By the message spec a ``nav_msgs/Odometry`` twist is in ``child_frame_id`` (the body), so
``twist.linear.x`` is the forward speed and ``twist.angular.z`` the yaw rate. Some publishers
fill it in the world frame instead (mavros's ``/mavros/global_position/local``: ENU velocity,
angular.z 0). The check, per odometry topic whose twist a map reads, when it carries a pose:

* the pose's own velocity, the differences of its position in the world frame, and the same
  rotated into the body by the pose's heading ψ (yaw of its quaternion);
* the twist's linear (x, y) against both: it is world-frame when it matches the world velocity
  within `MATCH` of the speed (RMS) and the body velocity does not (the heading turns enough
  to tell them apart); otherwise it is left as it is.

A world-frame twist is converted: forward speed ``v = vx·cosψ + vy·sinψ``, and when angular.z
is zero throughout while the heading turns, the yaw rate is the derivative of the unwrapped
heading. When there is no pose to tell (a zero or absent one) and the topic is a known
world-frame one (`WORLD_TOPICS`), its twist is refused as a body speed: the map's next
alternative is used. Each case is a warning naming the topic and what was done.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from trackan.io.mapping import SourcePath

__all__ = ["MATCH", "WORLD_TOPICS", "fix_frames", "frame_leaves", "is_frame_key"]

#: topics known to carry their twist in the world frame (by the end of their name)
WORLD_TOPICS = ("global_position/local",)
#: a twist matches a frame when its RMS difference from the pose's velocity in that frame is
#: under this share of the RMS speed
MATCH = 0.2
_LIN = ("twist", "twist", "linear", "x")
_ANG = ("twist", "twist", "angular", "z")
_EXTRA = {"px": ("pose", "pose", "position", "x"), "py": ("pose", "pose", "position", "y"),
          "qx": ("pose", "pose", "orientation", "x"), "qy": ("pose", "pose", "orientation", "y"),
          "qz": ("pose", "pose", "orientation", "z"), "qw": ("pose", "pose", "orientation", "w"),
          "vy": ("twist", "twist", "linear", "y"), "vx": _LIN, "wz": _ANG}
_KEY = "#frame"  # leaf keys of the check: "#frame:<field>@<topic>"


def _twist_topics(leaves: Mapping[str, SourcePath]) -> set[str]:
    return {sp.source for sp in leaves.values() if sp.fields in (_LIN, _ANG)
            and sp.index is None and sp.name is None}


def frame_leaves(leaves: Mapping[str, SourcePath]) -> dict[str, SourcePath]:
    """The extra leaves the check reads: the pose and the twist's other fields of every topic
    whose twist the map reads (keys `_KEY`…, never a signal)."""
    return {f"{_KEY}:{k}@{tp}": SourcePath(tp, f) for tp in sorted(_twist_topics(leaves))
            for k, f in _EXTRA.items()}


def is_frame_key(key: str) -> bool:
    return key.startswith(_KEY)


def _get(series: Mapping[str, tuple[Any, Any]], tp: str, k: str
         ) -> tuple[np.ndarray, np.ndarray]:
    t, v = series.get(f"{_KEY}:{k}@{tp}", ([], []))
    return np.asarray(t, dtype=np.float64), np.asarray(v, dtype=np.float64)


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x**2))) if x.size else 0.0


def _check(series: Mapping[str, tuple[Any, Any]], tp: str
           ) -> tuple[str, np.ndarray, np.ndarray, np.ndarray, str]:
    """(``"body"`` | ``"world"`` | ``"no-pose"``, times, forward speed, yaw rate, how)."""
    t, vx = _get(series, tp, "vx")
    parts = {k: _get(series, tp, k)[1] for k in ("vy", "px", "py", "qx", "qy", "qz", "qw", "wz")}
    n = t.size
    empty = np.zeros(0)
    if n < 3 or any(p.size != n for p in parts.values()) or not np.all(np.diff(t) > 0):
        return ("no-pose" if n >= 3 and parts["px"].size != n else "body"), t, empty, empty, ""
    px, py, vy, wz = parts["px"], parts["py"], parts["vy"], parts["wz"]
    qx, qy, qz, qw = parts["qx"], parts["qy"], parts["qz"], parts["qw"]
    if not (np.ptp(px) > 0 or np.ptp(py) > 0) or not np.any(qw**2 + qz**2 > 0):
        return "no-pose", t, empty, empty, ""
    psi = np.arctan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy**2 + qz**2))
    dx, dy = np.gradient(px, t), np.gradient(py, t)
    c, s = np.cos(psi), np.sin(psi)
    bx, by = dx * c + dy * s, -dx * s + dy * c
    speed = _rms(np.hypot(dx, dy))
    if not speed > 1e-3:
        return "body", t, empty, empty, ""
    e_world = _rms(np.hypot(vx - dx, vy - dy)) / speed
    e_body = _rms(np.hypot(vx - bx, vy - by)) / speed
    if not (e_world < MATCH <= e_body):
        return "body", t, empty, empty, ""
    v = vx * c + vy * s
    turn = np.unwrap(psi)
    how = (f"its linear (x, y) matches the pose's world-frame velocity ({e_world:.0%} RMS "
           f"difference of the {speed:.3g} m/s speed) and not the body-frame one "
           f"({e_body:.0%}): converted to the forward speed v = vx·cosψ + vy·sinψ with the "
           "pose's heading ψ")
    if np.all(wz == 0) and np.ptp(turn) > 0.1:
        wz = np.gradient(turn, t)
        how += (f"; its angular.z is 0 throughout while the heading turns by "
                f"{np.ptp(turn):.3g} rad, so the yaw rate is the derivative of the unwrapped "
                "heading")
    return "world", t, v, wz, how


def fix_frames(series: dict[str, tuple[Any, Any]], leaves: Mapping[str, SourcePath]
               ) -> list[str]:
    """Check the twist of every odometry the map reads (module docstring); converts
    world-frame twists in ``series`` (the leaves of `leaves` on the topic's linear.x and
    angular.z) and empties a known world-frame twist without a pose. Returns the warnings."""
    warns = []
    for tp in sorted(_twist_topics(leaves)):
        kind, t, v, r, how = _check(series, tp)
        keys = [(k, sp) for k, sp in leaves.items() if sp.source == tp and sp.fields in
                (_LIN, _ANG) and sp.index is None and sp.name is None]
        if kind == "world":
            for k, sp in keys:
                tk = np.asarray(series[k][0], dtype=np.float64)
                if tk.size:
                    series[k] = (series[k][0], np.interp(tk, t, v if sp.fields == _LIN else r))
            warns.append(f"{tp}: the odometry's twist is in the world frame, not the body's "
                         f"(child_frame_id) as the message spec says: {how}")
        elif kind == "no-pose" and tp.rstrip("/").endswith(WORLD_TOPICS):
            for k, _ in keys:
                series[k] = ([], [])
            warns.append(f"{tp}: its twist is in the world frame (ENU) for this topic, and it "
                         "carries no pose to convert it with: not used as the body's forward "
                         "speed and yaw rate (the map's next alternative is used, if any)")
    return warns
