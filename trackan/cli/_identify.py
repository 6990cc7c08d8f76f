"""``trackan identify``: the drive plant per side (and the soil with ``--soil``)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import typer

from trackan.cli import _common as cc
from trackan.cli._common import (
    check_count,
    check_output,
    cli_errors,
    echo,
    load_run,
    parse_window,
    print_json,
)
from trackan.errors import ConfigError

__all__ = ["identify_cmd"]

#: Most block-bootstrap refits (each is a full output-error fit).
MAX_BOOTSTRAP = 10_000
MODELS = ("auto", "coupled", "one-track")


def _coupled(run: Any, window: tuple[float, float] | None, as_json: bool) -> None:
    # lazy: the command loads the library when it runs (start-up)
    from trackan.identify import identify_coupled

    fit = identify_coupled(run, window=window)
    if as_json:
        print_json(fit.to_dict())
        return
    for line in fit.describe():
        echo(line)


def _pm(v: float | None, ci: tuple[float, float] | list[float] | None, unit: str = "",
        positive: bool = False) -> str:
    if v is None or ci is None:
        return "not determined"
    if positive and not (v > 0 and ci[0] > 0):  # > 0 by physics: a bound, never a value <= 0
        return (f"not determined; > 0 by physics, at most {ci[1]:.4g} {unit} (the interval's "
                "upper end)" if ci[1] > 0 else "not determined (no value > 0 in its interval)")
    half = (ci[1] - ci[0]) / 2
    return f"{v:.4g} ± {half:.2g} {unit}".rstrip() + f"  [{ci[0]:.4g}, {ci[1]:.4g}]"


@cli_errors
def identify_cmd(
    run_path: Path = typer.Argument(..., metavar="LOG", help="Any supported log or a FieldRun."),  # noqa: B008
    side: str = typer.Option("both", "--side", metavar="left|right|both",
                             help="left, right or both."),
    window: str | None = typer.Option(None, "--window", metavar="T0:T1",
                                      help="T0:T1 [s] of the run to use."),
    load_model: str = typer.Option("auto", "--load-model", metavar="MODEL",
                                   help="constant, coulomb, paper, coulomb+paper, traction, "
                                        "drift, or auto (coulomb unless another model cuts "
                                        "the residual by 30 % or more)."),
    method: str = typer.Option("ls+oe", "--method", metavar="ls|ls+oe", help="ls or ls+oe."),
    moving_only: bool = typer.Option(False, "--moving-only",
                                     help="Use only samples where both tracks move."),
    pooled: bool = typer.Option(False, "--pooled", help="Also fit one m, n for both sides."),
    loss: str = typer.Option("linear", "--loss", metavar="LOSS",
                             help="Output-error loss (soft_l1, huber…)."),
    bootstrap: int = typer.Option(0, "--bootstrap", metavar="N",
                                  help="Moving-block bootstrap refits for the CIs (blocks of "
                                       "the HAC lag) instead of the HAC sandwich."),
    interval: str = typer.Option("hac", "--intervals", metavar="hac|jacobian",
                                 help="hac (Newey–West, the default) or jacobian (white "
                                      "residuals only)."),
    hint: bool = typer.Option(True, "--hint/--no-hint",
                              help="Fit the other load models and note a much better one."),
    soil: bool = typer.Option(False, "--soil", help="Also fit K and F_max from the drive."),
    vehicle: Path | None = cc.VEHICLE_OPTION,
    preset: str | None = cc.PRESET_OPTION,
    map_path: Path | None = cc.MAP_OPTION,
    out: Path | None = typer.Option(None, "-o", "--output", metavar="PARAMS.toml",  # noqa: B008
                                    help="Write params TOML for `trackan replay --params`."),
    as_json: bool = cc.JSON_OPTION,
    verbose: bool = cc.VERBOSE_OPTION,
    quiet: bool = cc.QUIET_OPTION,
    model: str = typer.Option("auto", "--model", metavar="auto|coupled|one-track",
                              help="coupled (drives + thrust on slip + body, needs v and "
                                   "yaw_rate), one-track (per side, the body absorbed into m), "
                                   "or auto (coupled when the log has v and yaw_rate)."),
) -> None:
    """Identify the plant: the coupled drives, thrust and body (90 % intervals), or each track's
    drive alone (m, n and the load, 95 % intervals), with verdicts."""
    # lazy: the command loads the library when it runs (start-up)
    from trackan.identify import identify_drive

    if side not in ("left", "right", "both"):
        raise ConfigError(f"--side must be left, right or both, got {side!r}")
    if model not in MODELS:
        raise ConfigError(f"--model must be one of {', '.join(MODELS)}, got {model!r}")
    check_count(bootstrap, "--bootstrap", 0, MAX_BOOTSTRAP)
    check_output(out, "-o")
    run = load_run(run_path, preset=preset, signal_map=map_path, vehicle=vehicle)
    has_body = all(c in run.data.columns for c in ("v", "yaw_rate"))
    if model == "auto":
        # the one-track options (a params file, the soil, pooled or bootstrap fits, one side)
        # belong to the one-track fit
        one_track_only = (out is not None or soil or pooled or bootstrap > 0 or side != "both")
        model = "coupled" if has_body and not one_track_only else "one-track"
    if model == "coupled":
        _coupled(run, parse_window(window), as_json)
        return
    fit = identify_drive(run, side=side, load_model=load_model, method=method,
                         window=parse_window(window), moving_only=moving_only, pooled=pooled,
                         loss=loss, bootstrap=bootstrap, interval=interval, hint=hint)
    doc: dict[str, Any] = fit.to_dict()
    absorbs = ("one-track model: each m is the effective inertia m_eff = m + M·r_s/2 (the "
               "body's mass reaches the drive through the track)")
    if has_body:
        absorbs += "; --model coupled separates them"
    soil_fit = None
    if soil:
        # lazy: the command loads the library when it runs (start-up)
        from trackan.identify.soil import identify_soil_from_run

        soil_fit = identify_soil_from_run(run, fit)
        doc["soil"] = soil_fit.to_dict()
    if out is not None:
        # lazy: the command loads the library when it runs (start-up)
        from trackan._atomic import atomic_write_text

        # lazy: the command loads the library when it runs (start-up)
        from trackan.analysis.files import params_toml

        atomic_write_text(out, params_toml(fit, soil_fit))
    if as_json:
        print_json({**doc, "model": "one-track", "absorbs": absorbs})
        return
    echo(absorbs)
    for s, f in doc.items():
        if s == "soil":
            continue
        typer.echo(f"{s}: verdict {f['verdict']}  (R² {f['r2']:.4f}, NRMSE {f['nrmse']:.3g}, "
                   f"{f['n_samples']} samples, condition number {f['condition_number']:.3g})")
        typer.echo(f"  m = {_pm(f['m'], f['m_ci'], 'V·s²/rad', positive=True)}")
        typer.echo(f"  n = {_pm(f['n'], f['n_ci'], 'V·s/rad', positive=True)}")
        for k in fit[s].load:
            if k.startswith("d@") or k.split(".")[-1].startswith("d@"):
                continue
            typer.echo(f"  {k} = {_pm(f[k], f[f'{k}_ci'])}")
        knots = [v for k, v in fit[s].estimate.items() if "d@" in k]
        if knots:
            typer.echo(f"  d(t): {len(knots)} knots, {min(knots):.3g} … {max(knots):.3g} V")
        for note in f["notes"]:
            echo(f"  note: {note}")
    if soil_fit is not None:
        for line in soil_fit.describe():
            echo(line)
    if out is not None:
        echo(f"wrote {out}")
    if any(not math.isfinite(f["r2"]) for k, f in doc.items() if k != "soil"):
        typer.echo("note: a side's speed does not vary at all; R² is undefined", err=True)
