"""``trackan report``: a self-contained HTML report of a log, a run or a batch output."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import typer

from trackan.cli import _common as cc
from trackan.cli._common import (
    check_count,
    check_output,
    cli_errors,
    echo,
    parse_plant,
    read_gains_file,
    read_params_file,
)
from trackan.errors import ConfigError

__all__ = ["report_cmd"]


@cli_errors
def report_cmd(
    source: Path = typer.Argument(..., metavar="LOG_OR_OUTPUT_DIR", help="A log, a FieldRun, a batch file folder or a batch OUT folder."),  # noqa: B008, E501
    out: Path | None = typer.Option(None, "-o", "--output", metavar="REPORT.html", help="HTML file (default: report.html; index.html for a batch)."),  # noqa: B008, E501
    controllers: str = typer.Option("aitsm,smc,pid", "--controllers", metavar="NAME[,NAME...]", help="Replayed controllers."),  # noqa: E501
    gains: Path | None = typer.Option(None, "--gains", metavar="GAINS.toml", help="Gains TOML."),  # noqa: B008
    plant: str | None = typer.Option(None, "--plant", metavar="M,N", help="M,N for both sides."),
    params: Path | None = typer.Option(None, "--params", metavar="PARAMS.toml", help="Params TOML from trackan identify."),  # noqa: B008, E501
    sweep: Path | None = typer.Option(None, "--sweep", metavar="SWEEP.parquet", help="A sweep table (Parquet) to show."),  # noqa: B008, E501
    no_identify: bool = typer.Option(False, "--no-identify", help="Skip the identification."),
    preset: str | None = cc.PRESET_OPTION,
    map_path: Path | None = cc.MAP_OPTION,
    vehicle: Path | None = cc.VEHICLE_OPTION,
    workers: int | None = typer.Option(None, "--workers", metavar="N", help="Processes rendering a batch OUT folder's reports (default: the CPU count; 1: one at a time)."),  # noqa: E501
    verbose: bool = cc.VERBOSE_OPTION,
    quiet: bool = cc.QUIET_OPTION,
) -> None:
    """Write one HTML file: first how the logged run went (plant and gains used, its metrics and
    traces), then the replays of each side against it, the Table 2 comparison, spectra,
    identification, sweep results, the run details and the import report. A batch OUT folder's
    reports are rendered in parallel (--workers processes)."""
    # lazy: the command loads the library when it runs (start-up)
    from trackan._atomic import atomic_write_bytes

    # lazy: the command loads the library when it runs (start-up)
    from trackan.analysis.files import BatchLayout

    # lazy: the command loads the library when it runs (start-up)
    from trackan.batch.reports import build_report, check_report_source, render_reports

    # lazy: the command loads the library when it runs (start-up)
    from trackan.report.page import build_index

    if plant is not None and params is not None:
        raise ConfigError("give --plant or --params, not both")
    layout = BatchLayout(source)
    is_batch = layout.is_batch()
    check_output(out if out is not None or is_batch else Path("report.html"), "-o")
    pl: Any = parse_plant(plant) if plant else (read_params_file(params) if params else None)
    g = read_gains_file(gains) if gains is not None else None
    ctls = tuple(c.strip() for c in controllers.split(",") if c.strip())
    t0 = time.perf_counter()
    if is_batch:
        import csv  # lazy: the command loads it when it runs (start-up)

        import pandas as pd  # lazy: pandas only when this runs (start-up)

        # lazy: the command loads the library when it runs (start-up)
        from trackan.batch.campaign import batch_lock

        reports: dict[str, str] = {}
        cpus = os.cpu_count() or 1
        check_count(workers, "--workers", 1, 1024)
        # the batch's own lock: no batch may rewrite OUT while its reports are made
        with batch_lock(source, wait=10.0, on_note=lambda t: echo(f"trackan: note: {t}",
                                                                   err=True)):
            slots = list(layout.slots())
            kw = {"controllers": ctls, "gains": g, "plant": pl, "identify": not no_identify}
            n_proc = max(1, min(workers or cpus, cpus, len(slots)))
            render_reports([(s.folder, s.report) for s in slots], n_proc, **kw)
            for slot in slots:
                reports[slot.folder.name] = str(slot.report.relative_to(source))
            fails = []
            if layout.failures.is_file():
                with layout.failures.open(encoding="utf-8") as fh:
                    fails = [(r["file"], r["error"]) for r in csv.DictReader(fh)]
            idx = build_index(source, reports, pd.read_parquet(layout.results), fails)
        if out is not None and out.resolve() != idx.resolve():
            atomic_write_bytes(out, idx.read_bytes())
        echo(f"wrote {len(reports)} report(s) and {out or idx} "
             f"in {time.perf_counter() - t0:.1f} s ({n_proc} process(es))")
        return
    check_report_source(source)
    target = out or Path("report.html")
    seen: list[Any] = []
    build_report(source, target, controllers=ctls, gains=g, plant=pl, sweep=sweep,
                 identify=not no_identify, preset=preset, signal_map=map_path, vehicle=vehicle,
                 on_analysis=seen.append)
    echo(f"wrote {target} ({target.stat().st_size / 1e6:.2f} MB) "
         f"in {time.perf_counter() - t0:.1f} s")
    for an in seen:
        cc.exit_not_from_log(an, "the report's replays")

