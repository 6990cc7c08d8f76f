"""Absurd options and option files are one line and exit code 2 before any work: output paths
(missing or read-only folder, a folder or a device as the target, a full disk that must not
cost the old file), TOML nested hundreds of levels deep or megabytes large, control rates,
sweep sizes, vehicle geometry; the replay table and JSON agree on what diverged; and log text
is cleaned of control characters and cut wherever it is printed or embedded."""

from __future__ import annotations

import dataclasses
import json
import os
import re
import resource
import signal
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

import trackan as ta
from trackan._text import TEXT_LIMIT, clean, cut
from trackan._toml import MAX_BYTES, read_toml
from trackan.analysis.sweep import MAX_SETS, MAX_TRIALS, Axis, Space
from trackan.cli import app
from trackan.cli._common import print_json
from trackan.run import ImportReport, SourceReport

SAMPLES = Path(__file__).resolve().parents[2] / "data_samples"
BENCH = SAMPLES / "bench_mixed_aitsm.parquet"
TLOG = SAMPLES / "field_U_sandy_loam_aitsm.tlog"
runner = CliRunner()


def _bad(args: list[str], *match: str) -> str:
    """``trackan ARGS`` exits 2 with one line on stderr holding every ``match``."""
    r = runner.invoke(app, args)
    err = r.stderr.strip()
    assert r.exit_code == 2, r.output
    assert "Traceback" not in r.output and len(err.splitlines()) == 1, err
    for m in match:
        assert m in err, err
    return err


@pytest.fixture(scope="module")
def short_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = ta.FieldRun.read_parquet(BENCH).window(0.0, 3.0)
    return run.to_parquet(tmp_path_factory.mktemp("short") / "short.parquet")


# -- D9: output paths -------------------------------------------------------------------------


def _commands(log: Path, target: Path) -> dict[str, list[str]]:
    """Each command that writes, with ``target`` as the output it is given."""
    return {
        "import": ["import", str(log), "-o", str(target)],
        "identify": ["identify", str(log), "-o", str(target)],
        "sweep -o": ["sweep", str(log), "--grid", "k1=0.5,1", "-o", str(target)],
        "sweep --emit-gains": ["sweep", str(log), "--grid", "k1=0.5,1", "--emit-gains",
                               str(target)],
        "report": ["report", str(log), "-o", str(target)],
        "simulate": ["simulate", "--format", "mcap", "-o", str(target)],
    }


def test_bad_output_paths_are_refused_before_work(tmp_path: Path, short_log: Path) -> None:
    folder = tmp_path / "a-folder"
    folder.mkdir()
    for target, why in ((tmp_path / "missing" / "x.out", "does not exist"),
                        (folder, "is a folder"), (Path("/dev/null"), "is a character device")):
        for name, args in _commands(short_log, target).items():
            option = "--emit-gains" if "emit" in name else "-o"
            _bad(args, f"{option} {target}", why)
    assert stat.S_ISCHR(Path("/dev/null").stat().st_mode)  # a device is never removed
    assert list(folder.iterdir()) == []
    _bad(["simulate", "--format", "ros2", "-o", str(folder)], "not a ROS 2 bag; not replaced")
    (folder / "keep.txt").write_text("mine")
    _bad(["simulate", "--format", "ros2", "-o", str(folder)], "not a ROS 2 bag")
    assert (folder / "keep.txt").read_text() == "mine"
    _bad(["batch", str(short_log), "-o", str(short_log)], "exists and is not a folder")
    _bad(["batch", str(short_log), "-o", "/dev/null"], "exists and is not a folder")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_folder_is_refused_before_work(tmp_path: Path, short_log: Path) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        for args in _commands(short_log, ro / "x.out").values():
            _bad(args, "is not writable")
    finally:
        ro.chmod(0o700)


def _full_disk() -> None:
    """In the child: files may not grow beyond 20 kB (EFBIG, as on a full disk)."""
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))


