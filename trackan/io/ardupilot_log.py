"""What an ArduPilot Rover log (DataFlash ``.bin``, MAVLink ``.tlog``) says about its wheel-rate
controller, read as plain values: the log's parameters and median battery voltage
(`read_rover_log`), and the wheel-rate PID terms it logged (`logged_terms`). Turning these
into the controller's gains and the self-check arithmetic are the controller's
(`trackan.control.ardupilot_log`).

Where ArduPilot logs the wheel-rate controller (read from ``ArduPilot/ardupilot``):

* tlog: ``PID_TUNING`` on axis 7 (instance 0, the left wheel; ``GCS_PID_MASK`` bit 8) and 8
  (instance 1, right; bit 16), sent by ``Rover/GCS_Mavlink.cpp`` from ``get_pid_info()``:
  ``desired`` = the filtered target T, ``achieved`` = the measured rate, ``FF, P, I, D``;
* DataFlash: ``PIDW`` (``Rover/Log.cpp``, Rover 4.2 and later, ``Write_PID``:
  ``TimeUS,Tar,Act,Err,P,I,D,FF,…``), instance 0 (the left wheel) only; older Rovers log no
  wheel-rate PID in DataFlash (``Rover/Log.cpp`` @ 0393650983095f12c7d0e91e522206f6b91b0fed
  writes PIDS, PIDA, PIDP, PIDR).

Battery voltage (the volts ↔ throttle conversion of the ``ardupilot-rover`` preset): the median
of ``BAT.Volt`` (instance 0) in DataFlash, of ``SYS_STATUS.voltage_battery`` [mV] in a tlog.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from trackan.io.ardupilot import read_params
from trackan.io.mavlink import (
    DFStats,
    TlogStats,
    dataflash_types,
    read_dataflash,
    read_tlog,
    tlog_types,
)
from trackan.io.sniff import FAMILY, sniff_format

__all__ = ["WHEEL_PID_TERMS", "RoverLog", "battery_voltage", "logged_terms", "read_rover_log"]

#: the logged wheel-rate PID terms [% of full throttle], as `logged_terms` names them
WHEEL_PID_TERMS = ("ff", "p", "i", "d")


@dataclass(frozen=True)
class RoverLog:
    """A rover log's parameters and battery voltage.

    Attributes:
        family: ``"dataflash"`` or ``"mavlink"``.
        params: every parameter in the log.
        battery_v: median battery voltage [V], or None when the log has none.
    """

    family: str
    params: Mapping[str, float]
    battery_v: float | None


def battery_voltage(path: Path, family: str) -> float | None:
    """The median battery voltage [V] of a log (module docstring), None when it has none."""
    if family == "dataflash":
        tab = read_dataflash(path, {"BAT"}, DFStats()).get("BAT", {})
        v = np.asarray(tab.get("Volt", ()), dtype=np.float64)
        inst = tab.get("Inst")
        if inst is not None and len(inst) == len(v):
            v = v[np.asarray(inst) == 0]
    else:
        _, rec = read_tlog(path, {"SYS_STATUS"}, TlogStats())["SYS_STATUS"]
        raw = np.asarray(rec["voltage_battery"], dtype=np.float64) if rec.size else np.empty(0)
        v = raw[raw < 65535] / 1000.0
    v = v[np.isfinite(v) & (v > 0)]
    return float(np.median(v)) if v.size else None


def read_rover_log(path: str | Path) -> RoverLog | None:
    """The parameters and battery voltage of a DataFlash or tlog log (None for other
    formats)."""
    p = Path(path)
    fmt = sniff_format(p)
    family = FAMILY.get(fmt)
    if family not in ("dataflash", "mavlink"):
        return None
    return RoverLog(family, read_params(p, family), battery_voltage(p, family))


def logged_terms(path: str | Path) -> dict[str, dict[str, np.ndarray]]:
    """Side → ``t`` [s], ``target``, ``actual`` [rad/s], ``ff, p, i, d`` [%] as logged (tlog
    PID_TUNING axes 7/8, DataFlash PIDW for the left wheel); sides the log lacks are absent."""
    p = Path(path)
    family = FAMILY.get(sniff_format(p))
    out: dict[str, dict[str, np.ndarray]] = {}
    if family == "mavlink":
        if "PID_TUNING" not in tlog_types(p)[0]:
            return out
        ts, rec = read_tlog(p, {"PID_TUNING"}, TlogStats())["PID_TUNING"]
        for axis, side in ((7, "left"), (8, "right")):
            sel = rec["axis"] == axis
            if not sel.any():
                continue
            r = rec[sel]
            out[side] = {"t": ts[sel].astype(np.float64) * 1e-6,
                         "target": r["desired"].astype(np.float64),
                         "actual": r["achieved"].astype(np.float64),
                         **{k: r[k.upper()].astype(np.float64) for k in WHEEL_PID_TERMS}}
    elif family == "dataflash":
        if "PIDW" not in dataflash_types(p)[0]:
            return out
        tab = read_dataflash(p, {"PIDW"}, DFStats())["PIDW"]
        out["left"] = {"t": np.asarray(tab["TimeUS"], dtype=np.float64) * 1e-6,
                       "target": np.asarray(tab["Tar"], dtype=np.float64),
                       "actual": np.asarray(tab["Act"], dtype=np.float64),
                       **{k: np.asarray(tab[k.upper()], dtype=np.float64)
                          for k in WHEEL_PID_TERMS}}
    return {s: v for s, v in out.items() if len(v["t"]) >= 2}
