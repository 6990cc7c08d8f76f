"""Reading a log into a FieldRun: `open_run` sniffs the format, resolves the signal map (an
explicit map, a preset, or the automatic choice of `trackan.io.detect`), reads the mapped
sources of the format's family (`trackan.io._collect`), derives and aligns the signals on a
control clock and attaches the import report (`trackan.io._report`)."""

from __future__ import annotations

import dataclasses
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from trackan._text import cut
from trackan.errors import ConfigError, FieldRunError, LogReadError
from trackan.io._collect import COLLECT
from trackan.io._derive import local_xy, pwm_volts
from trackan.io._geometry import with_vehicle
from trackan.io._liberrors import library_errors
from trackan.io._limits import MAX_MEMORY, Budget, cut_error
from trackan.io._report import import_report, median_interval, missing_why, slow_warnings
from trackan.io.align import GAP_PERIODS, Series, align
from trackan.io.ardupilot import read_params
from trackan.io.detect import DRIVE, choose, hint, no_drive_message
from trackan.io.info import raw_inventory
from trackan.io.mapping import (
    PARAM_PRESETS,
    SignalMap,
    SignalSpec,
    load_battery_v,
    load_map,
    load_vehicle,
    preset_map,
)
from trackan.io.sniff import FAMILY, sniff_format
from trackan.run import DRIVE_SIGNALS, SIDES, FieldRun, RunMeta, VehicleGeometry

__all__ = ["AUTO", "open_run"]

#: ``preset`` values that mean "choose by what the log holds" (`trackan.io.detect`).
AUTO = (None, "auto")


def _resolve_map(path: Path, fmt: str, signal_map: str | Path | SignalMap | None,
                 preset: str | None, vehicle: str | Path | None,
                 inv: Any = None) -> tuple[SignalMap, list[Any] | None]:
    """The signal map to read ``path`` with, and (automatic choice only) the ranked presets
    (`trackan.io.detect.Choice`); an explicit map wins over the automatic preset."""
    geo = load_vehicle(vehicle) if vehicle is not None else None
    battery = load_battery_v(vehicle) if vehicle is not None else None
    if signal_map is not None and preset not in AUTO:
        raise ConfigError("give a signal map or a preset, not both")
    if isinstance(signal_map, SignalMap):
        smap = signal_map
        smap = dataclasses.replace(smap, vehicle=geo) if geo else smap
    elif signal_map is not None:
        smap = load_map(signal_map, geo)
    elif preset in AUTO:
        smap, ranked = choose(inv if inv is not None else raw_inventory(path, fmt), FAMILY[fmt],
                              geo)
        return (dataclasses.replace(smap, battery_v=battery) if battery else smap), ranked
    else:
        name = str(preset)
        params = None
        topics = None
        if name in PARAM_PRESETS and FAMILY[fmt] in PARAM_PRESETS[name]:
            params = inv.params if inv is not None else read_params(path, FAMILY[fmt])
        if name == "ros-diff-drive" and FAMILY[fmt] == "ros":
            topics = (inv if inv is not None else raw_inventory(path, fmt)).topics()
        smap = preset_map(name, FAMILY[fmt], geo, params, topics)
    return (dataclasses.replace(smap, battery_v=battery) if battery else smap), None