@pytest.mark.parametrize("cmd", ["import", "sweep -o"])
def test_a_failed_write_keeps_the_old_file(tmp_path: Path, short_log: Path, cmd: str) -> None:
    target = tmp_path / "old.out"
    target.write_text("the old result\n")
    args = _commands(short_log, target)[cmd]
    if cmd.startswith("sweep"):
        args += ["--grid", "k2=0.5:4:200"]  # a table past the 20 kB the disk has
    r = subprocess.run([sys.executable, "-m", "trackan", *args], capture_output=True, text=True,
                       timeout=120, preexec_fn=_full_disk, check=False)
    err = r.stderr.strip()
    # the work ran before the write failed, so its stages may have been said first (one line
    # per stage off a terminal, `trackan._progress`); the error is still one line
    lines = [ln for ln in err.splitlines() if not re.match(r"trackan: \[ *[0-9.]+ s\] ", ln)]
    assert r.returncode == 2 and len(lines) == 1, err
    assert "Traceback" not in err and str(target) in err and "unchanged" in err
    assert target.read_text() == "the old result\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old.out"]  # no temporary left


# -- D10: option files ------------------------------------------------------------------------


def _hostile_tomls(d: Path) -> dict[str, tuple[Path, str]]:
    files = {
        "arrays 600 deep": ("a = " + "[" * 600 + "]" * 600 + "\n", "nests"),
        "inline tables 600 deep": ("a = " + "{b = " * 600 + "1" + "}" * 600 + "\n", "nests"),
        "table header 5000 deep": ("[" + ".".join(["k"] * 5000) + "]\nx = 1\n", "nests"),
        "2 MB": ("# " + "x" * (2 * MAX_BYTES) + "\n", f"at most {MAX_BYTES:,}"),
    }
    out = {}
    for i, (name, (text, why)) in enumerate(files.items()):
        p = d / f"hostile{i}.toml"
        p.write_text(text)
        out[name] = (p, why)
    return out


@pytest.mark.parametrize("option", ["--gains", "--params", "--map", "--vehicle", "--space"])
def test_hostile_option_files_are_one_line(tmp_path: Path, option: str) -> None:
    for _name, (p, why) in _hostile_tomls(tmp_path).items():
        if option == "--space":
            args = ["sweep", str(BENCH), "--space", str(p)]
        else:  # --map and --vehicle are read for a log, not for a FieldRun
            args = ["replay", str(TLOG if option in ("--map", "--vehicle") else BENCH),
                    option, str(p)]
        _bad(args, str(p), why)


def test_a_fifo_as_an_option_file_is_refused_without_waiting(tmp_path: Path) -> None:
    fifo = tmp_path / "gains.toml"
    os.mkfifo(fifo)
    r = subprocess.run([sys.executable, "-m", "trackan", "replay", str(BENCH), "--gains",
                        str(fifo)], capture_output=True, text=True, timeout=60, check=False)
    assert r.returncode == 2
    assert r.stderr.strip() == (f"trackan: error: {fifo}: the gains file is a named pipe "
                                "(FIFO), not a regular file")


def test_option_files_within_the_limits_still_parse(tmp_path: Path) -> None:
    p = tmp_path / "ok.toml"
    p.write_text("a = " + "[" * 30 + "1" + "]" * 30 + "\n[t]\nk = 1\n")
    doc = read_toml(p, "test")
    assert doc["t"] == {"k": 1}
    with pytest.raises(ta.ConfigError, match="not found"):
        read_toml(tmp_path / "none.toml", "test")


# -- D13: control rates -------------------------------------------------------------------------


@pytest.mark.parametrize("rate", ["1e9", "nan", "inf", "-5", "0", "20001"])
def test_absurd_rates_are_refused_before_the_log_is_read(tmp_path: Path, rate: str) -> None:
    missing = str(tmp_path / "not-read.parquet")  # the rate is refused first
    _bad(["replay", missing, "--rate-hz", rate], "--rate-hz must be a finite rate")
    _bad(["import", missing, "-o", str(tmp_path / "x.parquet"), "--rate-hz", rate],
         "--rate-hz must be a finite rate")


