"""``trackan batch``: reprocess many logs on Dask."""

from __future__ import annotations

from pathlib import Path

import typer

from trackan.cli import _common as cc
from trackan.cli._common import check_count, cli_errors, echo, print_json

__all__ = ["batch_cmd"]


@cli_errors
def batch_cmd(
    inputs: list[str] = typer.Argument(..., metavar="INPUT...", help="Files, folders or globs."),  # noqa: B008
    out: Path = typer.Option(..., "-o", "--output", metavar="OUT_DIR", help="Output folder."),  # noqa: B008
    scheduler: str | None = typer.Option(None, "--scheduler", metavar="tcp://HOST:PORT", help="tcp://HOST:PORT of a Dask scheduler."),  # noqa: E501
    workers: int = typer.Option(2, "--workers", metavar="N", help="Worker processes of the local cluster."),  # noqa: E501
    steps: str = typer.Option("import,identify,replay", "--steps", metavar="STEP[,STEP...]", help="Comma list of import, identify, replay, sweep, report."),  # noqa: E501
    preset: str | None = cc.PRESET_OPTION,
    map_path: Path | None = cc.MAP_OPTION,
    vehicle: Path | None = cc.VEHICLE_OPTION,
    controllers: str = typer.Option("aitsm,smc,pid", "--controllers", metavar="NAME[,NAME...]", help="Replayed controllers."),  # noqa: E501
    load_model: str = typer.Option("auto", "--load-model", metavar="MODEL", help="Load model of identify (auto: coulomb unless another explains the log much better)."),  # noqa: E501
    space_path: Path | None = typer.Option(None, "--space", metavar="SPACE.toml", help="Space TOML for the sweep step."),  # noqa: B008, E501
    samples: int = typer.Option(256, "--samples", metavar="N", help="Gain sets per file for the sweep step."),  # noqa: E501
    force: bool = typer.Option(False, "--force", help="Redo files already done."),
    lock_wait: float = typer.Option(10.0, "--lock-wait", metavar="SECONDS", help="Seconds to wait for another batch on OUT."),  # noqa: E501
    as_json: bool = typer.Option(False, "--json", help="Print a JSON summary on stdout."),
    verbose: bool = cc.VERBOSE_OPTION,
    quiet: bool = cc.QUIET_OPTION,
) -> None:
    """Run each log through the steps as one Dask task; results.parquet and failures.csv in OUT.

    Exits 1 when any file failed (every other file is still processed), else 3 when a file's
    results rest on what its log does not determine (listed as not analysable, its rows
    marked)."""
    import math  # lazy: the command loads it when it runs (start-up)

    # lazy: the command loads the library when it runs (start-up)
    from trackan.analysis.sweep import MAX_SETS, Space

    # lazy: the command loads the library when it runs (start-up)
    from trackan.batch.campaign import run_batch

    # lazy: the command loads the library when it runs (start-up)
    from trackan.errors import ConfigError

    check_count(workers, "--workers", 1, 1024)
    check_count(samples, "--samples", 1, MAX_SETS)
    if not (math.isfinite(lock_wait) and 0 <= lock_wait <= 3600):
        raise ConfigError(f"--lock-wait must be 0 to 3600 s, got {lock_wait!r}")
    sweep_space = None
    sweep_controller = "aitsm"
    if space_path is not None:
        sp = Space.from_toml(space_path)
        sweep_controller = sp.controller
        sweep_space = {a.name: ({"min": a.lo, "max": a.hi, "scale": a.scale}
                                if a.values is None else list(a.values)) for a in sp.axes}
        sweep_space.update(sp.fixed)

    def done(path: str, ok: bool, msg: str) -> None:
        if not as_json and ok:
            if msg.startswith("not analysable ("):
                why = msg[len("not analysable ("):-1]
                echo(f"done, not analysable ({why}): {path}")
            else:
                echo(f"done: {path}" + (f" {msg[3:]}" if msg.startswith("ok (") else ""))

    res = run_batch(inputs, out, steps=[s.strip() for s in steps.split(",") if s.strip()],
                    scheduler=scheduler, workers=workers, preset=preset, signal_map=map_path,
                    vehicle=vehicle,
                    controllers=[c.strip() for c in controllers.split(",") if c.strip()],
                    load_model=load_model, sweep_space=sweep_space,
                    sweep_controller=sweep_controller, sweep_n=samples, force=force,
                    on_done=done, on_note=lambda t: echo(f"trackan: note: {t}", err=True),
                    lock_wait=lock_wait)
    unanalysable = res.not_analysable
    summary = {"processed": res.processed, "skipped": res.skipped,
               "failed": [{"file": f, "error": e} for f, e in res.failures],
               "not_analysable": [{"file": f, "why": w} for f, w in unanalysable],
               "results": str(res.out / "results.parquet"),
               "failures": str(res.out / "failures.csv"), "rows": len(res.results),
               "workers": res.workers, "notes": res.notes}
    if as_json:
        print_json(summary)
    else:
        for f, e in res.failures:
            echo(f"failed: {f}: {e}", err=True)
        for f, w in unanalysable:
            echo(f"not analysable: {f}: {w}", err=True)
        echo(f"{len(res.processed)} processed, {len(res.skipped)} skipped (unchanged), "
             f"{len(res.failures)} failed, {len(unanalysable)} not analysable (their rows "
             f"marked); wrote {summary['results']} ({summary['rows']} rows) and "
             f"{summary['failures']}")
    if res.failures:
        raise typer.Exit(1)
    if unanalysable:
        raise typer.Exit(cc.EXIT_NOT_FROM_LOG)
