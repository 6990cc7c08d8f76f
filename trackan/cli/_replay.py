"""``trackan replay``: replay AITSM/SMC/PID on a run and print the metrics."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import typer

from trackan._text import clean
from trackan.cli import _common as cc
from trackan.cli._ardupilot import (
    EMIT_OPTION,
    NODE_OPTION,
    check_emit,
    log_wrc_gains,
    write_emitted,
)
from trackan.cli._common import (
    check_count,
    check_rate,
    cli_errors,
    coupled_dict,
    load_run,
    parse_plant,
    parse_window,
    plant_line,
    print_json,
    read_gains_file,
    read_params_file,
)
from trackan.errors import ConfigError

__all__ = ["REPLAY_MEMORY_BUDGET", "replay_cmd"]

#: Bytes the arrays of one replay may take: `_replay_bytes` of a ``--rate-hz`` request is
#: checked against it once the run's length is known, before the replay allocates.
REPLAY_MEMORY_BUDGET = 1 << 30


def _replay_bytes(samples: int, controllers: int) -> int:
    """Bytes of a replay's arrays at ``samples`` steps: per side, the reference, its
    derivative, the load, the noise and the hold index, and per controller about ten trace
    and filter arrays, float64 (measured: 0.45 kB a step for three controllers; this says
    0.6 kB)."""
    return samples * 2 * (8 + 10 * controllers) * 8


@cli_errors
def replay_cmd(
    run_path: Path = typer.Argument(..., metavar="LOG", help="Log or run file (any format)."),  # noqa: B008
    controllers: str = typer.Option("aitsm,smc,pid", "--controllers", metavar="NAME[,NAME...]",
                                    help="Comma-separated."),
    gains: str = typer.Option(
        "auto", "--gains", metavar="auto|paper|GAINS.toml",
        help="auto (designed for the plant and the log's rate; the default), paper (Table 1), "
             "or a path: Gains TOML ([aitsm], [smc], [pid]); controllers it leaves out: auto."),
    plant: str | None = typer.Option(None, "--plant", metavar="M,N", help="M,N for both sides."),
    params: Path | None = typer.Option(None, "--params", metavar="PARAMS.toml", help="Params TOML ([left]/[right] m, n)."),  # noqa: B008, E501
    u_max: float = typer.Option(24.0, "--u-max", metavar="VOLTS", help="Command limit [V]."),
    window: str | None = typer.Option(None, "--window", metavar="T0:T1", help="Metrics window T0:T1 [s]."),  # noqa: E501
    rate_hz: float | None = typer.Option(None, "--rate-hz", metavar="HZ", help="Controller rate [Hz]."),  # noqa: E501
    noise: float = typer.Option(0.0, "--noise", metavar="SIGMA", help="Measurement-noise σ [rad/s]."),  # noqa: E501
    seed: int = typer.Option(0, "--seed", metavar="N", help="Seed of the noise."),
    preset: str | None = cc.PRESET_OPTION,
    map_path: Path | None = cc.MAP_OPTION,
    vehicle: Path | None = cc.VEHICLE_OPTION,
    load: str = typer.Option("reconstructed", "--load", metavar="reconstructed|exact|none",
                             help="Load from the log: reconstructed (smoothed), exact (the "
                                  "residual that replays the log as itself) or none. With "
                                  "--plant-model auto the coupled plant and the one-track "
                                  "fallback always take the exact residual."),
    plant_model: str = cc.PLANT_MODEL_OPTION,
    sensor: str = typer.Option(
        "auto", "--sensor", metavar="auto|mean|sample",
        help="What the log's ω is, for the coupled plant: mean (encoder counts differenced "
             "per period), sample, or auto (the mean when the log's loop dead time is at least "
             "half a period)."),
    as_json: bool = cc.JSON_OPTION,
    verbose: bool = cc.VERBOSE_OPTION,
    quiet: bool = cc.QUIET_OPTION,
    emit_params: tuple[str, str] | None = EMIT_OPTION,
    node_name: str = NODE_OPTION,
) -> None:
    """Replay controllers on LOG's references against the plant and the logged load; the
    log's own metrics come first, as controller 'logged'. The plant is the identified one when
    the log determines it, else the nominal drive (--plant/--params give one); the table says
    which, and which gains."""
    # lazy: the command loads the library when it runs (start-up)
    from trackan.analysis.analyse import GAINS_CHOICES, analyse

    names = [c.strip() for c in controllers.split(",") if c.strip()]
    emit = check_emit(emit_params, names)
    if load not in ("reconstructed", "exact", "none"):
        raise ConfigError(f"--load must be reconstructed, exact or none, got {load!r}")
    check_rate(rate_hz)
    check_count(seed, "--seed", 0, 2**63 - 1)
    if plant is not None and params is not None:
        raise ConfigError("give --plant or --params, not both")
    pl: Any = None
    if plant is not None:
        pl = parse_plant(plant)
    elif params is not None:
        pl = read_params_file(params)
    g: Any = gains if gains in GAINS_CHOICES else read_gains_file(Path(gains))
    run = load_run(run_path, preset=preset, signal_map=map_path, vehicle=vehicle)
    g, wrc_lines = log_wrc_gains(run_path, names, g)
    if rate_hz is not None:
        steps = math.floor(run.duration * rate_hz) + 1
        need = _replay_bytes(steps, max(len(names), 1))
        if need > REPLAY_MEMORY_BUDGET:
            raise ConfigError(
                f"--rate-hz {rate_hz:g}: {run.duration:.4g} s of run is {steps:,} steps, whose "
                f"replay needs about {need / 2**30:.3g} GiB (budget "
                f"{REPLAY_MEMORY_BUDGET / 2**30:g} GiB); choose a lower rate or a shorter run")
    # lazy: the command loads the library when it runs (start-up)
    from trackan.control import CONTROLLERS

    unknown = [c for c in names if c not in CONTROLLERS]
    if unknown or not names:
        raise ConfigError(f"--controllers: unknown controller(s) {unknown}; choose from "
                          f"{list(CONTROLLERS)}")
    an = analyse(run, identify=pl is None, controllers=names, gains=g, plant=pl,
                 plant_model=plant_model,
                 replay_options={"u_max": u_max, "window": parse_window(window),
                                 "noise": noise or None, "seed": seed, "rate_hz": rate_hz,
                                 "disturbance": load, "sensor": sensor})
    res = an.result
    if res is None:
        raise ConfigError(f"{run_path}: nothing to replay ({'; '.join(an.notes)})")
    records = _records(res.metrics)
    wrote = write_emitted(emit, dict(res.gains), node_name, f"trackan replay of {run_path}")
    if as_json:
        stab = _records(res.stability)
        print_json({"metrics": records, "stability": stab,
                    "notes": [*an.notes, *res.notes, *wrc_lines, *([wrote] if wrote else [])],
                    "run": str(run_path), "rate_hz": res.rate_hz, "load": res.disturbance,
                    "plant_source": an.plant_source, "gains_source": an.gains_source,
                    "gains": {c: gg.to_dict() for c, gg in res.gains.items()},
                    "plant": {s: {"m": p.m, "n": p.n, "lag_s": p.lag}
                              for s, p in res.plant.items()},
                    "one_track_fast": an.fast_fit.to_dict() if an.fast_fit is not None
                    else None,
                    "plant_model": an.plant_model,
                    "coupled_plant": coupled_dict(an.coupled_plant),
                    "logged_controller": an.logged_controller,
                    "dead_time": an.lag_fit.to_dict() if an.lag_fit is not None else None,
                    "intervals": list(an.prediction.notes) if an.prediction is not None
                    else None,
                    "sensor": _sensor_dict(an.sensor),
                    "not_from_log": list(an.not_from_log)})
    else:
        _print_table(run_path, res, records, an)
        for line in [*wrc_lines, *([wrote] if wrote else [])]:
            print(clean(line))
    cc.exit_not_from_log(an, "the replayed rows")


def _sensor_dict(est: Any) -> dict[str, Any] | None:
    """The log's measurement per channel (`trackan.identify.sensor`) for JSON."""
    if est is None:
        return None
    return {c: {"unit": e.unit, "quant_step": e.q, "quant_verdict": e.q_verdict,
                "sigma": e.sigma, "sigma_lo": e.sigma_ci[0], "sigma_hi": e.sigma_ci[1],
                "sigma_total": e.sigma_total, "sigma_verdict": e.sigma_verdict}
            for c, e in est.items()}


