"""Shared pieces of the CLI: loading runs and option files, errors as one line and exit 2."""

from __future__ import annotations

import functools
import json
import math
import os
import stat
import sys
import warnings
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import typer

from trackan._progress import QUIET_START_S, reporting, stage
from trackan._text import clean, cut
from trackan.errors import ConfigError, OutputError, TrackanError

if TYPE_CHECKING:  # numpy and pandas stay out of the CLI's start-up (trackan --help)
    from rich.console import Console
    from rich.table import Table

    from trackan.model.drive import DriveParams
    from trackan.run import FieldRun

__all__ = [
    "CONTEXT_SETTINGS",
    "EXIT_BAD_INPUT",
    "EXIT_NOT_FROM_LOG",
    "JSON_OPTION",
    "MAP_OPTION",
    "MAX_RATE_HZ",
    "PLANT_MODEL_OPTION",
    "PRESET_OPTION",
    "QUIET_OPTION",
    "VEHICLE_OPTION",
    "VERBOSE_OPTION",
    "check_count",
    "check_output",
    "check_rate",
    "cli_errors",
    "console",
    "default_output",
    "echo",
    "exit_not_from_log",
    "load_run",
    "outputs_checked",
    "parse_plant",
    "parse_window",
    "plant_line",
    "print_json",
    "read_gains_file",
    "read_params_file",
    "table",
]

#: Exit codes (the README's "Exit codes"): 0 done as asked; 1 a batch in which a file failed;
#: 2 bad input or options (one line on stderr says what); 3 done, but the results rest on what
#: the log does not determine (a nominal plant: `trackan.analysis.analyse.Analysis.not_from_log`)
#: — the rows are marked and a line on stderr says why.
EXIT_BAD_INPUT = 2
EXIT_NOT_FROM_LOG = 3
#: Import warnings a command that reads a log shows on stderr (the rest: ``trackan import``).
IMPORT_WARNINGS_SHOWN = 8
#: The app's and every command's context: ``-h`` as well as ``--help``.
CONTEXT_SETTINGS: dict[str, Any] = {"help_option_names": ["-h", "--help"]}
# the options the commands that read a log share, declared once
PRESET_OPTION = typer.Option(None, "--preset", metavar="NAME",
                             help="Signal-map preset for raw logs.")
MAP_OPTION = typer.Option(None, "--map", metavar="MAP.toml", help="Signal-map TOML for raw logs.")
VEHICLE_OPTION = typer.Option(None, "--vehicle", metavar="VEHICLE.toml", help="Vehicle TOML.")
JSON_OPTION = typer.Option(False, "--json", help="Print JSON on stdout.")
QUIET_OPTION = typer.Option(
    False, "--quiet", "-q",
    help="No progress on stderr (by default: a line per stage once the work takes a while, "
         "or one live line on a terminal); warnings and errors still show.")
VERBOSE_OPTION = typer.Option(
    False, "--verbose", "-v",
    help="More detail on stderr: every stage as a line from the start, with its time; where "
         "each warning comes from; on a log that cannot be read, the reader's full text.")
PLANT_MODEL_OPTION = typer.Option(
    "auto", "--plant-model", metavar="auto|coupled|one-track",
    help="auto (default: coupled when the log allows, else one-track, and the notes say why), "
         "coupled (both drives, thrust on slip and the body, identified from the log; needs "
         "both sides' ω, u and v, yaw_rate) or one-track (each drive alone under the logged "
         "load).")
#: Highest control clock an option may ask for [Hz] (ten times a fast drive loop).
MAX_RATE_HZ = 20_000.0
#: Longest string of a ``--json`` document (a path of PATH_MAX still fits).
JSON_TEXT_LIMIT = 4096
F = TypeVar("F", bound=Callable[..., Any])


def echo(text: str, *, err: bool = False) -> None:
    """One line of output with text from a log in it: `trackan._text.clean` first."""
    typer.echo(clean(text), err=err)


def _fail(text: str) -> typer.Exit:
    typer.echo(f"trackan: error: {clean(text)}", err=True)
    return typer.Exit(EXIT_BAD_INPUT)


class _Lines:
    """A stream seen as no terminal: with ``--verbose`` the stages stay on stderr as lines
    (`trackan._progress.reporting` shows one live line on a terminal)."""

    def __init__(self, stream: Any) -> None:
        self._stream = stream

    def write(self, text: str) -> int:
        return int(self._stream.write(text) or 0)

    def flush(self) -> None:
        self._stream.flush()

    def isatty(self) -> bool:
        return False


