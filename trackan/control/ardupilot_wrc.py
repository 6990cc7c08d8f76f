"""ArduPilot Rover's wheel-rate controller, ``AP_WheelRateControl`` over ``AC_PID``, per wheel.

What it is, read from ArduPilot's own source (repository ``ArduPilot/ardupilot``):

* ``libraries/AP_WheelEncoder/AP_WheelRateControl.cpp`` @ 08b63b03a3f4a52b792765e820b4a416adfec412
  (``get_rate_controlled_throttle``: ``update_all(desired, actual, limit) + get_ff()``, the
  limit flags set from the output of the previous iteration at ±100) and its older form @
  32a4dfb6f5b459c6ec83ad3d8819daee6f49319e (``set_input_filter_all`` on the rate error, one
  ``_RATE_FILT`` filter, I updated only while the output was not limited in the error's
  direction);
* ``libraries/AP_WheelEncoder/AP_WheelRateControl.h`` @ 38b68b27dee865b8cedd1b8cdc284721f787e44d
  (the defaults: RATE_MAX 12 rad/s, FF 8, P 2, I 2, IMAX 1, D 0.01, FILT 0);
* ``libraries/AC_PID/AC_PID.cpp`` @ 00e79c1a8acab395a4f068e626b86bde8855a3cb (``update_all``,
  ``update_i``, ``get_ff``, ``calc_lowpass_alpha_dt``) and ``AC_PID.h`` @
  02d56ea6d52cd839337562d4fa6ab8bede9b340c (FLTT/FLTE/FLTD defaults 0/0/20 Hz in AC_PID, SMAX);
* ``libraries/AR_Motors/AP_MotorsUGV.cpp`` @ 0648118feda7cc2ecbf94294c103eb7cf105cda5
  (``output_skid_steering`` → ``output_throttle(k_throttleLeft/Right, 100·motor, dt)`` →
  ``get_scaled_throttle`` → ``get_rate_controlled_throttle`` → the servo output).

One step of one wheel at the log's control period ``dt`` (ArduPilot passes its main-loop dt),
with every quantity as ArduPilot has it — rates in rad/s, the output in percent of full throttle::

    desired = clip(ω_ref, −RATE_MAX, RATE_MAX)     # the mixer's ±100 % of WRC_RATE_MAX
    first call (reset_filter):  T = desired;  E = T − ω;  D = 0
    otherwise:  E_prev = E
                T += αT·(desired − T)                                   (FLTT)
                E += αE·((T − ω) − E)                                   (FLTE)
                D += αD·((E − E_prev)/dt − D)                           (FLTD)
    update_i:   I = 0 if I gain is 0, else, unless limited (and not shrinking),
                I = clip(I + I_gain·E·dt, −IMAX, IMAX)
                (limited: the last output was ≥ 100 or ≤ −100; the integrator may still move
                toward zero: I > 0 with E < 0 or I < 0 with E > 0)
    out = P·E + I + D_gain·D + FF·T                 [% of full throttle]
    limit for the next step: out ≥ 100 or out ≤ −100

with ``α = dt/(dt + 1/(2π·f))`` (1 when f = 0: the filter is off). The integrator is updated
before the output is formed, as ``update_all`` does.

Volts ↔ throttle: trackan's u is the drive voltage [V]; the ``ardupilot-rover`` preset reads it
as the servo's throttle fraction (−1..1, from PWM) times the battery voltage. So here
``u_raw = out/100 · battery_v`` and the applied command is clipped to ±battery_v (the servo
output's ±100 %) and to the replay's ±u_max. Replaying a rover log, ``battery_v`` and ``u_max``
should both be the log's battery voltage (`gains_from_params` and the CLI do that).

Parameter names: the fields are ArduPilot's own names for instance 0 (``WRC_RATE_*``); a gain
set is applied to each wheel, and `to_params` writes it for both instances (``WRC_RATE_*`` and
``WRC2_RATE_*``). ArduPilot's parameter text says the terms output "−1 to +1", but the code's
output is in percent (its limit is ±100 and the default FF 8 × RATE_MAX 12 = 96): P, FF are
% throttle per rad/s, I % per rad, D % per rad/s², IMAX %. This module follows the code.

Versions matched: ArduPilot Rover 4.1 and later (AC_PID with FLTT/FLTE/FLTD and
``update_all``). Rover 3.x–4.0 (``_RATE_FILT``) is the same law with FLTT = FLTD = 0 and
FLTE = FILT (`gains_from_params` maps it), except that its integrator froze on the sign of the
unfiltered error against the limit side rather than the filtered error against the
integrator. Not modelled: SMAX (the slew limiter; 0, off, by default), MOT_THR_MIN and
MOT_THST_EXPO (both taken as 0, the linear throttle), MOT_SLEWRATE (it acts on the desired
throttle before this controller; the replay's reference is the logged desired rate), the
200 ms timeout reset, and ``update_all``'s return of 0 on a non-finite input (trackan reports
the divergence instead).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from trackan.control._gains import GainsBase, check_finite
from trackan.control._spec import BASE_TRACE, StabilityReport, module_spec
from trackan.errors import ConfigError
from trackan.model.drive import zoh

__all__ = ["PARAM_SUFFIXES", "SPEC", "ArduPilotWRCGains", "ArduPilotWRCStep", "alpha",
           "gains_from_params", "to_params"]

#: field → the parameter suffix after ``WRC_`` / ``WRC2_`` (instance 0 / 1)
PARAM_SUFFIXES: dict[str, str] = {
    "WRC_RATE_FF": "RATE_FF", "WRC_RATE_P": "RATE_P", "WRC_RATE_I": "RATE_I",
    "WRC_RATE_IMAX": "RATE_IMAX", "WRC_RATE_D": "RATE_D", "WRC_RATE_FLTT": "RATE_FLTT",
    "WRC_RATE_FLTE": "RATE_FLTE", "WRC_RATE_FLTD": "RATE_FLTD", "WRC_RATE_MAX": "RATE_MAX",
}


@dataclass(frozen=True, slots=True)
class ArduPilotWRCGains(GainsBase):
    """One wheel's rate controller; defaults are AP_WheelRateControl.h's (FILT 0 → FLTE 0).

    Attributes:
        WRC_RATE_FF: feed-forward on the (filtered) desired rate [% per rad/s].
        WRC_RATE_P: proportional gain [% per rad/s].
        WRC_RATE_I: integral gain [% per rad].
        WRC_RATE_IMAX: integrator limit [%].
        WRC_RATE_D: derivative gain on the filtered error's derivative [% per rad/s²].
        WRC_RATE_FLTT: target filter [Hz] (0 = off).
        WRC_RATE_FLTE: error filter [Hz] (0 = off; Rover 3.x–4.0's ``_RATE_FILT``).
        WRC_RATE_FLTD: derivative filter [Hz] (0 = off).
        WRC_RATE_MAX: the wheel's maximum rate [rad/s]; the desired rate is a percentage of it,
            so it is clipped to ±WRC_RATE_MAX.
        battery_v: the battery voltage [V] that 100 % throttle means (the volts ↔ throttle
            conversion; not an ArduPilot parameter).
    """

    WRC_RATE_FF: float = 8.0
    WRC_RATE_P: float = 2.0
    WRC_RATE_I: float = 2.0
    WRC_RATE_IMAX: float = 1.0
    WRC_RATE_D: float = 0.01
    WRC_RATE_FLTT: float = 0.0
    WRC_RATE_FLTE: float = 0.0
    WRC_RATE_FLTD: float = 0.0
    WRC_RATE_MAX: float = 12.0
    battery_v: float = 24.0

    NAME: ClassVar[str] = "ardupilot-wrc"
    KERNEL_FIELDS: ClassVar[tuple[str, ...]] = (
        "WRC_RATE_FF", "WRC_RATE_P", "WRC_RATE_I", "WRC_RATE_IMAX", "WRC_RATE_D",
        "WRC_RATE_FLTT", "WRC_RATE_FLTE", "WRC_RATE_FLTD", "WRC_RATE_MAX", "battery_v")

    def __post_init__(self) -> None:
        check_finite(self, self.KERNEL_FIELDS)
        for n in ("WRC_RATE_IMAX", "WRC_RATE_FLTT", "WRC_RATE_FLTE", "WRC_RATE_FLTD"):
            if getattr(self, n) < 0:
                raise ConfigError(f"ArduPilotWRCGains.{n} must be >= 0, got {getattr(self, n)!r}")
        if self.WRC_RATE_MAX <= 0:
            raise ConfigError(f"ArduPilotWRCGains.WRC_RATE_MAX must be > 0 (ArduPilot turns a "
                              f"rate limit of 0 into no control), got {self.WRC_RATE_MAX!r}")
        if self.battery_v <= 0:
            raise ConfigError(f"ArduPilotWRCGains.battery_v must be > 0, got {self.battery_v!r}")


def alpha(dt: float, hz: float) -> float:
    """AP_Math's ``calc_lowpass_alpha_dt``: ``dt/(dt + 1/(2π·hz))``; 1 (off) when hz ≤ 0."""
    if hz <= 0.0:
        return 1.0
    return dt / (dt + 1.0 / (2.0 * math.pi * hz))


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else (hi if x > hi else x)


class ArduPilotWRCStep:
    """``AP_WheelRateControl::get_rate_controlled_throttle`` for one wheel (module docstring).

    ``used`` holds the terms of the last step in percent (trace columns ``ff_pct, p_pct,
    i_pct, d_pct``), as ArduPilot logs them: FF·T, P·E, the integrator, D_gain·D."""

    def __init__(self, g: ArduPilotWRCGains, dt: float, u_max: float = 24.0) -> None:
        self.g, self.dt, self.u_max = g, dt, u_max
        self.at, self.ae, self.ad = (alpha(dt, g.WRC_RATE_FLTT), alpha(dt, g.WRC_RATE_FLTE),
                                     alpha(dt, g.WRC_RATE_FLTD))
        self.lim = min(u_max, g.battery_v)
        self.first = True
        self.target = self.error = self.deriv = self.integ = 0.0
        self.limited = False
        self.used: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)

    def reset(self, e0: float) -> None:
        """The first call takes the filters from its inputs (``reset_filter``); I = 0."""
        self.first = True
        self.target = self.error = self.deriv = self.integ = 0.0
        self.limited = False

    def update(self, wm: float, ref: float) -> float:
        """One ``get_rate_controlled_throttle``: the output [% of full throttle]."""
        g, dt = self.g, self.dt
        desired = _clip(ref, -g.WRC_RATE_MAX, g.WRC_RATE_MAX)
        if self.first:
            self.first = False
            self.target = desired
            self.error = desired - wm
            self.deriv = 0.0
        else:
            e_last = self.error
            self.target = self.target + self.at * (desired - self.target)
            self.error = self.error + self.ae * ((self.target - wm) - self.error)
            self.deriv = self.deriv + self.ad * ((self.error - e_last) / dt - self.deriv)
        e, i = self.error, self.integ
        if g.WRC_RATE_I == 0.0:
            i = 0.0
        elif (not self.limited) or (i > 0.0 and e < 0.0) or (i < 0.0 and e > 0.0):
            i = _clip(i + e * g.WRC_RATE_I * dt, -g.WRC_RATE_IMAX, g.WRC_RATE_IMAX)
        self.integ = i
        p, d, ff = e * g.WRC_RATE_P, self.deriv * g.WRC_RATE_D, self.target * g.WRC_RATE_FF
        out = p + i + d + ff
        self.limited = (out >= 100.0) or (out <= -100.0)
        self.used = (ff, p, i, d)
        return out

    def step(self, wm: float, ref: float, dref: float) -> tuple[float, float]:
        u_raw = self.update(wm, ref) * (self.g.battery_v / 100.0)
        return u_raw, _clip(u_raw, -self.lim, self.lim)

    def state_ok(self) -> bool:
        return all(math.isfinite(x) for x in (self.target, self.error, self.deriv, self.integ))


