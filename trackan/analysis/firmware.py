"""The robot's own controller from its log, for the callers above io and control (the command
line, the comparison, the report): an ArduPilot rover log's wheel-rate gains (`read_log_wrc`:
the log read in `trackan.io.ardupilot_log`, its parameters turned into the controller's gains by
`trackan.control.ardupilot_log`), and that controller replayed with them on the logged target
and measured rates, its FF, P, I, D terms against the logged ones (`wheel_rate_check`;
`logged_terms` and `self_check` are named here so that a caller needs this one import)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from trackan.control.ardupilot_log import LogWRC, log_wrc, self_check
from trackan.errors import TrackanError
from trackan.io.ardupilot_log import logged_terms, read_rover_log
from trackan.run import FieldRun

__all__ = ["FirmwareCheck", "LogWRC", "logged_terms", "read_log_wrc", "self_check",
           "wheel_rate_check"]


def read_log_wrc(path: str | Path) -> LogWRC | None:
    """The wheel-rate gains of a DataFlash or tlog rover log (None for other formats)."""
    log = read_rover_log(path)
    return None if log is None else log_wrc(log.family, log.params, log.battery_v)


@dataclass(frozen=True)
class FirmwareCheck:
    """The self-check of the log's own wheel-rate controller.

    Attributes:
        rows: per side: samples, period [ms], the largest |replayed − logged| of each term
            [% of full throttle], the largest of them and the largest logged term [%].
        worst: the largest difference over the sides [%].
        whence: where the gains came from (the log's parameters, or ArduPilot's defaults).
    """

    rows: pd.DataFrame
    worst: float
    whence: str


def wheel_rate_check(run: FieldRun) -> FirmwareCheck | None:
    """The check for an ArduPilot rover log (DataFlash or tlog) that holds the wheel-rate PID
    terms, else None (another log, a log that cannot be read again, no terms)."""
    src = Path(run.meta.source)
    if run.meta.format not in ("bin", "tlog") or not src.is_file():
        return None
    try:
        info = read_log_wrc(src)
        terms = logged_terms(src) if info is not None else {}
    except (OSError, ValueError, TrackanError):
        return None
    if info is None or not terms:
        return None
    rows: list[dict[str, Any]] = []
    worst = 0.0
    for side, tm in terms.items():
        sc = self_check(tm, info.gains[side], side)
        worst = max(worst, sc.largest)
        rows.append({"side": side, "samples": sc.n, "period [ms]": sc.dt * 1e3,
                     "FF [%]": sc.ff, "P [%]": sc.p, "I [%]": sc.i, "D [%]": sc.d,
                     "largest [%]": sc.largest, "largest logged term [%]": sc.scale})
    whence = "found in its parameters" if info.found else "none in the log: ArduPilot defaults"
    return FirmwareCheck(pd.DataFrame(rows), worst, whence)
