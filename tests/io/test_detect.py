"""Preset detection (`trackan.io.detect`): ROS sources by message type and role whatever their
names, the automatic choice and its runner-up, the no-drive error, the starter map of
``trackan map`` and the battery-voltage fallback of the rover preset."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

import trackan as ta
from tests.io.conftest import LOGS, needs_logs
from trackan.cli import app
from trackan.io import log_info, open_run
from trackan.io.write import RoverOutputs, write_run

N = 200  # messages per topic, at 50 Hz


def _msgs(ts: Any, ros1: bool, k: int, joints: tuple[str, str]) -> dict[str, tuple[str, Any]]:
    """One message per role at sample k: (type, message) by role."""
    T = ts.types
    ns = 10**18 + k * 2 * 10**7
    hdr = T["std_msgs/msg/Header"](
        **({"seq": k} if ros1 else {}),
        stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
        frame_id="odom")
    vec = T["geometry_msgs/msg/Vector3"]
    v, r = 0.5 + 0.1 * np.sin(0.05 * k), 0.2 * np.cos(0.05 * k)
    twist = T["geometry_msgs/msg/Twist"](linear=vec(x=v, y=0.0, z=0.0),
                                         angular=vec(x=0.0, y=0.0, z=r))
    cov = np.zeros(36)
    pose = T["geometry_msgs/msg/PoseWithCovariance"](
        pose=T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=0.01 * k, y=0.0, z=0.0),
            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)),
        covariance=cov)
    odom = T["nav_msgs/msg/Odometry"](
        header=hdr, child_frame_id="base_link", pose=pose,
        twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=cov))
    cmd = T["geometry_msgs/msg/TwistStamped"](header=hdr, twist=twist)
    js = T["sensor_msgs/msg/JointState"](
        header=hdr, name=list(joints), position=np.zeros(2),
        velocity=np.array([v / 0.1 - 1.0, v / 0.1 + 1.0]), effort=np.array([0.5, 0.6]))
    return {"odom": ("nav_msgs/msg/Odometry", odom),
            "cmd": ("geometry_msgs/msg/TwistStamped", cmd),
            "joints": ("sensor_msgs/msg/JointState", js), "ns": ("", ns)}


def _mcap(path: Path, topics: dict[str, str], joints: tuple[str, str] = ("a", "b")) -> Path:
    """A CDR MCAP with the given role → topic name."""
    from mcap.writer import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    with path.open("wb") as fh:
        w = Writer(fh)
        w.start(profile="ros2", library="trackan-test")
        chans = {}
        first = _msgs(ts, False, 0, joints)
        for role, topic in topics.items():
            typ = first[role][0]
            text, _ = ts.generate_msgdef(typ, ros_version=2)
            sid = w.register_schema(name=typ, encoding="ros2msg", data=text.encode())
            chans[role] = w.register_channel(topic, message_encoding="cdr", schema_id=sid)
        for k in range(N):
            m = _msgs(ts, False, k, joints)
            ns = m["ns"][1]
            for role, cid in chans.items():
                typ, msg = m[role]
                w.add_message(cid, log_time=ns, publish_time=ns,
                              data=bytes(ts.serialize_cdr(msg, typ)))
        w.finish()  # type: ignore[no-untyped-call]
    return path


def _bag(path: Path, topics: dict[str, str], joints: tuple[str, str] = ("a", "b")) -> Path:
    """A ROS 1 bag with the given role → topic name."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    w = Writer(path)
    w.open()
    first = _msgs(ts, True, 0, joints)
    conns = {role: w.add_connection(topic, first[role][0], typestore=ts)
             for role, topic in topics.items()}
    for k in range(N):
        m = _msgs(ts, True, k, joints)
        for role, conn in conns.items():
            typ, msg = m[role]
            w.write(conn, m["ns"][1], bytes(ts.serialize_ros1(msg, typ)))
    w.close()
    return path


def test_odometry_and_command_are_found_by_type_under_any_name(tmp_path: Path) -> None:
    p = _mcap(tmp_path / "r.mcap", {"odom": "/crawler_velocity_controller/odom",
                                    "cmd": "/crawler/cmd_vel"})
    run = open_run(p)  # preset auto
    cols = set(run.data.columns)
    assert {"left.omega", "right.omega", "left.omega_ref", "right.omega_ref", "v",
            "yaw_rate", "x", "y"} <= cols
    rep = run.meta.import_report
    assert rep.derived[0].startswith("preset auto: ros-diff-drive (drive signal(s) "
                                     "left.omega, left.omega_ref")
    assert "runner-up trackan (no drive signal" in rep.derived[0]
    # ω from the body twist, with the TR400 geometry said and --vehicle hinted
    assert any("default TR400 geometry" in w and "--vehicle" in w for w in rep.warnings)
    geo = run.meta.vehicle
    v = run.data["v"].to_numpy()
    r = run.data["yaw_rate"].to_numpy()
    np.testing.assert_allclose(run.data["left.omega"], (v - r * geo.track_gauge / 2)
                               / geo.sprocket_radius, atol=1e-9)
    # the source types are in the import report
    assert {s.type for s in rep.sources} == {"nav_msgs/msg/Odometry",
                                             "geometry_msgs/msg/TwistStamped"}


