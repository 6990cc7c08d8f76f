"""``trackan info``, ``trackan import`` and ``trackan simulate``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from trackan.cli import _common as cc
from trackan.cli._common import check_rate, cli_errors, echo, print_json
from trackan.errors import ConfigError

__all__ = ["import_cmd", "info_cmd", "map_cmd", "simulate_cmd"]


def _fmt_rate(r: Any) -> str:
    return "–" if r is None else f"{r:.4g}"


_UNITS = {"": 1, "K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}


def parse_bytes(text: str | None) -> int:
    """``--max-memory``: bytes, or a number with K, M, G or T (binary units); default 1G."""
    from trackan.io import MAX_MEMORY  # lazy: the command loads the library when it runs (start-up)

    if text is None:
        return MAX_MEMORY
    t = text.strip().upper().removesuffix("B").removesuffix("I")
    unit = t[-1:] if t[-1:] in _UNITS and t[-1:] else ""
    try:
        val = float(t[:-1] if unit else t)
    except ValueError:
        val = float("nan")
    if not (val == val and 1 <= val * _UNITS[unit] <= 1 << 50):  # noqa: PLR0124 - NaN test
        raise ConfigError(f"--max-memory expects a size such as 512M or 2G, got {text!r}")
    return int(val * _UNITS[unit])


_MAXMEM = typer.Option(None, "--max-memory", metavar="SIZE",
                       help="Reading budget: decoded bytes in flight (e.g. 512M, 2G; default 1G).")
_LOG = typer.Argument(..., metavar="LOG", help="Log file or ROS2 bag folder.")


@cli_errors
def info_cmd(
    log: Path = _LOG,
    as_json: bool = typer.Option(False, "--json", help="Print JSON on stdout."),
    verbose: bool = cc.VERBOSE_OPTION,
    quiet: bool = cc.QUIET_OPTION,
    max_memory: str | None = _MAXMEM,
) -> None:
    """List a log's topics or message types with counts and rates, and what each preset finds."""
    from trackan.io import log_info  # lazy: the command loads the library when it runs (start-up)

    doc = log_info(log, max_memory=parse_bytes(max_memory))
    if as_json:
        print_json(doc)
        return
    from rich.markup import escape  # lazy: rich only when a table is printed (start-up)

    con = cc.console()
    # lazy: the command loads the library when it runs (start-up)
    from trackan.io._limits import clean_text

    dur = doc["duration_s"]
    con.print(clean_text(f"{log}: {doc['format']}, " + (f"{dur:.3f} s" if dur is not None else
                                                         "duration unknown"), 400),
              markup=False, soft_wrap=True)
    t = cc.table(None, [("source", "left"), ("type", "left"), ("count", "right"),
                        ("rate [Hz]", "right")])
    for s in doc["sources"]:
        t.add_row(escape(clean_text(str(s["name"]))),
                  escape(clean_text(str(s["type"])) + (" (skipped)" if s.get("skipped")
                                                       else "")),
                  "?" if s["count"] is None else str(s["count"]), _fmt_rate(s["rate_hz"]))
    con.print(t)
    for w in doc.get("warnings", ()):
        con.print(f"warning: {w}", markup=False, soft_wrap=True)
    for line in preset_lines(doc):
        con.print(line, markup=False, soft_wrap=True)


def preset_lines(doc: dict[str, Any]) -> list[str]:
    """What each preset finds (by name), its warnings, and the automatic choice, as lines."""
    from trackan._text import clean  # lazy: the command loads the library when it runs (start-up)

    out = []
    for name, pr in doc["presets"].items():
        found = pr["found"]
        out.append(clean(f"preset {name}: finds {len(found)} signal(s)"
                         + (f" ({', '.join(found)})" if found else "")
                         + (f"; missing {', '.join(pr['missing'])}" if pr["missing"] else ""),
                         2000))
        out += [clean(f"  note: {n}", 600) for n in pr.get("notes", ())]
        out += [clean(f"  warning: {w}", 600) for w in pr.get("warnings", ())]
    auto = doc.get("auto")
    if auto:
        if auto.get("preset"):
            out.append(clean(f"preset auto (the default): {auto['preset']}, drive signal(s) "
                             f"{', '.join(auto['drive'])}"
                             + (f"; runner-up {auto['runner_up']}" if auto.get("runner_up")
                                else ""), 600))
        else:
            out.append(clean(f"preset auto (the default): {auto.get('reason', 'no preset')}",
                             1600))
    return out


def report_lines(run: Any) -> list[str]:
    """The import report as lines (log text in it made safe: one line each)."""
    # lazy: the command loads the library when it runs (start-up)
    from trackan.io._limits import clean_text

    return [clean_text(x, 2000) for x in _report_lines(run)]


def _report_lines(run: Any) -> list[str]:
    rep = run.meta.import_report
    out = [f"{run.meta.source}: {run.meta.format}, {len(run.data)} samples at "
           f"{1 / run.dt:g} Hz, {run.duration:.3f} s"]
    for s in rep.sources:
        out.append(f"  {s.name}: seen {s.seen}, decoded {s.decoded}, failed {s.failed}, "
                   f"rate {_fmt_rate(s.rate_hz)} Hz")
    out += [f"  derived: {d}" for d in rep.derived]
    out += [f"  gap: {g[0]} {g[1]:.3f}–{g[2]:.3f} s" for g in rep.gaps]
    if rep.missing:
        out.append(f"  missing: {', '.join(rep.missing)}")
    out += [f"  warning: {w}" for w in rep.warnings]
    return out


