"""Batch reprocessing on a real distributed.LocalCluster (worker processes)."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from trackan.batch.campaign import discover, run_batch
from trackan.cli import app

SAMPLES = Path(__file__).resolve().parents[1] / "data_samples"
pytestmark = pytest.mark.slow


@pytest.fixture
def dataset(tmp_path: Path) -> Path:
    d = tmp_path / "season" / "day1"
    d.mkdir(parents=True)
    shutil.copy(SAMPLES / "field_L_dry_sand_aitsm.parquet", d)
    shutil.copy(SAMPLES / "field_U_sandy_loam_aitsm.tlog", d)
    shutil.copytree(SAMPLES / "field_U_dry_sand_aitsm_ros2", d / "bag_ros2")
    (d / "corrupt.mcap").write_bytes(b"\x89MCAP0\r\n" + bytes(range(256)) * 4)
    (d / "empty.bag").write_bytes(b"")
    (d / "notes.txt").write_text("not a log")
    return tmp_path / "season"


def _failures(out: Path) -> dict[str, str]:
    with (out / "failures.csv").open(encoding="utf-8") as fh:
        return {r["file"]: r["error"] for r in csv.DictReader(fh)}


def test_discover_finds_logs_and_keeps_damaged_ones(dataset: Path) -> None:
    paths, problems = discover([dataset, dataset / "nothing-*.bag", dataset / "missing.tlog"])
    names = sorted(p.name for p in paths)
    assert names == ["bag_ros2", "corrupt.mcap", "empty.bag", "field_L_dry_sand_aitsm.parquet",
                     "field_U_sandy_loam_aitsm.tlog"]
    assert {why for _, why in problems} == {"the pattern matches no file",
                                            "no such file or folder"}


def test_batch_cli_good_and_bad_files_then_resume(dataset: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    r = CliRunner().invoke(app, ["batch", str(dataset), "-o", str(out), "--workers", "2"])
    assert r.exit_code == 1, r.output  # two files failed
    res = pd.read_parquet(out / "results.parquet")
    good = {Path(f).name for f in res["file"]}
    assert good == {"field_L_dry_sand_aitsm.parquet", "field_U_sandy_loam_aitsm.tlog",
                    "bag_ros2"}
    assert len(res) == 3 * 2 * 4  # file × side × controller (logged + 3)
    assert res["m"].notna().all() and set(res["identify_verdict"]) == {"ok"}
    fails = _failures(out)
    assert {Path(f).name for f in fails} == {"corrupt.mcap", "empty.bag"}
    assert all(Path(f).name in e for f, e in fails.items())  # the error names the file
    assert any("empty file" in e for e in fails.values())
    slots = list((out / "files").iterdir())
    assert all(s.resolve().parent == (out / "files").resolve() for s in slots)
    # a second run skips the three done files and retries the two failures
    r2 = CliRunner().invoke(app, ["batch", str(dataset), "-o", str(out), "--json"])
    assert r2.exit_code == 1
    doc = json.loads(r2.stdout)
    assert len(doc["skipped"]) == 3 and doc["processed"] == [] and len(doc["failed"]) == 2
    assert len(pd.read_parquet(out / "results.parquet")) == 24  # 3 files × 2 sides × (logged + 3)
    # a changed file is redone
    changed = dataset / "day1" / "field_L_dry_sand_aitsm.parquet"
    shutil.copy(SAMPLES / "field_L_sandy_loam_aitsm.parquet", changed)
    again = run_batch([dataset], out)
    assert again.processed == [str(changed.resolve())] and len(again.skipped) == 2


def test_batch_on_an_existing_scheduler_with_sweep(dataset: Path, tmp_path: Path) -> None:
    from distributed import LocalCluster

    logs = [dataset / "day1" / "field_L_dry_sand_aitsm.parquet"]
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                      dashboard_address=":0") as cluster:
        res = run_batch(logs, tmp_path / "o", steps=("identify", "replay", "sweep"),
                        scheduler=cluster.scheduler_address, sweep_n=64, force=True)
    assert res.ok
    swept = res.results[res.results["controller"] == "aitsm:swept"]
    assert len(swept) == 2 and (swept["rmse"] < 0.05).all()
    slot = next((tmp_path / "o" / "files").iterdir())
    assert (slot / "sweep.parquet").is_file() and (slot / "params.toml").is_file()


def test_bad_steps_are_refused(tmp_path: Path) -> None:
    r = CliRunner().invoke(app, ["batch", str(SAMPLES), "-o", str(tmp_path), "--steps",
                                 "import,plot"])
    assert r.exit_code == 2 and "unknown step(s) plot" in r.output
    assert not (tmp_path / "results.parquet").exists()