def _warning_lines(verbose: bool) -> Callable[..., None]:
    """A `warnings.showwarning` that says each Python warning once, as one cleaned line
    ``trackan: warning: …`` on stderr (with ``verbose``, its category and origin too)."""
    said: set[str] = set()

    def show(message: Warning | str, category: type[Warning], filename: str, lineno: int,
             file: Any = None, line: str | None = None) -> None:
        text = " ".join(str(message).split())
        if text in said:
            return
        said.add(text)
        where = f" ({category.__name__}, {Path(filename).name}:{lineno})" if verbose else ""
        typer.echo(f"trackan: warning: {clean(text)}{where}", err=True)

    return show


def cli_errors(fn: F) -> F:
    """Turn trackan's errors, and the system's refusal to write or read a file (a full
    disk, a read-only folder), into one line on stderr and exit code 2 (never a traceback).
    The line is cleaned (`trackan._text.clean`): a log's text in a message cannot reach the
    terminal raw. While the command runs, the library's stages are shown on stderr
    (`trackan._progress.reporting`; none with a ``quiet`` option set, every one as a line with
    ``verbose``), and Python warnings become one line each (`_warning_lines`). With
    ``verbose``, an error that keeps a longer text (``detail``) prints it first."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        quiet, verbose = bool(kwargs.get("quiet", False)), bool(kwargs.get("verbose", False))
        try:
            if quiet and verbose:
                raise ConfigError("give --verbose or --quiet, not both")
            with warnings.catch_warnings():
                warnings.showwarning = _warning_lines(verbose)
                stream = _Lines(sys.stderr) if verbose else None
                with reporting(quiet=quiet, stream=stream, after=0.0 if verbose else
                               QUIET_START_S):
                    return fn(*args, **kwargs)
        except TrackanError as err:
            detail = getattr(err, "detail", None)
            if verbose and detail:
                for line in str(detail).splitlines():
                    typer.echo(clean(line, 4000), err=True)
            raise _fail(str(err)) from None
        except OSError as err:  # the system said no: a disk, a folder, a permission
            where = f"{err.filename}: " if err.filename else ""
            raise _fail(f"{where}{err.strerror or err}") from None

    return wrapper  # type: ignore[return-value]


def check_rate(rate_hz: float | None, option: str = "--rate-hz") -> None:
    """A control-clock option: finite, > 0 and at most `MAX_RATE_HZ`."""
    if rate_hz is None:
        return
    if not (math.isfinite(rate_hz) and 0 < rate_hz <= MAX_RATE_HZ):
        raise ConfigError(f"{option} must be a finite rate in (0, {MAX_RATE_HZ:g}] Hz, got "
                          f"{rate_hz!r}")


def check_count(value: int | None, option: str, lo: int, hi: int) -> None:
    """A whole-number option within ``lo``..``hi``."""
    if value is not None and not lo <= value <= hi:
        raise ConfigError(f"{option} must be between {lo:,} and {hi:,}, got {value:,}")


def _kind(mode: int) -> str:
    # lazy: the command loads the library when it runs (start-up)
    from trackan._toml import file_kind

    return file_kind(mode)


def check_output(path: Path | None, option: str, *, folder: bool = False) -> None:
    """An output path a user named, checked before any work: its folder exists and is
    writable, and the path is not a folder (or, with ``folder``, a file), a device, a FIFO
    or a socket. A bad one is an `OutputError` naming the option; nothing is touched."""
    if path is None:
        return
    try:
        mode: int | None = path.stat().st_mode
    except FileNotFoundError:
        mode = None
    except OSError as err:
        raise OutputError(f"{option} {path}: {err.strerror or err}") from None
    if mode is not None:
        if stat.S_ISDIR(mode) and not folder:
            raise OutputError(f"{option} {path}: is a folder; give a file name")
        if stat.S_ISREG(mode) and folder:
            raise OutputError(f"{option} {path}: is a file; expected a folder")
        if not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):
            raise OutputError(f"{option} {path}: is {_kind(mode)}; not written over")
    parent = path.absolute().parent
    if not parent.is_dir():
        raise OutputError(f"{option} {path}: the folder {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"{option} {path}: the folder {parent} is not writable")


def default_output(source: Path, suffix: str, option: str = "-o") -> Path:
    """The output a command writes when ``option`` is not given: ``source``'s name with
    ``suffix`` in the current folder (``run.bag`` → ``./run.parquet``, a bag folder
    ``drive/`` → ``./drive.parquet``). It is never ``source`` itself: that is an
    `OutputError` asking for ``option``."""
    name = Path(source.name).stem if source.suffix else source.name
    out = Path(f"{name or 'trackan'}{suffix}")
    try:
        same = out.exists() and source.exists() and out.samefile(source)
    except OSError:
        same = False
    if same:
        raise OutputError(f"{source}: the default output {out} is the input itself; give "
                          f"{option} FILE")
    return out


#: Width of the tables and lines off a terminal (a pipe, a file, CI) when COLUMNS is not
#: set: wide enough that nothing is folded at 80 columns.
PIPE_WIDTH = 10_000


def console() -> Console:
    """A rich console on stdout for tables and lines: a terminal's own width (or COLUMNS);
    off a terminal, COLUMNS when set, else `PIPE_WIDTH` (no 80-column limit)."""
    from rich.console import Console  # lazy: rich only when a table is printed (start-up)

    con = Console(highlight=False)
    if not con.is_terminal and not os.environ.get("COLUMNS", "").isdigit():
        con = Console(highlight=False, width=PIPE_WIDTH)
    return con


def table(title: str | None, heads: Sequence[tuple[str, str]]) -> Table:
    """A rich table with the columns ``(header, justify)``, each folded onto more lines when
    the console is too narrow (never cut: no number is printed truncated). Title and headers
    are printed as given (escape markup in them first)."""
    from rich.table import Table  # lazy: rich only when a table is printed (start-up)

    t = Table(title=title)
    for head, justify in heads:
        t.add_column(head, justify=justify, overflow="fold")  # type: ignore[arg-type]
    return t


def outputs_checked(fn: F, check: Callable[[Mapping[str, Any]], None]) -> F:
    """``fn`` with ``check(options)`` run first (with `cli_errors`' one-line errors): the
    output checks of a command whose module does not make them itself."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        cli_errors(check)(kwargs)
        return fn(*args, **kwargs)

    return wrapper  # type: ignore[return-value]


def load_run(path: Path, *, preset: str | None = None, signal_map: Path | None = None,
             vehicle: Path | None = None, rate_hz: float = 100.0) -> FieldRun:
    """Open any supported log or run file by its content (`trackan.io.open_run`); the
    control clock is checked first (`check_rate`)."""
    from trackan.io import open_run  # lazy: the command loads the library when it runs (start-up)

    check_rate(rate_hz)
    stage(f"reading {path.name}")
    run = open_run(path, preset=preset, signal_map=signal_map, vehicle=vehicle,
                   rate_hz=rate_hz)
    said = run.meta.import_report.warnings
    for w in said[:IMPORT_WARNINGS_SHOWN]:  # what the import did to the data: said, not hidden
        typer.echo(f"trackan: warning: {clean(w, 400)}", err=True)
    if len(said) > IMPORT_WARNINGS_SHOWN:
        typer.echo(f"trackan: warning: and {len(said) - IMPORT_WARNINGS_SHOWN} more import "
                   f"warning(s): trackan import {clean(str(path))} lists them all", err=True)
    return run


def read_gains_file(path: Path) -> dict[str, Any]:
    """Gains TOML (`trackan.analysis.files.read_gains`)."""
    # lazy: the command loads the library when it runs (start-up)
    from trackan.analysis.files import read_gains

    return read_gains(path)


def read_params_file(path: Path) -> dict[str, DriveParams]:
    """Params TOML (`trackan.analysis.files.read_params`); its warnings go to stderr."""
    # lazy: the command loads the library when it runs (start-up)
    from trackan.analysis.files import read_params

    out, warnings = read_params(path)
    for w in warnings:
        typer.echo(f"trackan: warning: {w}", err=True)
    return out


def parse_plant(text: str) -> DriveParams:
    """``M,N`` → DriveParams."""
    # lazy: the command loads the library when it runs (start-up)
    from trackan.model.drive import DriveParams

    parts = text.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        return DriveParams(float(parts[0]), float(parts[1]))
    except ValueError as err:
        raise ConfigError(f"--plant expects M,N with m > 0 (e.g. 0.043,1.025), got {text!r}"
                          ) from err


def parse_window(text: str | None) -> tuple[float, float] | None:
    """``T0:T1`` [s] → (t0, t1); either side may be empty (open)."""
    if text is None:
        return None
    parts = text.split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        t0 = float(parts[0]) if parts[0].strip() else -math.inf
        t1 = float(parts[1]) if parts[1].strip() else math.inf
    except ValueError as err:
        raise ConfigError(f"--window expects T0:T1 in seconds (e.g. 5:60), got {text!r}"
                          ) from err
    if not t0 < t1:
        raise ConfigError(f"--window needs T0 < T1, got {text!r}")
    return t0, t1


def _clean(o: Any) -> Any:
    if isinstance(o, float) and not math.isfinite(o):
        return None
    if isinstance(o, str):
        return cut(o, JSON_TEXT_LIMIT)
    if isinstance(o, dict):
        return {cut(str(k), JSON_TEXT_LIMIT): _clean(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_clean(v) for v in o]
    if hasattr(o, "item"):
        return _clean(o.item())
    return o


def print_json(doc: dict[str, Any]) -> None:
    """Print a JSON document on stdout (non-finite numbers as null; control characters are
    escaped by JSON itself, and strings longer than `JSON_TEXT_LIMIT` are cut)."""
    sys.stdout.write(json.dumps(_clean(doc), indent=2) + "\n")


def coupled_dict(p: Any) -> dict[str, Any] | None:
    """A coupled plant's parameters for JSON (None: no coupled plant)."""
    if p is None:
        return None
    return {"left": {"m": p.left.m, "n": p.left.n}, "right": {"m": p.right.m, "n": p.right.n},
            "thrust_max": p.thrust_max, "slip_scale": p.slip_scale,
            "slip_stiffness": p.slip_stiffness, "body_mass": p.body_mass,
            "body_inertia": p.body_inertia, "sprocket_radius": p.sprocket_radius,
            "track_gauge": p.track_gauge, "lag_s": p.lag, "substeps": p.substeps}


def _drive_text(side: str, p: Any) -> str:
    return (f"{side} m = {p.m:.4g} V·s²/rad, n = {p.n:.4g} V·s/rad"
            + (f", dead time {p.lag * 1e3:.2f} ms" if getattr(p, "lag", 0.0) else ""))


def plant_line(an: Any) -> str:
    """Which plant the replays used, where each number came from, with units."""
    p = getattr(an, "coupled_plant", None)
    if getattr(an, "plant_model", "one-track") == "coupled" and p is not None:
        # lazy: the identification's rule for whether the log split m_eff (a CLI-side read)
        from trackan.identify.replay_plant import BODY_SHARE_PRIOR, split_determined

        fit = getattr(an, "coupled_fit", None)
        split = ("" if fit is None or split_determined(fit) else
                 f"; m and the body's M are split from the effective inertia m_eff by a prior "
                 f"({BODY_SHARE_PRIOR * 100:.0f} % to the body): the log determines m_eff, not the "
                 f"split")
        return (f"plant: coupled (both drives, thrust on slip, body), identified from this log —"
                f" {_drive_text('left', p.left)}; {_drive_text('right', p.right)}; slip "
                f"stiffness {p.slip_stiffness:.4g} V, body M = {p.body_mass:.4g} V·s²/m, dead "
                f"time {p.lag * 1e3:.2f} ms{split}")
    src = an.plant_source
    text = "; ".join(_drive_text(s, p) for s, p in an.plant.items())
    fast = getattr(an, "fast_fit", None)
    if fast is not None:
        how = ", ".join(f"{s} {st}" for s, st in fast.status.items())
        n_from = ("n identified from this log" if src == "identified" else
                  "n of the nominal TR400 drive (the log does not determine it)" if
                  src == "nominal" else f"n {src}")
        return (f"plant: one-track (no coupled plant: the notes say why), each drive with the "
                f"inertia and dead time its controller meets, from this log's command changes "
                f"({how}), {n_from} — {text}")
    if src == "identified":
        why = "identified from this log"
    elif src == "given":
        why = "given (--plant/--params)"
    else:
        why = "nominal TR400 drive" + (f" ({an.identify_error})" if an.identify_error else
                                       " (the log does not determine m and n)")
    return f"plant: {text} — {why}"


def exit_not_from_log(an: Any, what: str) -> None:
    """End a command whose output is written with `EXIT_NOT_FROM_LOG` when ``an``'s results
    rest on what its log does not determine, with one line on stderr saying what; else
    return."""
    lines = list(getattr(an, "not_from_log", None) or ())
    if not lines:
        return
    mark = getattr(an, "mark", None) or "not from this log"
    typer.echo(f"trackan: {clean(what)} rest on what the log does not determine "
               f"(rows marked {mark!r}, exit {EXIT_NOT_FROM_LOG}): "
               f"{clean('; '.join(lines))}", err=True)
    raise typer.Exit(EXIT_NOT_FROM_LOG)
