"""Batch under faults: a worker killed mid-file, a step that raises, an interrupted batch.
Afterwards results.parquet holds every completed file, the failures are listed, and a re-run
finishes the rest."""

from __future__ import annotations

import csv
import shutil
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
from distributed.diagnostics.plugin import WorkerPlugin

from trackan.batch import run_batch

SAMPLES = Path(__file__).resolve().parents[2] / "data_samples"
pytestmark = pytest.mark.slow


class _Sabotage(WorkerPlugin):
    """A worker plugin (re-applied to every restarted worker): files named KILL make the
    worker process exit on the spot; files named RAISE make the step raise."""

    name = "trackan-sabotage"

    def setup(self, worker: Any) -> None:
        import os

        import trackan.batch as b

        real = b._process

        def sabotaged(path: str, slot: str, opts: Any) -> Any:
            if "KILL" in Path(path).name:
                os._exit(3)
            if "RAISE" in Path(path).name:
                raise RuntimeError("injected failure in the identify step")
            return real(path, slot, opts)

        b._process = sabotaged



@pytest.fixture
def logs(tmp_path: Path) -> list[Path]:
    d = tmp_path / "in"
    d.mkdir()
    names = ["a_field_L_dry_sand_aitsm.parquet", "b_KILL.parquet", "c_RAISE.parquet",
             "d_field_U_sandy_loam_aitsm.parquet"]
    srcs = ["field_L_dry_sand_aitsm.parquet", "field_L_sandy_loam_aitsm.parquet",
            "field_U_dry_sand_aitsm.parquet", "field_U_sandy_loam_aitsm.parquet"]
    for n, s in zip(names, srcs, strict=True):
        shutil.copy(SAMPLES / s, d / n)
    return sorted(d.iterdir())


def _failures(out: Path) -> dict[str, str]:
    with (out / "failures.csv").open(encoding="utf-8") as fh:
        return {Path(r["file"]).name: r["error"] for r in csv.DictReader(fh)}


def test_killed_worker_and_raising_step_then_rerun(logs: list[Path], tmp_path: Path) -> None:
    from distributed import Client, LocalCluster

    out = tmp_path / "out"
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=":0") as cluster:
        with Client(cluster) as client:  # the scheduler keeps the plugin for new workers
            client.register_plugin(_Sabotage())
        res = run_batch(logs, out, scheduler=cluster.scheduler_address)
    assert not res.ok
    done = {Path(f).name for f in pd.read_parquet(out / "results.parquet")["file"]}
    assert done == {"a_field_L_dry_sand_aitsm.parquet", "d_field_U_sandy_loam_aitsm.parquet"}
    fails = _failures(out)
    assert set(fails) == {"b_KILL.parquet", "c_RAISE.parquet"}
    killed = fails["b_KILL.parquet"]
    assert "KilledWorker" in killed and "also when run alone" in killed
    assert "injected failure" in fails["c_RAISE.parquet"]
    # a re-run without the sabotage finishes the two and skips the two done
    again = run_batch(logs, out, workers=2)
    assert again.ok and len(again.skipped) == 2 and len(again.processed) == 2
    assert len(pd.read_parquet(out / "results.parquet")) == 4 * 2 * 4  # file × side × (logged + 3)
    assert _failures(out) == {}


def test_interrupted_batch_keeps_what_finished(logs: list[Path], tmp_path: Path) -> None:
    out = tmp_path / "out"
    good = [p for p in logs if "KILL" not in p.name and "RAISE" not in p.name]
    seen: list[str] = []

    def interrupt(path: str, ok: bool, msg: str) -> None:
        seen.append(path)
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_batch(good, out, workers=1, on_done=interrupt)
    table = pd.read_parquet(out / "results.parquet")
    assert set(table["file"]) == set(seen) and len(seen) == 1  # written before the interrupt
    assert not list(out.glob(".*.tmp*"))  # atomic writes leave no temporaries
    rest = run_batch(good, out, workers=1)
    assert rest.ok and rest.skipped == seen and len(rest.processed) == 1