def stability(g: ArduPilotWRCGains, a: float, b: float, dt: float) -> StabilityReport:
    """The roots of the linear loop (no IMAX, no ±100 % limit, no limit flag; the target
    filter is outside the loop): with K = battery_v/100, βx = 1 − αx,
    ``(z − a)(z − 1)(z − βD)(z − βE) + K·b·αE·z·[P(z − 1)(z − βD) + I·dt·z(z − βD) +
    (D·αD/dt)(z − 1)²]``; without the I term (I = 0 clears the integrator) the factor
    (z − 1) is dropped from both sides."""
    P = np.polynomial.Polynomial
    z = P([0.0, 1.0])
    ae, ad = alpha(dt, g.WRC_RATE_FLTE), alpha(dt, g.WRC_RATE_FLTD)
    be, bd = 1.0 - ae, 1.0 - ad
    kb = g.battery_v / 100.0 * b
    kd = g.WRC_RATE_D * ad / dt
    if g.WRC_RATE_I != 0.0:
        char = (z - a) * (z - 1) * (z - bd) * (z - be) + kb * ae * z * (
            g.WRC_RATE_P * (z - 1) * (z - bd) + g.WRC_RATE_I * dt * z * (z - bd)
            + kd * (z - 1) ** 2)
    else:
        char = (z - a) * (z - bd) * (z - be) + kb * ae * z * (
            g.WRC_RATE_P * (z - bd) + kd * (z - 1))
    roots = char.roots()
    rho = float(np.max(np.abs(roots)))
    why = (f"largest closed-loop root |z| = {rho:.4g} of the linear loop (IMAX, the ±100 % "
           "limit and its flag aside)")
    if rho >= 1.0 and kb * kd > 1.0:
        why += f" (derivative term K·b·D·αD/dt = {kb * kd:.3g} > 1)"
    return StabilityReport("ardupilot-wrc", rho < 1.0, rho, tuple(complex(r) for r in roots),
                           reason=why)


