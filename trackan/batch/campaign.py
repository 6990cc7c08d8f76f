"""Batch reprocessing of field datasets on Dask: one task per log, resumable, never stopped by a
bad file.

`run_batch(inputs, out, steps=..., scheduler=None, workers=2, ...)`:

* ``inputs``: files, folders (searched recursively for every format trackan reads; a ROS2 bag
  folder is one input) or glob patterns.
* Each log goes through the chosen ``steps`` (``import``, ``identify``, ``replay``, ``sweep``,
  ``report``) as one task on a `distributed.Client`: a `distributed.LocalCluster` of worker
  *processes* made on the spot, or the cluster at ``scheduler`` (``tcp://HOST:PORT``), which
  runs the same code.
* Outputs under ``out``:
  - ``results.parquet``: one row per file × side × controller with the identified m, n and the
    replay metrics (the log's own as controller ``logged``, and the swept best, controller
    ``<name>:swept``), for every file finished into ``out``: a later batch into the same folder
    adds its files to the earlier ones' rows (their ``done.json``) instead of replacing them;
    the column ``not_from_log`` says what a file's results rest on that its log does not
    determine (a nominal plant, an identification not possible): such a file is listed as
    *not analysable* (`BatchResult.not_analysable`) and its replayed rows' verdicts are marked
    (`trackan.analysis.analyse.mark_verdicts`), never ``ok``;
  - ``failures.csv``: ``file,error`` for every file that failed, with the error;
  - ``files/<name>-<hash>/``: per file, ``run.parquet``, ``params.toml``, ``sweep.parquet``,
    ``report.html`` and ``done.json``; with the report step, ``index.html`` links the reports
    above the campaign table. Folder names are sanitised and salted with a hash of the input
    path, so no input name can escape ``out``.
  Both tables are written atomically (temporary file, then rename) at most every
  `FLUSH_EVERY_S` seconds while files complete, at the end, and on an interrupt; each file's
  ``done.json`` holds its rows as soon as it is done, so an interrupted (even killed) batch
  keeps everything finished so far, and a re-run picks it up.
* Never a hang on a dead worker: a file whose worker process dies is run again (by
  ``distributed``, then once alone), and fails as ``KilledWorker`` if it kills its worker each
  time; a task lost with its worker (no worker left, or never handed out again: `_Watch`)
  fails its file after `STALL_MIN_S` (or 3 × the longest file) without any change on the
  cluster, and the batch goes on with the others.
* Resumable: a file whose content hash and options match its ``done.json`` is skipped on the
  next run and its rows reused; ``force=True`` redoes it. Failed files are always retried.
* Hostile inputs: only regular files (and ROS2 bag folders of regular files) are read; a FIFO,
  device or socket is refused before anything opens it, and listed with what it is. Globs do
  not descend into symlinked folders, and every input is taken once, by its real path.
* One batch at a time per ``out``: ``out/.trackan-batch.lock`` (made with ``O_EXCL``) names
  the holder's pid, host and start; a second batch waits up to ``lock_wait`` seconds, then
  refuses with a line naming the holder. The lock of a local process that has died is taken
  over, with a note.
* ``workers`` is capped at the number of files to do and of CPUs; ``scheduler`` is parsed
  before use, and a scheduler that cannot be reached within ``connect_timeout`` seconds is one
  `ConfigError`.
"""

from __future__ import annotations

import csv
import fnmatch
import hashlib
import json
import os
import re
import socket
import stat
import time
import uuid
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, cast

import pandas as pd

from trackan._atomic import atomic_write
from trackan._progress import stage
from trackan._toml import file_kind
from trackan.analysis.files import BatchLayout, Slot
from trackan.errors import ConfigError, OutputError

__all__ = ["LOCK_NAME", "STEPS", "BatchResult", "batch_lock", "discover", "not_analysable_of",
           "not_analysable_reason", "parse_scheduler", "run_batch"]

STEPS = ("import", "identify", "replay", "sweep", "report")
#: Suffixes that mark a file in a searched folder as meant to be a log even when its content is
#: not recognised (empty, truncated): it is kept, and fails in its task with the reason.
LOG_SUFFIXES = {".bag", ".mcap", ".tlog", ".bin", ".parquet", ".db3", ".mav", ".log"}
_SKIP_DIRS = {".git", "__pycache__", ".ipynb_checkpoints"}
#: The lock file of a batch output folder.
LOCK_NAME = ".trackan-batch.lock"
#: Seconds between two rewrites of results.parquet and failures.csv while files complete.
FLUSH_EVERY_S = 2.0
#: URL schemes of `distributed` that reach a scheduler over the network.
SCHEDULER_SCHEMES = ("tcp", "tls", "ws", "wss")
_GLOB_MAGIC = re.compile(r"[*?[]")


@dataclass
class BatchResult:
    """What a batch did: the results table, the failures, the skipped (already done) files."""

    results: pd.DataFrame
    failures: list[tuple[str, str]]
    skipped: list[str] = field(default_factory=list)
    processed: list[str] = field(default_factory=list)
    out: Path = Path()

    workers: int = 0
    notes: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.failures

    @property
    def not_analysable(self) -> list[tuple[str, str]]:
        """(file, why) of the files analysed but not as asked: their results rest on what the
        log does not determine (a nominal plant, no identification: the rows' column
        ``not_from_log``, `not_analysable_reason`). Their rows are in the table, marked."""
        return not_analysable_of(self.results)


