"""``trackan report``: a sweep table given as the source, a batch OUT folder rendered in
parallel; and help text that keeps its bracketed content."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from trackan.cli import app

SAMPLES = Path(__file__).resolve().parents[2] / "data_samples"


@pytest.mark.parametrize(("cmd", "parts"), [
    (["replay"], ["Gains TOML ([aitsm], [smc], [pid])", "T0:T1 [s]"]),
    (["sweep"], ["[aitsm] k1 = {min, max, scale}", "--controllers"]),
    (["batch"], ["sweep, report"]),
])
def test_help_keeps_bracketed_text(cmd: list[str], parts: list[str]) -> None:
    r = CliRunner().invoke(app, [*cmd, "--help"], terminal_width=200)
    assert r.exit_code == 0, r.output
    flat = " ".join(r.output.split())
    for p in parts:
        assert p in flat, (p, r.output)


def test_report_on_a_sweep_table_points_to_sweep(tmp_path: Path) -> None:
    table = tmp_path / "sweep.parquet"
    s = CliRunner().invoke(app, ["sweep", str(SAMPLES / "field_L_sandy_loam_aitsm.parquet"),
                                 "--grid", "k1=0.5,1", "-o", str(table)])
    assert s.exit_code == 0, s.output
    r = CliRunner().invoke(app, ["report", str(table), "-o", str(tmp_path / "r.html")])
    assert r.exit_code == 2
    assert "is a sweep table" in r.output and "--sweep" in r.output
    assert "no time column" not in r.output


def test_report_of_a_batch_out_folder_renders_in_parallel(tmp_path: Path) -> None:
    d = tmp_path / "in"
    d.mkdir()
    for name in ("field_L_sandy_loam_aitsm.parquet", "field_U_dry_sand_aitsm.parquet"):
        shutil.copy(SAMPLES / name, d)
    out = tmp_path / "out"
    b = CliRunner().invoke(app, ["batch", str(d), "-o", str(out), "--steps", "import,replay",
                                 "--controllers", "smc", "--workers", "1"])
    # no identify step: the replays stand on the nominal drive, so both files are listed as
    # not analysable and the batch exits 3 (`trackan.cli._common.EXIT_NOT_FROM_LOG`)
    assert b.exit_code == 3, b.output
    assert "2 not analysable" in b.output
    r = CliRunner().invoke(app, ["report", str(out), "--workers", "2", "--no-identify",
                                 "--controllers", "smc"])
    assert r.exit_code == 0, r.output
    assert "wrote 2 report(s)" in r.output and "(2 process(es))" in r.output
    reports = sorted((out / "files").glob("*/report.html"))
    assert len(reports) == 2
    for rep in reports:
        text = rep.read_text(encoding="utf-8")
        assert "How the run went" in text and "nominal TR400" in text
    index = (out / "index.html").read_text(encoding="utf-8")
    assert all(p.parent.name in index for p in reports)
    bad = CliRunner().invoke(app, ["report", str(out), "--workers", "0"])
    assert bad.exit_code == 2 and "--workers" in bad.output
    # a file that fails in a worker is one error line naming it, not a broken pool
    (reports[0].parent / "run.parquet").write_bytes(b"not parquet")
    broken = CliRunner().invoke(app, ["report", str(out), "--workers", "2", "--no-identify",
                                      "--controllers", "smc"])
    assert broken.exit_code == 2, broken.output
    assert "run.parquet" in broken.output and "not a readable Parquet" in broken.output
