"""Shared pieces of the CLI: loading runs and option files, errors as one line and exit 2."""

from __future__ import annotations

import functools
import json
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import typer

from trackan._toml import read_toml
from trackan.control._gains import gains_from_mapping
from trackan.errors import ConfigError, TrackanError
from trackan.model.drive import DriveParams
from trackan.run import SIDES, FieldRun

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
    """Gains TOML: tables ``[aitsm]``, ``[smc]``, ``[pid]`` with gain-field keys (+ variant)."""
    from trackan.control import CONTROLLERS

    doc = read_toml(path, "gains")
    unknown = [k for k in doc if k not in CONTROLLERS]
    if unknown:
        raise ConfigError(
            f"{path}: unknown table(s) {', '.join(unknown)}; expected {', '.join(CONTROLLERS)}"
        )
    out: dict[str, Any] = {}
    for name, table in doc.items():
        if not isinstance(table, dict):
            raise ConfigError(f"{path}: [{name}] must be a table of gains")
        out[name] = gains_from_mapping(CONTROLLERS[name].gains, table, where=f"{path} [{name}]")
    return out


def read_params_file(path: Path) -> dict[str, DriveParams]:
    """Params TOML: ``[left]`` and ``[right]`` tables with ``m`` and ``n`` (other keys, such as
    the intervals ``trackan identify`` writes, are kept out of the plant)."""
    doc = read_toml(path, "params")
    out: dict[str, DriveParams] = {}
    for side in SIDES:
        tab = doc.get(side)
        if not isinstance(tab, dict):
            raise ConfigError(f"{path}: missing table [{side}] with m and n")
        try:
            m, n = tab["m"], tab["n"]
        except KeyError as err:
            raise ConfigError(f"{path}: [{side}] lacks key {err.args[0]!r}") from err
        if isinstance(m, bool) or isinstance(n, bool) or not (
            isinstance(m, int | float) and isinstance(n, int | float)
        ):
            raise ConfigError(f"{path}: [{side}] m and n must be numbers")
        try:
            out[side] = DriveParams(float(m), float(n))
        except ValueError as err:
            raise ConfigError(f"{path}: [{side}] {err}") from err
        verdict = tab.get("verdict")
        if isinstance(verdict, str) and verdict != "ok":
            typer.echo(f"trackan: warning: {path} [{side}] was identified with verdict "
                       f"{verdict!r}; using m, n anyway", err=True)
    return out


def parse_plant(text: str) -> DriveParams:
    """``M,N`` → DriveParams."""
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
