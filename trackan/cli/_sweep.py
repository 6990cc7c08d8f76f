"""``trackan sweep``: search a controller's gains on a log."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from trackan._atomic import atomic_write_text
from trackan._text import clean
from trackan.cli import _common as cc
from trackan.cli._ardupilot import EMIT_OPTION, NODE_OPTION, check_emit, log_wrc_base, write_emitted
from trackan.errors import ConfigError

__all__ = ["sweep_cmd"]


@cc.cli_errors
def sweep_cmd(
    run_path: Path = typer.Argument(..., metavar="LOG", help="Any supported log or a FieldRun."),  # noqa: B008
    controller: str = typer.Option("aitsm", "--controller", "--controllers", metavar="NAME", help="aitsm, smc, pid or ardupilot-wrc (one)."),  # noqa: E501
    space_path: Path | None = typer.Option(None, "--space", metavar="SPACE.toml", help="Space TOML ([aitsm] k1 = {min, max, scale}). Without --space or --grid: the default space, each tuned gain ×0.25 to ×4 of the unswept gains (--gains, else designed), log-spaced (5 points a gain on a grid): aitsm k1, k2, lambda0, eta2; smc k, eta; pid kp, ki, kd; ardupilot-wrc WRC_RATE_FF, _P, _I, _D (a gain at 0 stays 0)."),  # noqa: B008, E501
    grid: list[str] = typer.Option([], "--grid", metavar="NAME=LO:HI:COUNT", help="NAME=LO:HI:COUNT, NAME=LO:HI:log:COUNT or NAME=V1,V2 (repeatable)."),  # noqa: B008, E501
    method: str = typer.Option("grid", "--method", metavar="grid|random|lhs|optuna", help="grid, random, lhs or optuna."),  # noqa: E501
    samples: int | None = typer.Option(None, "--samples", metavar="N", help="Sets to draw (random, lhs, optuna)."),  # noqa: E501
    seed: int = typer.Option(0, "--seed", metavar="N", help="Sampling seed."),
    objective: str = typer.Option("rmse", "--objective", metavar="METRIC", help="Metric to minimise (worst side)."),  # noqa: E501
    chatter: str = typer.Option("tv_rate", "--chatter", metavar="METRIC", help="Chattering index of the Pareto front."),  # noqa: E501
    constraint: list[str] = typer.Option([], "--constraint", metavar="METRIC<=VALUE", help='e.g. "tv_rate<=20" (repeatable; <, <=, >, >=, ==).'),  # noqa: B008, E501
    side: str = typer.Option("both", "--side", metavar="left|right|both", help="left, right or both."),  # noqa: E501
    gains: Path | None = typer.Option(None, "--gains", metavar="GAINS.toml", help="Gains TOML whose [CONTROLLER] table gives the gains not swept (default: the gains designed for the plant, as replay --gains auto); it is replayed as a reference row too."),  # noqa: B008, E501
    plant: str | None = typer.Option(None, "--plant", metavar="M,N", help="M,N for both sides."),
    params: Path | None = typer.Option(None, "--params", metavar="PARAMS.toml", help="Params TOML from trackan identify."),  # noqa: B008, E501
    u_max: float = typer.Option(24.0, "--u-max", metavar="VOLTS", help="Voltage limit [V]."),
    window: str | None = typer.Option(None, "--window", metavar="T0:T1", help="Metrics window T0:T1 [s]."),  # noqa: E501
    top: int = typer.Option(10, "--top", metavar="N", help="Rows of the ranking to print."),
    out: Path | None = typer.Option(None, "-o", "--output", metavar="SWEEP.parquet", help="Write the full table (Parquet)."),  # noqa: B008, E501
    emit_gains: Path | None = typer.Option(None, "--emit-gains", metavar="GAINS.toml", help="Write the best set as a gains TOML."),  # noqa: B008, E501
    preset: str | None = cc.PRESET_OPTION,
    map_path: Path | None = cc.MAP_OPTION,
    vehicle: Path | None = cc.VEHICLE_OPTION,
    plant_model: str = cc.PLANT_MODEL_OPTION,
    as_json: bool = cc.JSON_OPTION,
    verbose: bool = cc.VERBOSE_OPTION,
    quiet: bool = cc.QUIET_OPTION,
    emit_params: tuple[str, str] | None = EMIT_OPTION,
    node_name: str = NODE_OPTION,
) -> None:
    """Replay many gain sets and rank them; print the best and the Pareto front. Without
    --space or --grid, a default space around the unswept gains (see --space). A best set on
    an edge of the space is warned about on stderr, with the gain and the edge."""
    # lazy: the command loads the library when it runs (start-up)
    from trackan.analysis.sweep import Space, default_space, parse_grid, sweep

    emit = check_emit(emit_params, [controller])
    if space_path is not None and grid:
        raise ConfigError("give --space SPACE.toml or one or more --grid axes, not both")
    if plant is not None and params is not None:
        raise ConfigError("give --plant or --params, not both")
    cc.check_count(seed, "--seed", 0, 2**63 - 1)
    cc.check_count(top, "--top", 1, 10_000)
    cc.check_output(out, "-o")
    cc.check_output(emit_gains, "--emit-gains")
    pl: Any = cc.parse_plant(plant) if plant else (cc.read_params_file(params) if params else None)
    base = None
    if gains is not None:
        table = cc.read_gains_file(gains)
        if controller not in table:
            raise ConfigError(f"--gains {gains}: no [{controller}] table (has "
                              f"{', '.join(table) or 'none'}); the sweep is for {controller}")
        base = table[controller]
    wrc_base, wrc_lines = log_wrc_base(run_path, controller) if base is None else (None, [])
    space: Space | None = None  # None: the default space, once the unswept gains are known
    if space_path is not None:
        space = Space.from_toml(space_path, controller)
    elif grid:
        space = Space(controller, tuple(parse_grid(g) for g in grid))
    if space is not None and method in ("grid", "random", "lhs", "optuna"):
        space.size(method, samples)  # before the run is read or anything allocated
    # lazy: the command loads the library when it runs (start-up)
    from trackan.analysis.analyse import PLANT_MODELS, analyse, choose_gains, coupled_plant

    if plant_model not in PLANT_MODELS:
        raise ConfigError(f"--plant-model must be one of {', '.join(PLANT_MODELS)}, got "
                          f"{plant_model!r}")
    run = cc.load_run(run_path, preset=preset, signal_map=map_path, vehicle=vehicle)
    # one plant rule with replay and report: given, else the coupled plant identified from the
    # log when it has the body signals, else (auto) the one-track fallback's plant with the
    # inertia and dead time the log gives (swept on the exact residual, as replay runs it),
    # else the identified one-track plant when the log determines it, else nominal; the
    # unswept gains, when no file gives them, designed for the drive (m, n)
    an = (analyse(run, identify=False, controllers=(), plant=pl) if pl is not None
          else coupled_plant(run, plant_model))
    if wrc_base is not None:
        base, base_src = wrc_base, "the log's own (WRC_* parameters, battery voltage)"
    elif base is None:
        designed, src = choose_gains((controller,), "auto", an.plant, run.dt)
        base, base_src = designed[controller], src[controller]
    else:
        base_src = f"given ({gains})"
    space_line = []
    if space is None:
        space, line = default_space(controller, base)
        space_line = [line]
    res = sweep(run, controller, space, side=side, objective=objective, chatter=chatter,
                constraints=constraint, method=method, n=samples, seed=seed,
                plant=an.coupled_plant if an.coupled_plant is not None else an.plant,
                u_max=u_max, window=cc.parse_window(window), base=base,
                disturbance="exact" if an.coupled_plant is None
                and getattr(an, "fast_fit", None) is not None else None,
                ref_derivative=an.ref_derivative)
    context = [cc.plant_line(an), *an.notes, *res.notes, f"unswept gains: {base_src}",
               *space_line]
    if out is not None:
        res.to_parquet(out)
    if emit_gains is not None:
        atomic_write_text(emit_gains, res.gains_toml())
    wrote = None
    if emit is not None and res.best is not None:
        wrote = write_emitted(emit, {controller: res.gains_of(res.best)}, node_name,
                              f"trackan sweep of {run_path}: best row {res.best}, "
                              f"{res.objective} {float(res.table['objective'].iloc[res.best]):.4g}")
    # said with the results, once the outputs are written (a failed write stays one line)
    for w in res.warnings:
        typer.echo(f"trackan: warning: {clean(w)}", err=True)
    if res.warnings and space_line:
        typer.echo("trackan: note: the space was the default one; widen it with --grid "
                   "NAME=LO:HI:log:COUNT (or --space SPACE.toml)", err=True)
    if as_json:
        doc = res.summary(str(out) if out is not None else None)
        doc.update(plant_source=an.plant_source, plant_model=an.plant_model,
                   coupled_plant=cc.coupled_dict(an.coupled_plant), unswept_gains=base_src,
                   notes=[*an.notes, *res.notes, *space_line],
                   not_from_log=list(an.not_from_log))
        cc.print_json(doc)
    else:
        _print(res, top, out, emit_gains, base_src)
        for line in [*context, *wrc_lines, *([wrote] if wrote else [])]:
            typer.echo(clean(line))
    cc.exit_not_from_log(an, "the swept rows and the best gains")


def _print(res: Any, top: int, out: Path | None, emit: Path | None,
           base_src: str = "given (--gains)") -> None:
    from rich.markup import escape  # lazy: rich only when a table is printed (start-up)

    con = cc.console()
    swept = [c for c in res.gain_names if res.table[c].nunique() > 1]
    t = res.table
    ranked = t[t["feasible"]].sort_values(["objective", "chatter"]).head(top)
    tab = cc.table(escape(f"{res.controller} sweep: {res.n} gain sets, objective "
                          f"{res.objective} (worst side), chattering index {res.chatter}"),
                   [(h, "right") for h in ("row", *swept, res.objective, res.chatter,
                                           "stable", "verdicts", "pareto")])
    for i, r in ranked.iterrows():
        stable = all(bool(r[f"{s}.stable"]) for s in res.sides)
        verdicts = "/".join(str(r[f"{s}.verdict"]) for s in res.sides)
        tab.add_row(str(i), *(f"{r[c]:.4g}" for c in swept), f"{r['objective']:.4g}",
                    f"{r['chatter']:.4g}", "yes" if stable else "no", verdicts,
                    "*" if r["pareto"] else "")
    con.print(tab)
    if res.best is None:
        con.print("no gain set satisfies the constraints (or all diverged)", markup=False)
    else:
        g = res.gains_of(res.best).to_dict()
        con.print("best: row " + str(res.best) + ": " + ", ".join(
            f"{k} = {g[k]:.4g}" for k in swept), markup=False)
        if res.ties:
            con.print(f"tie: row(s) {', '.join(str(i) for i in res.ties)} have the same "
                      f"{res.objective} and {res.chatter} as the best; it was picked by row "
                      "order (narrow the space or add a constraint to separate them)",
                      markup=False)
    for origin in ("defaults", "gains"):  # the reference rows, as they are
        if origin not in set(t["origin"]):
            continue
        d = t[t["origin"] == origin].iloc[0]
        stable = all(bool(d[f"{s}.stable"]) for s in res.sides)
        shown = ", ".join(f"{k} = {d[k]:.4g}" for k in swept)
        label, predicted = ((f"{res.controller} defaults ({shown})" if shown else
                             f"{res.controller} defaults",
                             f"predicted {'stable' if stable else 'unstable'}, ")
                            if origin == "defaults" else
                            (f"unswept gains as they are (row {d.name}, {base_src})", ""))
        con.print(f"{label}: {res.objective} {d['objective']:.4g}, {res.chatter} "
                  f"{d['chatter']:.4g}, {predicted}verdicts "
                  f"{'/'.join(str(d[f'{s}.verdict']) for s in res.sides)}", markup=False)
    con.print(f"Pareto front: {int(t['pareto'].sum())} set(s); "
              f"{res.steps_per_s:.3g} controller steps/s", markup=False)
    if out is not None:
        con.print(f"wrote {out}", markup=False)
    if emit is not None:
        con.print(f"wrote {emit}", markup=False)