def test_wheel_joints_rank_before_the_body_twist_in_a_namespaced_bag(tmp_path: Path) -> None:
    p = _bag(tmp_path / "r.bag", {"odom": "/mavros/local_position/odom",
                                  "joints": "/robot7/joint_states"},
             joints=("front_left_wheel", "front_right_wheel"))
    run = open_run(p)
    assert "ros-diff-drive: wheel joints /robot7/joint_states (front_left_wheel, " \
           "front_right_wheel)" in run.meta.import_report.derived
    v = run.data["v"].to_numpy()
    np.testing.assert_allclose(run.data["left.omega"], v / 0.1 - 1.0, atol=1e-9)
    np.testing.assert_allclose(run.data["right.current"], 0.6, atol=1e-12)
    assert not any("TR400" in w for w in run.meta.import_report.warnings)
    info = log_info(p)
    assert info["auto"]["preset"] == "ros-diff-drive"
    assert info["auto"]["runner_up"] == "trackan"
    assert "left.omega" in info["presets"]["ros-diff-drive"]["found"]


def test_auto_keeps_trackan_for_trackans_own_logs(tmp_path: Path) -> None:
    run0 = ta.simulate_field_run("U", "dry-sand", duration=2.0, seed=1)
    p = write_run(run0, tmp_path / "t.mcap", "mcap")
    run = open_run(p)
    assert run.meta.import_report.derived[0].startswith(
        "preset auto: trackan (drive signal(s) left.omega, left.omega_ref, left.u")
    assert "runner-up ros-diff-drive" in run.meta.import_report.derived[0]
    # an explicit map still wins over the automatic preset
    m = tmp_path / "m.toml"
    m.write_text('[signals]\n"left.u" = "/motor_voltage:data[0]"\n')
    assert list(open_run(p, signal_map=m).data.columns) == ["left.u"]


def test_no_drive_error_lists_the_candidates(tmp_path: Path) -> None:
    p = _mcap(tmp_path / "j.mcap", {"joints": "/arm/joint_states"}, joints=("j1", "j2"))
    with pytest.raises(ta.LogReadError, match=r"no preset maps the drive signals") as ei:
        open_run(p)
    text = str(ei.value)
    assert "/arm/joint_states (sensor_msgs/JointState: velocity[j1], velocity[j2])" in text
    assert "trackan map LOG -o map.toml" in text and "\n" not in text
    res = CliRunner().invoke(app, ["import", str(p), "-o", str(tmp_path / "x.parquet")])
    assert res.exit_code == 2
    assert "trackan map" in res.output and len(res.output.strip().splitlines()) == 1


