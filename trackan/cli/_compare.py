"""``trackan compare``: Table 2 across field runs and the prediction audit
(`trackan.analysis.compare`)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import typer

from trackan._text import clean
from trackan.cli import _common as cc
from trackan.cli._common import (
    check_output,
    cli_errors,
    parse_plant,
    parse_window,
    print_json,
    read_params_file,
)
from trackan.errors import ConfigError

__all__ = ["compare_cmd", "parse_gains_for"]


def parse_gains_for(specs: list[str], logs: list[Path]) -> dict[str, Path]:
    """``LOG=G.toml`` options → log (as given) → gains file. LOG must be one of the logs
    given (matched as written, or as the same path); a path may itself hold ``=``."""
    out: dict[str, Path] = {}
    given = [str(p) for p in logs]
    for spec in specs:
        match = [g for g in given if spec.startswith(g + "=")]
        if not match:
            log, sep, gains = spec.rpartition("=")
            if not sep or not log or not gains:
                raise ConfigError(f"--gains-for expects LOG=G.toml, got {spec!r}")
            same = [g for g in given if Path(g).absolute() == Path(log).absolute()]
            if not same:
                raise ConfigError(f"--gains-for {spec}: names a log not given ({log}; logs: "
                                  f"{', '.join(given)})")
            match = same
            tail = gains
        else:
            g0 = max(match, key=len)
            match, tail = [g0], spec[len(g0) + 1:]
        if not tail:
            raise ConfigError(f"--gains-for {spec}: no gains file after '='")
        if match[0] in out:
            raise ConfigError(f"--gains-for: {match[0]} is given twice")
        out[match[0]] = Path(tail)
    return out


@cli_errors
def compare_cmd(
    logs: list[Path] = typer.Argument(..., metavar="LOG [LOG ...]", help="Field logs (any format), one per driven run."),  # noqa: B008, E501
    gains_for: list[str] = typer.Option([], "--gains-for", metavar="LOG=G.toml", help="The logged controller of LOG and its gains: a gains TOML with one table (repeat per log). Without it, what the log says made it; else 'controller unknown'."),  # noqa: B008, E501
    baseline: str | None = typer.Option(None, "--baseline", metavar="LOG", help="The run the improvements are relative to (default the first)."),  # noqa: E501
    plant: str | None = typer.Option(None, "--plant", metavar="M,N", help="M,N for both sides, for every replay (default: identified on each log, else nominal)."),  # noqa: E501
    params: Path | None = typer.Option(None, "--params", metavar="PARAMS.toml", help="Params TOML ([left]/[right] m, n) for every replay."),  # noqa: B008, E501
    u_max: float = typer.Option(24.0, "--u-max", metavar="VOLTS", help="Command limit [V]."),
    window: str | None = typer.Option(None, "--window", metavar="T0:T1", help="Metrics window T0:T1 [s]."),  # noqa: E501
    ref_tol: float = typer.Option(0.02, "--ref-tol", metavar="SHARE", help="References agree when their RMS difference is at most this share of the reference's RMS."),  # noqa: E501
    plant_model: str = cc.PLANT_MODEL_OPTION,
    preset: str | None = cc.PRESET_OPTION,
    map_path: Path | None = cc.MAP_OPTION,
    vehicle: Path | None = cc.VEHICLE_OPTION,
    as_json: bool = typer.Option(False, "--json", help="Print JSON on stdout (schema trackan.analysis.compare/1)."),  # noqa: E501
    out: Path | None = typer.Option(None, "-o", "--output", metavar="COMPARE.html", help="Write the comparison as a self-contained HTML page."),  # noqa: B008, E501
    html: Path | None = typer.Option(None, "--html", metavar="COMPARE.html", hidden=True, help="Deprecated: -o/--output."),  # noqa: B008, E501
    verbose: bool = cc.VERBOSE_OPTION,
    quiet: bool = cc.QUIET_OPTION,
) -> None:
    """Compare field runs: each run's logged controller and measured RMSE, MAXE and chattering
    side by side with improvements over a baseline run (the paper's Table 2 across runs); and
    the prediction audit: from every log, the replay (as `trackan replay` does it) of every
    run's controller with that run's gains, against that run's measured metrics — relative
    errors, and whether the ranking of the controllers agrees. A log that cannot be read is
    listed and the others still compared."""
    # lazy: the command loads the library when it runs (start-up)
    from trackan.analysis.compare import compare_runs

    if html is not None and out is not None:
        raise ConfigError("give -o/--output (or the deprecated --html), not both")
    page, page_opt = (out, "-o") if html is None else (html, "--html")
    check_output(page, page_opt)
    missing = [p for p in logs if not p.exists()]
    if missing:
        raise ConfigError(f"{missing[0]}: no such file")
    if not (math.isfinite(ref_tol) and ref_tol >= 0):
        raise ConfigError(f"--ref-tol must be finite and >= 0, got {ref_tol!r}")
    if not u_max > 0:
        raise ConfigError(f"--u-max must be > 0, got {u_max!r}")
    if plant is not None and params is not None:
        raise ConfigError("give --plant or --params, not both")
    pl: Any = parse_plant(plant) if plant else (read_params_file(params) if params else None)
    gf = parse_gains_for(gains_for, logs)
    if baseline is not None and not any(baseline == str(p) or
                                        Path(baseline).absolute() == p.absolute()
                                        for p in logs):
        raise ConfigError(f"--baseline {baseline}: names a log not given (logs: "
                          f"{', '.join(map(str, logs))})")
    cmp = compare_runs(list(logs), gf, baseline=baseline, plant=pl, ref_tol=ref_tol,
                       u_max=u_max, window=parse_window(window), preset=preset,
                       signal_map=map_path, vehicle=vehicle, plant_model=plant_model)
    if not any(r.run is not None for r in cmp.runs):
        raise ConfigError("no log could be read: " + "; ".join(
            f"{r.name}: {r.error}" for r in cmp.runs))
    wrote = None
    if page is not None:
        # lazy: the command loads the library when it runs (start-up)
        from trackan.report.compare import build_compare_report

        build_compare_report(cmp, page)
        if html is not None:  # said once the work is done: an error stays one line
            typer.echo("trackan: warning: --html is deprecated; use -o/--output", err=True)
        wrote = f"wrote {page}"
    if as_json:
        doc = cmp.to_dict()
        if wrote:
            doc["notes"] = [*doc["notes"], wrote]
        print_json(doc)
        return
    _print(cmp)
    if wrote:
        typer.echo(clean(wrote))


def _fmt(v: Any, pct: bool = False) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int | float):
        return f"{100 * v:+.1f} %" if pct else f"{v:.4g}"
    return str(v)


def _print(cmp: Any) -> None:
    from rich.markup import escape  # lazy: rich only when a table is printed (start-up)

    con = cc.console()

    def table(title: str, heads: list[str], rows: list[list[Any]]) -> None:
        t = cc.table(escape(clean(title)), [
            (escape(clean(h)), "right" if h.endswith(("]", "%", "err"))
             or h.startswith(("Δ", "err")) else "left") for h in heads])
        for r in rows:
            t.add_row(*(escape(clean(x)) for x in r))
        con.print(t)

    table("runs", ["run", "controller", "gains from", "status", "duration [s]"],
          [[r.name, r.controller or "–", r.controller_source, r.status,
            _fmt(None if r.run is None else r.run.duration)] for r in cmp.runs])
    wide = cmp.table2(wide=True)
    if len(wide):
        runs = [c for c in wide.columns if c != "unit" and not c.startswith("improvement_pct ")]
        heads = ["side", "criterion", "unit", *runs,
                 *[f"Δ {c[len('improvement_pct '):]} %" for c in wide.columns
                   if c.startswith("improvement_pct ")]]
        rows = []
        for (side, crit), r in wide.iterrows():
            rows.append([side, crit, r["unit"], *[_fmt(r[c]) for c in runs],
                         *[_fmt(r[c] / 100, pct=True) for c in wide.columns
                           if c.startswith("improvement_pct ")]])
        table(f"Table 2 across runs (measured; Δ = improvement over {cmp.baseline}, "
              "positive = better)", heads, rows)
    aud = cmp.audit()
    if len(aud):
        inside = any(aud[f"{m}_inside"].notna().any() for m in ("rmse", "maxe", "tv_rate"))
        heads = ["from log", "run", "side", "status", "rmse meas", "rmse pred", "rmse err",
                 "maxe err", "tv_rate meas", "tv_rate pred", "tv_rate err"]
        if inside:
            heads += ["rmse in 90 %", "maxe in 90 %", "tv_rate in 90 %"]
        rows = []
        for r in aud.to_dict(orient="records"):
            run = f"{r['run']} ({r['controller']})" if r["controller"] else r["run"]
            row = [r["from_run"] or "–", run, r["side"] or "–", r["status"],
                   _fmt(r["measured_rmse"]), _fmt(r["predicted_rmse"]),
                   _fmt(r["rmse_err"], True), _fmt(r["maxe_err"], True),
                   _fmt(r["measured_tv_rate"]), _fmt(r["predicted_tv_rate"]),
                   _fmt(r["tv_rate_err"], True)]
            if inside:
                row += [_fmt(r[f"{m}_inside"]) for m in ("rmse", "maxe", "tv_rate")]
            rows.append(row)
        table("prediction audit: replay from each log vs the run's measured metrics "
              "(err = (predicted − measured) / measured)", heads, rows)
    rk = cmp.ranking()
    if len(rk):
        table("ranking by RMSE (best first): measured vs predicted from each log",
              ["from log", "side", "measured", "predicted", "agrees"],
              [[r["from_run"], r["side"], r["measured"], r["predicted"], _fmt(r["agrees"])]
               for r in rk.to_dict(orient="records")])
    con.print("units: rmse, maxe [rad/s]; iae [rad]; energy [V²·s]; tv_rate [V/s]; "
              "reversal_rate [1/s]", markup=False)
    for name, (src, pl) in cmp.plants.items():
        text = "; ".join(f"{s} m = {p.m:.4g}, n = {p.n:.4g}" for s, p in pl.items())
        model = cmp.plant_models.get(name)
        label = f"{model} plant, " if model else ""
        con.print(clean(f"plant on {name}: {text} ({label}{src})"), markup=False)
    for n in cmp.notes:
        con.print(clean(f"note: {n}"), markup=False)
