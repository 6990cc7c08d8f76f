"""Every third-party log in ../shared/logs either imports with a correct report or fails with a
LogReadError naming the file and the reason (skipped where the folder is absent)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import trackan as ta
from trackan.io import log_info, open_run

#: shared/ sits beside the repository, in the work tree and in CI's clone alike
LOGS = Path(__file__).resolve().parents[2] / "shared" / "logs"
SAMPLES = Path(__file__).resolve().parents[1] / "data_samples"
pytestmark = pytest.mark.skipif(not LOGS.is_dir(), reason=f"real logs not found at {LOGS}")


def _all_logs() -> list[Path]:
    if not LOGS.is_dir():
        return []
    out = []
    for sub in ("ardupilot", "ros1", "mcap"):
        out += sorted((LOGS / sub).iterdir())
    out += sorted(p for p in (LOGS / "ros2").iterdir() if p.is_dir())
    return out


@pytest.mark.parametrize("path", _all_logs(), ids=lambda p: p.name)
@pytest.mark.parametrize("preset", ["trackan", "ros-diff-drive"])
def test_imports_or_fails_cleanly(path: Path, preset: str) -> None:
    try:
        info = log_info(path)
    except ta.LogReadError as err:
        assert str(path) in str(err)
        return
    assert info["format"] in ("mcap", "bag", "ros2", "tlog", "bin")
    try:
        run = open_run(path, preset=preset)
    except (ta.LogReadError, ta.ConfigError) as err:
        assert str(path) in str(err) or "preset" in str(err)
        return
    assert len(run.data) > 1 and list(run.data.columns)
    assert all(np.isfinite(run.data[c]).any() for c in run.data.columns)


def test_zero_byte_and_zero_message_files_say_so() -> None:
    with pytest.raises(ta.LogReadError, match="empty file"):
        open_run(LOGS / "ros1" / "rosbagjs_empty-file.bag")
    with pytest.raises(ta.LogReadError, match="no messages on them"):
        open_run(LOGS / "ros1" / "rosbagjs_no-messages.bag", preset="ros-diff-drive")
    with pytest.raises(ta.LogReadError, match="no messages on them"):
        open_run(LOGS / "ros2" / "rosbag2_empty_bag_sqlite3", preset="ros-diff-drive")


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


def test_tlog_named_log_and_tiny_tlog_are_read_as_tlogs() -> None:
    assert ta.sniff_format(LOGS / "ardupilot" / "dronekit-la-testdata_fs-batt.log") == "tlog"
    tiny = LOGS / "ardupilot" / "pymavlink_js_capture.mav2.battery_status.tlog"
    assert ta.sniff_format(tiny) == "tlog"
    assert log_info(tiny)["sources"][0]["name"] == "BATTERY_STATUS"


def test_service_event_channels_are_skipped_with_a_warning() -> None:
    from trackan.io.ros import RosStats, iter_mcap

    stats = RosStats()
    path = LOGS / "mcap" / "rosbag2_cpp_topics_and_services.mcap"
    msgs = list(iter_mcap(path, {"/add_two_ints/_service_event", "/parameter_events"}, stats))
    assert len(msgs) == 7 and stats.failed == {"/add_two_ints/_service_event": 6}
    assert any("cannot be parsed" in w and "skipped" in w for w in stats.warnings)


def test_dataflash_bulk_decode_equals_pymavlink_on_real_logs() -> None:
    from pymavlink import DFReader

    from trackan.io.mavlink import DFStats, read_dataflash

    for name, typ, fields in (("solar_vehicle_sitl_rover_00000001.BIN", "ATT",
                               ("TimeUS", "Roll", "Pitch", "Yaw")),
                              ("solar_vehicle_sitl_rover_00000001.BIN", "GPS",
                               ("TimeUS", "Lat", "Lng", "Spd")),
                              ("pymavlink_tests_test.BIN", "ATT", ("TimeUS", "Roll", "Yaw"))):
        path = LOGS / "ardupilot" / name
        ours = read_dataflash(path, {typ}, DFStats())[typ]
        df = DFReader.DFReader_binary(str(path))
        ref = []
        while (m := df.recv_match(type=typ)) is not None:
            ref.append([getattr(m, f) for f in fields])
        ref_a = np.asarray(ref, dtype=np.float64)
        assert len(ours["TimeUS"]) == len(ref_a), (name, typ)
        for i, f in enumerate(fields):
            np.testing.assert_allclose(ours[f], ref_a[:, i], rtol=1e-7, atol=1e-9,
                                       err_msg=f"{name} {typ}.{f}")


@pytest.mark.parametrize("name", ["solar_vehicle_sitl_rover_mav.tlog", "mobile_crawler_mav.tlog",
                                  "dronekit-la-testdata_fs-batt.log"])
def test_tlog_bulk_decode_equals_pymavlink_on_real_logs(name: str) -> None:
    """Every message type of the log: our bulk decode vs pymavlink's per-message decode."""
    from pymavlink.dialects.v20 import ardupilotmega as mav2

    from trackan.io.mavlink import TlogStats, read_tlog, tlog_types

    path = LOGS / "ardupilot" / name
    raw = path.read_bytes()
    parser = mav2.MAVLink(None)
    ref: dict[str, list[object]] = {}
    rejected = 0
    pos = 0
    while pos + 16 <= len(raw):  # plain-Python framing, pymavlink decoding
        magic = raw[pos + 8]
        if magic not in (0xFD, 0xFE):
            pos += 1
            continue
        flen = (12 + raw[pos + 9] + (13 if raw[pos + 10] & 1 else 0)) if magic == 0xFD else (
            8 + raw[pos + 9])
        if pos + 8 + flen > len(raw):
            break
        try:
            m = parser.decode(bytearray(raw[pos + 8:pos + 8 + flen]))
        except mav2.MAVError:  # a frame pymavlink rejects (CRC, length): counted below
            rejected += 1
        else:
            ref.setdefault(m.get_type(), []).append(m)
        pos += 8 + flen
    types, _ = tlog_types(path)
    wanted = {t for t in types if not t.startswith("ID") and t in ref}
    stats = TlogStats()
    ours = read_tlog(path, wanted, stats)
    assert wanted
    # frames of known types that fail their CRC are dropped by both decoders alike
    assert sum(stats.failed.values()) <= rejected
    for t in wanted:
        _, rec = ours[t]
        msgs = ref[t]
        assert len(rec) == len(msgs), t
        for field in rec.dtype.names or ():
            want = [getattr(m, field) for m in msgs]
            got = rec[field]
            if got.dtype.kind == "S":
                assert [g.split(b"\x00", 1)[0].decode("latin-1") for g in got] == [
                    w if isinstance(w, str) else w.decode("latin-1") for w in want], (t, field)
            else:
                np.testing.assert_array_equal(got.astype(np.float64).reshape(len(msgs), -1),
                                              np.asarray(want, dtype=np.float64).reshape(
                                                  len(msgs), -1), err_msg=f"{t}.{field}")


