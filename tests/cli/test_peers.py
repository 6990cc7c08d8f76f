"""A CLI that behaves like its peers (issue 25, item 4): ``-h``, ``-v``/``-q`` and readable
metavars on every command, ``-o`` as the output with defaults, Python warnings as one line,
tables that fold instead of cutting numbers, and sweep's default space and edge warnings."""

from __future__ import annotations

import io
import json
import re
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
import typer
from rich.console import Console
from typer.testing import CliRunner

import trackan as ta
from trackan.analysis.sweep import (
    TUNED_GAINS,
    Axis,
    Space,
    default_space,
    edge_warnings,
)
from trackan.cli import _common as cc
from trackan.cli import app
from trackan.control import CONTROLLERS

SAMPLES = Path(__file__).resolve().parents[2] / "data_samples"
SAMPLE = SAMPLES / "field_L_sandy_loam_aitsm.parquet"
runner = CliRunner()
GROUP: Any = typer.main.get_command(app)  # a click group (typer's own click in typer 0.29)
COMMANDS = sorted(GROUP.commands)
# typer's own type labels, which say nothing of what to type
_TYPE_LABEL = re.compile(r"<(str|int|float|path|bool|list|tuple|Path)\b")


def test_every_command_is_covered() -> None:
    assert {"info", "import", "map", "simulate", "replay", "identify", "sweep", "compare",
            "report", "batch"} <= set(COMMANDS)


@pytest.mark.parametrize("cmd", [None, *COMMANDS])
def test_h_is_help_on_the_app_and_every_command(cmd: str | None) -> None:
    args = [] if cmd is None else [cmd]
    short = runner.invoke(app, [*args, "-h"])
    long = runner.invoke(app, [*args, "--help"])
    assert short.exit_code == 0 and long.exit_code == 0, short.output
    assert short.stdout == long.stdout and "Usage: " in short.stdout
    assert "-h, --help" in short.stdout


@pytest.mark.parametrize("cmd", COMMANDS)
def test_every_command_has_verbose_quiet_and_readable_metavars(cmd: str) -> None:
    command = GROUP.commands[cmd]
    opts = {o for p in command.params for o in p.opts}
    assert {"-v", "--verbose", "-q", "--quiet"} <= opts
    for p in command.params:
        if p.param_type_name == "option" and not p.is_flag and not p.hidden:
            assert p.metavar, f"{cmd} {p.opts[0]}: no metavar"
    text = runner.invoke(app, [cmd, "-h"], env={"COLUMNS": "200"}).stdout
    options = text[text.index("Options:"):]
    assert not _TYPE_LABEL.search(options), options


def test_output_option_is_o_everywhere_it_writes() -> None:
    for cmd in ("import", "map", "simulate", "identify", "sweep", "compare", "report", "batch"):
        opts = {o for p in GROUP.commands[cmd].params for o in p.opts}
        assert {"-o", "--output"} <= opts, cmd
    text = runner.invoke(app, ["compare", "-h"]).stdout
    assert "--html" not in text  # the deprecated alias is hidden


def test_verbose_and_quiet_together_are_one_line() -> None:
    r = runner.invoke(app, ["info", str(SAMPLE), "-v", "-q"])
    assert r.exit_code == 2
    assert r.stderr.strip() == "trackan: error: give --verbose or --quiet, not both"


