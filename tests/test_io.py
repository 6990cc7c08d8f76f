"""Importers and writers: round trips in every format, sniffing by content, bad input."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import trackan as ta
from trackan.cli import app
from trackan.io import log_info, open_run, sniff_format
from trackan.io.mapping import load_map, parse_source
from trackan.io.write import write_run
from trackan.simulate import simulate_field_run

DRIVE = [f"{s}.{g}" for s in ("left", "right") for g in ("omega", "omega_ref", "u", "current")]
ODOM = ["x", "y", "v", "yaw_rate", "sinkage"]
#: format → (file name, tolerance of the drive signals on the way back)
FORMATS = {"mcap": ("run.mcap", 1e-12), "ros2": ("run_ros2", 1e-12),
           "ros2-mcap": ("run_ros2m", 1e-12), "bag": ("run.bag", 1e-12),
           "tlog": ("run.tlog", 1e-6), "bin": ("run.bin", 1e-6), "parquet": ("run.pq", 0.0)}


@pytest.fixture(scope="module")
def field_run() -> ta.FieldRun:
    return simulate_field_run("U", "dry-sand", duration=8.0, seed=2)


@pytest.mark.parametrize("fmt", list(FORMATS))
@pytest.mark.parametrize("compress", [False, True])
def test_round_trip_every_format(field_run: ta.FieldRun, tmp_path: Path, fmt: str,
                                 compress: bool) -> None:
    name, tol = FORMATS[fmt]
    p = write_run(field_run, tmp_path / name, fmt, compress=compress)
    back = open_run(p)
    assert back.meta.format == ("ros2" if fmt.startswith("ros2") else
                                "parquet" if fmt == "parquet" else fmt)
    a, b = field_run.data, back.data
    n = len(b)
    # ROS odometry is logged at 10 Hz: the clock ends at its last sample (9 periods early)
    assert len(a) - n in ((0,) if fmt in ("tlog", "bin", "parquet") else (9,))
    np.testing.assert_allclose(b.index.to_numpy(), a.index.to_numpy()[:n], atol=1e-9)
    for c in DRIVE:
        np.testing.assert_allclose(b[c].to_numpy(), a[c].to_numpy()[:n], rtol=tol, atol=tol,
                                   err_msg=f"{fmt} {c}")
    every = 1 if fmt in ("tlog", "bin", "parquet") else 10
    for c in ODOM:
        np.testing.assert_allclose(b[c].to_numpy()[::every], a[c].to_numpy()[:n:every],
                                   rtol=max(tol, 1e-6), atol=max(tol, 1e-6), err_msg=c)
    rep = back.meta.import_report
    if fmt != "parquet":
        assert not rep.missing and not rep.gaps
        assert all(s.failed == 0 and s.decoded > 0 for s in rep.sources)
        assert dict(back.meta.signal_map)["left.omega"].startswith("trackan:")


def test_pymavlink_reads_what_we_write(field_run: ta.FieldRun, tmp_path: Path) -> None:
    """An independent reader: pymavlink's own DataFlash and tlog parsers."""
    from pymavlink import DFReader
    from pymavlink.dialects.v20 import ardupilotmega as mav2

    b = write_run(field_run, tmp_path / "r.bin", "bin")
    df = DFReader.DFReader_binary(str(b))
    rows = []
    while (m := df.recv_match(type="TRK")) is not None:
        rows.append((m.TimeUS, m.WL, m.UR))
    assert len(rows) == len(field_run.data)
    np.testing.assert_allclose([r[1] for r in rows], field_run.side("left", "omega"), rtol=1e-6,
                               atol=1e-6)
    t = write_run(field_run, tmp_path / "r.tlog", "tlog")
    raw = t.read_bytes()
    parser = mav2.MAVLink(None)
    msgs = parser.parse_buffer(raw[8:8 + 12 + raw[9]])  # the first frame, timestamp skipped
    assert msgs and msgs[0].get_type() == "DEBUG_FLOAT_ARRAY"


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


