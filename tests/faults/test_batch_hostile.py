"""A batch under hostile inputs: FIFOs, devices and sockets refused before anything opens them
(the batch ends, it never hangs), globs through symlink loops, inputs de-duplicated by real
path, one batch per output folder (a lock that names its holder, taken over when the holder
is dead), the tables throttled but complete on an interrupt, workers capped, and scheduler
addresses checked with a connection failure reported in seconds."""

from __future__ import annotations

import glob
import json
import os
import shutil
import socket
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import pandas as pd
import pytest

import trackan as ta
from trackan.batch import campaign as batch
from trackan.batch.campaign import LOCK_NAME, batch_lock, discover, parse_scheduler, run_batch

SAMPLES = Path(__file__).resolve().parents[2] / "data_samples"
#: A hostile input must end the CLI well within this [s] (its start-up included).
CLI_DEADLINE_S = 60


def _cli(*args: str, timeout: float = CLI_DEADLINE_S) -> subprocess.CompletedProcess[str]:
    """``trackan ARGS`` in its own process, killed (and the test failed) past ``timeout``."""
    return subprocess.run([sys.executable, "-m", "trackan", *args], capture_output=True,
                          text=True, timeout=timeout, check=False)


@pytest.fixture
def short_log(tmp_path: Path) -> Path:
    """3 s of the bench run: a real log that a worker replays in well under a second."""
    run = ta.FieldRun.read_parquet(SAMPLES / "bench_mixed_aitsm.parquet").window(0.0, 3.0)
    return run.to_parquet(tmp_path / "short.parquet")


# -- D5/D6: only regular files are read ---------------------------------------------------------


def test_fifos_devices_and_sockets_are_refused_up_front_and_never_hang(tmp_path: Path) -> None:
    fifo = tmp_path / "stuck.bag"
    os.mkfifo(fifo)
    bag = tmp_path / "bag_ros2"
    shutil.copytree(SAMPLES / "field_U_dry_sand_aitsm_ros2", bag)
    storage = next(p for p in bag.iterdir() if p.name != "metadata.yaml")
    storage.unlink()
    os.mkfifo(storage)  # a bag whose storage file is a FIFO
    sock_path = tmp_path / "s.mcap"
    sock = socket.socket(socket.AF_UNIX)
    sock.bind(str(sock_path))
    try:
        t0 = time.monotonic()
        r = _cli("batch", str(fifo), "/dev/zero", "/dev/urandom", str(bag), str(sock_path),
                 "-o", str(tmp_path / "out"))
        took = time.monotonic() - t0
    finally:
        sock.close()
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr and took < CLI_DEADLINE_S
    lines = {ln.split(": ")[1]: ln for ln in r.stderr.splitlines() if ln.startswith("failed:")}
    assert "named pipe (FIFO)" in lines[str(fifo)]
    assert "character device" in lines["/dev/zero"] and "character device" in lines[
        "/dev/urandom"]
    assert "socket" in lines[str(sock_path)]
    assert f"holds {storage.name}, which is a named pipe (FIFO)" in lines[str(bag)]
    fails = pd.read_csv(tmp_path / "out" / "failures.csv")
    assert len(fails) == 5 and stat.S_ISFIFO(fifo.lstat().st_mode)  # listed, left as it was


def test_a_fifo_named_as_a_log_inside_a_folder_is_listed_not_opened(tmp_path: Path) -> None:
    d = tmp_path / "day"
    d.mkdir()
    os.mkfifo(d / "run.tlog")
    os.mkfifo(d / "notes")  # not named as a log: passed over like any other non-log
    shutil.copy(SAMPLES / "field_L_dry_sand_aitsm.parquet", d)
    paths, problems = discover([d])
    assert [p.name for p in paths] == ["field_L_dry_sand_aitsm.parquet"]
    assert problems == [(str(d / "run.tlog"),
                         "is a named pipe (FIFO), not a regular file; not read")]


# -- D7: globs through symlink loops, inputs once by real path ---------------------------------


def test_globs_do_not_follow_symlinked_folders(tmp_path: Path) -> None:
    d = tmp_path / "d"
    (d / "sub").mkdir(parents=True)
    shutil.copy(SAMPLES / "field_L_dry_sand_aitsm.parquet", d / "sub" / "a.parquet")
    (d / "loop1").symlink_to(".")
    (d / "sub" / "loop2").symlink_to("..")
    t0 = time.monotonic()
    paths, problems = discover([f"{d}/**", f"{d}/**/*.parquet", f"{d}/*/a.parquet"])
    assert time.monotonic() - t0 < 5
    assert paths == [(d / "sub" / "a.parquet").resolve()] and problems == []