def test_a_python_warning_is_one_tidy_line(monkeypatch: pytest.MonkeyPatch) -> None:
    import trackan.io

    real = trackan.io.log_info

    def noisy(path: Path, **kw: object) -> object:
        for _ in range(3):  # the same text thrice: said once
            warnings.warn("the log is odd\nin two lines", stacklevel=1)
        warnings.warn("a second thing", RuntimeWarning, stacklevel=1)
        return real(path, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(trackan.io, "log_info", noisy)
    r = runner.invoke(app, ["info", str(SAMPLE), "--json"])
    assert r.exit_code == 0, r.output
    json.loads(r.stdout)  # stdout stays JSON
    assert r.stderr.splitlines() == ["trackan: warning: the log is odd in two lines",
                                     "trackan: warning: a second thing"]
    r = runner.invoke(app, ["info", str(SAMPLE), "--json", "-v"])
    assert "trackan: warning: the log is odd in two lines (UserWarning, test_peers.py:" \
        in r.stderr
    assert "Warning:" not in r.stderr  # never Python's own two-line form


def test_verbose_prints_every_stage_from_the_start() -> None:
    r = runner.invoke(app, ["identify", str(SAMPLE), "--json", "-v"])
    assert r.exit_code == 0, r.output
    json.loads(r.stdout)
    assert re.search(r"trackan: \[\s*\d+\.\d s\] reading field_L_sandy_loam_aitsm\.parquet…",
                     r.stderr), r.stderr
    r = runner.invoke(app, ["identify", str(SAMPLE), "--json", "-q"])
    assert r.stderr == ""


def test_import_writes_the_input_stem_in_the_current_folder(tmp_path: Path,
                                                            monkeypatch: pytest.MonkeyPatch
                                                            ) -> None:
    monkeypatch.chdir(tmp_path)
    src = SAMPLES / "field_L_sandy_loam_aitsm.tlog"
    r = runner.invoke(app, ["import", str(src)])
    assert r.exit_code == 0, r.output
    out = tmp_path / "field_L_sandy_loam_aitsm.parquet"
    assert out.is_file() and "wrote field_L_sandy_loam_aitsm.parquet" in r.stdout
    assert "replaced" not in r.stderr
    r = runner.invoke(app, ["import", str(src)])  # again: replaced, and said so
    assert r.exit_code == 0 and "replaced the existing field_L_sandy_loam_aitsm.parquet" \
        in r.stderr
    # a ROS 2 bag folder: its name
    r = runner.invoke(app, ["import", str(SAMPLES / "field_L_sandy_loam_aitsm_ros2")])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "field_L_sandy_loam_aitsm_ros2.parquet").is_file()
    # the input itself is never the default output
    r = runner.invoke(app, ["import", "field_L_sandy_loam_aitsm.parquet"])
    assert r.exit_code == 2 and "is the input itself; give -o FILE" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_compare_o_and_the_deprecated_html_alias(tmp_path: Path) -> None:
    r = runner.invoke(app, ["compare", str(SAMPLE), "-o", str(tmp_path / "a.html"),
                            "--html", str(tmp_path / "b.html")])
    assert r.exit_code == 2 and "not both" in r.stderr
    r = runner.invoke(app, ["compare", str(SAMPLE), "-o", str(tmp_path / "no" / "a.html")])
    assert r.exit_code == 2 and "-o " in r.stderr and "does not exist" in r.stderr


def test_tables_fold_numbers_instead_of_cutting_them() -> None:
    buf = io.StringIO()
    con = Console(file=buf, width=30, highlight=False)
    t = cc.table("narrow", [("name", "left"), ("rmse [rad/s]", "right"), ("x", "right")])
    t.add_row("a long controller name", "0.0123456789", "123456.789")
    con.print(t)
    text = buf.getvalue()
    assert "…" not in text and len(text.splitlines()) > 5  # folded onto more lines
    # every digit of both numbers is there (folded cells interleave line by line)
    assert sorted(re.sub(r"[^0-9.]", "", text)) == sorted("0.0123456789" "123456.789")


def test_off_a_terminal_tables_are_not_cut_at_80_columns(monkeypatch: pytest.MonkeyPatch
                                                         ) -> None:
    monkeypatch.delenv("COLUMNS", raising=False)
    assert cc.console().width == cc.PIPE_WIDTH
    monkeypatch.setenv("COLUMNS", "100")
    assert cc.console().width == 100


