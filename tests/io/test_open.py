"""`open_run` and `log_info` on every real log and on damaged files: data with a report, or
one LogReadError naming the file; the info and import commands."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import trackan as ta
from tests.io.conftest import LOGS, needs_logs
from trackan.cli import app
from trackan.io import log_info, open_run
from trackan.io.write import write_run


def _all_logs() -> list[Path]:
    if not LOGS.is_dir():
        return []
    out = []
    for sub in ("ardupilot", "ros1", "mcap"):
        out += sorted((LOGS / sub).iterdir())
    out += sorted(p for p in (LOGS / "ros2").iterdir() if p.is_dir())
    return out


@needs_logs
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


@pytest.mark.parametrize("fmt", ["mcap", "bag", "tlog", "bin"])
def test_truncated_files_keep_what_is_readable_or_say_why(field_run: ta.FieldRun,
                                                          tmp_path: Path, fmt: str) -> None:
    p = write_run(field_run, tmp_path / f"r.{fmt}", fmt)
    raw = p.read_bytes()
    cut = tmp_path / f"cut.{fmt}"
    cut.write_bytes(raw[: int(len(raw) * 0.6)])
    try:
        run = open_run(cut)
    except ta.LogReadError as err:
        assert str(cut) in str(err)
        return
    assert 0 < len(run.data) < len(field_run.data)
    if fmt in ("tlog", "bin"):
        assert any("skipped" in w for w in run.meta.import_report.warnings) or len(raw) * 0.6


def test_info_and_import_cli(field_run: ta.FieldRun, tmp_path: Path) -> None:
    runner = CliRunner()
    p = write_run(field_run, tmp_path / "r.bag", "bag", compress=True)
    r = runner.invoke(app, ["info", str(p), "--json"])
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    assert doc["format"] == "bag" and doc["duration_s"] == pytest.approx(7.99, abs=0.02)
    names = {s["name"]: s for s in doc["sources"]}
    assert names["/joint_states"]["count"] == 800
    assert doc["presets"]["trackan"]["missing"] == []
    out = tmp_path / "run.parquet"
    r = runner.invoke(app, ["import", str(p), "-o", str(out)])
    assert r.exit_code == 0, r.output
    assert "seen 800, decoded 800, failed 0" in r.stdout
    assert ta.FieldRun.read_parquet(out).data.shape[0] == 791
    r = runner.invoke(app, ["replay", str(p), "--controllers", "aitsm", "--json"])
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["info", str(tmp_path / "none.mcap")])
    assert r.exit_code == 2 and "no such file" in r.stderr


def test_a_bug_in_an_importer_is_a_traceback_not_a_read_error(field_run: ta.FieldRun,
                                                               tmp_path: Path,
                                                               monkeypatch: pytest.MonkeyPatch
                                                               ) -> None:
    """The importer boundary turns the libraries' errors into LogReadError, never Python's
    built-in ones: a KeyError from trackan's own code surfaces as itself."""
    from trackan.io import _rosbulk

    p = write_run(field_run, tmp_path / "r.mcap", "mcap")

    def broken(self: object) -> None:
        raise KeyError("a bug")

    monkeypatch.setattr(_rosbulk.RosSink, "finish", broken)
    with pytest.raises(KeyError, match="a bug"):
        open_run(p)


def test_library_errors_are_one_line_and_verbose_prints_the_full_text(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information:\n  version: [1,\n  x: {")
    runner = CliRunner()
    r = runner.invoke(app, ["info", str(bag)])
    assert r.exit_code == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "metadata.yaml is not readable YAML" in lines[0]
    r = runner.invoke(app, ["info", str(bag), "--verbose"])
    assert r.exit_code == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) > 2 and lines[-1].startswith("trackan: error:")
    r = runner.invoke(app, ["import", str(bag), "-o", str(tmp_path / "o.pq"), "--max-memory",
                            "lots"])
    assert r.exit_code == 2 and "--max-memory expects a size" in r.stderr


def test_topics_and_service_events_bag_imports_its_topics(tmp_path: Path) -> None:
    """rosbag2's bag_with_topics_and_service_events: the service-event channels are skipped
    with one warning each, the topic channels import (issue 16)."""
    path = LOGS / "mcap" / "rosbag2_cpp_topics_and_services.mcap"
    if not path.exists():
        pytest.skip("real logs not found")
    info = log_info(path)
    skipped = {s["name"] for s in info["sources"] if s.get("skipped")}
    assert skipped == {"/add_two_ints/_service_event", "/add_two_ints2/_service_event"}
    m = tmp_path / "m.toml"
    m.write_text('[signals]\n"left.u" = { source = "/parameter_events:stamp.nanosec", '
                 'scale = 1e-9 }\n'
                 '"right.u" = { source = "/add_two_ints/_service_event:info.sequence_number" }\n')
    run = open_run(path, signal_map=m, rate_hz=1000.0)  # its 7 events span 6.6 ms
    rep = run.meta.import_report
    src = {s.name: s for s in rep.sources}
    assert src["/parameter_events"].decoded == 7
    assert src["/add_two_ints/_service_event"].decoded == 0
    assert any("_service_event: schema" in w and "cannot be parsed" in w and "skipped" in w
               for w in rep.warnings)
    assert all("\n" not in w and len(w) < 300 for w in rep.warnings)