def not_analysable_reason(rows: Sequence[Mapping[Any, Any]]) -> str | None:
    """Why one file's rows are not an analysis as asked (their ``not_from_log``), or None."""
    return next((str(r["not_from_log"]) for r in rows if r.get("not_from_log")), None)


def not_analysable_of(results: pd.DataFrame) -> list[tuple[str, str]]:
    """(file, why) for every file of a results table whose rows carry ``not_from_log``."""
    if results.empty or "not_from_log" not in results.columns:
        return []
    out = []
    for f, grp in results.groupby("file", sort=True):
        why = not_analysable_reason(grp.to_dict("records"))
        if why is not None:
            out.append((str(f), why))
    return out


def _not_regular(path: Path) -> str | None:
    """Why ``path`` is not read (a FIFO, a device, a socket), from its ``stat`` alone; None
    for a regular file or a folder. Nothing is opened."""
    try:
        mode = path.stat().st_mode
    except OSError as err:
        return f"cannot be read ({err.strerror or err})"
    if stat.S_ISREG(mode) or stat.S_ISDIR(mode):
        return None
    return f"is {file_kind(mode)}, not a regular file; not read"


def _linked_folder(path: Path) -> bool:
    return path.is_symlink() and path.is_dir()


def _glob(pattern: str) -> list[Path]:
    """Expand a glob pattern like `glob.glob(recursive=True)`, except that a wildcard never
    matches a symlinked folder and ``**`` never descends into one (so ``ln -s . loop`` cannot
    make it endless); a folder named without wildcards is followed. Names starting with a dot
    match only a pattern part that starts with one."""
    pat = Path(pattern)
    parts = pat.parts
    current = [Path(parts[0])] if pat.is_absolute() else [Path()]
    parts = parts[1:] if pat.is_absolute() else parts
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        nxt: list[Path] = []
        if part == "**":
            for c in current:
                nxt += _below(c, dirs_only=not last)
        elif not _GLOB_MAGIC.search(part):
            nxt = [c / part for c in current
                   if (os.path.lexists(c / part) if last else (c / part).is_dir())]
        else:
            for c in current:
                try:
                    names = sorted(e.name for e in os.scandir(c))
                except OSError:
                    continue
                for name in names:
                    if name.startswith(".") and not part.startswith("."):
                        continue
                    hit = c / name
                    if fnmatch.fnmatchcase(name, part) and not _linked_folder(hit) and (
                            last or hit.is_dir()):
                        nxt.append(hit)
        current = list(dict.fromkeys(nxt))
    return current


def _below(folder: Path, *, dirs_only: bool) -> list[Path]:
    """``folder`` and everything below it (folders only, or everything), in name order,
    without following symlinked folders or hidden names (``**`` of a glob)."""
    if not folder.is_dir():
        return []
    out = [folder]
    for top, dirs, files in os.walk(folder):  # os.walk enters no symlinked folder
        base = Path(top)
        dirs[:] = sorted(d for d in dirs if not d.startswith(".")
                         and not _linked_folder(base / d))
        names = dirs if dirs_only else sorted([*dirs, *(f for f in files
                                                        if not f.startswith("."))])
        out += [base / n for n in names]
    return out


def discover(inputs: Iterable[str | Path]) -> tuple[list[Path], list[tuple[str, str]]]:
    """Expand inputs into log paths. Files named explicitly are always kept (a bad one fails
    in its task, with its error); inside folders a file is kept when `sniff_format` recognises
    it or its suffix is one of `LOG_SUFFIXES` (so an empty or damaged log is listed as failed,
    not passed over).
    Returns (paths, [(input, problem)] for inputs that match nothing)."""
    from trackan.errors import LogReadError  # lazy: with the readers, when inputs are searched
    from trackan.io import sniff_format  # lazy: the readers load only when inputs are searched

    found: list[Path] = []
    problems: list[tuple[str, str]] = []
    walked: set[tuple[int, int]] = set()

    def children(folder: Path) -> Iterator[os.DirEntry[str]]:
        try:
            st = folder.stat()
            if (st.st_dev, st.st_ino) in walked:  # the same folder reached twice
                return iter(())
            walked.add((st.st_dev, st.st_ino))
            with os.scandir(folder) as it:
                return iter(sorted(it, key=lambda e: e.name))
        except OSError as err:
            problems.append((str(folder), f"cannot be listed ({err.strerror or err})"))
            return iter(())

    def walk(folder: Path) -> None:
        """Depth first in name order, never into a symlinked folder (no recursion, so no
        depth limit)."""
        if (folder / "metadata.yaml").is_file():
            found.append(folder)
            return
        stack = [children(folder)]
        while stack:
            child = next(stack[-1], None)
            if child is None:
                stack.pop()
                continue
            if child.name in _SKIP_DIRS or child.is_symlink():
                continue
            path = Path(child.path)
            if child.is_dir(follow_symlinks=False):
                if (path / "metadata.yaml").is_file():
                    found.append(path)
                else:
                    stack.append(children(path))
            elif child.is_file(follow_symlinks=False):
                if path.suffix.lower() not in LOG_SUFFIXES:
                    try:
                        sniff_format(path)
                    except LogReadError:
                        continue  # not a log (README, CSV, ...)
                found.append(path)
            elif path.suffix.lower() in LOG_SUFFIXES:  # a FIFO, device or socket named as a log
                problems.append((str(path), _not_regular(path) or "not a regular file"))

    def take(p: Path) -> None:
        why = _not_regular(p)
        if why is not None:
            problems.append((str(p), why))
        elif p.is_dir():
            walk(p)
        else:
            found.append(p)

    for item in inputs:
        text = str(item)
        p = Path(text)
        if p.exists():
            take(p)
        elif _GLOB_MAGIC.search(text):
            hits = _glob(text)
            if not hits:
                problems.append((text, "the pattern matches no file"))
            for hp in hits:
                take(hp)
        else:
            problems.append((text, "no such file or folder"))
    unique = list(dict.fromkeys(x.resolve() for x in found))
    return unique, list(dict(problems).items())