@cli_errors
def import_cmd(
    log: Path = _LOG,
    out: Path | None = typer.Option(  # noqa: B008
        None, "-o", "--output", metavar="RUN.parquet",
        help="FieldRun Parquet to write (default: LOG's name with .parquet in the current "
             "folder, e.g. run.bag → ./run.parquet; an existing one is replaced, as every "
             "output is, and a note says so)."),
    preset: str | None = typer.Option(
        None, "--preset", metavar="NAME",
        help="Signal-map preset: trackan, ros-diff-drive, ardupilot-rover or auto (the "
             "default: the one that finds the most drive signals)."),
    map_path: Path | None = typer.Option(None, "--map", metavar="MAP.toml",  # noqa: B008
                                         help="Signal-map TOML (wins over the automatic "
                                              "preset)."),
    vehicle: Path | None = typer.Option(None, "--vehicle", metavar="VEHICLE.toml",  # noqa: B008
                                        help="Vehicle TOML (geometry, battery_v)."),
    rate_hz: float = typer.Option(100.0, "--rate-hz", metavar="HZ", help="Control clock [Hz]."),
    as_json: bool = typer.Option(False, "--json", help="Print the import report as JSON."),
    verbose: bool = cc.VERBOSE_OPTION,
    quiet: bool = cc.QUIET_OPTION,
    max_memory: str | None = _MAXMEM,
) -> None:
    """Read LOG into a FieldRun (Parquet) and print the import report."""
    import dataclasses  # lazy: the command loads it when it runs (start-up)

    from trackan.io import open_run  # lazy: the command loads the library when it runs (start-up)

    check_rate(rate_hz)
    replaced = False
    if out is None:  # the default, unlike a named -o, is not the user's choice: say it
        out = cc.default_output(log, ".parquet")
        cc.check_output(out, "-o")
        replaced = out.is_file()
    run = open_run(log, preset=preset, signal_map=map_path, vehicle=vehicle, rate_hz=rate_hz,
                   max_memory=parse_bytes(max_memory))
    run.to_parquet(out)
    if replaced:
        echo(f"trackan: note: replaced the existing {out}", err=True)
    if as_json:
        print_json({"output": str(out), "samples": len(run.data), "duration_s": run.duration,
                    "columns": list(run.data.columns),
                    "report": dataclasses.asdict(run.meta.import_report)})
        return
    for line in report_lines(run):
        typer.echo(line)
    typer.echo(f"wrote {out}")


@cli_errors
def map_cmd(
    log: Path = _LOG,
    out: Path = typer.Option(..., "-o", "--output", metavar="MAP.toml",  # noqa: B008
                             help="Signal-map TOML to write."),
    verbose: bool = cc.VERBOSE_OPTION,
    quiet: bool = cc.QUIET_OPTION,
    max_memory: str | None = _MAXMEM,
) -> None:
    """Write a starter signal map for LOG: what the best preset finds, and every source of the
    log, commented; edit it and pass it to import (or any command) with --map."""
    # lazy: the command loads the library when it runs (start-up)
    from trackan._atomic import atomic_write_text

    # lazy: the command loads the library when it runs (start-up)
    from trackan.io import starter_map

    text, mapped = starter_map(log, max_memory=parse_bytes(max_memory))
    atomic_write_text(out, text)
    echo(f"wrote {out}: {mapped} signal(s) mapped"
         + ("" if mapped else " (none found: every candidate source is listed, commented)"))


@cli_errors
def simulate_cmd(
    path: str = typer.Option("L", "--path", metavar="L|U", help="The path driven: L or U."),
    soil: str = typer.Option("sandy-loam", "--soil", metavar="NAME", help="Soil preset."),
    controller: str = typer.Option("aitsm", "--controller", "--controllers", metavar="NAME",
                                   help="aitsm, smc or pid."),
    fmt: str = typer.Option("parquet", "--format", metavar="FORMAT",
                            help="mcap, bag, ros2, ros2-mcap, tlog, bin or parquet."),
    out: Path = typer.Option(..., "-o", "--output", metavar="FILE",  # noqa: B008
                             help="File (or bag folder) to write."),
    seed: int = typer.Option(0, "--seed", metavar="N", help="Seed of the simulation."),
    duration: float | None = typer.Option(None, "--duration", metavar="SECONDS",
                                          help="Seconds (default: to the path end)."),
    verbose: bool = cc.VERBOSE_OPTION,
    quiet: bool = cc.QUIET_OPTION,
) -> None:
    """Simulate a closed-loop field run and write it in a log format."""
    # lazy: the command loads the library when it runs (start-up)
    from trackan.analysis.simulate import simulate_field_run

    # lazy: the command loads the library when it runs (start-up)
    from trackan.io.write import WRITE_FORMATS, write_run

    if fmt not in WRITE_FORMATS:
        raise ConfigError(f"--format must be one of {', '.join(WRITE_FORMATS)}, got {fmt!r}")
    try:
        run = simulate_field_run(path, soil, controller, seed=seed, duration=duration)
    except ValueError as err:
        raise ConfigError(str(err)) from err
    write_run(run, out, fmt, compress=True)
    typer.echo(f"wrote {out} ({fmt}, {len(run.data)} samples, {run.duration:.2f} s)")