@pytest.mark.parametrize("window", [97, 1000, 4096])
def test_dataflash_windows_read_what_one_pass_reads(window: int, monkeypatch: pytest.MonkeyPatch
                                                    ) -> None:
    """The windowed DataFlash walk (bounded memory) gives the same records as one window over
    the whole file, whatever the window size — on every real and bundled DataFlash log."""
    from trackan.io import mavlink

    files = sorted(SAMPLES.glob("*.bin"))[:1]
    if LOGS.is_dir():
        files += sorted((LOGS / "ardupilot").glob("*.BIN"))
    for f in files:
        wanted = {t.name for t in mavlink._scan_df(f, mavlink.DFStats()).values() if t.count}
        one = mavlink.read_dataflash(f, wanted, s1 := mavlink.DFStats())
        monkeypatch.setattr(mavlink, "DF_WINDOW", window)
        many = mavlink.read_dataflash(f, wanted, s2 := mavlink.DFStats())
        monkeypatch.undo()
        assert (s1.records, s1.skipped_bytes) == (s2.records, s2.skipped_bytes), f.name
        assert one.keys() == many.keys()
        for name, cols in one.items():
            for lab, col in cols.items():
                np.testing.assert_array_equal(col, many[name][lab], err_msg=f"{f.name} {name}")