class _RefusedError(Exception):
    """A file that is not read (not a regular file); the message says what it is."""


def _open_regular(path: Path) -> int:
    """A read descriptor of ``path``, only when it is a regular file (opened without blocking,
    so a FIFO swapped in since the listing cannot stall the batch)."""
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        raise _RefusedError(f"is {file_kind(mode)}, not a regular file; not read")
    return fd


def _bag_files(folder: Path) -> list[Path]:
    """The files of a bag folder, in name order, each checked to be regular (`_RefusedError`
    naming the first that is not); symlinked subfolders are not entered."""
    files: list[Path] = []
    for top, dirs, names in os.walk(folder):
        dirs.sort()
        for n in sorted(names):
            f = Path(top) / n
            why = _not_regular(f)
            if why is not None:
                raise _RefusedError(f"holds {f.relative_to(folder)}, which {why}")
            files.append(f)
    return files


def _content_hash(path: Path) -> str:
    h = hashlib.sha256()
    files = _bag_files(path) if path.is_dir() else [path]
    for f in files:
        h.update(str(f.relative_to(path) if path.is_dir() else f.name).encode())
        with os.fdopen(_open_regular(f), "rb") as fh:
            while block := fh.read(1 << 20):
                h.update(block)
    return h.hexdigest()


def parse_scheduler(text: str) -> str:
    """A ``--scheduler`` address checked before use: ``SCHEME://HOST:PORT`` (or ``HOST:PORT``,
    taken as tcp) with a scheme of `SCHEDULER_SCHEMES`, a host and a port in 1–65535.
    Returns the normalised address; a `ConfigError` says what is wrong."""
    from urllib.parse import urlsplit  # lazy: only a --scheduler address needs it

    raw = text.strip()
    addr = raw if "://" in raw else f"tcp://{raw}"
    hint = "expected SCHEME://HOST:PORT, e.g. tcp://127.0.0.1:8786"
    try:
        u = urlsplit(addr)
        port = u.port
    except ValueError as err:
        raise ConfigError(f"--scheduler {text!r}: {err}; {hint}") from None
    if u.scheme not in SCHEDULER_SCHEMES:
        raise ConfigError(f"--scheduler {text!r}: scheme {u.scheme!r} is not one of "
                          f"{', '.join(SCHEDULER_SCHEMES)}; {hint}")
    host = u.hostname
    if not host or any(ch.isspace() for ch in host) or u.path not in ("", "/") or u.query \
            or u.username is not None:
        raise ConfigError(f"--scheduler {text!r}: no valid host; {hint}")
    if port is None or not 0 < port < 65536:
        raise ConfigError(f"--scheduler {text!r}: missing or bad port; {hint}")
    return f"{u.scheme}://[{host}]:{port}" if ":" in host else f"{u.scheme}://{host}:{port}"


# -- the output folder's lock ---------------------------------------------------------------------


def _read_lock(lock: Path) -> dict[str, Any] | None:
    """The holder record of a lock file; None while it is being written (or unreadable)."""
    try:
        fd = os.open(lock, os.O_RDONLY | os.O_NONBLOCK)
        with os.fdopen(fd, "rb") as fh:
            rec = json.loads(fh.read(4096).decode("utf-8"))
    except (OSError, ValueError):
        return None
    return rec if isinstance(rec, dict) else None


def _proc_start(pid: int) -> float | None:
    """Start of process ``pid`` [s since the epoch], from /proc (Linux); None elsewhere."""
    try:
        stat_line = Path(f"/proc/{pid}/stat").read_text(encoding="ascii", errors="replace")
        ticks = int(stat_line.rsplit(")", 1)[1].split()[19])
        btime = next(int(x.split()[1]) for x in
                     Path("/proc/stat").read_text(encoding="ascii").splitlines()
                     if x.startswith("btime "))
        return btime + ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError, StopIteration):
        return None


def _holder_alive(rec: Mapping[str, Any]) -> bool | None:
    """Is the holder of a lock alive? None when it cannot be told (another host)."""
    if rec.get("host") != socket.gethostname():
        return None
    pid = rec.get("pid")
    if not isinstance(pid, int) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # exists, another user's
        return True
    start = _proc_start(pid)
    since = rec.get("started_epoch")
    # a pid taken by a process that started after the lock was made is not the holder
    return not (start is not None and isinstance(since, int | float) and start > since + 2.0)