def design(m: float, n: float, dt: float) -> tuple[ArduPilotWRCGains, str]:
    """FF for the drive's steady state and PI by internal-model control, in percent of the
    default battery voltage K = battery_v/100 [V/%]: ``FF = n/K``, ``P = m/(τc·K)``,
    ``I = n/(τc·K)`` (the zero cancels the drive's pole, a first-order loop of time constant
    τc), τc = 4·dt doubled until `stability` says stable; IMAX 50 %, D 0, filters off,
    WRC_RATE_MAX and battery_v at their defaults."""

    a, b = zoh(m, n, dt)
    k = ArduPilotWRCGains().battery_v / 100.0
    tau = 4.0 * dt
    for _ in range(8):
        g = ArduPilotWRCGains(WRC_RATE_FF=n / k, WRC_RATE_P=m / (tau * k),
                              WRC_RATE_I=n / (tau * k), WRC_RATE_IMAX=50.0, WRC_RATE_D=0.0)
        if stability(g, a, b, dt).stable:
            break
        tau *= 2.0
    return g, (f"FF = n/K and PI by internal-model control (P = m/(τc·K), I = n/(τc·K), "
               f"τc = {tau:.3g} s = {tau / dt:.3g} periods, K = {g.battery_v:g} V/100 %), "
               "IMAX 50 %, D 0, filters off")


