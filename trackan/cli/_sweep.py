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
    controller: str = typer.Option("aitsm", "--controller", "--controllers", help="aitsm, smc or pid (one)."),  # noqa: E501
    space_path: Path | None = typer.Option(None, "--space", help="Space TOML ([aitsm] k1 = {min, max, scale})."),  # noqa: B008, E501
    grid: list[str] = typer.Option([], "--grid", help="NAME=LO:HI:COUNT, NAME=LO:HI:log:COUNT or NAME=V1,V2 (repeatable)."),  # noqa: B008, E501
    method: str = typer.Option("grid", "--method", help="grid, random, lhs or optuna."),
    samples: int | None = typer.Option(None, "--samples", help="Sets to draw (random, lhs, optuna)."),  # noqa: E501
    seed: int = typer.Option(0, "--seed", help="Sampling seed."),
    objective: str = typer.Option("rmse", "--objective", help="Metric to minimise (worst side)."),
    chatter: str = typer.Option("tv_rate", "--chatter", help="Chattering index of the Pareto front."),  # noqa: E501
    constraint: list[str] = typer.Option([], "--constraint", help='e.g. "tv_rate<=20" (repeatable).'),  # noqa: B008, E501
    side: str = typer.Option("both", "--side", help="left, right or both."),
    gains: Path | None = typer.Option(None, "--gains", help="Gains TOML whose [CONTROLLER] table gives the gains not swept (default: the gains designed for the plant, as replay --gains auto); it is replayed as a reference row too."),  # noqa: B008, E501
    plant: str | None = typer.Option(None, "--plant", help="M,N for both sides."),
    params: Path | None = typer.Option(None, "--params", help="Params TOML from trackan identify."),  # noqa: B008
    u_max: float = typer.Option(24.0, "--u-max", help="Voltage limit [V]."),
    window: str | None = typer.Option(None, "--window", help="T0:T1 [s]."),
    top: int = typer.Option(10, "--top", help="Rows of the ranking to print."),
    out: Path | None = typer.Option(None, "-o", "--output", help="Write the full table (Parquet)."),  # noqa: B008
    emit_gains: Path | None = typer.Option(None, "--emit-gains", help="Write the best set as a gains TOML."),  # noqa: B008, E501
    preset: str | None = cc.PRESET_OPTION,
    map_path: Path | None = cc.MAP_OPTION,
    vehicle: Path | None = cc.VEHICLE_OPTION,
    plant_model: str = cc.PLANT_MODEL_OPTION,
    as_json: bool = cc.JSON_OPTION,
    quiet: bool = cc.QUIET_OPTION,
    emit_params: tuple[str, str] | None = EMIT_OPTION,
    node_name: str = NODE_OPTION,
) -> None:
    """Replay many gain sets and rank them; print the best and the Pareto front."""
    # lazy: the command loads the library when it runs (start-up)
    from trackan.analysis.sweep import Space, parse_grid, sweep

    emit = check_emit(emit_params, [controller])
    if (space_path is None) == (not grid):
        raise ConfigError("give --space SPACE.toml or one or more --grid axes (not both)")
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
    if space_path is not None:
        space = Space.from_toml(space_path, controller)
    else:
        space = Space(controller, tuple(parse_grid(g) for g in grid))
    if method in ("grid", "random", "lhs", "optuna"):  # the sweep refuses other names itself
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
    res = sweep(run, controller, space, side=side, objective=objective, chatter=chatter,
                constraints=constraint, method=method, n=samples, seed=seed,
                plant=an.coupled_plant if an.coupled_plant is not None else an.plant,
                u_max=u_max, window=cc.parse_window(window), base=base,
                disturbance="exact" if an.coupled_plant is None
                and getattr(an, "fast_fit", None) is not None else None)
    context = [cc.plant_line(an), *an.notes, f"unswept gains: {base_src}"]
    if out is not None:
        res.to_parquet(out)
    if emit_gains is not None:
        atomic_write_text(emit_gains, res.gains_toml())
    wrote = None
    if emit is not None and res.best is not None:
        wrote = write_emitted(emit, {controller: res.gains_of(res.best)}, node_name,
                              f"trackan sweep of {run_path}: best row {res.best}, "
                              f"{res.objective} {float(res.table['objective'].iloc[res.best]):.4g}")
    if as_json:
        doc = res.summary(str(out) if out is not None else None)
        doc.update(plant_source=an.plant_source, plant_model=an.plant_model,
                   coupled_plant=cc.coupled_dict(an.coupled_plant), unswept_gains=base_src,
                   notes=list(an.notes))
        cc.print_json(doc)
        return
    _print(res, top, out, emit_gains, base_src)
    for line in [*context, *wrc_lines, *([wrote] if wrote else [])]:
        typer.echo(clean(line))


def _print(res: Any, top: int, out: Path | None, emit: Path | None,
           base_src: str = "given (--gains)") -> None:
    from rich.console import Console  # lazy: rich only when a terminal shows progress
    from rich.table import Table  # lazy: rich only when a terminal shows progress

    con = Console(highlight=False)
    if not con.is_terminal:
        con = Console(highlight=False, width=160)
    swept = [c for c in res.gain_names if res.table[c].nunique() > 1]
    t = res.table
    ranked = t[t["feasible"]].sort_values(["objective", "chatter"]).head(top)
    tab = Table(title=f"{res.controller} sweep: {res.n} gain sets, objective {res.objective} "
                      f"(worst side), chattering index {res.chatter}")
    for h in ("row", *swept, res.objective, res.chatter, "stable", "verdicts", "pareto"):
        tab.add_column(h, justify="right")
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
        label, predicted = (("defaults (Table 1 for AITSM/SMC)",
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
