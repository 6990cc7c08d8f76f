"""The ``ardupilot-rover`` preset: a skid-steer ArduPilot Rover's logs (DataFlash ``.bin`` and
MAVLink ``.tlog``) into the drive signals, using the vehicle's own parameters from the log.

Which servo output drives which track is read from the log: the channel ``n`` whose
``SERVOn_FUNCTION`` is 73 (ThrottleLeft) feeds ``left``, 74 (ThrottleRight) ``right``. Its PWM
is normalised with that channel's ``SERVOn_MIN/TRIM/MAX`` (and ``SERVOn_REVERSED``) to a
throttle in [-1, 1] — ``(pwm − trim)/(max − trim)`` above trim, ``(pwm − trim)/(trim − min)``
below — and multiplied by the battery voltage to give the drive voltage u [V].

Sources (DataFlash; tlog):

* ω per side: ``WENC.Dist0/Dist1``; ``WHEEL_DISTANCE.distance[0/1]`` — d/dt ÷ r_s;
* u per side: ``RCOU.Cn`` × ``BAT.Volt`` (instance 0); ``SERVO_OUTPUT_RAW.servon_raw`` ×
  ``SYS_STATUS.voltage_battery`` [mV];
* ω_ref per side: ``THR.DesSpeed`` (or ``PIDA.Tar``) and ``STER.DesTurnRate`` [deg/s] through
  the skid-steer kinematics; ``PID_TUNING.desired`` on axes WHEEL_LEFT (7) / WHEEL_RIGHT (8);
* current per side: ``ESC.Curr`` of instance n−1; ``ESC_TELEMETRY_1_TO_4.current[n−1]`` [cA];
* x, y: ``GPS.Lat/Lng`` (Status ≥ 3, a 3D fix); ``GPS_RAW_INT.lat/lon`` [degE7] (fix_type ≥
  3) — east/north [m] of the first fix;
* v, yaw_rate: ``THR.Speed``, ``STER.TurnRate`` [deg/s]; ``VFR_HUD.groundspeed``,
  ``ATTITUDE.yawspeed``.

A log without battery voltage (no ``BAT``; no ``SYS_STATUS``) still gives u when a nominal
voltage is known: ``battery_v`` of the vehicle file (`trackan.io.mapping.load_battery_v`) or,
failing that, the first positive of the log's ``MOT_BAT_VOLT_MAX`` (the full-pack voltage of
ArduPilot's thrust compensation, where the firmware has it; Rover does not), ``BATT_ARM_VOLT``
(the least voltage to arm), ``BATT_LOW_VOLT`` and ``BATT_CRT_VOLT`` (the failsafe thresholds,
0 = disabled). The thresholds are lower bounds of the pack's voltage, so the import report
warns which one was used; with none of them the report says why u is missing.

Wheel encoder 0 is taken as the left track and 1 as the right (ArduPilot's convention for
skid-steer rovers). Missing parameters fall back to ArduPilot's defaults (1100/1500/1900) and
are named in the import report; a log without ThrottleLeft/ThrottleRight outputs (an Ackermann
rover: GroundSteering 26 and Throttle 70) is reported as such.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from trackan.io.mavlink import DFStats, TlogStats, read_dataflash, read_tlog

__all__ = ["BATTERY_PARAMS", "THROTTLE_LEFT", "THROTTLE_RIGHT", "nominal_battery",
           "read_params", "rover_doc"]

THROTTLE_LEFT = 73
THROTTLE_RIGHT = 74
_PWM_DEFAULTS = {"MIN": 1100.0, "TRIM": 1500.0, "MAX": 1900.0}
_FUNCTION_NAMES = {26: "GroundSteering", 70: "Throttle", 73: "ThrottleLeft",
                   74: "ThrottleRight"}


def read_params(path: Path, family: str) -> dict[str, float]:
    """The parameters stored in a log: DataFlash ``PARM`` records or tlog ``PARAM_VALUE``
    messages (the last value of each name wins, as on the vehicle)."""
    names: Any
    values: Any
    if family == "dataflash":
        tab = read_dataflash(path, {"PARM"}, DFStats()).get("PARM", {})
        names, values = tab.get("Name", ()), tab.get("Value", ())
    else:
        _, rec = read_tlog(path, {"PARAM_VALUE"}, TlogStats())["PARAM_VALUE"]
        names = rec["param_id"] if rec.size else ()
        values = rec["param_value"] if rec.size else ()
    out: dict[str, float] = {}
    for nm, val in zip(names, values, strict=True):
        key = bytes(nm).split(b"\x00", 1)[0].decode("ascii", "replace")
        if key and np.isfinite(val):
            out[key] = float(val)
    return out


#: Parameters that give a nominal battery voltage [V], best first (module docstring).
BATTERY_PARAMS = ("MOT_BAT_VOLT_MAX", "BATT_ARM_VOLT", "BATT_LOW_VOLT", "BATT_CRT_VOLT")


def nominal_battery(params: Mapping[str, float]) -> tuple[float, str] | None:
    """(voltage [V], where it comes from) from the log's parameters, or None."""
    for key in BATTERY_PARAMS:
        v = params.get(key)
        if v is not None and 1.0 <= v <= 1000.0:
            return v, f"the log's {key} parameter"
    return None


def _channels(params: Mapping[str, float]) -> dict[int, int]:
    """SERVOn_FUNCTION value → n (the first channel with that function)."""
    out: dict[int, int] = {}
    for n in range(1, 17):
        f = params.get(f"SERVO{n}_FUNCTION")
        if f is not None and float(f).is_integer():
            out.setdefault(int(f), n)
    return out