def _holder_text(rec: Mapping[str, Any] | None) -> str:
    if rec is None:
        return "another batch (its lock is being written)"
    return (f"another batch (pid {rec.get('pid')} on {rec.get('host')}, since "
            f"{rec.get('started')})")


@contextmanager
def batch_lock(out: Path, *, wait: float = 10.0, on_note: Callable[[str], None] | None = None
               ) -> Iterator[Path]:
    """Hold ``out``'s batch lock (module docstring) for the ``with`` block. A live holder is
    waited for up to ``wait`` seconds, then `OutputError` names it; the lock of a dead local
    process (or one left half-written for a minute) is taken over, with ``on_note``."""
    lock = out / LOCK_NAME
    guard = out / (LOCK_NAME + ".takeover")
    token = uuid.uuid4().hex
    deadline = time.monotonic() + wait
    while True:
        try:
            fd = os.open(lock, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            rec = _read_lock(lock)
            alive = _holder_alive(rec) if rec is not None else None
            if rec is None:
                try:
                    alive = None if time.time() - lock.stat().st_mtime < 60 else False
                except FileNotFoundError:
                    continue
            if alive is False and _take_over(lock, guard, rec):
                if on_note is not None:
                    on_note(f"{out}: took over the lock of {_holder_text(rec)}, which is no "
                            "longer running")
                continue
            if time.monotonic() >= deadline:
                raise OutputError(f"{out}: in use by {_holder_text(rec)}; wait for it to "
                                  f"finish, or remove {lock} if it is gone") from None
            time.sleep(0.2)
            continue
        except OSError as err:
            raise OutputError(f"{out}: cannot create the batch lock "
                              f"({err.strerror or err})") from err
        rec_new = {"pid": os.getpid(), "host": socket.gethostname(),
                   "started": datetime.now(UTC).isoformat(timespec="seconds"),
                   "started_epoch": time.time(), "token": token}
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(rec_new, fh)
        break
    try:
        yield lock
    finally:
        held = _read_lock(lock)
        if held is not None and held.get("token") == token:
            lock.unlink(missing_ok=True)


def _take_over(lock: Path, guard: Path, seen: Mapping[str, Any] | None) -> bool:
    """Remove a stale lock, unless another process is at it or the lock changed since it was
    judged stale (a guard file made with ``O_EXCL`` lets one process do it)."""
    try:
        os.close(os.open(guard, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644))
    except FileExistsError:
        try:
            if time.time() - guard.stat().st_mtime > 30:  # a taker that died at it
                guard.unlink(missing_ok=True)
        except FileNotFoundError:
            pass
        return False
    try:
        if _read_lock(lock) == seen:
            lock.unlink(missing_ok=True)
            return True
        return False
    finally:
        guard.unlink(missing_ok=True)


def _check_out_folder(out: Path) -> None:
    """``out`` is (or can be made) a writable folder; else one `OutputError`."""
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out}: exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputError(f"{out}: cannot make the output folder ({err.strerror or err})"
                          ) from err
    if not os.access(out, os.W_OK | os.X_OK):
        raise OutputError(f"{out}: the output folder is not writable")


def _cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def process_file(path: str, slot: str, opts: Mapping[str, Any]
                 ) -> list[dict[str, Any]] | dict[str, str]:
    """One log through the steps (runs on a Dask worker). Returns the result rows, or
    ``{"error": message}`` for a file trackan refuses with a named error (bad input); anything
    else raises, and the client records it."""
    from trackan.errors import TrackanError  # lazy: imported on the worker, with the task

    try:
        return _process(path, slot, opts)
    except TrackanError as err:
        return {"error": f"{type(err).__name__}: {err}"}


def _process(path: str, slot: str, opts: Mapping[str, Any]) -> list[dict[str, Any]]:
    import math  # lazy: with the analysis below

    from trackan.analysis.analyse import SweepRequest, analyse  # lazy: loads on the worker
    from trackan.analysis.files import Slot, params_toml  # lazy: loads on the worker

    p, sl = Path(path), Slot(Path(slot))
    sl.folder.mkdir(parents=True, exist_ok=True)
    steps = opts["steps"]
    sweep = None
    if "sweep" in steps:
        sweep = SweepRequest(opts["sweep_controller"], opts["sweep_space"],
                             method=opts.get("sweep_method", "lhs"), n=opts.get("sweep_n", 256))
    an = analyse(p, preset=opts.get("preset"), signal_map=opts.get("signal_map"),
                 vehicle=opts.get("vehicle"), identify="identify" in steps,
                 load_model=opts.get("load_model", "auto"),
                 controllers=tuple(opts.get("controllers", ("aitsm", "smc", "pid")))
                 if "replay" in steps else (), sweep=sweep)
    run = an.run
    if "import" in steps:
        run.to_parquet(sl.run)
    rep = run.meta.import_report
    base: dict[str, Any] = {"file": str(p), "format": run.meta.format,
                            "duration_s": run.duration, "plant_source": an.plant_source,
                            "plant_model": an.plant_model,
                            "import_warnings": len(rep.warnings) if rep is not None else 0}
    fits: dict[str, Any] = {}
    if an.fit is not None:
        atomic_write(sl.params, lambda t: t.write_text(params_toml(an.fit), encoding="utf-8"))
        fits = an.fit.sides
    # a log that cannot be identified (no voltage, say) is still processed: what could not
    # be done is in each row's notes, and the CLI's line for the file
    base["notes"] = "; ".join(an.notes)
    # what the results rest on that the log does not determine: the file is "not analysable"
    why = list(an.not_from_log)
    if not why and "identify" in steps and an.identify_error is not None:
        why = [f"identification not possible: {an.identify_error}"]
    base["not_from_log"] = "; ".join(why)
    rows: list[dict[str, Any]] = []

    def row(side: str, controller: str, metrics: Mapping[str, Any]) -> dict[str, Any]:
        f = fits.get(side)
        r = dict(base, side=side, controller=controller,
                 gains_source="swept" if controller.endswith(":swept")
                 else an.gains_source.get(controller, "the log's own"),
                 m=f.m if f is not None else math.nan, n=f.n if f is not None else math.nan,
                 identify_verdict=f.verdict if f is not None else None)
        r.update({k: (v.item() if hasattr(v, "item") else v) for k, v in metrics.items()})
        return r

    if an.result is not None:
        for key, met in an.result.metrics.iterrows():
            ctl_side = cast(tuple[str, str], key)
            rows.append(row(ctl_side[1], ctl_side[0], {str(k): v for k, v in met.items()}))
    if an.sweep is not None:
        an.sweep.to_parquet(sl.sweep)
        if an.sweep.best is not None:
            for side, sm in an.sweep.metrics_of(an.sweep.best).items():
                rows.append(row(side, f"{opts['sweep_controller']}:swept", sm))
    if "report" in steps:
        from trackan.batch.reports import build_report  # lazy: only with the report step

        build_report(an, sl.report)
    if not rows:  # import/identify only: one row per side with what is known
        for s in ("left", "right"):
            rows.append(row(s, "", {}))
    return rows