def test_inputs_are_taken_once_by_real_path(tmp_path: Path) -> None:
    a = tmp_path / "a.parquet"
    shutil.copy(SAMPLES / "field_L_dry_sand_aitsm.parquet", a)
    (tmp_path / "link.parquet").symlink_to(a)
    paths, _ = discover([a, tmp_path / "link.parquet", tmp_path, f"{tmp_path}/*.parquet",
                         tmp_path / "." / "a.parquet"])
    assert paths == [a.resolve()]


def test_glob_matches_the_standard_library_where_no_link_is_involved(tmp_path: Path) -> None:
    for rel in ("x/a.bag", "x/y/b.bag", "x/y/z/c.mcap", "x/.hid/d.bag", "x/y/.e.bag", "w.tlog"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_bytes(b"")
    for pat in ("**", "x/**", "x/**/*.bag", "**/*.mcap", "x/*/*.bag", "x/y/*", "*.tlog",
                "x/?/b.bag", "x/[xy]/*", "x/.*/*.bag", "x/nothing/*.bag"):
        ours = [str(p) for p in batch._glob(str(tmp_path / pat))]
        std = glob.glob(str(tmp_path / pat), recursive=True)  # noqa: PTH207
        assert sorted(p.rstrip("/") for p in ours) == sorted(p.rstrip("/") for p in std), pat
    assert batch._glob(str(tmp_path / "nothing" / "**")) == []  # glob.glob says "nothing/"


# -- D8: one batch per output folder ------------------------------------------------------------


def test_a_second_batch_into_one_folder_adds_to_the_campaign_table(tmp_path: Path) -> None:
    run = ta.FieldRun.read_parquet(SAMPLES / "bench_mixed_aitsm.parquet")
    logs = [run.window(3.0 * i, 3.0 * i + 3.0).to_parquet(tmp_path / f"w{i}.parquet")
            for i in range(3)]
    out = tmp_path / "out"
    first = run_batch(logs[:2], out, steps=("import", "replay"), workers=1)
    second = run_batch(logs[2:], out, steps=("import", "replay"), workers=1)
    assert first.ok and second.ok
    table = pd.read_parquet(out / "results.parquet")
    assert sorted(set(table["file"])) == sorted(str(p.resolve()) for p in logs)
    assert len(table) == len(first.results) + len(second.results)
    again = run_batch(logs[:1], out, steps=("import", "replay"), workers=1)  # a redo replaces
    assert again.skipped == [str(logs[0].resolve())]
    assert len(pd.read_parquet(out / "results.parquet")) == len(table)


def _write_lock(out: Path, pid: int, host: str | None = None, age_s: float = 5.0) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / LOCK_NAME).write_text(json.dumps({
        "pid": pid, "host": host or socket.gethostname(), "started": "2026-01-01T00:00:00",
        "started_epoch": time.time() - age_s, "token": "someone-else"}))


def test_a_held_lock_refuses_a_second_batch_naming_the_holder(tmp_path: Path,
                                                               short_log: Path) -> None:
    out = tmp_path / "out"
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        time.sleep(0.2)
        _write_lock(out, holder.pid, age_s=0.0)
        t0 = time.monotonic()
        with pytest.raises(ta.OutputError, match=rf"in use by another batch \(pid {holder.pid}"):
            run_batch([short_log], out, lock_wait=0.5)
        assert 0.5 <= time.monotonic() - t0 < 5
        assert not (out / "results.parquet").exists()  # refused before any work
        r = _cli("batch", str(short_log), "-o", str(out), "--lock-wait", "0")
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
        assert f"pid {holder.pid}" in r.stderr and LOCK_NAME in r.stderr
    finally:
        holder.kill()
        holder.wait()


def test_a_lock_on_another_host_is_never_taken_over(tmp_path: Path) -> None:
    _write_lock(tmp_path, 1, host="elsewhere.example")
    with pytest.raises(ta.OutputError, match=r"pid 1 on elsewhere\.example"), \
            batch_lock(tmp_path, wait=0.0):
        pass
    assert (tmp_path / LOCK_NAME).is_file()


