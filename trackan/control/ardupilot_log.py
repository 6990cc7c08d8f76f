"""The rover's log side of `ardupilot-wrc`, as the controller sees it: its gains from the
log's own parameters (`log_wrc`), and a self-check of the controller against the wheel-rate PID
terms the log holds (`self_check`). The log is read by `trackan.io.ardupilot_log` (the
parameters, the battery voltage, the logged terms as plain values); this module only does the
controller's arithmetic on them.

The self-check replays the gains on the logged target and measured rate, sample by sample
(each logged sample one controller update, its period the logged spacing: the check needs the
terms streamed at the loop rate), starting from the state the first logged sample implies
(I from the logged I, the error from P/P-gain, the derivative from D/D-gain, the limit flag
from FF + P + I + D), and compares FF, P, I and D. The logged target is already filtered, so
the check runs with FLTT off.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from trackan.control.ardupilot_wrc import ArduPilotWRCGains, ArduPilotWRCStep, gains_from_params
from trackan.run import FieldRun

__all__ = ["TERMS", "LogWRC", "SelfCheck", "log_wrc", "self_check", "wheel_pid_of"]

#: the compared terms [% of full throttle]
TERMS = ("ff", "p", "i", "d")
_SIDES = ("left", "right")


@dataclass(frozen=True)
class LogWRC:
    """What a rover log says about its wheel-rate controller.

    Attributes:
        family, params, battery_v: the log's format family, every parameter in it and its
            median battery voltage [V] (None when it has none), as the reader gave them.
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


def log_wrc(family: str, params: Mapping[str, float], battery_v: float | None) -> LogWRC:
    """The wheel-rate gains a rover log's parameters give (``params``, ``battery_v`` the
    median battery voltage [V] or None; `trackan.io.ardupilot_log.read_rover_log`), with the
    notes of what was assumed."""
    vb = battery_v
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
    """Replay ``gains`` on one wheel's logged target and measured rate
    (`trackan.io.ardupilot_log.logged_terms`) and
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