def test_default_space_is_around_the_unswept_gains() -> None:
    for name, gains in TUNED_GAINS.items():
        assert set(gains) <= set(CONTROLLERS[name].gains.KERNEL_FIELDS), name
    base = CONTROLLERS["pid"].gains(kp=2.0, ki=10.0, kd=0.0)
    space, line = default_space("pid", base)
    assert [(a.name, a.lo, a.hi, a.scale) for a in space.axes] == [
        ("kp", 0.5, 8.0, "log"), ("ki", 2.5, 40.0, "log")]
    assert "kd = 0 not swept" in line and "×0.25 to ×4" in line
    grid = space.sample("grid", None, 0)
    assert sorted(set(grid["kp"])) == pytest.approx([0.5, 1.0, 2.0, 4.0, 8.0])
    # the help says which gains
    text = " ".join(runner.invoke(app, ["sweep", "-h"]).stdout.split())
    assert "×0.25 to ×4" in text and "pid kp, ki, kd" in text
    assert "aitsm k1, k2, lambda0, eta2" in text and "smc k, eta" in text


def test_edge_warnings_name_the_gain_and_the_edge() -> None:
    space = Space("pid", (Axis("kp", 1.0, 16.0, "log"), Axis("ki", 0.0, 10.0),
                          Axis("kd", values=(0.0, 0.1, 0.2))))
    table = pd.DataFrame({"origin": ["defaults", "sweep", "sweep"],
                          "kp": [8.2, 16.0, 4.0], "ki": [1.3, 0.0, 10.0],
                          "kd": [0.1, 0.1, 0.2]})
    out = edge_warnings(space, table, 1, "grid")
    assert len(out) == 1  # ki = 0 is the gain's own bound; kd inside its list
    assert "kp = 16 sits on the upper edge of the searched 1–16" in out[0]
    assert "widen kp above 16 (e.g. up to 64)" in out[0]
    out = edge_warnings(space, table, 2, "grid")
    assert [w.split(" = ")[0] for w in out] == ["the best set's ki", "the best set's kd"]
    assert "upper edge of the searched 0–10" in out[0] and "up to 20" in out[0]
    out = edge_warnings(space, table, 0, "grid")  # a reference row: no drawn set beat it
    assert out == ["the best set is row 0, the defaults replayed as a reference, not a set of "
                   "the space: no set of the searched space beats it; move or widen the space "
                   "around it"]
    table.loc[1, "kp"] = 15.0  # sampled: within 5 % (on the log scale) of the end
    assert len(edge_warnings(space, table, 1, "lhs")) == 1
    assert edge_warnings(space, table, 1, "grid") == []


@pytest.fixture(scope="module")
def gap_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = ta.FieldRun.read_parquet(SAMPLE).window(0.0, 12.0)
    data = run.data.copy()
    data.iloc[100:110, data.columns.get_loc("left.omega")] = np.nan
    out = tmp_path_factory.mktemp("gap") / "gap.parquet"
    ta.FieldRun(data, run.meta).to_parquet(out)
    return out


def test_sweep_default_space_edge_warning_and_gap_note(gap_log: Path) -> None:
    """A sweep given no space sweeps the default one; the replays' gap is a note (no raw
    UserWarning); a best set on the edge is a warning line on stderr; PID's defaults row is not
    labelled Table 1."""
    r = runner.invoke(app, ["sweep", str(gap_log), "--controller", "pid", "--plant-model",
                            "one-track", "--json"])
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    assert any(n.startswith("default space: kp ") for n in doc["notes"])
    assert any("longest gap-free stretch" in n for n in doc["notes"])
    assert "UserWarning" not in r.stderr and "warnings.warn" not in r.stderr
    for w in doc["warnings"]:
        assert f"trackan: warning: {w}" in r.stderr
    r = runner.invoke(app, ["sweep", str(gap_log), "--controller", "pid", "--plant-model",
                            "one-track", "--grid", "kp=2,3", "--grid", "ki=40,60"])
    assert r.exit_code == 0, r.output
    assert "Table 1" not in r.stdout
    assert "pid defaults (kp = 8.2, ki = 1.3, kd = 0.1)" in r.stdout
    assert "trackan: warning: the best set's kp = 3 sits on the upper edge of the searched " \
           "2–3: the best may lie beyond it; widen kp above 3" in r.stderr
    assert "…" not in r.stdout
