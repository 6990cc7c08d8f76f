"""ROS bags (ROS 1 and ROS 2): the libraries' path (`trackan.io.ros`) and the bulk import on
real bags."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.io.conftest import LOGS, needs_logs
from trackan.io import open_run


@needs_logs
@pytest.mark.parametrize("bag", ["rosbag2_talker_mcap", "rosbag2_talker_sqlite3"])
def test_talker_bags_do_not_come_back_empty(bag: str, tmp_path: Path) -> None:
    """rosbags yields 0 of the 20 messages; trackan reads the storage directly and says so."""
    from trackan.io.ros import RESET, RosStats, iter_ros

    stats = RosStats()
    msgs = list(iter_ros(LOGS / "ros2" / bag, "ros2", {"/topic", "/rosout"}, stats))
    assert msgs[0] is RESET and len(msgs) == 21
    assert any("fewer messages than metadata.yaml lists" in w for w in stats.warnings)
    m = tmp_path / "m.toml"
    m.write_text('[signals]\n"left.u" = { source = "/rosout:level" }\n')
    run = open_run(LOGS / "ros2" / bag, signal_map=m)
    assert run.data["left.u"].iloc[0] == 20.0  # INFO
    assert any("storage files directly" in w for w in run.meta.import_report.warnings)


@needs_logs
def test_husky_odometry_with_ros_diff_drive() -> None:
    run = open_run(LOGS / "ros1" / "robot_localization_test1.bag", preset="ros-diff-drive")
    d = run.data
    vmax = d["v"].max()
    assert vmax > 1.0 and vmax < 1.03 and d["yaw_rate"].abs().max() < 0.6
    rep = run.meta.import_report
    assert "left.omega_ref" in rep.missing and "left.u" in rep.missing
    assert any("derived from a body speed and yaw rate" in x for x in rep.derived)
    # the derived track speeds are the body twist through the stated kinematics
    np.testing.assert_allclose(d["left.omega"] * 0.12 + d["yaw_rate"] * 0.55 / 2, d["v"],
                               atol=1e-9)
    src = {s.name: s for s in rep.sources}
    assert src["/husky_velocity_controller/odom"].decoded == 3952