def test_the_lock_of_a_dead_process_is_taken_over_with_a_note(tmp_path: Path) -> None:
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    _write_lock(tmp_path, gone.pid)
    notes: list[str] = []
    with batch_lock(tmp_path, wait=0.0, on_note=notes.append) as lock:
        mine = json.loads(lock.read_text())
        assert mine["pid"] == os.getpid() and mine["host"] == socket.gethostname()
    assert len(notes) == 1 and f"pid {gone.pid}" in notes[0] and "no longer running" in notes[0]
    assert not (tmp_path / LOCK_NAME).exists()  # released on leaving


def test_the_lock_is_released_on_an_error_and_held_by_one_at_a_time(tmp_path: Path) -> None:
    with pytest.raises(RuntimeError), batch_lock(tmp_path):
        raise RuntimeError("boom")
    assert not (tmp_path / LOCK_NAME).exists()
    inside, most, errors = [0], [0], []
    guard = threading.Lock()

    def hold() -> None:
        try:
            with batch_lock(tmp_path, wait=20.0):
                with guard:
                    inside[0] += 1
                    most[0] = max(most[0], inside[0])
                time.sleep(0.02)
                with guard:
                    inside[0] -= 1
        except Exception as err:  # collected and asserted below
            errors.append(err)

    threads = [threading.Thread(target=hold) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30)
    assert errors == [] and most[0] == 1


# -- D8 (tables), D20: throttled tables, complete on an interrupt; workers capped ---------------


def test_tables_are_throttled_but_complete_on_interrupt_and_workers_capped(
        tmp_path: Path, short_log: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    other = tmp_path / "short2.parquet"
    shutil.copy(short_log, other)
    out = tmp_path / "out"
    monkeypatch.setattr(batch, "FLUSH_EVERY_S", 3600.0)  # no rewrite between files
    seen: list[int] = []
    notes: list[str] = []

    def done(path: str, ok: bool, msg: str) -> None:
        seen.append(len(pd.read_parquet(out / "results.parquet")))
        if len(seen) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_batch([short_log, other], out, workers=8, on_done=done, on_note=notes.append)
    assert seen == [0, 0]  # throttled: not rewritten after each file...
    assert len(pd.read_parquet(out / "results.parquet")) == 2 * 2 * 4  # ...but on the interrupt
    cpus = len(os.sched_getaffinity(0))
    assert notes == [f"--workers 8 capped at {min(2, cpus)} (2 file(s) to do, {cpus} CPU(s))"]
    again = run_batch([short_log, other], out)
    assert sorted(again.skipped) == sorted(str(p.resolve()) for p in (short_log, other))


# -- D15: scheduler addresses ----------------------------------------------------------------------


@pytest.mark.parametrize(("text", "why"), [
    ("not a url", "no valid host"), ("tcp://127.0.0.1", "missing or bad port"),
    ("http://127.0.0.1:8786", "scheme 'http'"), ("tcp://127.0.0.1:99999", "out of range"),
    ("tcp://:8786", "no valid host"), ("tcp://h:8786/path", "no valid host"),
    ("tcp://h:0", "missing or bad port")])
def test_bad_scheduler_addresses_are_refused_before_use(text: str, why: str) -> None:
    with pytest.raises(ta.ConfigError, match=why):
        parse_scheduler(text)


def test_good_scheduler_addresses_are_normalised() -> None:
    assert parse_scheduler("127.0.0.1:8786") == "tcp://127.0.0.1:8786"
    assert parse_scheduler(" tls://sched.lan:8786 ") == "tls://sched.lan:8786"
    assert parse_scheduler("tcp://[::1]:8786") == "tcp://[::1]:8786"


def test_an_unreachable_scheduler_is_one_line_within_seconds(tmp_path: Path,
                                                              short_log: Path) -> None:
    t0 = time.monotonic()
    with pytest.raises(ta.ConfigError, match="cannot connect within 1 s"):
        run_batch([short_log], tmp_path / "o1", scheduler="tcp://127.0.0.1:1",
                  connect_timeout=1.0)
    assert time.monotonic() - t0 < 10
    assert not (tmp_path / "o1" / LOCK_NAME).exists()
    t0 = time.monotonic()
    r = _cli("batch", str(short_log), "-o", str(tmp_path / "o2"), "--scheduler",
             "tcp://127.0.0.1:1")
    assert r.returncode == 2 and time.monotonic() - t0 < 30
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(
        "trackan: error: --scheduler tcp://127.0.0.1:1: cannot connect within 5 s"), lines
    r = _cli("batch", str(short_log), "-o", str(tmp_path / "o3"), "--scheduler", "not a url")
    assert r.returncode == 2 and "Traceback" not in r.stderr and "no valid host" in r.stderr