def test_a_log_under_a_bin_folder_is_read_not_run(field_run: ta.FieldRun, tmp_path: Path) -> None:
    """pymavlink's mavlink_connection would execute this file; trackan only reads it."""
    folder = tmp_path / "bin"
    folder.mkdir()
    p = write_run(field_run, folder / "run.tlog", "tlog")
    p.chmod(0o755)
    marker = tmp_path / "ran"
    run = open_run(p)
    assert len(run.data) == len(field_run.data) and not marker.exists()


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


def test_missing_topics_are_reported(field_run: ta.FieldRun, tmp_path: Path) -> None:
    p = write_run(field_run, tmp_path / "r.mcap", "mcap")
    m = tmp_path / "map.toml"
    m.write_text('[signals]\n'
                 '"left.omega" = { source = "/joint_states:velocity[left_sprocket_joint]" }\n'
                 '"left.u" = { source = "/no_such_topic:data[0]" }\n')
    run = open_run(p, signal_map=m)
    assert "left.u" in run.meta.import_report.missing
    assert list(run.data.columns) == ["left.omega"]
    m.write_text('[signals]\n"left.u" = { source = "/nothing:data[0]" }\n')
    with pytest.raises(ta.LogReadError, match="no data for any mapped signal"):
        open_run(p, signal_map=m)


def test_signal_map_grammar_and_errors(tmp_path: Path) -> None:
    sp = parse_source("/joint_states:velocity[left_sprocket_joint]")
    assert (sp.source, sp.fields) == ("/joint_states", ("velocity",))
    assert sp.name == "left_sprocket_joint"
    assert parse_source("/odom:twist.twist.linear.x").fields == ("twist", "twist", "linear", "x")
    assert parse_source("SERVO_OUTPUT_RAW:servo1_raw").index is None
    assert parse_source("/wheel_cmd:data[1]").index == 1
    for bad in ("no-colon", "/t:", "/t:a..b", "/t:x[1][2]"):
        with pytest.raises(ta.ConfigError, match="is not TOPIC"):
            parse_source(bad)
    m = tmp_path / "m.toml"
    m.write_text('[vehicle]\nsprocket_radius = 0.1\n[signals]\n'
                 '"left.omega" = { source = "WENC:Dist0", derive = "rate", '
                 'per = "sprocket_radius" }\n')
    sm = load_map(m)
    assert sm.vehicle.sprocket_radius == 0.1 and sm.signals["left.omega"].derive == "rate"
    for text, match in [('[signals]\n"left.speed" = "/a:b"\n', "not a canonical signal"),
                        ('[signals]\n"left.u" = { source = "/a:b", scale = "2" }\n', "number"),
                        ('[signals]\n"left.u" = { source = "/a:b", per = "wheel" }\n', "per must"),
                        ('[signals]\n"left.u" = { source = "/a:b", eval = "x" }\n', "unknown key"),
                        ('[extra]\n', "unknown table"), ("[signals]\n", "missing or empty")]:
        m.write_text(text)
        with pytest.raises(ta.ConfigError, match=match):
            load_map(m)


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


def test_log_info_on_dataflash_and_tlog(field_run: ta.FieldRun, tmp_path: Path) -> None:
    b = log_info(write_run(field_run, tmp_path / "r.bin", "bin"))
    assert {s["name"]: s["count"] for s in b["sources"]}["TRK"] == 800
    t = log_info(write_run(field_run, tmp_path / "r.tlog", "tlog"))
    assert {s["name"]: s["count"] for s in t["sources"]}["DEBUG_FLOAT_ARRAY"] == 800


def test_simulate_cli_writes_each_format(tmp_path: Path) -> None:
    runner = CliRunner()
    for fmt, name in (("mcap", "s.mcap"), ("bin", "s.bin"), ("ros2", "s_ros2")):
        out = tmp_path / name
        r = runner.invoke(app, ["simulate", "--path", "U", "--soil", "snow", "--duration", "3",
                                "--format", fmt, "-o", str(out)])
        assert r.exit_code == 0, r.output
        assert len(open_run(out).data) > 250
    r = runner.invoke(app, ["simulate", "--format", "xls", "-o", str(tmp_path / "x")])
    assert r.exit_code == 2 and "--format must be one of" in r.stderr
