"""Gains back to the robot: an ArduPilot ``.param`` file and a ROS 2 parameters file.

* ``ardupilot``: Mission Planner's ``.param`` format, one ``NAME,VALUE`` a line and ``#``
  comments, for `trackan.control.ardupilot_wrc` gains: both wheels (``WRC_RATE_*`` and
  ``WRC2_RATE_*``, ``WRC_RATE_MAX`` once, ``WRC_ENABLE = 1``), with a header stating the
  battery voltage taken as 100 % throttle and the rate limit the conversion used.
* ``ros2``: a ROS 2 parameters YAML file (``node_name: ros__parameters: …``) for any registered
  controller: one group per controller (its name with ``-`` as ``_``, ROS 2 parameter names
  allow no hyphen) holding every gain field; loaded with ``--params-file`` or
  ``parameters=[path]`` in a launch file.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from trackan.control.ardupilot_wrc import ArduPilotWRCGains, to_params
from trackan.errors import ConfigError

__all__ = ["EMIT_FORMATS", "ardupilot_param_text", "emit_params", "read_param_file",
           "ros2_yaml_text"]

EMIT_FORMATS = ("ardupilot", "ros2")
_NODE = re.compile(r"[A-Za-z_/][A-Za-z0-9_/]*")


def ardupilot_param_text(gains: Any, header: str = "") -> str:
    """The ``.param`` text of ardupilot-wrc gains (module docstring)."""

    if not isinstance(gains, ArduPilotWRCGains):
        raise ConfigError(f"--emit-params ardupilot writes ardupilot-wrc gains (WRC_RATE_*), "
                          f"not {type(gains).__name__}; use --emit-params ros2 for others")
    lines = [f"# {ln}" for ln in header.splitlines() if ln.strip()]
    lines += [f"# the throttle conversion: 100 % throttle = battery {gains.battery_v:g} V; "
              f"desired rate ±100 % = WRC_RATE_MAX {gains.WRC_RATE_MAX:g} rad/s",
              "# gains in % throttle per rad/s (P, FF), per rad (I), per rad/s² (D); IMAX in %"]
    lines += [f"{k},{_num(v)}" for k, v in to_params(gains).items()]
    return "\n".join(lines) + "\n"


def read_param_file(path: str | Path) -> dict[str, float]:
    """A Mission Planner ``.param`` file: ``NAME,VALUE`` (or ``NAME VALUE``) lines, ``#``
    comments."""
    p = Path(path)
    out: dict[str, float] = {}
    for i, raw in enumerate(p.read_text(encoding="utf-8").splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        parts = re.split(r"[,\s]+", line)
        if len(parts) != 2:
            raise ConfigError(f"{p}:{i}: expected NAME,VALUE, got {raw!r}")
        try:
            out[parts[0]] = float(parts[1])
        except ValueError:
            raise ConfigError(f"{p}:{i}: {parts[1]!r} is not a number") from None
    return out


def _num(v: float) -> str:
    """A float as YAML 1.1 and Mission Planner read it back exactly (``1e-05`` → ``1.0e-05``:
    PyYAML takes an exponent without a dot for a string)."""
    r = repr(float(v))
    if "e" in r and "." not in r.split("e")[0]:
        r = r.replace("e", ".0e", 1)
    return r


def _yaml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        if not math.isfinite(float(v)):
            raise ConfigError(f"a gain of {v!r} cannot go to the robot")
        return _num(float(v))
    return '"' + str(v).replace("\\", "\\\\").replace('"', '\\"') + '"'


def ros2_yaml_text(gains: Mapping[str, Any], node_name: str = "trackan_controller",
                   header: str = "") -> str:
    """A ROS 2 parameters file: controller name → gains (module docstring)."""
    if not _NODE.fullmatch(node_name):
        raise ConfigError(f"--node-name {node_name!r}: a ROS 2 node name is letters, digits, "
                          "_ (and / for a namespace), not starting with a digit")
    lines = [f"# {ln}" for ln in header.splitlines() if ln.strip()]
    lines += [f"{node_name}:", "  ros__parameters:"]
    for name, g in gains.items():
        lines.append(f"    {name.replace('-', '_')}:")
        for k, v in g.to_dict().items():
            lines.append(f"      {k}: {_yaml_value(v)}")
    return "\n".join(lines) + "\n"


def emit_params(fmt: str, gains: Mapping[str, Any], node_name: str = "trackan_controller",
                header: str = "") -> str:
    """The text of ``--emit-params FMT``: ``ardupilot`` (the ardupilot-wrc set in ``gains``)
    or ``ros2`` (every controller in ``gains``)."""
    if fmt == "ardupilot":
        if "ardupilot-wrc" not in gains:
            raise ConfigError("--emit-params ardupilot needs the ardupilot-wrc controller "
                              f"(have {', '.join(gains) or 'none'})")
        return ardupilot_param_text(gains["ardupilot-wrc"], header)
    if fmt == "ros2":
        return ros2_yaml_text(gains, node_name, header)
    raise ConfigError(f"--emit-params {fmt!r}: choose from {', '.join(EMIT_FORMATS)}")