def sample(rng: np.random.Generator) -> ArduPilotWRCGains:
    """A random gain set: filters on and off, I on and off, IMAX small (saturating) to wide."""
    def hz() -> float:
        return 0.0 if rng.random() < 0.4 else float(rng.uniform(0.5, 40.0))

    return ArduPilotWRCGains(
        WRC_RATE_FF=float(rng.uniform(0.0, 10.0)), WRC_RATE_P=float(rng.uniform(0.0, 15.0)),
        WRC_RATE_I=0.0 if rng.random() < 0.2 else float(rng.uniform(0.0, 60.0)),
        WRC_RATE_IMAX=float(rng.choice([1.0, 20.0, 100.0])) if rng.random() < 0.5
        else float(rng.uniform(0.0, 100.0)),
        WRC_RATE_D=0.0 if rng.random() < 0.3 else float(rng.uniform(0.0, 0.1)),
        WRC_RATE_FLTT=hz(), WRC_RATE_FLTE=hz(), WRC_RATE_FLTD=hz(),
        WRC_RATE_MAX=float(rng.uniform(2.0, 20.0)), battery_v=float(rng.uniform(6.0, 30.0)))


def _block_key(g: ArduPilotWRCGains) -> tuple[Any, ...]:
    return ()


def _notes(g: ArduPilotWRCGains) -> tuple[str, ...]:
    return (f"ardupilot-wrc: 100 % throttle = battery_v = {g.battery_v:g} V; SMAX, "
            "MOT_THR_MIN, MOT_THST_EXPO taken as 0 (see trackan.control.ardupilot_wrc)",)