def test_a_slow_clock_measures_chattering_below_its_nyquist_rate(short_log: Path) -> None:
    r = runner.invoke(app, ["replay", str(short_log), "--rate-hz", "15", "--controllers", "smc"])
    # a log this short does not determine the drives: the rows are marked, exit 3 (issue 25)
    assert r.exit_code == 3, r.output
    assert "plant not determined" in r.stdout
    assert "measured above 3.75 Hz (a quarter of the rate)" in r.stdout


def test_a_rate_beyond_the_memory_budget_for_the_run_is_refused(tmp_path: Path) -> None:
    t = np.arange(20_000) * 0.01  # 200 s: at 20 kHz, 4 M steps
    df = pd.DataFrame({f"{s}.{c}": np.ones(t.size) for s in ("left", "right")
                       for c in ("omega", "omega_ref", "u")}, index=pd.Index(t, name="t"))
    p = ta.FieldRun.from_frame(df, dt=0.01).to_parquet(tmp_path / "long.parquet")
    _bad(["replay", str(p), "--rate-hz", "20000"], "3,999,801 steps", "GiB (budget 1 GiB)")


# -- D14: sweep sizes -------------------------------------------------------------------------


def test_sweep_sizes_are_checked_before_anything_is_read_or_allocated(tmp_path: Path) -> None:
    missing = str(tmp_path / "not-read.parquet")
    _bad(["sweep", missing, "--grid", "k1=0.1:2:1000000000"],
         "the grid has 1,000,000,000 gain sets (k1 1,000,000,000)", f"at most {MAX_SETS:,}")
    _bad(["sweep", missing, "--grid", "k1=0.1:2:1000", "--grid", "k2=1:2:1000"],
         "1,000,000 gain sets (k1 1,000 × k2 1,000)")
    _bad(["sweep", missing, "--grid", "k1=0.1:2:3", "--method", "lhs", "--samples",
          "1000000000000"], "1,000,000,000,000 gain sets asked for")
    _bad(["sweep", missing, "--grid", "k1=0.1:2:3", "--method", "random", "--samples", "-3"],
         "whole number >= 1")
    _bad(["sweep", missing, "--grid", "k1=0.1:2:3", "--method", "optuna", "--samples",
          str(MAX_TRIALS + 1)], f"may draw at most {MAX_TRIALS:,}")
    _bad(["batch", missing, "-o", str(tmp_path / "o"), "--steps", "sweep", "--samples",
          str(MAX_SETS + 1)], "--samples must be between")
    space = Space("aitsm", (Axis("k1", 0.1, 2.0, count=10**6), Axis("k2", values=(1.0, 2.0))))
    with pytest.raises(ta.ConfigError, match="2,000,000 gain sets"):
        space.sample("grid", None, 0)
    assert space.size("lhs", MAX_SETS) == MAX_SETS


# -- D17: what diverged -----------------------------------------------------------------------


def test_a_controller_that_did_not_diverge_is_not_shown_as_diverged() -> None:
    args = ["replay", str(BENCH), "--u-max", "inf", "--controllers", "aitsm,smc", "--gains",
            "paper", "--plant", "0.043,1.025"]
    r = runner.invoke(app, args)
    assert r.exit_code == 0, r.output
    rows = {tuple(c.strip() for c in ln.split("│")[1:3]): ln for ln in r.stdout.splitlines()
            if ln.startswith("│")}
    assert "nan" not in r.stdout
    assert "diverged at t = 0.04 s" in rows[("aitsm", "left")]  # the README's example
    assert "diverged" not in rows[("smc", "left")] and "chattering" in rows[("smc", "left")]
    doc = json.loads(runner.invoke(app, [*args, "--json"]).stdout)
    by = {(m["controller"], m["side"]): m for m in doc["metrics"]}
    assert by[("smc", "left")]["diverged_at"] is None
    assert by[("smc", "left")]["verdict"] == "chattering"
    assert by[("aitsm", "left")]["diverged_at"] == pytest.approx(0.04)


# -- D18: log text ------------------------------------------------------------------------------


