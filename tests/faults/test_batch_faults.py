"""Batch under faults: a worker killed mid-file, a step that raises, an interrupted batch.
Afterwards results.parquet holds every completed file, the failures are listed, and a re-run
finishes the rest."""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
from distributed.diagnostics.plugin import WorkerPlugin

from trackan.batch.campaign import run_batch

REPO = Path(__file__).resolve().parents[2]
SAMPLES = REPO / "data_samples"
pytestmark = pytest.mark.slow


class _Sabotage(WorkerPlugin):
    """A worker plugin (re-applied to every restarted worker): files named KILL make the
    worker process exit on the spot; files named RAISE make the step raise."""

    name = "trackan-sabotage"

    def setup(self, worker: Any) -> None:
        import os

        import trackan.batch.campaign as b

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


#: Bound [s] of the killed-worker batch (and its re-run), in a process of its own: idle it takes
#: about 90 s, on a loaded 2-core machine a few minutes (each death restarts a worker, which
#: imports trackan again); past this its process group is killed and this test alone fails.
KILLED_BATCH_S = 900


def _killed_worker_batch(inp: str, out: str, which: str) -> None:
    """A batch of `test_killed_worker_and_raising_step_then_rerun` in a process of its own
    (`python -c`): ``first``, the sabotaged batch; ``again``, the re-run without the
    sabotage. Prints what it returned as one JSON line."""
    import json
    import sys

    from distributed import Client, LocalCluster

    logs = sorted(Path(inp).iterdir())
    if which == "first":
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                          dashboard_address=":0") as cluster:
            with Client(cluster) as client:  # the scheduler keeps the plugin for new workers
                client.register_plugin(_Sabotage())
            res = run_batch(logs, out, scheduler=cluster.scheduler_address)
    else:
        res = run_batch(logs, out, workers=2)
    sys.stdout.write(json.dumps({"ok": res.ok, "failures": res.failures,
                                 "skipped": res.skipped, "processed": res.processed}) + "\n")


def _run_bounded(code: str, *args: str, timeout: float) -> subprocess.CompletedProcess[str]:
    """``python -c code args`` from the repository's root, in a session of its own (the Dask
    cluster's processes with it), all killed and the test failed past ``timeout`` seconds."""
    proc = subprocess.Popen([sys.executable, "-c", code, *args], cwd=REPO, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)
    try:
        stdout, stderr = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        stdout, stderr = proc.communicate()
        pytest.fail(f"the batch did not end within {timeout:g} s (killed); its stderr ends:\n"
                    f"{stderr[-4000:]}")
    finally:  # pytest-timeout's signal, or any other way out: no process is left behind
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr)


@pytest.mark.timeout(2 * KILLED_BATCH_S + 60)
def test_killed_worker_and_raising_step_then_rerun(logs: list[Path], tmp_path: Path) -> None:
    out = tmp_path / "out"
    code = ("import sys; from tests.faults.test_batch_faults import _killed_worker_batch as run; "
            "run(*sys.argv[1:])")
    r = _run_bounded(code, str(logs[0].parent), str(out), "first", timeout=KILLED_BATCH_S)
    assert r.returncode == 0, r.stderr[-4000:]
    first = json.loads(r.stdout.strip().splitlines()[-1])
    assert not first["ok"]
    done = {Path(f).name for f in pd.read_parquet(out / "results.parquet")["file"]}
    assert done == {"a_field_L_dry_sand_aitsm.parquet", "d_field_U_sandy_loam_aitsm.parquet"}
    fails = _failures(out)
    assert set(fails) == {"b_KILL.parquet", "c_RAISE.parquet"}
    assert {Path(f).name for f, _ in first["failures"]} == set(fails)
    killed = fails["b_KILL.parquet"]
    assert "KilledWorker" in killed and "also when run alone" in killed
    assert "injected failure" in fails["c_RAISE.parquet"]
    # a re-run without the sabotage finishes the two and skips the two done
    r = _run_bounded(code, str(logs[0].parent), str(out), "again", timeout=KILLED_BATCH_S)
    assert r.returncode == 0, r.stderr[-4000:]
    again = json.loads(r.stdout.strip().splitlines()[-1])
    assert again["ok"] and len(again["skipped"]) == 2 and len(again["processed"]) == 2
    assert len(pd.read_parquet(out / "results.parquet")) == 4 * 2 * 4  # file × side × (logged + 3)
    assert _failures(out) == {}


