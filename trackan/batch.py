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
    replay metrics (and the swept best, controller ``<name>:swept``);
  - ``failures.csv``: ``file,error`` for every file that failed, with the error;
  - ``files/<name>-<hash>/``: per file, ``run.parquet``, ``params.toml``, ``sweep.parquet``,
    ``report.html`` and ``done.json``; with the report step, ``index.html`` links the reports
    above the campaign table. Folder names are sanitised and salted with a hash of the input
    path, so no input name can escape ``out``.
  Both tables are written atomically (temporary file, then rename) after every completed file,
  so an interrupted batch keeps everything finished so far.
* Resumable: a file whose content hash and options match its ``done.json`` is skipped on the
  next run and its rows reused; ``force=True`` redoes it. Failed files are always retried.
"""

from __future__ import annotations

import csv
import glob
import hashlib
import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from trackan._atomic import atomic_write
from trackan.errors import ConfigError, IdentificationError
from trackan.files import BatchLayout, Slot

__all__ = ["STEPS", "BatchResult", "discover", "run_batch"]

STEPS = ("import", "identify", "replay", "sweep", "report")
#: Suffixes that mark a file in a searched folder as meant to be a log even when its content is
#: not recognised (empty, truncated): it is kept, and fails in its task with the reason.
LOG_SUFFIXES = {".bag", ".mcap", ".tlog", ".bin", ".parquet", ".db3", ".mav", ".log"}
_SKIP_DIRS = {".git", "__pycache__", ".ipynb_checkpoints"}


@dataclass
class BatchResult:
    """What a batch did: the results table, the failures, the skipped (already done) files."""

    results: pd.DataFrame
    failures: list[tuple[str, str]]
    skipped: list[str] = field(default_factory=list)
    processed: list[str] = field(default_factory=list)
    out: Path = Path()

    @property
    def ok(self) -> bool:
        return not self.failures


def discover(inputs: Iterable[str | Path]) -> tuple[list[Path], list[tuple[str, str]]]:
    """Expand inputs into log paths. Files named explicitly are always kept (a bad one fails
    in its task, with its error); inside folders a file is kept when `sniff_format` recognises
    it or its suffix is one of `LOG_SUFFIXES` (so an empty or damaged log is listed as failed,
    not passed over).
    Returns (paths, [(input, problem)] for inputs that match nothing)."""
    from trackan.errors import LogReadError
    from trackan.io import sniff_format

    found: list[Path] = []
    problems: list[tuple[str, str]] = []

    def walk(folder: Path) -> None:
        if (folder / "metadata.yaml").is_file():
            found.append(folder)
            return
        for child in sorted(folder.iterdir()):
            if child.name in _SKIP_DIRS or child.is_symlink():
                continue
            if child.is_dir():
                walk(child)
            elif child.is_file():
                if child.suffix.lower() not in LOG_SUFFIXES:
                    try:
                        sniff_format(child)
                    except LogReadError:
                        continue  # not a log (README, CSV, ...)
                found.append(child)

    for item in inputs:
        text = str(item)
        p = Path(text)
        if p.is_dir():
            walk(p)
        elif p.exists():
            found.append(p)
        elif any(ch in text for ch in "*?["):
            hits = sorted(glob.glob(text, recursive=True))  # noqa: PTH207 - absolute patterns
            if not hits:
                problems.append((text, "the pattern matches no file"))
            for h in hits:
                hp = Path(h)
                walk(hp) if hp.is_dir() else found.append(hp)
        else:
            problems.append((text, "no such file or folder"))
    unique = list(dict.fromkeys(x.resolve() for x in found))
    return unique, problems


def _content_hash(path: Path) -> str:
    h = hashlib.sha256()
    files = sorted(q for q in path.rglob("*") if q.is_file()) if path.is_dir() else [path]
    for f in files:
        h.update(str(f.relative_to(path) if path.is_dir() else f.name).encode())
        with f.open("rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()


def process_file(path: str, slot: str, opts: Mapping[str, Any]
                 ) -> list[dict[str, Any]] | dict[str, str]:
    """One log through the steps (runs on a Dask worker). Returns the result rows, or
    ``{"error": message}`` for a file trackan refuses with a named error (bad input); anything
    else raises, and the client records it."""
    from trackan.errors import TrackanError

    try:
        return _process(path, slot, opts)
    except TrackanError as err:
        return {"error": f"{type(err).__name__}: {err}"}


def _process(path: str, slot: str, opts: Mapping[str, Any]) -> list[dict[str, Any]]:
    import math

    from trackan.files import Slot, params_toml
    from trackan.pipeline import SweepRequest, analyse

    p, sl = Path(path), Slot(Path(slot))
    sl.folder.mkdir(parents=True, exist_ok=True)
    steps = opts["steps"]
    sweep = None
    if "sweep" in steps:
        sweep = SweepRequest(opts["sweep_controller"], opts["sweep_space"],
                             method=opts.get("sweep_method", "lhs"), n=opts.get("sweep_n", 256))
    an = analyse(p, preset=opts.get("preset"), signal_map=opts.get("signal_map"),
                 vehicle=opts.get("vehicle"), identify="identify" in steps,
                 load_model=opts.get("load_model", "coulomb"),
                 controllers=tuple(opts.get("controllers", ("aitsm", "smc", "pid")))
                 if "replay" in steps else (), sweep=sweep)
    run = an.run
    if "import" in steps:
        run.to_parquet(sl.run)
    rep = run.meta.import_report
    base: dict[str, Any] = {"file": str(p), "format": run.meta.format,
                            "duration_s": run.duration,
                            "import_warnings": len(rep.warnings) if rep is not None else 0}
    fits: dict[str, Any] = {}
    if an.fit is not None:
        atomic_write(sl.params, lambda t: t.write_text(params_toml(an.fit), encoding="utf-8"))
        fits = an.fit.sides
    elif an.identify_error is not None:
        raise IdentificationError(an.identify_error)
    rows: list[dict[str, Any]] = []

    def row(side: str, controller: str, metrics: Mapping[str, Any]) -> dict[str, Any]:
        f = fits.get(side)
        r = dict(base, side=side, controller=controller,
                 m=f.m if f is not None else math.nan, n=f.n if f is not None else math.nan,
                 identify_verdict=f.verdict if f is not None else None)
        r.update({k: (v.item() if hasattr(v, "item") else v) for k, v in metrics.items()})
        return r

    if an.result is not None:
        for key, met in an.result.metrics.iterrows():
            ctl_side: tuple[str, str] = key
            rows.append(row(ctl_side[1], ctl_side[0], {str(k): v for k, v in met.items()}))
    if an.sweep is not None:
        an.sweep.to_parquet(sl.sweep)
        if an.sweep.best is not None:
            for side, sm in an.sweep.metrics_of(an.sweep.best).items():
                rows.append(row(side, f"{opts['sweep_controller']}:swept", sm))
    if "report" in steps:
        from trackan.report import build_report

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
    load_model: str = "coulomb",
    sweep_space: Mapping[str, Any] | None = None,
    sweep_controller: str = "aitsm",
    sweep_n: int = 256,
    force: bool = False,
    on_done: Any = None,
) -> BatchResult:
    """Process every log of ``inputs`` on Dask (module docstring); returns a `BatchResult`.
    ``on_done(path, ok, message)`` is called as each file finishes (the CLI prints there)."""
    bad = [s for s in steps if s not in STEPS]
    if bad or not steps:
        raise ConfigError(f"unknown step(s) {', '.join(bad) or '(none given)'}; choose from "
                          f"{', '.join(STEPS)}")
    if workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {workers}")
    out_p = Path(out)
    out_p.mkdir(parents=True, exist_ok=True)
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
    layout = BatchLayout(out_p)
    for p in paths:
        slot = layout.slot(p).folder
        try:
            key = f"{_content_hash(p)}:{opts_key}"
        except OSError as err:
            failures[str(p)] = f"cannot be read: {err}"
            continue
        done = Slot(slot).done
        if not force and done.is_file():
            try:
                rec = json.loads(done.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                rec = {}
            if rec.get("key") == key and isinstance(rec.get("rows"), list):
                results[str(p)] = rec["rows"]
                skipped.append(str(p))
                continue
        todo.append((p, slot, key))
    processed: list[str] = []

    def flush() -> None:
        rows = [r for rs in results.values() for r in rs]
        table = pd.DataFrame(rows)
        atomic_write(layout.results, lambda t: table.to_parquet(t, index=False))

        def write_fail(t: Path) -> None:
            with t.open("w", newline="", encoding="utf-8") as fh:
                w = csv.writer(fh)
                w.writerow(["file", "error"])
                for f, e in sorted(failures.items()):
                    w.writerow([f, e])

        atomic_write(layout.failures, write_fail)

    flush()
    if todo:
        _run_tasks(todo, opts, scheduler, workers, results, failures, processed, flush,
                   on_done)
    flush()
    if "report" in steps:
        from trackan.report import build_index

        reports = {f: str(layout.slot(Path(f)).report.relative_to(out_p.resolve()))
                   for f in results if layout.slot(Path(f)).report.is_file()}
        build_index(out_p, reports, pd.DataFrame([r for rs in results.values() for r in rs]),
                    sorted(failures.items()))
    return BatchResult(pd.DataFrame([r for rs in results.values() for r in rs]),
                       sorted(failures.items()), skipped, processed, out_p)


def _run_tasks(todo: list[tuple[Path, Path, str]], opts: Mapping[str, Any],
               scheduler: str | None, workers: int, results: dict[str, list[dict[str, Any]]],
               failures: dict[str, str], processed: list[str], flush: Any, on_done: Any
               ) -> None:
    import logging

    from distributed import Client, LocalCluster, as_completed, wait

    cluster = None
    if scheduler is None:
        cluster = LocalCluster(  # type: ignore[no-untyped-call]
            n_workers=workers, threads_per_worker=1, processes=True,
            dashboard_address=":0", silence_logs=logging.CRITICAL)
        client = Client(cluster)  # type: ignore[no-untyped-call]
    else:
        client = Client(scheduler, timeout="30s")  # type: ignore[no-untyped-call]
    def finish(fut: Any, p: Path, slot: Path, key: str, final: bool) -> bool:
        """Record one finished task; False when its worker died and it is worth a retry."""
        out = fut.result() if fut.status == "finished" else None
        if isinstance(out, list):
            results[str(p)] = out
            failures.pop(str(p), None)
            atomic_write(Slot(slot).done, lambda t: t.write_text(
                json.dumps({"key": key, "rows": out}, default=_json_default),
                encoding="utf-8"))
            processed.append(str(p))
            msg = "ok"
        else:
            if isinstance(out, dict):
                msg = out["error"]
            else:
                err = fut.exception()
                if type(err).__name__ == "KilledWorker" and not final:
                    fut.release()
                    return False
                msg = f"{type(err).__name__}: {err}".strip()
                if type(err).__name__ == "KilledWorker":
                    msg += " (its worker process died on this file, also when run alone)"
            failures[str(p)] = msg
            results.pop(str(p), None)
        flush()
        if on_done is not None:
            on_done(str(p), str(p) not in failures, msg)
        fut.release()
        return True

    try:
        futs = {}
        for p, slot, key in todo:
            fut = client.submit(process_file, str(p), str(slot), dict(opts), pure=False,
                                key=f"trackan-{slot.name}-{key[:12]}")
            futs[fut] = (p, slot, key)
        retry = []
        for fut in as_completed(list(futs)):  # type: ignore[no-untyped-call]
            if not finish(fut, *futs[fut], final=False):
                retry.append(futs[fut])
        # a worker that dies takes the files queued on it down too: retry those one at a time,
        # so only a file that kills its worker on its own is reported as such
        for p, slot, key in retry:
            fut = client.submit(process_file, str(p), str(slot), dict(opts), pure=False,
                                key=f"trackan-{slot.name}-{key[:12]}-retry")
            wait([fut])  # type: ignore[no-untyped-call]
            finish(fut, p, slot, key, final=True)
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