def _records(df: Any) -> list[dict[str, Any]]:
    """(controller, side)-indexed frame → records with ``controller`` and ``side`` first."""
    out = []
    for key, row in df.iterrows():
        c, s = key
        out.append({"controller": c, "side": s, **{str(k): v for k, v in row.items()}})
    return out


def _fmt(v: float) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    return f"{v:.4g}"


def _diverged_at(v: Any) -> float | None:
    """The time a replay diverged [s], or None when it did not: the metrics frame holds NaN
    (not None) in that column for the rows that did not diverge."""
    if v is None:
        return None
    t = float(v)
    return t if math.isfinite(t) else None


def _print_table(run_path: Path, res: Any, records: list[dict[str, Any]], an: Any) -> None:
    from rich.markup import escape  # lazy: rich only when a table is printed (start-up)

    con = cc.console()
    narrow = con.width < 130  # the full table is 123 columns: drop the least-read ones
    cols: tuple[str, ...] = ("rmse", "maxe", "iae", "energy", "tv_rate", "hf_share",
                             "reversal_rate", "saturated_share")
    if narrow:
        cols = ("rmse", "maxe", "tv_rate", "hf_share", "saturated_share")
    interval = "rmse_lo" in res.metrics.columns
    t = cc.table(escape(clean(f"replay of {run_path} at {res.rate_hz:g} Hz, "
                              f"u_max = {res.u_max:g} V")),
                 [(h, "left" if h in ("controller", "side", "verdict") else "right")
                  for h in ("controller", "side", *cols, "verdict",
                            *(("rmse 90 %",) if interval else ()))])
    for r in records:
        verdict = r["verdict"]
        at = _diverged_at(r["diverged_at"])
        if at is not None:
            verdict = f"diverged at t = {at:.4g} s"
        cells = [r["controller"], r["side"], *[_fmt(r[c]) for c in cols], verdict]
        if interval:
            lo, hi = r.get("rmse_lo"), r.get("rmse_hi")
            away = r.get("runaway")
            cells.append(("–" if lo is None or not math.isfinite(float(lo)) else
                          f"{_fmt(float(lo))}–{_fmt(float(hi or math.nan))}")
                         + (f" ({100 * float(away):.0f} % of draws run away)"
                            if away is not None and float(away) > 0 else ""))
        t.add_row(*(escape(clean(x)) for x in cells))
    con.print(t)
    con.print("units: rmse, maxe [rad/s]; iae [rad]; energy [V²·s]; tv_rate [V/s]; "
              "reversal_rate [1/s]", markup=False)
    con.print(clean(plant_line(an)), markup=False)
    for c, src in an.gains_source.items():
        con.print(clean(f"gains {c}: {src}"), markup=False)
    for (c, s), row in res.stability.iterrows():
        flag = "" if row["agrees"] is None or row["agrees"] else "  (replay disagrees)"
        con.print(clean(f"predicted {c} {s}: {row['predicted']} — {row['reason']}{flag}"),
                  markup=False)
    for n in (*an.notes, *res.notes):
        con.print(clean(f"note: {n}"), markup=False)
