"""A vehicle file over the geometry a stored run carries (`with_vehicle`): ``open_run(run.parquet,
vehicle=V.toml)``.

A trackan Parquet run stores canonical signals and the geometry they were derived with. A
vehicle file given for it overrides that geometry (the analysis reads `RunMeta.vehicle`), and
what the import derived from the old geometry is derived again, so nothing in the run is left
stale silently:

* per-side speeds the import made from a body twist (``ω = (v ∓ r·B/2)/r_s``, a line of the
  import report's ``derived`` says so with the B and r_s used): when both sides were, v and r
  are recovered exactly from the pair and the pair is made again with the new B and r_s; a side
  without its pair keeps its values, and a warning says they rest on the old geometry;
* signals the map divided by a geometry value (``per = "sprocket_radius"`` …, named in the
  run's signal map): rescaled by old / new.

The import report says what was overridden (each changed length, old → new [m]) and what was
derived again. Lines of the stored report are read by pattern, never evaluated.
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np

from trackan._text import cut
from trackan.io.mapping import load_battery_v, load_vehicle
from trackan.run import SIDES, FieldRun, VehicleGeometry

__all__ = ["with_vehicle"]

_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
#: the line `trackan.io.open` writes for a side's speed derived from a body twist
_TWIST_LINE = re.compile(
    r"^(?P<sig>(?:left|right)\.(?:omega|omega_ref)) = \(.{1,600}\)/r_s with "
    rf"B = (?P<b>{_NUM}) m, r_s = (?P<r>{_NUM}) m \(derived from a body speed and yaw rate[;)]")
_PER = re.compile(r"(?:^| )/(?P<per>sprocket_radius|track_gauge|track_length|track_width)(?: |$)")
#: the import's warning that a twist was turned into speeds with the default geometry
_DEFAULT_GEO = "derived from a body twist with the default TR400 geometry"
_NAMES = {"sprocket_radius": "sprocket radius", "track_gauge": "track gauge",
          "track_length": "track length", "track_width": "track width"}


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= 1e-5 * max(abs(a), abs(b))


def with_vehicle(run: FieldRun, path: Path) -> FieldRun:
    """``run`` with the geometry of the vehicle file ``path`` (module docstring); raises
    `ConfigError` naming the file and the field when the file is malformed or a length is
    zero, not finite or outside `VehicleGeometry.RANGE_M`."""
    new = load_vehicle(path)
    battery = load_battery_v(path)
    old = run.meta.vehicle
    rep = run.meta.import_report
    data = run.data.copy()
    changed = [f"{_NAMES[f.name]} {getattr(old, f.name):g} → {getattr(new, f.name):g} m"
               for f in dataclasses.fields(VehicleGeometry)
               if getattr(old, f.name) != getattr(new, f.name)]
    notes: list[str] = []
    derived = list(rep.derived)
    # signal → (its line, B, r_s, where B's value starts in the line) of its derivation
    twist: dict[str, tuple[int, float, float, int]] = {}
    for i, line in enumerate(derived):
        m = _TWIST_LINE.match(line)
        if m is not None and m["sig"] in data.columns:
            b, r = float(m["b"]), float(m["r"])
            # the stored geometry, when it is the one printed (the line has 6 digits)
            b = old.track_gauge if _close(b, old.track_gauge) else b
            r = old.sprocket_radius if _close(r, old.sprocket_radius) else r
            twist[m["sig"]] = (i, b, r, m.start("b"))
    again: list[str] = []
    stale: list[str] = []
    for kind in ("omega", "omega_ref"):
        left, right = (f"{s}.{kind}" for s in SIDES)
        if left in twist and right in twist and (_close(twist[left][1], twist[right][1])
                                                 and _close(twist[left][2], twist[right][2])):
            _, b, r, _ = twist[left]
            wl, wr = data[left].to_numpy(np.float64), data[right].to_numpy(np.float64)
            v, yaw = r * (wl + wr) / 2, r * (wr - wl) / b
            if (b, r) != (new.track_gauge, new.sprocket_radius):
                data[left] = (v - yaw * new.track_gauge / 2) / new.sprocket_radius
                data[right] = (v + yaw * new.track_gauge / 2) / new.sprocket_radius
                again += [left, right]
            for sig in (left, right):
                i, at = twist[sig][0], twist[sig][3]
                derived[i] = (f"{derived[i][:at]}{new.track_gauge:g} m, r_s = "
                              f"{new.sprocket_radius:g} m (derived from a body speed and yaw "
                              f"rate; geometry of {path})")
        else:
            stale += [s for s in (left, right) if s in twist
                      and (twist[s][1], twist[s][2]) != (new.track_gauge, new.sprocket_radius)]
    for sig, desc in run.meta.signal_map:
        m = _PER.search(desc)
        if m is None or sig not in data.columns or sig in twist:
            continue
        o, n = getattr(old, m["per"]), getattr(new, m["per"])
        if o != n:
            data[sig] = data[sig].to_numpy(np.float64) * (o / n)
            again.append(sig)
            derived.append(f"{sig}: divided by {m['per']} on import; rescaled ×{o / n:.6g} "
                           f"({o:g} → {n:g} m, geometry of {path})")
    what = ", ".join(changed) if changed else "the same lengths as stored"
    line = f"vehicle from {path} overrides the geometry stored in the run: {what}"
    if again:
        line += f"; {', '.join(again)} (derived from the geometry on import) derived again with it"
    notes.append(line)
    if stale:
        notes.append(f"{', '.join(stale)} derived on import from a body twist with B = "
                     f"{twist[stale[0]][1]:g} m, r_s = {twist[stale[0]][2]:g} m and kept as "
                     "they are (the run lacks the other side to recover the twist): they rest "
                     f"on the old geometry; import the log again with --vehicle {path}")
    if battery is not None:
        notes.append(f"battery_v = {battery:g} V of {path} not used: the run stores its "
                     "voltages in V already")
    warnings = [w for w in rep.warnings if not (_DEFAULT_GEO in w and not stale)]
    report = dataclasses.replace(rep, derived=tuple(derived),
                                 warnings=(*warnings, *(cut(x, 1000) for x in notes)))
    meta = dataclasses.replace(run.meta, vehicle=new, import_report=report)
    return FieldRun(data, meta)