#: A small default space for ``--steps ...,sweep`` (corrected AITSM around the bench gains).
DEFAULT_SWEEP_SPACE: dict[str, Any] = {
    "k1": {"min": 0.1, "max": 5.0, "scale": "log"},
    "k2": {"min": 0.3, "max": 10.0, "scale": "log"},
    "lambda0": {"min": 0.5, "max": 20.0, "scale": "log"},
    "eta2": {"min": 1.0, "max": 100.0, "scale": "log"},
}


def run_batch(
    inputs: Sequence[str | Path],
    out: str | Path,
    *,
    steps: Sequence[str] = ("import", "identify", "replay"),
    scheduler: str | None = None,
    workers: int = 2,
    preset: str | None = None,
    signal_map: str | Path | None = None,
    vehicle: str | Path | None = None,
    controllers: Sequence[str] = ("aitsm", "smc", "pid"),
    load_model: str = "auto",
    sweep_space: Mapping[str, Any] | None = None,
    sweep_controller: str = "aitsm",
    sweep_n: int = 256,
    force: bool = False,
    on_done: Any = None,
    on_note: Callable[[str], None] | None = None,
    lock_wait: float = 10.0,
    connect_timeout: float = 5.0,
) -> BatchResult:
    """Process every log of ``inputs`` on Dask (module docstring); returns a `BatchResult`.
    ``on_done(path, ok, message)`` is called as each file finishes (the CLI prints there);
    ``on_note(text)`` with what the batch decided on its own (a lock taken over, workers
    capped); the notes are also in the result."""
    bad = [s for s in steps if s not in STEPS]
    if bad or not steps:
        raise ConfigError(f"unknown step(s) {', '.join(bad) or '(none given)'}; choose from "
                          f"{', '.join(STEPS)}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ConfigError(f"--workers must be a whole number >= 1, got {workers!r}")
    address = parse_scheduler(scheduler) if scheduler is not None else None
    if "sweep" in steps:
        from trackan.analysis.sweep import Space  # lazy: only with the sweep step

        Space.from_mapping(sweep_controller, dict(sweep_space or DEFAULT_SWEEP_SPACE)
                           ).size("lhs", sweep_n)
    if signal_map or vehicle:  # a bad map fails the batch here, not every file in its task
        from trackan.io.mapping import load_map, load_vehicle  # lazy: only with a map

        if signal_map:
            load_map(signal_map)
        if vehicle:
            load_vehicle(vehicle)
    out_p = Path(out)
    _check_out_folder(out_p)
    notes: list[str] = []

    def note(text: str) -> None:
        notes.append(text)
        if on_note is not None:
            on_note(text)

    with batch_lock(out_p, wait=lock_wait, on_note=note):
        return _run_locked(inputs, out_p, steps, address, workers, preset, signal_map, vehicle,
                           controllers, load_model, sweep_space, sweep_controller, sweep_n,
                           force, on_done, note, notes, connect_timeout)


def _run_locked(inputs: Sequence[str | Path], out_p: Path, steps: Sequence[str],
                scheduler: str | None, workers: int, preset: str | None,
                signal_map: str | Path | None, vehicle: str | Path | None,
                controllers: Sequence[str], load_model: str,
                sweep_space: Mapping[str, Any] | None, sweep_controller: str, sweep_n: int,
                force: bool, on_done: Any, note: Callable[[str], None], notes: list[str],
                connect_timeout: float) -> BatchResult:
    paths, problems = discover(inputs)
    opts: dict[str, Any] = {
        "steps": list(steps), "preset": preset,
        "signal_map": str(signal_map) if signal_map else None,
        "vehicle": str(vehicle) if vehicle else None, "controllers": list(controllers),
        "load_model": load_model, "sweep_space": dict(sweep_space or DEFAULT_SWEEP_SPACE),
        "sweep_controller": sweep_controller, "sweep_n": sweep_n}
    opts_key = hashlib.sha256(json.dumps(opts, sort_keys=True).encode()).hexdigest()
    for extra in (signal_map, vehicle):
        if extra:
            opts_key = hashlib.sha256((opts_key + _content_hash(Path(extra))).encode()
                                      ).hexdigest()
    results: dict[str, list[dict[str, Any]]] = {}
    failures: dict[str, str] = {text: why for text, why in problems}
    skipped: list[str] = []
    todo: list[tuple[Path, Path, str]] = []
    # with force, the rows of a file done before (same content and options) stay in the
    # table until the file is done again: a redo that fails (a full disk, say) never leaves
    # the campaign's table emptier than it was
    previous: dict[str, list[dict[str, Any]]] = {}
    layout = BatchLayout(out_p)
    for p in paths:
        slot = layout.slot(p).folder
        try:
            key = f"{_content_hash(p)}:{opts_key}"
        except _RefusedError as err:
            failures[str(p)] = str(err)
            continue
        except OSError as err:
            failures[str(p)] = f"cannot be read ({err.strerror or err})"
            continue
        done = Slot(slot).done
        if done.is_file():
            try:
                rec = json.loads(done.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                rec = {}
            if rec.get("key") == key and isinstance(rec.get("rows"), list):
                if not force:
                    results[str(p)] = rec["rows"]
                    skipped.append(str(p))
                    continue
                previous[str(p)] = rec["rows"]  # still this file's result until redone
        todo.append((p, slot, key))
    processed: list[str] = []
    last_flush = -float("inf")
    earlier = _earlier_rows(layout, {layout.slot(p).folder for p in paths})

    def current() -> list[dict[str, Any]]:
        """The campaign table's rows: this batch's files (done now, or before and not yet
        redone), then the earlier batches' files."""
        kept = [r for f, rs in previous.items() if f not in results for r in rs]
        return [r for rs in results.values() for r in rs] + kept + earlier

    def flush(force: bool = True) -> None:
        """Rewrite both tables (``force=False``: only if `FLUSH_EVERY_S` have passed: with
        thousands of small files a rewrite per file would dominate the batch)."""
        nonlocal last_flush
        if not force and time.monotonic() - last_flush < FLUSH_EVERY_S:
            return
        table = pd.DataFrame(current())
        atomic_write(layout.results, lambda t: table.to_parquet(t, index=False))

        def write_fail(t: Path) -> None:
            with t.open("w", newline="", encoding="utf-8") as fh:
                w = csv.writer(fh)
                w.writerow(["file", "error"])
                for f, e in sorted(failures.items()):
                    w.writerow([f, e])

        atomic_write(layout.failures, write_fail)
        last_flush = time.monotonic()

    flush()
    n_workers = workers
    if todo and scheduler is None:
        n_workers = min(workers, len(todo), _cpus())
        if n_workers < workers:
            note(f"--workers {workers} capped at {n_workers} ({len(todo)} file(s) to do, "
                 f"{_cpus()} CPU(s))")
    try:
        if todo:
            _run_tasks(todo, opts, scheduler, n_workers, results, failures, processed, flush,
                       on_done, connect_timeout)
    finally:  # an interrupt too: the tables hold every file finished so far
        flush()
    if "report" in steps:
        from trackan.report.page import build_index  # lazy: only with the report step

        reports = {f: str(layout.slot(Path(f)).report.relative_to(out_p.resolve()))
                   for f in results if layout.slot(Path(f)).report.is_file()}
        build_index(out_p, reports, pd.DataFrame([r for rs in results.values() for r in rs]),
                    sorted(failures.items()))
    mine = [r for rs in results.values() for r in rs]
    mine += [r for f, rs in previous.items() if f not in results for r in rs]
    return BatchResult(pd.DataFrame(mine),
                       sorted(failures.items()), skipped, processed, out_p,
                       workers=n_workers if todo else 0, notes=notes)


def _earlier_rows(layout: BatchLayout, mine: set[Path]) -> list[dict[str, Any]]:
    """The rows of files an earlier batch finished into the same ``out`` and this one does
    not touch (their ``done.json``): results.parquet is the campaign's table, so a second
    batch into one folder adds to it instead of replacing it."""
    rows: list[dict[str, Any]] = []
    if not layout.files.is_dir():
        return rows
    for d in sorted(layout.files.iterdir()):
        if d.resolve() in mine or d.is_symlink() or not d.is_dir():
            continue
        done = Slot(d).done
        try:
            if not done.is_file() or done.stat().st_size > 64 << 20:
                continue
            rec = json.loads(done.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        got = rec.get("rows") if isinstance(rec, dict) else None
        if isinstance(got, list):
            rows += [r for r in got if isinstance(r, dict)]
    return rows


#: Seconds a reached scheduler may take to show its first worker.
WORKER_WAIT_S = 30.0


def _connect(address: str, timeout: float) -> Any:
    """A `distributed.Client` on the scheduler at ``address`` with at least one worker, or a
    `ConfigError`: after ``timeout`` seconds when it cannot be reached, after `WORKER_WAIT_S`
    when it has no worker (tasks would wait for ever)."""
    from distributed import Client  # lazy: distributed loads only for a batch

    try:
        client = Client(address, timeout=f"{timeout}s")  # type: ignore[no-untyped-call]
    except (OSError, TimeoutError) as err:
        raise ConfigError(f"--scheduler {address}: cannot connect within {timeout:g} s "
                          f"({str(err).splitlines()[0] if str(err) else type(err).__name__})"
                          ) from None
    try:
        client.wait_for_workers(1, timeout=WORKER_WAIT_S)
    except (OSError, TimeoutError) as err:
        client.close()  # type: ignore[no-untyped-call]
        raise ConfigError(f"--scheduler {address}: the scheduler has no worker (none joined "
                          f"within {WORKER_WAIT_S:g} s)") from err
    return client


#: Seconds between two looks at the scheduler while no task of the batch completes.
POLL_S = 2.0
#: A task of the batch is lost with its worker when the scheduler has it running on no worker,
#: none of the batch's tasks is running anywhere, and nothing has changed on the cluster (no task
#: completing, starting or moving, no worker joining or leaving) for this long [s] at least...
STALL_MIN_S = 300.0
#: ... or for this many times the longest a file of the batch has taken so far, if longer.
STALL_PER_FILE = 3.0
#: Seconds to fetch the result of a task that completed (a few rows).
RESULT_WAIT_S = 60.0


class _Watch:
    """When the tasks a batch waits for are lost with their workers, from the scheduler's view
    of the cluster: its workers, and the tasks each is running (`Client.processing`).

    A task whose worker dies is run again by the scheduler (on the worker its nanny restarts,
    or another), up to ``distributed.scheduler.allowed-failures`` times, then fails with
    ``KilledWorker``: either way its future ends. But a nanny does not always bring its
    worker back (on a loaded machine, after a few deaths in a row, one stays without a worker
    and logs nothing more), and when no worker is left, or the task is never handed out
    again, its future stays pending for ever. `lost` says so once none of the batch runs
    anywhere and nothing has changed on the cluster for `stall_s`: a deadline that grows with
    the work (the longest file so far), not a guess at how fast the machine is. A task that
    runs is never lost here, however long it takes (a worker that stops answering is the
    scheduler's to remove, ``distributed.scheduler.worker-ttl``)."""

    def __init__(self, client: Any) -> None:
        self.client = client
        self.state: tuple[frozenset[str], frozenset[tuple[str, str]]] | None = None
        self.changed = time.monotonic()
        self.running_since: dict[str, float] = {}
        self.longest = 0.0
        self.workers = 0

    @property
    def stall_s(self) -> float:
        return max(STALL_MIN_S, STALL_PER_FILE * self.longest)

    def ended(self, key: str) -> None:
        """The task ``key`` ended (a change; its run time counts in `stall_s`)."""
        now = time.monotonic()
        self.changed = now
        start = self.running_since.pop(key, None)
        if start is not None:
            self.longest = max(self.longest, now - start)

    def lost(self, keys: Iterable[str]) -> str | None:
        """Why the pending tasks ``keys`` will never end; None while they still may."""
        now = time.monotonic()
        try:
            processing = self.client.processing()
        except Exception:  # no answer from the scheduler: no news, so no change either
            processing = None
        if processing is not None:
            running = {(str(w), str(k)) for w, ks in processing.items() for k in ks}
            state = (frozenset(str(w) for w in processing), frozenset(running))
            if state != self.state:
                self.state, self.changed = state, now
            self.workers = len(processing)
            for _, k in running:
                self.running_since.setdefault(k, now)
            if {k for _, k in running} & set(keys):
                return None
        stall = self.stall_s
        if now - self.changed < stall:
            return None
        if processing is None:
            return (f"lost: the scheduler did not answer for {stall:.0f} s and no task "
                    "ended (its worker died, or the scheduler is gone)")
        if not self.workers:
            return (f"lost with its worker: no worker left to run it for {stall:.0f} s (its "
                    "worker died and none came back)")
        return (f"lost with its worker: no worker ran it for {stall:.0f} s (its worker died "
                "and the scheduler did not run it again)")


def _run_tasks(todo: list[tuple[Path, Path, str]], opts: Mapping[str, Any],
               scheduler: str | None, workers: int, results: dict[str, list[dict[str, Any]]],
               failures: dict[str, str], processed: list[str], flush: Any, on_done: Any,
               connect_timeout: float = 5.0) -> None:
    """Run the files of ``todo`` as tasks, recording each as it ends. Never waits for ever: a
    task lost with its worker (`_Watch`) ends as a failure of its file, and the batch goes on
    with the others."""
    import logging  # lazy: only a batch configures distributed's logs
    from concurrent.futures import CancelledError  # lazy: with distributed, only for a batch

    from distributed import Client, LocalCluster, wait  # lazy: distributed only for a batch

    cluster = None
    if scheduler is None:
        cluster = LocalCluster(  # type: ignore[no-untyped-call]
            n_workers=workers, threads_per_worker=1, processes=True,
            dashboard_address=":0", silence_logs=logging.CRITICAL)
        client = Client(cluster)  # type: ignore[no-untyped-call]
    else:
        client = _connect(scheduler, connect_timeout)
    watch = _Watch(client)
    tally = {"done": 0, "failed": 0, "not analysable": 0}
    on = (f"{workers} worker{'s' if workers != 1 else ''}" if scheduler is None
          else "the scheduler's workers")
    stage(f"analysing {len(todo)} file{'s' if len(todo) != 1 else ''} on {on}")

    def ended(p: Path, slot: Path, key: str, out: Any, msg: str) -> None:
        """Record one file's end: its rows (``out`` a list), else the failure ``msg``; say how
        many of the files are done (`trackan._progress.stage`)."""
        tally["done" if isinstance(out, list) else "failed"] += 1
        why = not_analysable_reason(out) if isinstance(out, list) else None
        tally["not analysable"] += why is not None
        n = tally["done"] + tally["failed"]
        stage(f"{n} of {len(todo)} files done"
              + (f", {tally['failed']} failed" if tally["failed"] else "")
              + (f", {tally['not analysable']} not analysable" if tally["not analysable"]
                 else "")
              + ("" if isinstance(out, list) else f" ({p.name} failed: {msg})")
              + ("" if why is None else f" ({p.name} not analysable: {why})"))
        if isinstance(out, list):
            results[str(p)] = out
            failures.pop(str(p), None)
            atomic_write(Slot(slot).done, lambda t: t.write_text(
                json.dumps({"key": key, "rows": out}, default=_json_default),
                encoding="utf-8"))
            processed.append(str(p))
        else:
            failures[str(p)] = msg
            results.pop(str(p), None)
        flush(force=False)
        if on_done is not None:
            on_done(str(p), str(p) not in failures, msg)

    def finish(fut: Any, p: Path, slot: Path, key: str, final: bool) -> str:
        """Record one completed task: ``"done"``; ``"retry"`` when its worker died and it is
        worth a retry; ``"pending"`` when it is running again.

        ``result()``, not the status: a worker that dies after computing a file loses its
        result before the client gathers it, and the future is then pending again (the
        scheduler recomputes it elsewhere) although it was seen done."""
        err: BaseException | None = None
        try:
            out = fut.result(timeout=RESULT_WAIT_S)
        except TimeoutError as e:  # its result lost with its worker: being recomputed
            if not fut.done():
                return "pending"
            out, err = None, e
        except Exception as e:  # the task's own failure, or its workers' deaths
            out, err = None, e
        if isinstance(out, list):
            said = out[0].get("notes") if out and isinstance(out[0], dict) else None
            why = not_analysable_reason(out)
            msg = (f"not analysable ({why})" if why is not None
                   else f"ok ({said})" if said else "ok")
        elif isinstance(out, dict):
            msg = out["error"]
        else:
            if type(err).__name__ in ("KilledWorker", "CancelledError",
                                      "FutureCancelledError") and not final:
                fut.release()
                return "retry"
            msg = f"{type(err).__name__}: {err}".strip()
            if type(err).__name__ == "KilledWorker":
                msg += " (its worker process died on this file, also when run alone)"
        fut.release()
        ended(p, slot, key, out, msg)
        return "done"

    def settle(pending: dict[Any, tuple[Path, Path, str]], final: bool
               ) -> list[tuple[Path, Path, str]]:
        """Wait for the futures of ``pending`` (bounded: `POLL_S` at a time, then a look at
        the cluster), recording each; returns the files whose worker died (or that were lost
        with it), to retry; with ``final``, those fail."""
        retry: list[tuple[Path, Path, str]] = []
        while pending:
            with suppress(TimeoutError, CancelledError):  # none done yet, or one cancelled
                wait(list(pending), timeout=POLL_S,  # type: ignore[no-untyped-call]
                     return_when="FIRST_COMPLETED")
            for fut in [f for f in pending if f.done()]:
                outcome = finish(fut, *pending[fut], final=final)
                if outcome == "pending":
                    continue
                watch.ended(str(fut.key))
                item = pending.pop(fut)
                if outcome == "retry":
                    retry.append(item)
            if not pending:
                break
            why = watch.lost(str(f.key) for f in pending)
            if why is not None:
                for fut, item in list(pending.items()):
                    del pending[fut]
                    # forgotten, so a worker that comes back does not run it (unless the
                    # scheduler is gone too: then there is nothing left to cancel)
                    with suppress(Exception):
                        fut.cancel()
                    fut.release()
                    if final:
                        ended(*item, None, why)
                    else:  # perhaps lost with the workers another file killed: run alone
                        retry.append(item)
        return retry

    try:
        futs = {}
        for p, slot, key in todo:
            fut = client.submit(process_file, str(p), str(slot), dict(opts), pure=False,
                                key=f"trackan-{slot.name}-{key[:12]}")
            futs[fut] = (p, slot, key)
        retry = settle(futs, final=False)
        # a worker that dies takes the files queued on it down too: retry those one at a time,
        # so only a file that kills its worker on its own is reported as such
        for p, slot, key in retry:
            fut = client.submit(process_file, str(p), str(slot), dict(opts), pure=False,
                                key=f"trackan-{slot.name}-{key[:12]}-retry")
            settle({fut: (p, slot, key)}, final=True)
    finally:
        client.close()  # type: ignore[no-untyped-call]
        if cluster is not None:
            cluster.close()


def _json_default(v: Any) -> Any:
    if hasattr(v, "item"):
        return v.item()
    if hasattr(v, "isoformat"):
        return v.isoformat()
    return str(v)