def test_clean_escapes_control_characters_and_cuts_with_the_length() -> None:
    assert clean("/odom\x1b[2J\x1b[31m") == "/odom\\x1b[2J\\x1b[31m"
    assert clean("a\nb\r\tc\x00\x7f\x9b") == "a\\nb\\r\\tc\\x00\\x7f\\x9b"
    assert clean("abc\u202edcba\u2066") == "abc\\u202edcba\\u2066"  # bidi overrides
    assert clean("ω_ref → ok, 日本語") == "ω_ref → ok, 日本語"  # text is left alone
    long = "x" * 6_000_000
    assert clean(long) == "x" * TEXT_LIMIT + "… (6,000,000 characters)"
    assert clean("y" * TEXT_LIMIT) == "y" * TEXT_LIMIT
    assert cut("\x1b" * 5, 3) == "\x1b" * 3 + "… (5 characters)"


def test_json_output_cuts_long_strings(capsys: pytest.CaptureFixture[str]) -> None:
    print_json({"w": ["\x1b[31m" + "z" * 10_000], "k" * 5000: 1})
    out = capsys.readouterr().out
    assert "\x1b" not in out and "\\u001b" in out
    doc = json.loads(out)
    assert doc["w"][0].endswith("… (10,005 characters)") and len(doc["w"][0]) < 4200
    assert all(len(k) < 4200 for k in doc)


def test_the_report_cleans_and_cuts_log_text(tmp_path: Path) -> None:
    run = ta.FieldRun.read_parquet(BENCH).window(0.0, 5.0)
    rep = ImportReport(
        sources=tuple(SourceReport(name=f"/t{i}\x1b[31m", type="std_msgs/Float64", seen=1)
                      for i in range(5000)),
        warnings=("schema " + "S" * 6_000_000 + " is odd", "\x1b]0;pwned\x07title",
                  *(f"warning {i}" for i in range(3000))))
    hostile = ta.FieldRun(run.data, dataclasses.replace(run.meta, import_report=rep))
    html = ta.build_report(hostile, tmp_path / "r.html", controllers=("smc",),
                                  identify=False)
    assert "\x1b" not in html and "\x07" not in html
    assert "… (6,000,014 characters)" in html and "\\x1b]0;pwned\\x07title" in html
    assert "… and 4,800 more sources (5,000 in all" in html
    assert "… and 2,802 more warnings (3,002 in all" in html
    assert len(html) < 6_000_000  # not the 6 MB name, not 8,000 list items


def test_cli_errors_and_batch_lines_are_cleaned(tmp_path: Path) -> None:
    evil = tmp_path / "\x1b[2Jevil\nfake line.bag"
    evil.write_bytes(b"")
    r = runner.invoke(app, ["replay", str(evil)])
    assert r.exit_code == 2 and "\x1b" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "\\x1b[2Jevil\\nfake line.bag" in r.stderr
    r = runner.invoke(app, ["batch", str(evil), "-o", str(tmp_path / "out")])
    assert r.exit_code == 1 and "\x1b" not in r.output
    failed = [ln for ln in r.stderr.splitlines() if ln.startswith("failed:")]
    assert len(failed) == 1 and "evil\\nfake line.bag" in failed[0]


# -- also seen: vehicle geometry --------------------------------------------------------------


def test_vehicle_geometry_has_physical_ranges(tmp_path: Path) -> None:
    for field in ("sprocket_radius", "track_gauge", "track_length", "track_width"):
        for v in (1e308, 1e-4, 11.0):
            with pytest.raises(ta.ModelError, match=rf"{field} = .* outside the physical range"):
                ta.VehicleGeometry(**{field: v})
    ta.VehicleGeometry(sprocket_radius=0.001, track_gauge=10.0)  # the ends are in range
    v = tmp_path / "v.toml"
    v.write_text("[vehicle]\ntrack_gauge = 1e308\n")
    _bad(["import", str(TLOG), "--vehicle", str(v), "-o", str(tmp_path / "x.parquet")],
         f"{v}: VehicleGeometry.track_gauge = 1e+308 m is outside the physical range")