def rover_doc(params: Mapping[str, float], family: str
              ) -> tuple[dict[str, Any], list[str], list[str]]:
    """The signal-map document of the ``ardupilot-rover`` preset for this log's parameters,
    notes for the import report (channels chosen) and warnings (defaults used, what cannot be
    mapped)."""
    df = family == "dataflash"
    notes: list[str] = []
    warns: list[str] = []
    chans = _channels(params)
    nominal = nominal_battery(params)
    sig: dict[str, Any] = {}
    sk = "with_scale"
    for side, fn, idx in (("left", THROTTLE_LEFT, 0), ("right", THROTTLE_RIGHT, 1)):
        sig[f"{side}.omega"] = {
            "source": f"WENC:Dist{idx}" if df else f"WHEEL_DISTANCE:distance[{idx}]",
            "derive": "rate", "per": "sprocket_radius", "kind": "continuous"}
        if df:
            ref = {"source": "THR:DesSpeed", "derive": f"skid_{side}",
                   "with": "STER:DesTurnRate", sk: np.pi / 180, "kind": "command",
                   "or": {"source": "PIDA:Tar", "derive": f"skid_{side}",
                          "with": "STER:DesTurnRate", sk: np.pi / 180, "kind": "command"}}
        else:
            ref = {"source": f"PID_TUNING:desired[axis={7 + idx}]", "kind": "command"}
        sig[f"{side}.omega_ref"] = ref
        n = chans.get(fn)
        if n is None:
            have = ", ".join(f"SERVO{c}_FUNCTION = {f} ({_FUNCTION_NAMES.get(f, 'other')})"
                             for f, c in sorted(chans.items(), key=lambda kv: kv[1]) if f)
            warns.append(f"no output has SERVOn_FUNCTION = {fn} "
                         f"({_FUNCTION_NAMES[fn]}): {side}.u and {side}.current are not mapped"
                         + (f" (the log has {have})" if have else
                            " (the log holds no SERVOn_FUNCTION parameters)"))
            continue
        pwm = []
        for key in ("MIN", "TRIM", "MAX"):
            val = params.get(f"SERVO{n}_{key}")
            if val is None:
                val = _PWM_DEFAULTS[key]
                warns.append(f"SERVO{n}_{key} not in the log; ArduPilot's default {val:g} used")
            pwm.append(val)
        if not pwm[0] < pwm[2] or not pwm[0] <= pwm[1] <= pwm[2]:
            warns.append(f"SERVO{n}_MIN/TRIM/MAX = {pwm} are inconsistent; defaults used")
            pwm = list(_PWM_DEFAULTS.values())
        rev = bool(params.get(f"SERVO{n}_REVERSED", 0.0))
        notes.append(f"{side}.u from servo output {n} (SERVO{n}_FUNCTION = {fn}, PWM "
                     f"{pwm[0]:g}/{pwm[1]:g}/{pwm[2]:g}{', reversed' if rev else ''})")
        fb: dict[str, Any] = {}
        if nominal is not None:
            fb = {"with_fallback": nominal[0], "fallback_from": nominal[1]}
        if df:
            u = {"source": f"RCOU:C{n}", "derive": "pwm", "pwm": pwm, "reversed": rev,
                 "with": "BAT:Volt[Inst=0]", "kind": "command",
                 "or": {"source": f"RCOU:C{n}", "derive": "pwm", "pwm": pwm, "reversed": rev,
                        "with": "BAT:Volt", "kind": "command", **fb}}
            cur: dict[str, Any] = {"source": f"ESC:Curr[Instance={n - 1}]"}
        else:
            u = {"source": f"SERVO_OUTPUT_RAW:servo{n}_raw", "derive": "pwm", "pwm": pwm,
                 "reversed": rev, "with": "SYS_STATUS:voltage_battery", sk: 1e-3,
                 "kind": "command", **fb}
            cur = ({"source": f"ESC_TELEMETRY_1_TO_4:current[{n - 1}]", "scale": 0.01}
                   if n <= 4 else {"source": f"ESC_TELEMETRY_5_TO_8:current[{n - 5}]",
                                   "scale": 0.01})
        sig[f"{side}.u"] = u
        sig[f"{side}.current"] = cur
    if df:
        sig["x"] = {"source": "GPS:Lat[Status>=3]", "derive": "local_x",
                    "with": "GPS:Lng[Status>=3]"}
        sig["y"] = {"source": "GPS:Lat[Status>=3]", "derive": "local_y",
                    "with": "GPS:Lng[Status>=3]"}
        sig["v"] = {"source": "THR:Speed"}
        sig["yaw_rate"] = {"source": "STER:TurnRate", "scale": np.pi / 180}
    else:
        sig["x"] = {"source": "GPS_RAW_INT:lat[fix_type>=3]", "scale": 1e-7,
                    "derive": "local_x", "with": "GPS_RAW_INT:lon[fix_type>=3]", sk: 1e-7}
        sig["y"] = {"source": "GPS_RAW_INT:lat[fix_type>=3]", "scale": 1e-7,
                    "derive": "local_y", "with": "GPS_RAW_INT:lon[fix_type>=3]", sk: 1e-7}
        sig["v"] = {"source": "VFR_HUD:groundspeed"}
        sig["yaw_rate"] = {"source": "ATTITUDE:yawspeed"}
    if "WENC_RADIUS" in params:
        notes.append(f"the log's WENC_RADIUS is {params['WENC_RADIUS']:g} m: WENC distances "
                     "are in metres at that radius; ω divides them by the vehicle's "
                     "sprocket_radius")
    return {"signals": sig}, notes, warns