def gains_from_params(params: Mapping[str, float], instance: int = 0,
                      battery_v: float | None = None) -> tuple[ArduPilotWRCGains, list[str]]:
    """The gains of wheel ``instance`` (0: ``WRC_*``, 1: ``WRC2_*``) from a log's parameters,
    and notes: which names were missing (defaults used), legacy ``_RATE_FILT`` mapped to FLTE,
    and the battery voltage used (default: the gains' default)."""
    pre = "WRC_" if instance == 0 else "WRC2_"
    notes: list[str] = []
    kw: dict[str, float] = {}
    missing = []
    for field, suffix in PARAM_SUFFIXES.items():
        # RATE_MAX is one parameter for both wheels (WRC_RATE_MAX)
        name = "WRC_RATE_MAX" if suffix == "RATE_MAX" else pre + suffix
        if name in params:
            kw[field] = float(params[name])
        elif suffix == "RATE_FLTE" and pre + "RATE_FILT" in params:
            kw[field] = float(params[pre + "RATE_FILT"])
            notes.append(f"{pre}RATE_FILT = {kw[field]:g} Hz (Rover 3.x–4.0) taken as the "
                         "error filter FLTE")
        elif not suffix.startswith("RATE_FLT"):
            missing.append(name)
    if missing:
        notes.append(f"not in the log, ArduPilot's defaults used: {', '.join(missing)}")
    if params.get("WRC_ENABLE", 1.0) == 0.0:
        notes.append("the log's WRC_ENABLE is 0: the rover did not run this controller")
    if battery_v is not None:
        kw["battery_v"] = float(battery_v)
    return ArduPilotWRCGains(**kw), notes


def to_params(g: ArduPilotWRCGains) -> dict[str, float]:
    """The gain set as ArduPilot parameters for both wheels (``WRC_RATE_*``, ``WRC2_RATE_*``;
    ``WRC_RATE_MAX`` once), ``WRC_ENABLE = 1`` first."""
    out: dict[str, float] = {"WRC_ENABLE": 1.0}
    for pre in ("WRC_", "WRC2_"):
        for field, suffix in PARAM_SUFFIXES.items():
            if suffix == "RATE_MAX" and pre == "WRC2_":
                continue
            out[pre + suffix] = float(getattr(g, field))
    return out


SPEC = module_spec(globals(), name="ardupilot-wrc", firmware="ardupilot",
                   title="ArduPilot Rover wheel-rate controller (AP_WheelRateControl over AC_PID)",
                   gains=ArduPilotWRCGains, step=ArduPilotWRCStep,
                   trace=(*BASE_TRACE, "ff_pct", "p_pct", "i_pct", "d_pct"))