#: Bound [s] of the interrupted batch and its re-run: each starts a cluster whose worker
#: analyses one field sample (coupled plant, intervals). Warm, the whole test takes 30 s; with
#: the worker compiling the kernels (a fresh install) one batch took 134 s on a 2-core machine,
#: and on a busy one two did not fit the faults' default 180 s
INTERRUPTED_BATCH_S = 600


@pytest.mark.timeout(INTERRUPTED_BATCH_S)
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


class _Scheduler:
    """What `_Watch` asks of a client: the tasks each worker runs (`Client.processing`)."""

    def __init__(self) -> None:
        self.workers: dict[str, list[str]] = {}

    def processing(self) -> dict[str, list[str]]:
        return self.workers


def test_a_task_lost_with_its_workers_is_named_once_nothing_runs(
        monkeypatch: pytest.MonkeyPatch) -> None:
    import time

    from trackan.batch import campaign

    monkeypatch.setattr(campaign, "STALL_MIN_S", 0.3)
    monkeypatch.setattr(campaign, "STALL_PER_FILE", 0.1)
    sched = _Scheduler()
    sched.workers = {"w1": ["a"], "w2": ["b"]}
    watch = campaign._Watch(sched)
    assert watch.lost(["a", "b"]) is None
    time.sleep(0.4)
    assert watch.lost(["a", "b"]) is None  # running: never lost, however long it takes
    sched.workers = {"w1": ["a"]}  # w2 died with b, which waits for w1
    assert watch.lost(["a", "b"]) is None
    time.sleep(0.4)
    assert watch.lost(["a", "b"]) is None  # a still runs: b is queued behind it
    watch.ended("a")
    sched.workers = {}  # and w1 died too, none came back
    assert watch.lost(["b"]) is None  # a change: the clock starts again
    time.sleep(0.4)
    why = watch.lost(["b"])
    assert why is not None and "no worker left" in why
    sched.workers = {"w3": []}  # a worker that runs nothing of the batch for that long
    assert watch.lost(["b"]) is None
    time.sleep(0.4)
    why = watch.lost(["b"])
    assert why is not None and "no worker ran it" in why
    watch.ended("x")
    watch.longest = 10.0  # the deadline grows with the work: the longest file so far
    assert watch.stall_s == pytest.approx(1.0) and watch.lost(["b"]) is None


@pytest.mark.timeout(INTERRUPTED_BATCH_S)
def test_a_forced_redo_that_fails_keeps_the_rows_done_before(tmp_path: Path) -> None:
    """``force=True`` redoes a file done before; while it runs, and when the redo fails (a full
    disk, a step that raises), the campaign's table keeps the rows done before: a failed redo
    never leaves results.parquet emptier than it was."""
    from distributed import Client, LocalCluster

    d = tmp_path / "in"
    d.mkdir()
    log = d / "a_RAISE.parquet"
    shutil.copy(SAMPLES / "bench_mixed_aitsm.parquet", log)
    out = tmp_path / "out"
    first = run_batch([log], out, workers=1)  # no sabotage yet: done
    assert first.ok and len(first.results) == 2 * 4
    before = pd.read_parquet(out / "results.parquet")
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                      dashboard_address=":0") as cluster:
        with Client(cluster) as client:
            client.register_plugin(_Sabotage())
        redo = run_batch([log], out, scheduler=cluster.scheduler_address, force=True)
    assert not redo.ok and "injected failure" in _failures(out)["a_RAISE.parquet"]
    after = pd.read_parquet(out / "results.parquet")
    pd.testing.assert_frame_equal(after, before)
    assert len(redo.results) == len(before)
