"""An odometry whose twist is in the world frame (mavros's global_position/local) is told from
its own pose and converted to the body's forward speed and yaw rate, said in a warning; a
body-frame twist is untouched; a known world-frame topic without a pose is not taken as a body
speed (`trackan.io._frames`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import trackan as ta
from trackan.io import open_run

R, W0, A, BETA = 3.0, 0.4, 0.5, 0.8  # circle radius [m]; heading ψ = W0·t + A·sin(BETA·t)
HZ, N = 50, 400


def _path(t: np.ndarray) -> dict[str, np.ndarray]:
    """The closed form: position on the circle, heading, forward speed and yaw rate."""
    psi = W0 * t + A * np.sin(BETA * t)
    r = W0 + A * BETA * np.cos(BETA * t)
    return {"x": R * np.sin(psi), "y": R * (1 - np.cos(psi)), "psi": psi, "v": R * r, "r": r}


def _bag(path: Path, topics: dict[str, str], *, pose: bool = True) -> Path:
    """A ROS 1 bag (rosbags' writer) with odometries on the path: topic → "world" (twist as
    mavros's global_position/local fills it: ENU velocity, angular.z 0) or "body"."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    T = ts.types
    typ = "nav_msgs/msg/Odometry"
    w = Writer(path)
    w.open()
    conns = {tp: w.add_connection(tp, typ, typestore=ts) for tp in topics}
    vec, cov = T["geometry_msgs/msg/Vector3"], np.zeros(36)
    for k in range(N):
        t = k / HZ
        p = {key: float(val[0]) for key, val in _path(np.array([t])).items()}
        ns = 10**18 + k * 10**9 // HZ
        for tp, frame in topics.items():
            if frame == "world":
                lin = vec(x=p["v"] * np.cos(p["psi"]), y=p["v"] * np.sin(p["psi"]), z=0.0)
                ang = vec(x=0.0, y=0.0, z=0.0)
            else:
                lin, ang = vec(x=p["v"], y=0.0, z=0.0), vec(x=0.0, y=0.0, z=p["r"])
            has = pose and frame != "bare"
            msg = T[typ](
                header=T["std_msgs/msg/Header"](
                    seq=k, stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9,
                                                                   nanosec=ns % 10**9),
                    frame_id="map"),
                child_frame_id="base_link",
                pose=T["geometry_msgs/msg/PoseWithCovariance"](
                    pose=T["geometry_msgs/msg/Pose"](
                        position=T["geometry_msgs/msg/Point"](
                            x=p["x"] if has else 0.0, y=p["y"] if has else 0.0, z=0.0),
                        orientation=T["geometry_msgs/msg/Quaternion"](
                            x=0.0, y=0.0, z=np.sin(p["psi"] / 2) if has else 0.0,
                            w=np.cos(p["psi"] / 2) if has else 1.0)),
                    covariance=cov),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](
                    twist=T["geometry_msgs/msg/Twist"](linear=lin, angular=ang),
                    covariance=cov))
            w.write(conns[tp], ns, bytes(ts.serialize_ros1(msg, typ)))
    w.close()
    return path


def _check_path(run: ta.FieldRun) -> None:
    truth = _path(run.t)  # the run's t = 0 is the first message
    inner = slice(5, -5)  # the ends of a difference are one-sided
    np.testing.assert_allclose(run.data["v"].to_numpy()[inner], truth["v"][inner], atol=5e-3)
    np.testing.assert_allclose(run.data["yaw_rate"].to_numpy()[inner], truth["r"][inner],
                               atol=5e-3)


def test_a_world_frame_twist_is_converted_and_said(tmp_path: Path) -> None:
    p = _bag(tmp_path / "world.bag", {"/mavros/global_position/local": "world"})
    run = open_run(p)
    _check_path(run)
    warn = next(w for w in run.meta.import_report.warnings
                if w.startswith("/mavros/global_position/local: the odometry's twist is in "
                                "the world frame"))
    assert "v = vx·cosψ + vy·sinψ" in warn and "derivative of the unwrapped heading" in warn
    # the speeds of the tracks are made from the converted twist
    geo = run.meta.vehicle
    v, r = run.data["v"].to_numpy(), run.data["yaw_rate"].to_numpy()
    np.testing.assert_allclose(run.data["left.omega"], (v - r * geo.track_gauge / 2)
                               / geo.sprocket_radius, atol=1e-9)


def test_a_body_frame_twist_is_untouched(tmp_path: Path) -> None:
    p = _bag(tmp_path / "body.bag", {"/robot/odom": "body"})
    run = open_run(p)
    _check_path(run)
    assert not any("frame" in w for w in run.meta.import_report.warnings)
    # as logged: the twist itself on the 50 Hz messages, the 100 Hz ticks between them
    # interpolated linearly
    np.testing.assert_allclose(run.data["v"].to_numpy()[::2], _path(run.t[::2])["v"],
                               atol=1e-9)


def test_a_known_world_topic_without_a_pose_is_not_a_body_speed(tmp_path: Path) -> None:
    p = _bag(tmp_path / "bare.bag", {"/mavros/global_position/local": "bare",
                                     "/body/odom": "body"})
    m = tmp_path / "map.toml"
    m.write_text('[signals]\n'
                 '"v" = { source = "/mavros/global_position/local:twist.twist.linear.x", '
                 'or = { source = "/body/odom:twist.twist.linear.x" } }\n'
                 '"yaw_rate" = { source = "/mavros/global_position/local:twist.twist.angular.z",'
                 ' or = { source = "/body/odom:twist.twist.angular.z" } }\n')
    run = open_run(p, signal_map=m)
    _check_path(run)
    rep = run.meta.import_report
    assert any(w.startswith("/mavros/global_position/local: its twist is in the world frame")
               and "carries no pose" in w for w in rep.warnings)
    assert any("used alternative /body/odom:twist.twist.linear.x" in d for d in rep.derived)


@pytest.mark.parametrize("frame", ["world", "body"])
def test_a_frame_check_leaves_the_position_alone(tmp_path: Path, frame: str) -> None:
    run = open_run(_bag(tmp_path / f"{frame}.bag", {"/a/odom": frame}))
    np.testing.assert_allclose(run.data["x"].to_numpy()[::2], _path(run.t[::2])["x"],
                               atol=1e-9)
