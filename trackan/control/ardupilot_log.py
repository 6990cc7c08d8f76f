"""The rover's log side of `ardupilot-wrc`: its gains and battery voltage from the log's own
parameters, and a self-check of the controller against the wheel-rate PID terms the log holds.

Where ArduPilot logs the wheel-rate controller (read from ``ArduPilot/ardupilot``):

* tlog: ``PID_TUNING`` on axis 7 (instance 0, the left wheel; ``GCS_PID_MASK`` bit 8) and 8
  (instance 1, right; bit 16), sent by ``Rover/GCS_Mavlink.cpp`` from ``get_pid_info()``:
  ``desired`` = the filtered target T, ``achieved`` = the measured rate, ``FF, P, I, D``;
* DataFlash: ``PIDW`` (``Rover/Log.cpp``, Rover 4.2 and later, ``Write_PID``:
  ``TimeUS,Tar,Act,Err,P,I,D,FF,…``), instance 0 (the left wheel) only; older Rovers log no
  wheel-rate PID in DataFlash (``Rover/Log.cpp`` @ 0393650983095f12c7d0e91e522206f6b91b0fed
  writes PIDS, PIDA, PIDP, PIDR).

The self-check replays the gains on the logged target and measured rate, sample by sample
(each logged sample one controller update, its period the logged spacing: the check needs the
terms streamed at the loop rate), starting from the state the first logged sample implies
(I from the logged I, the error from P/P-gain, the derivative from D/D-gain, the limit flag
from FF + P + I + D), and compares FF, P, I and D. The logged target is already filtered, so
the check runs with FLTT off.

Battery voltage (the volts ↔ throttle conversion of the ``ardupilot-rover`` preset): the median
of ``BAT.Volt`` (instance 0) in DataFlash, of ``SYS_STATUS.voltage_battery`` [mV] in a tlog.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from trackan.control.ardupilot_wrc import ArduPilotWRCGains, ArduPilotWRCStep, gains_from_params
from trackan.run import FieldRun

__all__ = ["TERMS", "LogWRC", "SelfCheck", "logged_terms", "read_log_wrc", "self_check",
           "wheel_pid_of"]

#: the compared terms [% of full throttle]
TERMS = ("ff", "p", "i", "d")
_SIDES = ("left", "right")


@dataclass(frozen=True)
class LogWRC:
    """What a rover log says about its wheel-rate controller.

    Attributes:
        family: ``"dataflash"`` or ``"mavlink"``.
        params: every parameter in the log.
        battery_v: median battery voltage [V], or None when the log has none.
        gains: per side (left = instance 0, right = 1), with ``battery_v`` when known.
        found: the log holds WRC_* parameters.
        notes: what was assumed (defaults, legacy names, differing instances).
    """

    family: str
    params: Mapping[str, float]
    battery_v: float | None
    gains: Mapping[str, ArduPilotWRCGains]
    found: bool
    notes: tuple[str, ...]


def _battery(path: Path, family: str) -> float | None:
    from trackan.io.mavlink import DFStats, TlogStats, read_dataflash, read_tlog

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


def read_log_wrc(path: str | Path) -> LogWRC | None:
    """The wheel-rate gains of a DataFlash or tlog rover log (None for other formats)."""
    from trackan.io import FAMILY, sniff_format
    from trackan.io.ardupilot import read_params

    p = Path(path)
    fmt = sniff_format(p)
    family = FAMILY.get(fmt)
    if family not in ("dataflash", "mavlink"):
        return None
    params = read_params(p, family)
    vb = _battery(p, family)
    notes: list[str] = []
    gains = {}
    for inst, side in enumerate(_SIDES):
        g, n = gains_from_params(params, inst, vb)
        gains[side] = g
        notes.extend(n if inst == 0 else [x for x in n if x not in notes])
    found = any(k.startswith(("WRC_", "WRC2_")) for k in params)
    if gains["left"] != gains["right"]:
        notes.append("WRC2_RATE_* differ from WRC_RATE_*: each wheel replays its own gains in "
                     "the self-check; a replay applies one gain set to both wheels")
    if vb is None:
        notes.append("the log has no battery voltage: 100 % throttle taken as "
                     f"{gains['left'].battery_v:g} V")
    return LogWRC(family, params, vb, gains, found, tuple(dict.fromkeys(notes)))


def logged_terms(path: str | Path) -> dict[str, dict[str, np.ndarray]]:
    """Side → ``t`` [s], ``target``, ``actual`` [rad/s], ``ff, p, i, d`` [%] as logged (tlog
    PID_TUNING axes 7/8, DataFlash PIDW for the left wheel); sides the log lacks are absent."""
    from trackan.io import FAMILY, sniff_format
    from trackan.io.mavlink import (
        DFStats,
        TlogStats,
        dataflash_types,
        read_dataflash,
        read_tlog,
        tlog_types,
    )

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
                         **{k: r[k.upper()].astype(np.float64) for k in TERMS}}
    elif family == "dataflash":
        if "PIDW" not in dataflash_types(p)[0]:
            return out
        tab = read_dataflash(p, {"PIDW"}, DFStats())["PIDW"]
        out["left"] = {"t": np.asarray(tab["TimeUS"], dtype=np.float64) * 1e-6,
                       "target": np.asarray(tab["Tar"], dtype=np.float64),
                       "actual": np.asarray(tab["Act"], dtype=np.float64),
                       **{k: np.asarray(tab[k.upper()], dtype=np.float64) for k in TERMS}}
    return {s: v for s, v in out.items() if len(v["t"]) >= 2}


@dataclass(frozen=True)
class SelfCheck:
    """The replayed terms against the logged ones, one wheel [% of full throttle].

    Attributes:
        side: ``left`` or ``right``.
        n: samples compared (the first seeds the state).
        dt: the period used [s] (the median logged spacing).
        ff, p, i, d: the largest absolute difference of each term.
        largest: the largest of the four.
        scale: the largest logged |term|, for scale.
    """

    side: str
    n: int
    dt: float
    ff: float
    p: float
    i: float
    d: float
    largest: float
    scale: float


def self_check(terms: Mapping[str, np.ndarray], gains: ArduPilotWRCGains, side: str = "left",
               dt: float | None = None) -> SelfCheck:
    """Replay ``gains`` on one wheel's logged target and measured rate (`logged_terms`) and
    compare the FF, P, I, D terms (module docstring)."""
    t = np.asarray(terms["t"], dtype=np.float64)
    if dt is None:  # the logged spacing, on the logs' microsecond grid
        dt = round(float(np.median(np.diff(t))) * 1e6) / 1e6
    g = dataclasses.replace(gains, WRC_RATE_FLTT=0.0)
    ctl = ArduPilotWRCStep(g, dt)
    ctl.reset(0.0)
    tar, act = terms["target"], terms["actual"]
    ff0, p0, i0, d0 = (float(terms[k][0]) for k in TERMS)
    ctl.first = False
    ctl.target = float(tar[0])
    ctl.error = p0 / g.WRC_RATE_P if g.WRC_RATE_P != 0.0 else float(tar[0] - act[0])
    ctl.deriv = d0 / g.WRC_RATE_D if g.WRC_RATE_D != 0.0 else 0.0
    ctl.integ = i0
    out0 = ff0 + p0 + i0 + d0
    ctl.limited = out0 >= 100.0 or out0 <= -100.0
    n = len(t)
    got = np.empty((n - 1, 4))
    for k in range(1, n):
        ctl.update(float(act[k]), float(tar[k]))
        got[k - 1] = ctl.used
    logged = np.column_stack([np.asarray(terms[k], dtype=np.float64)[1:] for k in TERMS])
    diff = np.abs(got - logged).max(axis=0) if n > 1 else np.zeros(4)
    return SelfCheck(side, n, dt, ff=float(diff[0]), p=float(diff[1]), i=float(diff[2]),
                     d=float(diff[3]), largest=float(diff.max()),
                     scale=float(np.abs(logged).max()) if n > 1 else 0.0)


def wheel_pid_of(run: FieldRun, gains: ArduPilotWRCGains) -> dict[str, dict[str, np.ndarray]]:
    """What a rover running ``gains`` would log as its wheel-rate terms on ``run``: per side
    the filtered target, the measured rate (the run's ω) and FF, P, I, D [%], from the run's
    own reference and ω at its period (for `trackan.io.write.RoverOutputs.wheel_pid`)."""
    out: dict[str, dict[str, np.ndarray]] = {}
    for side in _SIDES:
        if f"{side}.omega" not in run.data or f"{side}.omega_ref" not in run.data:
            continue
        w = run.side(side, "omega")
        ref = run.side(side, "omega_ref")
        ctl = ArduPilotWRCStep(gains, run.dt)
        ctl.reset(0.0)
        rows = np.empty((len(w), 5))
        for k in range(len(w)):
            ctl.update(float(w[k]), float(ref[k]))
            rows[k, 0] = ctl.target
            rows[k, 1:] = ctl.used
        out[side] = {"target": rows[:, 0], "actual": np.asarray(w, dtype=np.float64),
                     **{c: rows[:, i + 1] for i, c in enumerate(TERMS)}}
    return out