def test_map_writes_a_starter_map_that_imports_the_log(tmp_path: Path) -> None:
    p = _bag(tmp_path / "r.bag", {"odom": "/base/odom", "cmd": "/base/cmd_vel"})
    out = tmp_path / "map.toml"
    res = CliRunner().invoke(app, ["map", str(p), "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert "8 signal(s) mapped" in res.output
    text = out.read_text()
    assert "# /base/odom (nav_msgs/Odometry, 200 messages): twist.twist.linear.x" in text
    assert '# "left.u" = ' in text  # not in this log: commented
    auto = open_run(p)
    mapped = open_run(p, signal_map=out)
    assert set(mapped.data.columns) == set(auto.data.columns)
    for c in auto.data.columns:
        np.testing.assert_allclose(mapped.data[c], auto.data[c], atol=1e-12)
    res = CliRunner().invoke(app, ["map", str(p), "-o", str(tmp_path)])
    assert res.exit_code == 2 and "is a folder" in res.output


def _rover_run() -> ta.FieldRun:
    return ta.simulate_field_run("U", "dry-sand", duration=2.0, seed=3)


@pytest.mark.parametrize("fmt", ["bin", "tlog"])
def test_rover_without_battery_uses_the_nominal_voltage_and_says_so(tmp_path: Path,
                                                                     fmt: str) -> None:
    run0 = _rover_run()
    ref = open_run(write_run(run0, tmp_path / f"ref.{fmt}", fmt, preset="ardupilot-rover",
                             rover=RoverOutputs(battery_v=24.0)))
    # no battery messages and no battery parameters: u missing, with the reason
    p = write_run(run0, tmp_path / f"nobat.{fmt}", fmt, preset="ardupilot-rover",
                  rover=RoverOutputs(battery_v=24.0, log_battery=False))
    run = open_run(p)
    rep = run.meta.import_report
    assert "left.u" in rep.missing
    why = next(w for w in rep.warnings if w.startswith("no data for left.u"))
    assert "0 sample(s)" in why and "battery_v in the vehicle file" in why
    assert "meant from servo output 1" in why  # the map's note goes with the reason …
    assert not any(d.startswith("left.u") for d in rep.derived)  # … not into the derivations
    # BATT_ARM_VOLT in the log
    p = write_run(run0, tmp_path / f"arm.{fmt}", fmt, preset="ardupilot-rover",
                  rover=RoverOutputs(battery_v=24.0, log_battery=False,
                                     extra_params=(("BATT_ARM_VOLT", 24.0),)))
    run = open_run(p)
    assert any("24 V from the log's BATT_ARM_VOLT parameter" in w
               for w in run.meta.import_report.warnings)
    n = min(len(run.data), len(ref.data))
    np.testing.assert_allclose(run.data["left.u"][:n], ref.data["left.u"][:n], atol=1e-6)
    # battery_v of the vehicle file wins over the parameters
    veh = tmp_path / "veh.toml"
    veh.write_text("[vehicle]\nbattery_v = 12.0\n")
    run = open_run(p, vehicle=veh)
    assert any("12 V from battery_v of the vehicle file" in w
               for w in run.meta.import_report.warnings)
    np.testing.assert_allclose(run.data["left.u"][:n], ref.data["left.u"][:n] / 2, atol=1e-6)


def test_info_text_names_what_presets_find(tmp_path: Path) -> None:
    p = _mcap(tmp_path / "r.mcap", {"odom": "/wheel/odom"})
    res = CliRunner().invoke(app, ["info", str(p)])
    assert res.exit_code == 0, res.output
    assert "preset ros-diff-drive: finds 6 signal(s) (left.omega, right.omega, v, x, y, " \
           "yaw_rate)" in res.output
    assert "default TR400 geometry; pass --vehicle" in res.output
    assert "preset auto (the default): ros-diff-drive" in res.output


@needs_logs
def test_real_logs_import_without_a_preset() -> None:
    husky = open_run(LOGS / "ros1" / "robot_localization_test1.bag")
    assert {"left.omega", "right.omega"} <= set(husky.data.columns)
    turtle = open_run(LOGS / "mcap" / "evo_nav2_turtlebot.mcap")
    assert {"left.omega", "right.omega"} <= set(turtle.data.columns)
    rover = open_run(LOGS / "ardupilot" / "solar_vehicle_sitl_rover_00000001.BIN")
    assert rover.meta.import_report.derived[0].startswith("preset auto: ardupilot-rover")
    info = log_info(LOGS / "ardupilot" / "solar_vehicle_sitl_rover_mav.tlog")
    warns = info["presets"]["ardupilot-rover"]["warnings"]
    assert any("SERVOn_FUNCTION = 73" in w for w in warns)
    with pytest.raises(ta.LogReadError, match="candidate sources: /imu"):
        open_run(LOGS / "ros2" / "plotjuggler_rosbag2_test")


def test_source_types_are_never_empty(tmp_path: Path) -> None:
    from mcap.writer import Writer

    p = tmp_path / "j.mcap"
    with p.open("wb") as fh:
        w = Writer(fh)
        w.start(profile="", library="trackan-test")
        cid = w.register_channel("/speed", message_encoding="json", schema_id=0)
        for k in range(10):
            w.add_message(cid, log_time=10**18 + k * 10**7, publish_time=10**18,
                          data=b'{"v": 1.0}')
        w.finish()  # type: ignore[no-untyped-call]
    types = {s["name"]: s["type"] for s in log_info(p)["sources"]}
    assert types == {"/speed": "json"}  # the encoding stands in for a missing schema name
    m = tmp_path / "m.toml"
    m.write_text('[signals]\n"v" = "/speed:v"\n')
    rep = open_run(p, signal_map=m).meta.import_report
    assert [(s.name, s.type) for s in rep.sources] == [("/speed", "json")]


@pytest.mark.parametrize("name", ['/a"b\\c', "/nl\nx", "/del\x7fx", "/ctl\x01x", "/é/😀"])
def test_starter_map_strings_are_toml(name: str) -> None:
    import tomllib

    from trackan.io.detect import _toml_str

    assert tomllib.loads(f"k = {_toml_str(name)}")["k"] == name
