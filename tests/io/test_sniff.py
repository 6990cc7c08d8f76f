"""Formats recognised by content, never by suffix; bad and empty files named with the problem."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

import trackan as ta
from tests.io.conftest import LOGS, needs_logs
from trackan.io import log_info, open_run, sniff_format
from trackan.io.write import write_run


def test_sniffing_ignores_the_suffix(field_run: ta.FieldRun, tmp_path: Path) -> None:
    t = write_run(field_run, tmp_path / "x.tlog", "tlog")
    disguised = tmp_path / "flight.log"
    shutil.copy(t, disguised)
    assert sniff_format(disguised) == "tlog"
    b = write_run(field_run, tmp_path / "x.bin", "bin")
    renamed = tmp_path / "data.mcap"
    shutil.copy(b, renamed)
    assert sniff_format(renamed) == "bin"
    assert open_run(renamed).data.shape == (len(field_run.data), 13)


@pytest.mark.parametrize(
    ("content", "match"),
    [(b"", "empty file"), (b"hello world" * 10, "unrecognised content"),
     (b"SQLite format 3\x00" + b"\x00" * 100, "SQLite")],
)
def test_bad_files_name_the_file_and_the_problem(tmp_path: Path, content: bytes, match: str
                                                 ) -> None:
    p = tmp_path / "bad.bag"
    p.write_bytes(content)
    with pytest.raises(ta.LogReadError, match=match) as ei:
        open_run(p)
    assert str(p) in str(ei.value)


@needs_logs
def test_zero_byte_and_zero_message_files_say_so() -> None:
    with pytest.raises(ta.LogReadError, match="empty file"):
        open_run(LOGS / "ros1" / "rosbagjs_empty-file.bag")
    with pytest.raises(ta.LogReadError, match="no messages on them"):
        open_run(LOGS / "ros1" / "rosbagjs_no-messages.bag", preset="ros-diff-drive")
    with pytest.raises(ta.LogReadError, match="no messages on them"):
        open_run(LOGS / "ros2" / "rosbag2_empty_bag_sqlite3", preset="ros-diff-drive")


@needs_logs
def test_tlog_named_log_and_tiny_tlog_are_read_as_tlogs() -> None:
    assert ta.sniff_format(LOGS / "ardupilot" / "dronekit-la-testdata_fs-batt.log") == "tlog"
    tiny = LOGS / "ardupilot" / "pymavlink_js_capture.mav2.battery_status.tlog"
    assert ta.sniff_format(tiny) == "tlog"
    assert log_info(tiny)["sources"][0]["name"] == "BATTERY_STATUS"
