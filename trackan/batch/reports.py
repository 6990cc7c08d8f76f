"""Reports of logs end to end: a log, a FieldRun or a batch file folder analysed
(`trackan.analysis.analyse.analyse`) and its page rendered (`trackan.report.page.build_report`)
— one (`build_report`), or the folders of a batch in worker processes (`render_reports`)."""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

import pandas as pd

from trackan.analysis.analyse import Analysis, analyse
from trackan.analysis.compare import Comparison
from trackan.analysis.files import BatchLayout, read_soil_table
from trackan.analysis.firmware import wheel_rate_check
from trackan.errors import ConfigError, TrackanError
from trackan.report import page
from trackan.run import FieldRun

__all__ = ["build_report", "check_report_source", "render_reports"]


def build_report(
    source: Any,
    out: str | Path | None = None,
    *,
    controllers: Sequence[str] = ("aitsm", "smc", "pid"),
    gains: Mapping[str, Any] | None = None,
    plant: Any = None,
    sweep: str | Path | pd.DataFrame | None = None,
    identify: bool = True,
    title: str | None = None,
    preset: str | None = None,
    signal_map: Any = None,
    vehicle: Any = None,
    reference_path: Any = None,
    on_analysis: Callable[[Analysis], None] | None = None,
) -> str:
    """The report of ``source`` (`trackan.report.page.build_report`); written to ``out`` when
    given. Returns the HTML; ``on_analysis`` is given the Analysis rendered (the CLI's exit
    code reads what it rests on).

    ``source``: an Analysis (rendered as it is), a FieldRun, a log path, or a batch file folder
    (its ``run.parquet``, with the ``sweep.parquet`` and the soil of the ``params.toml`` beside
    it). Anything but an Analysis goes through `trackan.analysis.analyse.analyse` with
    ``controllers``, ``gains``, ``plant`` (default: the plant rule of
    `trackan.analysis.plant_choice`) and ``identify``. An ArduPilot log gets its own wheel-rate
    controller's self-check (`trackan.analysis.firmware.wheel_rate_check`). A
    `trackan.analysis.compare.Comparison` renders as the comparison page."""
    if isinstance(source, Comparison):
        return page.build_report(source, out, title=title)
    soil = None
    if isinstance(source, Analysis):
        an = source
    else:
        slot = None if isinstance(source, FieldRun) else BatchLayout.of_slot(Path(source))
        if slot is not None:
            run = FieldRun.read_parquet(slot.run)
            if sweep is None and slot.sweep.is_file():
                sweep = slot.sweep
            if plant is None and slot.params.is_file():
                soil = read_soil_table(slot.params)
            source = run
        an = analyse(source, preset=preset, signal_map=signal_map, vehicle=vehicle,
                     identify=identify, controllers=controllers, gains=gains, plant=plant)
    html = page.build_report(an, out, title=title, sweep=sweep, soil=soil,
                             reference_path=reference_path, firmware=wheel_rate_check(an.run))
    if on_analysis is not None:
        on_analysis(an)
    return html


def check_report_source(path: Path) -> None:
    """Refuse a folder that is neither a log (ROS2 bag) nor a batch file folder, and a sweep
    table (it is shown with ``--sweep`` beside the log it was swept on)."""
    if path.is_dir() and not (path / "run.parquet").is_file() and not (
            path / "metadata.yaml").is_file():
        raise ConfigError(f"{path}: a folder to report on holds run.parquet (a batch file "
                          "folder) or metadata.yaml (a ROS2 bag)")
    if path.is_file() and _is_sweep_table(path):
        raise ConfigError(f"{path}: is a sweep table (trackan sweep -o), not a run; report on "
                          f"the log it was swept on and show the table with --sweep: trackan "
                          f"report LOG --sweep {path}")


def _is_sweep_table(path: Path) -> bool:
    """A Parquet file with the sweep's columns (objective, chatter, pareto) and no time."""
    try:
        with path.open("rb") as fh:
            if fh.read(4) != b"PAR1":
                return False
        import pyarrow.parquet as pq  # lazy: pyarrow only to read a Parquet file's schema

        names = set(pq.read_schema(path).names)
    except (OSError, ValueError, ImportError):
        return False
    return {"objective", "chatter", "pareto"} <= names and "t" not in names


def _render_one(folder: Path, report: Path, kw: Mapping[str, Any]) -> None:
    try:
        build_report(folder, report, **kw)
    except TrackanError as err:
        # as a plain TrackanError: some subclasses (LogReadError) do not survive the pickling
        # back from a worker process, which would break the whole pool
        raise TrackanError(str(err)) from None


def _one_thread() -> None:
    """A worker's kernels run on one thread: the pool is the parallelism (the kernels'
    own threads on top would oversubscribe the CPUs)."""
    import numba  # lazy: in the worker process only

    numba.set_num_threads(1)


def render_reports(jobs: Sequence[tuple[Path, Path]], processes: int = 1, **kw: Any) -> None:
    """`build_report` of each (batch file folder, report path) with the options ``kw``, in
    ``processes`` worker processes (``trackan report OUT`` caps them at the CPU count) or
    here when 1. The workers start from a fork server that has imported the report's modules
    (not forked from this process: the kernels' OpenMP runtime must not be forked), each with
    one kernel thread. On the first error the renders not yet started are cancelled, the
    running ones finish, and the error is raised."""
    if processes <= 1 or len(jobs) <= 1:
        for folder, report in jobs:
            _render_one(folder, report, kw)
        return

    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(["trackan.batch.reports", "trackan.engine", "trackan.identify"])
    with ProcessPoolExecutor(max_workers=processes, mp_context=ctx,
                             initializer=_one_thread) as pool:
        futs = [pool.submit(_render_one, folder, report, kw) for folder, report in jobs]
        try:
            for f in futs:
                f.result()
        except BrokenProcessPool as err:
            raise TrackanError(f"a report process ended abruptly ({err}); try --workers 1"
                               ) from err
        except BaseException:
            pool.shutdown(wait=True, cancel_futures=True)
            raise
