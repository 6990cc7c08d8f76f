"""Shared pieces of the CLI: loading runs and option files, errors as one line and exit 2."""

from __future__ import annotations

import functools
import json
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import typer

from trackan.errors import ConfigError, TrackanError

if TYPE_CHECKING:  # numpy and pandas stay out of the CLI's start-up (trackan --help)
    from trackan.model.drive import DriveParams
    from trackan.run import FieldRun

__all__ = [
    "EXIT_BAD_INPUT",
    "cli_errors",
    "load_run",
    "parse_plant",
    "parse_window",
    "print_json",
    "read_gains_file",
    "read_params_file",
]

EXIT_BAD_INPUT = 2
F = TypeVar("F", bound=Callable[..., Any])


def cli_errors(fn: F) -> F:
    """Turn trackan's errors into one line on stderr and exit code 2."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except TrackanError as err:
            typer.echo(f"trackan: error: {err}", err=True)
            raise typer.Exit(EXIT_BAD_INPUT) from None

    return wrapper  # type: ignore[return-value]


def load_run(path: Path, *, preset: str | None = None, signal_map: Path | None = None,
             vehicle: Path | None = None, rate_hz: float = 100.0) -> FieldRun:
    """Open any supported log or run file by its content (`trackan.io.open_run`)."""
    from trackan.io import open_run

    return open_run(path, preset=preset, signal_map=signal_map, vehicle=vehicle,
                    rate_hz=rate_hz)


def read_gains_file(path: Path) -> dict[str, Any]:
    """Gains TOML (`trackan.files.read_gains`)."""
    from trackan.files import read_gains

    return read_gains(path)


def read_params_file(path: Path) -> dict[str, DriveParams]:
    """Params TOML (`trackan.files.read_params`); its warnings go to stderr."""
    from trackan.files import read_params

    out, warnings = read_params(path)
    for w in warnings:
        typer.echo(f"trackan: warning: {w}", err=True)
    return out


def parse_plant(text: str) -> DriveParams:
    """``M,N`` → DriveParams."""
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
    if isinstance(o, dict):
        return {k: _clean(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_clean(v) for v in o]
    if hasattr(o, "item"):
        return _clean(o.item())
    return o


def print_json(doc: dict[str, Any]) -> None:
    """Print a JSON document on stdout (non-finite numbers as null)."""
    sys.stdout.write(json.dumps(_clean(doc), indent=2) + "\n")