def open_run(
    path: str | Path,
    *,
    signal_map: str | Path | SignalMap | None = None,
    preset: str | None = None,
    vehicle: str | Path | None = None,
    rate_hz: float = 100.0,
    gap_periods: int = GAP_PERIODS,
    max_memory: int = MAX_MEMORY,
) -> FieldRun:
    """Read any supported log into a FieldRun on a ``rate_hz`` control clock.

    The format is sniffed from the content. ``signal_map`` (a TOML path or `SignalMap`) or
    ``preset`` (default ``"trackan"``) says which sources become which signals; ``vehicle`` is
    a TOML file with the geometry used by derivations (on a trackan Parquet run it overrides
    the stored geometry, and signals the import derived from it are derived again:
    `trackan.io._geometry.with_vehicle`). Each signal's source interval is recorded
    (`ImportReport.source_intervals`), with a warning for a source much slower than the
    control clock (`trackan.io._report.SLOW_PERIODS`). ``max_memory`` [bytes] bounds the
    decoded data in flight (`trackan.io._limits`): a chunk or file that would inflate beyond it,
    or like a decompression bomb, stops the import with one line. Raises `LogReadError` naming
    the file and the problem; damage that leaves data is reported in ``meta.import_report``.
    """
    p = Path(path)
    budget = Budget(max_memory)
    fmt = sniff_format(p)
    if fmt == "parquet":
        run = FieldRun.read_parquet(p, max_memory=max_memory)
        unused = [w for w, given in (("the signal map", signal_map is not None),
                                     (f"preset {preset!r}", preset not in AUTO)) if given]
        if unused:  # an option given must take effect or say why it does not
            rep = run.meta.import_report
            run = FieldRun(run.data, dataclasses.replace(run.meta, import_report=(
                dataclasses.replace(rep, warnings=(*rep.warnings, (
                    f"{p.name}: {' and '.join(unused)} not used: the file is a trackan run, "
                    "whose signals are mapped already (a map or preset reads raw logs)"))))))
        return with_vehicle(run, Path(vehicle)) if vehicle is not None else run
    if not (rate_hz > 0 and np.isfinite(rate_hz)):
        raise ConfigError(f"rate_hz must be finite and > 0, got {rate_hz!r}")
    inv = None
    try:
        if signal_map is None and preset in AUTO:
            inv = raw_inventory(p, fmt, max_memory)
        smap, ranked = _resolve_map(p, fmt, signal_map, preset, vehicle, inv)
        if ranked is not None and inv is not None and not ranked[0].drive:
            raise LogReadError(p, no_drive_message(inv, ranked))
        col = COLLECT[FAMILY[fmt]](p, fmt, smap, budget)
    except (LogReadError, ConfigError):
        raise
    except library_errors() as err:
        line, full = cut_error(err)
        raise LogReadError(p, f"cannot be read as {fmt} ({line})", detail=full) from err
    series: dict[str, Series] = {}
    missing: list[str] = []
    why: dict[str, str] = {}
    derived: list[str] = []
    used: dict[str, SignalSpec] = {}
    geo = smap.vehicle
    default_geo = geo == VehicleGeometry()
    twist: list[str] = []  # signals derived from a body twist with the default geometry
    intervals: dict[str, float] = {}  # signal → median interval of its source's samples [s]
    for sig, top in smap.signals.items():
        spec: SignalSpec | None = top
        level = 0
        fallback: tuple[float, str] | None = None
        while spec is not None:
            t, v = col.series.get(f"{sig}@{level}", ([], []))
            tw, vw = col.series.get(f"{sig}@{level}#with", ([], []))
            if len(t) >= 2 and (spec.with_ is None or len(tw) >= 2):
                break
            spec, level = spec.alt, level + 1
        if spec is None:  # a battery source without data: a nominal voltage, if one is known
            spec, level = top, 0
            while spec is not None:
                t, v = col.series.get(f"{sig}@{level}", ([], []))
                nominal = ((smap.battery_v, "battery_v of the vehicle file")
                           if smap.battery_v is not None else
                           (spec.with_fallback, spec.fallback_from)
                           if spec.with_fallback is not None else None)
                if len(t) >= 2 and spec.derive == "pwm" and nominal is not None:
                    fallback = (float(nominal[0]), nominal[1])
                    tw, vw = np.array([0.0, 1.0]), np.full(2, fallback[0] / spec.with_scale)
                    break
                spec, level = spec.alt, level + 1
        if spec is None:
            missing.append(sig)
            why[sig] = missing_why(sig, top, col, smap.battery_v)
            continue
        if fallback is not None:
            col.warnings.append(f"{sig}: the log has no battery voltage ({spec.with_}); "
                                f"{fallback[0]:g} V from {fallback[1]} used as the battery "
                                "voltage throughout")
        used[sig] = spec
        tt = np.asarray(t, dtype=np.float64)  # an array stays the same object: shared times
        vv = np.asarray(v, dtype=np.float64)
        if spec.scale != 1.0 or spec.offset != 0.0:
            with np.errstate(invalid="ignore", over="ignore"):  # damaged values: align counts
                vv = vv * spec.scale + spec.offset
        if spec.per:
            vv = vv / getattr(geo, spec.per)
        if spec.derive == "rate":
            vv = np.gradient(vv, tt)
            derived.append(f"{sig} = d/dt of {spec.describe()}")
        elif spec.derive in ("skid_left", "skid_right"):
            r = np.interp(tt, np.asarray(tw, dtype=np.float64),
                          np.asarray(vw, dtype=np.float64)) * spec.with_scale
            sgn = -1.0 if spec.derive == "skid_left" else 1.0
            vv = (vv + sgn * r * geo.track_gauge / 2) / geo.sprocket_radius
            ws = f"×{spec.with_scale:g}" if spec.with_scale != 1.0 else ""
            derived.append(f"{sig} = ({spec.source} {'−' if sgn < 0 else '+'} "
                           f"{spec.with_}{ws}·B/2)/r_s with B = {geo.track_gauge:g} m, "
                           f"r_s = {geo.sprocket_radius:g} m (derived from a body speed and "
                           "yaw rate)")
            if default_geo:
                twist.append(sig)
        elif spec.derive == "pwm" and spec.pwm is not None:
            tt, vv = pwm_volts(sig, spec, tt, vv, tw, vw, derived, col.warnings)
        elif spec.derive in ("local_x", "local_y"):
            lon = np.interp(tt, np.asarray(tw, dtype=np.float64),
                            np.asarray(vw, dtype=np.float64)) * spec.with_scale
            vv = local_xy(vv, lon)[0 if spec.derive == "local_x" else 1]
            derived.append(f"{sig} = {'east' if spec.derive == 'local_x' else 'north'} of the "
                           f"first fix from {spec.source} and {spec.with_} (equirectangular)")
        if level > 0:
            derived.append(f"{sig}: primary source had no data; used alternative "
                           f"{spec.describe()}")
        iv = median_interval(tt)
        if spec.derive in ("skid_left", "skid_right"):  # as slow as the slower of the two
            iv = max(iv, median_interval(np.asarray(tw, dtype=np.float64)))
        if iv > 0:
            intervals[sig] = iv
        series[sig] = Series(tt, vv, spec.kind)
    if not series:
        listed = {s.name: s.seen for s in col.sources if s.seen}
        lost = [f"{s.name} lists {s.seen}, {s.decoded} decoded" for s in col.sources
                if s.seen and not s.decoded]
        why_all = (f"; the file lists messages that could not be read ({'; '.join(lost)})"
                   if lost else "" if listed else "; the file has no messages on them")
        more = f"; {hint(inv)}" if inv is not None else ""
        raise LogReadError(p, cut(f"no data for any mapped signal; the map ({smap.name}) needs "
                                  f"{', '.join(sorted(smap.sources()))}{why_all}{more}", 1500))
    try:
        al = align(series, rate_hz, gap_periods, max_bytes=max_memory)
    except ValueError as err:
        raise LogReadError(p, str(err)) from err
    missing += [sig for sig in series if sig not in al.frame.columns]  # left out by align
    drive_missing = [f"{s}.{g}" for s in SIDES for g in DRIVE_SIGNALS
                     if f"{s}.{g}" not in al.frame.columns]
    if twist:
        col.warnings.append(
            f"{', '.join(twist)} derived from a body twist with the default TR400 geometry "
            f"(B = {geo.track_gauge:g} m, r_s = {geo.sprocket_radius:g} m); pass --vehicle "
            "VEHICLE.toml with your robot's track_gauge and sprocket_radius")
    if ranked is not None and not any(c in al.frame.columns for c in DRIVE):
        raise LogReadError(p, cut(f"the drive signals of preset {smap.name} have no data ("
                                  + "; ".join(f"{s}: {why.get(s, 'left out by the alignment')}"
                                              for s in DRIVE if s in smap.signals)
                                  + "); write a starter signal map with `trackan map LOG -o "
                                    "map.toml`, edit it and pass it with --map", 1500))
    slow = slow_warnings(intervals, used, al.frame.columns, rate_hz)
    t_abs = col.base + al.t0
    start = datetime.fromtimestamp(t_abs, tz=UTC) if col.absolute and t_abs > 1e8 else None
    report = import_report(smap, col, al, derived, missing, why, drive_missing)
    report = dataclasses.replace(report, warnings=report.warnings + tuple(slow),
                                 source_intervals=tuple((k, v) for k, v in intervals.items()
                                                        if k in al.frame.columns))
    applied = tuple((k, f"{smap.name}: {v.describe()}") for k, v in used.items())
    meta = RunMeta(source=str(p), format=fmt, start_time=start, dt=1.0 / rate_hz, vehicle=geo,
                   signal_map=applied, import_report=report)
    try:
        return FieldRun.from_frame(al.frame, dt=1.0 / rate_hz, source=str(p), meta=meta,
                                   _owned=True)
    except FieldRunError as err:
        raise LogReadError(p, str(err).removeprefix(f"{p}: ")) from err
