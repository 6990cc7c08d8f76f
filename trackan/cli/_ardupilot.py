"""What ``replay`` and ``sweep`` add for an ArduPilot rover: the log's own wheel-rate gains, the
self-check against the logged terms, and ``--emit-params``."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import typer

from trackan._atomic import atomic_write_text
from trackan.cli._common import check_output
from trackan.errors import ConfigError, TrackanError

#: the parameter formats that are a robot firmware's own (its controller must be replayed)
FIRMWARES = ("ardupilot",)

__all__ = ["EMIT_HELP", "EMIT_OPTION", "NODE_HELP", "NODE_OPTION", "check_emit", "log_wrc_base",
           "log_wrc_gains", "write_emitted"]

EMIT_HELP = ("FORMAT PATH: the gains back to the robot — ardupilot (Mission Planner .param, "
             "WRC_RATE_* and WRC2_RATE_*) or ros2 (a ROS 2 parameters YAML).")
NODE_HELP = "Node name of --emit-params ros2."
# the options every gain-producing command takes, declared once
EMIT_OPTION = typer.Option(None, "--emit-params", metavar="FORMAT PATH", help=EMIT_HELP)
NODE_OPTION = typer.Option("trackan_controller", "--node-name", metavar="NAME", help=NODE_HELP)


def check_emit(emit: tuple[str, str] | None, controllers: list[str]
               ) -> tuple[str, Path] | None:
    """``--emit-params FORMAT PATH`` checked before any work (None when not given)."""
    if emit is None:
        return None
    fmt, path = emit
    # lazy: start-up (the controllers load when a parameter file is asked for)
    from trackan.control.emit import EMIT_FORMATS

    if fmt not in EMIT_FORMATS:
        raise ConfigError(f"--emit-params {fmt!r}: choose from {', '.join(EMIT_FORMATS)}")
    if fmt in FIRMWARES and _firmware_controller(controllers, fmt) is None:
        own = _firmware_controller(list(_registry()), fmt)
        raise ConfigError(f"--emit-params {fmt} needs the {own} controller "
                          f"(have {', '.join(controllers)}); use ros2 for the others")
    check_output(Path(path), "--emit-params")
    return fmt, Path(path)


def _registry() -> Mapping[str, Any]:
    from trackan.control import CONTROLLERS  # lazy: start-up (the registry loads controllers)

    return CONTROLLERS


def _firmware_controller(names: Sequence[str], firmware: str) -> str | None:
    """The first of ``names`` that is ``firmware``'s own controller (the registry's
    `trackan.control.ControllerSpec.firmware`), or None."""
    reg = _registry()
    return next((c for c in names if c in reg and reg[c].firmware == firmware), None)


def log_wrc_gains(run_path: Path, names: list[str], gains: Any) -> tuple[Any, list[str]]:
    """With ardupilot-wrc replayed on a DataFlash or tlog log and no gains given for it
    (``gains`` ``None``, ``"auto"`` or a mapping without it; ``"paper"`` keeps ArduPilot's
    defaults): the log's own (WRC_* parameters, the median battery voltage as 100 %
    throttle) added to the mapping, and lines that say so, with the self-check where the log
    has the wheel-rate terms."""
    wrc = _firmware_controller(names, "ardupilot")
    if wrc is None or (isinstance(gains, Mapping) and wrc in gains) or gains == "paper":
        return gains, []
    # lazy: start-up (the log is read only for ardupilot-wrc)
    from trackan.analysis.firmware import logged_terms, read_log_wrc, self_check

    try:
        info = read_log_wrc(run_path)
    except (OSError, ValueError, TrackanError):  # an unreadable log is load_run's to report
        return gains, []
    if info is None:
        return gains, []
    g = info.gains["left"]
    lines = []
    if info.found:
        shown = ", ".join(f"{k} = {v:g}" for k, v in g.to_dict().items() if k != "battery_v")
        lines.append(f"ardupilot-wrc: the log's own gains (instance 0, WRC_*): {shown}")
    else:
        lines.append("ardupilot-wrc: the log has no WRC_* parameters; ArduPilot's defaults")
    vb = (f"{info.battery_v:.4g} V, the log's median battery voltage" if info.battery_v
          else f"{g.battery_v:g} V (no battery voltage in the log)")
    lines.append(f"ardupilot-wrc: 100 % throttle = {vb} (the ardupilot-rover preset's "
                 "volts = throttle × battery)")
    lines += [f"ardupilot-wrc: {n}" for n in info.notes]
    for side, terms in logged_terms(run_path).items():
        sc = self_check(terms, info.gains[side], side)
        lines.append(f"self-check {side} (logged wheel-rate terms, {sc.n} samples at "
                     f"{sc.dt * 1e3:.4g} ms): largest difference FF {sc.ff:.3g}, P {sc.p:.3g}, "
                     f"I {sc.i:.3g}, D {sc.d:.3g} % (terms up to {sc.scale:.3g} %)")
    base = dict(gains) if isinstance(gains, Mapping) else {}
    return {**base, wrc: g}, lines


def write_emitted(emit: tuple[str, Path] | None, gains: dict[str, Any], node_name: str,
                  header: str) -> str | None:
    """Write ``--emit-params`` and return the line that says so."""
    if emit is None:
        return None
    fmt, path = emit
    from trackan.control.emit import emit_params  # lazy: start-up (the controllers)

    atomic_write_text(path, emit_params(fmt, gains, node_name, header))
    return f"wrote {path} ({fmt})"



def log_wrc_base(run_path: Path, controller: str) -> tuple[Any, list[str]]:
    """For a sweep of ardupilot-wrc on a rover log: the log's own gains as the unswept ones
    (its WRC_* parameters and battery voltage), and the lines that say so; (None, []) else."""
    if _firmware_controller([controller], "ardupilot") is None:
        return None, []
    g, lines = log_wrc_gains(run_path, [controller], None)
    if not lines or not isinstance(g, Mapping):
        return None, []
    return g[controller], [ln for ln in lines if not ln.startswith("self-check")]
