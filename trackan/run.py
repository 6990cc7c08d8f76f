"""`FieldRun`: the one data model every stage of trackan takes.

A time-aligned, uniformly sampled run of one vehicle. ``data`` is a pandas DataFrame indexed by
``t`` [s from run start, float64]; columns are the canonical signals below. ``meta`` is a frozen
`RunMeta`.

Canonical signals (units in brackets):

=====================  ==========================================================
``left.omega``         measured left drive-wheel speed [rad/s]
``left.omega_ref``     left drive-wheel speed reference [rad/s]
``left.u``             left armature command voltage [V]
``left.current``       left motor current [A] (optional)
``right.*``            the same for the right track
``v``                  ground speed [m/s] (optional)
``yaw_rate``           yaw rate [rad/s] (optional)
``x``, ``y``           position in local ENU [m] (optional)
``sinkage``            track sinkage [m] (optional)
=====================  ==========================================================
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import stat as stat_mod
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

import numpy as np
import pandas as pd

from trackan._atomic import atomic_write
from trackan.errors import FieldRunError, LogReadError, ModelError

__all__ = [
    "ABSURD",
    "ABSURD_DEFAULT",
    "ALIGN_MAX_STEP",
    "DRIVE_SIGNALS",
    "OPTIONAL_SIGNALS",
    "SIDES",
    "SIGNAL_UNITS",
    "TIME_RTOL",
    "FieldRun",
    "ImportReport",
    "LoggedController",
    "RunMeta",
    "SourceReport",
    "VehicleGeometry",
]

SIDES: tuple[str, str] = ("left", "right")

#: Signals a drive analysis needs, per side.
DRIVE_SIGNALS: tuple[str, ...] = ("omega", "omega_ref", "u")

#: Units of every canonical column.
SIGNAL_UNITS: Mapping[str, str] = {
    **{f"{s}.omega": "rad/s" for s in SIDES},
    **{f"{s}.omega_ref": "rad/s" for s in SIDES},
    **{f"{s}.u": "V" for s in SIDES},
    **{f"{s}.current": "A" for s in SIDES},
    "v": "m/s",
    "yaw_rate": "rad/s",
    "x": "m",
    "y": "m",
    "sinkage": "m",
}

#: |value| beyond which a sample of a canonical signal is damage, not data (UTM-sized
#: positions pass; currents up to 1e5 A).
ABSURD_DEFAULT = 1e4
ABSURD: Mapping[str, float] = {"x": 1e8, "y": 1e8, "left.current": 1e5, "right.current": 1e5}

OPTIONAL_SIGNALS: tuple[str, ...] = tuple(
    c for c in SIGNAL_UNITS if not any(c == f"{s}.{g}" for s in SIDES for g in DRIVE_SIGNALS)
)

#: Uniform-time tolerance: every step of the time index lies within this fraction of ``dt``.
TIME_RTOL = 1e-3
#: A run read with time that jitters about its tick is aligned onto the tick (`FieldRun.on_tick`)
#: when every step is shorter than this many ``dt``; a longer step is a gap, refused.
ALIGN_MAX_STEP = 1.5
#: Commands (held by the actuator between ticks): aligned by the nearest sample, not
#: interpolated.
_HELD = frozenset(f"{s}.{g}" for s in SIDES for g in ("omega_ref", "u"))

_META_KEY = b"trackan.meta"
_SCHEMA_VERSION = 1


@dataclass(frozen=True, slots=True)
class VehicleGeometry:
    """Geometry used for derivations. Defaults are TR400-like (stated, not measured).

    Attributes:
        sprocket_radius: drive sprocket pitch radius r [m].
        track_gauge: centre-to-centre track distance B [m].
        track_length: ground-contact length L [m].
        track_width: track width b [m].
    """

    sprocket_radius: float = 0.12
    track_gauge: float = 0.55
    track_length: float = 0.50
    track_width: float = 0.10

    #: Physical range of every length [m]: a sprocket of a millimetre to a gauge of ten metres.
    RANGE_M = (1e-3, 10.0)

    def __post_init__(self) -> None:
        lo, hi = self.RANGE_M
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ModelError(f"VehicleGeometry.{f.name} must be a finite number > 0, got {v!r}")
            if not lo <= v <= hi:
                raise ModelError(f"VehicleGeometry.{f.name} = {v:g} m is outside the physical "
                                 f"range {lo:g}–{hi:g} m")


@dataclass(frozen=True, slots=True)
class SourceReport:
    """What an importer saw of one source (topic or message type)."""

    name: str
    type: str = ""
    seen: int = 0
    decoded: int = 0
    failed: int = 0
    first_t: float | None = None
    last_t: float | None = None
    rate_hz: float | None = None


@dataclass(frozen=True, slots=True)
class ImportReport:
    """What the import did: per-source counts, gaps, derivations, missing signals, warnings."""

    sources: tuple[SourceReport, ...] = ()
    gaps: tuple[tuple[str, float, float], ...] = ()
    derived: tuple[str, ...] = ()
    missing: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()
    #: canonical signal → the median interval [s] between the samples of the source it was made
    #: from (before the alignment resampled it onto the control clock); a signal made of two
    #: sources (a body speed with a yaw rate) has the longer of the two
    source_intervals: tuple[tuple[str, float], ...] = ()

    def source_interval(self, signal: str) -> float | None:
        """The median source interval [s] of ``signal``, when the import recorded it."""
        return next((v for k, v in self.source_intervals if k == signal), None)


#: the logged controller's gain values: numbers, words and switches, a bounded number of them
_GAIN_VALUE = int | float | str | bool
_MAX_GAINS = 64


@dataclass(frozen=True, slots=True)
class LoggedController:
    """The controller that made a run, as the run's source says (written by the importers and
    the simulator, read by the analysis, the comparison and the report; checked against the log
    before it is believed).

    Attributes:
        name: the controller's registry name (``"aitsm"``, ``"ardupilot-wrc"`` …).
        gains: its gain values by field name (plain numbers, words and switches, as the
            controller's gains class takes them), empty when the source names no gains.
        source: where it was found (``"simulate"``, ``"the log's WRC_* parameters"`` …).
    """

    name: str
    gains: tuple[tuple[str, _GAIN_VALUE], ...] = ()
    source: str = ""

    @classmethod
    def of(cls, name: str, gains: Mapping[str, _GAIN_VALUE], source: str) -> LoggedController:
        return cls(str(name), tuple((str(k), v) for k, v in gains.items()), str(source))

    def gains_dict(self) -> dict[str, _GAIN_VALUE]:
        return dict(self.gains)

    def to_dict(self) -> dict[str, object]:
        return {"name": self.name, "gains": dict(self.gains), "source": self.source}

    @classmethod
    def from_dict(cls, d: object) -> LoggedController:
        """Inverse of `to_dict`; ``ValueError`` (saying which key) when malformed."""
        if not isinstance(d, dict):
            raise ValueError("logged_controller is not an object")
        g = d.get("gains", {})
        if not isinstance(g, dict) or len(g) > _MAX_GAINS:
            raise ValueError("logged_controller.gains is not an object of at most "
                             f"{_MAX_GAINS} values")
        for k, v in g.items():
            if not isinstance(v, int | float | str | bool) or (isinstance(v, str)
                                                                and len(v) > 40):
                raise ValueError(f"logged_controller.gains.{str(k)[:40]}: expected a number, "
                                 "a word or a switch")
        return cls.of(_text(d.get("name"), "logged_controller.name")[:40], g,
                      _text(d.get("source", ""), "logged_controller.source")[:200])


#: the line the simulator wrote in the import report before runs carried `LoggedController`:
#: ``… controller <name> with gains {'k1': 0.5, …}``, read by pattern, never evaluated
_MADE_BY = re.compile(r"(?:^|: )(?:logged )?controller (?P<c>[\w-]{1,40}) with gains "
                      r"(?P<g>\{.*\})\s*$")
_PAIR = re.compile(r"'(?P<k>\w{1,40})':\s*(?P<v>[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|"
                   r"'[\w-]{0,40}'|True|False|inf|nan)\s*(?:,|$)")


def legacy_logged_controller(derived: Sequence[str]) -> LoggedController | None:
    """The logged controller of a run written before runs carried one, from the simulator's
    import-report line (every pair must match its pattern; nothing is evaluated), or None."""
    for line in derived:
        mt = _MADE_BY.search(line)
        if mt is None:
            continue
        body = mt["g"].strip()
        if len(body) > 4000:
            continue
        body = body[1:-1].strip()
        out: dict[str, _GAIN_VALUE] = {}
        pos = 0
        while pos < len(body):
            m = _PAIR.match(body, pos)
            if m is None:
                break
            v = m["v"]
            out[m["k"]] = (v[1:-1] if v.startswith("'") else v == "True"
                           if v in ("True", "False") else float(v))
            pos = m.end()
            while pos < len(body) and body[pos] == " ":
                pos += 1
        else:
            return LoggedController.of(mt["c"], out, "the simulator, as its import report says")
    return None


@dataclass(frozen=True, slots=True)
class RunMeta:
    """Metadata of a FieldRun.

    Attributes:
        source: where the run came from (a path, or ``"memory"``).
        format: the source format (``"parquet"``, ``"mcap"``, ``"memory"`` …).
        start_time: absolute time of ``t = 0`` (UTC), when known.
        dt: control period [s].
        vehicle: geometry used for derivations.
        signal_map: canonical signal → source description, as applied.
        import_report: what the importer saw and did.
        logged_controller: the controller that made the run, when its source says.
    """

    source: str = "memory"
    format: str = "memory"
    start_time: datetime | None = None
    dt: float = 0.01
    vehicle: VehicleGeometry = field(default_factory=VehicleGeometry)
    signal_map: tuple[tuple[str, str], ...] = ()
    import_report: ImportReport = field(default_factory=ImportReport)
    logged_controller: LoggedController | None = None

    def to_json(self) -> str:
        """Serialise to JSON (used in Parquet metadata)."""
        d = dataclasses.asdict(self)
        d["start_time"] = self.start_time.isoformat() if self.start_time else None
        d["schema_version"] = _SCHEMA_VERSION
        d["logged_controller"] = (self.logged_controller.to_dict()
                                  if self.logged_controller is not None else None)
        return json.dumps(d, allow_nan=True)

    @classmethod
    def from_json(cls, text: str) -> RunMeta:
        """Inverse of `to_json`. Raises ``ValueError`` (saying which key) if malformed: every
        value is checked for its type, so nothing malformed reaches a printer."""
        try:
            d = json.loads(text)
        except RecursionError as err:
            raise ValueError("run metadata nests too deep") from err
        if not isinstance(d, dict):
            raise ValueError("run metadata is not a JSON object")
        st = d.get("start_time")
        rep = d.get("import_report") or {}
        if not isinstance(rep, dict):
            raise ValueError("import_report is not an object")
        veh = d.get("vehicle", {})
        if not isinstance(veh, dict) or not all(
                isinstance(v, int | float) and not isinstance(v, bool) for v in veh.values()):
            raise ValueError("vehicle is not an object of numbers")
        try:
            vehicle = VehicleGeometry(**veh)
        except TypeError as err:
            raise ValueError(f"vehicle: {err}") from err
        dt = d.get("dt")
        if isinstance(dt, bool) or not isinstance(dt, int | float):
            raise ValueError(f"dt is not a number: {str(dt)[:40]!r}")
        if st is not None and not isinstance(st, str):
            raise ValueError("start_time is not a string")
        return cls(
            source=_text(d.get("source", "memory"), "source"),
            format=_text(d.get("format", "memory"), "format"),
            start_time=datetime.fromisoformat(st) if st else None,
            dt=float(dt),
            vehicle=vehicle,
            signal_map=tuple((_text(k, "signal_map"), _text(v, "signal_map"))
                             for k, v in _pairs(d.get("signal_map", ()), "signal_map")),
            import_report=ImportReport(
                sources=tuple(_source(s) for s in _list(rep.get("sources", ()), "sources")),
                gaps=tuple(_gap(g) for g in _list(rep.get("gaps", ()), "gaps")),
                derived=tuple(_text(x, "derived") for x in _list(rep.get("derived", ()),
                                                                 "derived")),
                missing=tuple(_text(x, "missing") for x in _list(rep.get("missing", ()),
                                                                 "missing")),
                warnings=tuple(_text(x, "warnings") for x in _list(rep.get("warnings", ()),
                                                                   "warnings")),
                source_intervals=tuple(_interval(p) for p in _pairs(
                    rep.get("source_intervals", ()), "source_intervals")),
            ),
            logged_controller=(LoggedController.from_dict(lc)
                               if (lc := d.get("logged_controller")) is not None else
                               legacy_logged_controller(
                                   [x for x in rep.get("derived", ()) if isinstance(x, str)])),
        )


def _text(v: object, key: str) -> str:
    if not isinstance(v, str):
        raise ValueError(f"{key}: expected text, got {type(v).__name__}")
    return v


def _list(v: object, key: str) -> list[object]:
    if not isinstance(v, list | tuple):
        raise ValueError(f"{key}: expected a list, got {type(v).__name__}")
    return list(v)


def _num(v: object, key: str, *, none: bool = False, whole: bool = False) -> float | None:
    if v is None and none:
        return None
    if isinstance(v, bool) or not isinstance(v, int | float) or (whole and not
                                                                   isinstance(v, int)):
        raise ValueError(f"{key}: expected a number, got {str(v)[:40]!r}")
    return v


def _pairs(v: object, key: str) -> list[tuple[object, object]]:
    out = []
    for p in _list(v, key):
        if not isinstance(p, list | tuple) or len(p) != 2:
            raise ValueError(f"{key}: expected [name, text] pairs")
        out.append((p[0], p[1]))
    return out


def _gap(g: object) -> tuple[str, float, float]:
    if not isinstance(g, list | tuple) or len(g) != 3:
        raise ValueError("gaps: expected [signal, start, end] triples")
    return _text(g[0], "gaps"), float(_num(g[1], "gaps") or 0.0), float(_num(g[2], "gaps") or 0.0)


def _interval(p: tuple[object, object]) -> tuple[str, float]:
    v = _num(p[1], "source_intervals")
    if v is None or not (math.isfinite(v) and v > 0):
        raise ValueError(f"source_intervals: expected a positive number of seconds, got {v!r}")
    return _text(p[0], "source_intervals"), float(v)


def _source(s: object) -> SourceReport:
    if not isinstance(s, dict):
        raise ValueError("sources: expected objects")
    bad = set(s) - {f.name for f in dataclasses.fields(SourceReport)}
    if bad:
        raise ValueError(f"sources: unknown key(s) {', '.join(sorted(map(str, bad)))[:80]}")
    ints = {k: _num(s.get(k, 0), f"sources.{k}", whole=True) for k in ("seen", "decoded",
                                                                       "failed")}
    if any(v is not None and v < 0 for v in ints.values()):
        raise ValueError("sources: negative counts")
    return SourceReport(
        name=_text(s.get("name", ""), "sources.name"), type=_text(s.get("type", ""),
                                                                  "sources.type"),
        seen=int(ints["seen"] or 0), decoded=int(ints["decoded"] or 0),
        failed=int(ints["failed"] or 0),
        first_t=_num(s.get("first_t"), "sources.first_t", none=True),
        last_t=_num(s.get("last_t"), "sources.last_t", none=True),
        rate_hz=_num(s.get("rate_hz"), "sources.rate_hz", none=True))


def _fmt_t(t: float) -> str:
    return f"t = {t:.6g} s"


def _check_increasing(src: str, t: np.ndarray, steps: np.ndarray, why: str = "") -> None:
    """Raise `FieldRunError` at the first step of ``t`` that does not increase."""
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        k = int(bad[0])
        raise FieldRunError(
            f"{src}: time is not strictly increasing at {_fmt_t(t[k + 1])} "
            f"(previous sample {_fmt_t(t[k])}); {bad.size} such step(s){why}")


class FieldRun:
    """A time-aligned, uniformly sampled run (see the module docstring for columns)."""

    __slots__ = ("data", "meta")

    def __init__(self, data: pd.DataFrame, meta: RunMeta) -> None:
        self.data = data
        self.meta = meta

    def __repr__(self) -> str:
        n = len(self.data)
        span = float(self.data.index[-1] - self.data.index[0]) if n else 0.0
        return (
            f"FieldRun(source={self.meta.source!r}, format={self.meta.format!r}, "
            f"samples={n}, duration={span:.3f} s, dt={self.meta.dt:g} s, "
            f"columns={list(self.data.columns)})"
        )

    # -- construction -------------------------------------------------------------------------

    @classmethod
    def from_frame(
        cls,
        df: pd.DataFrame,
        *,
        dt: float | None = None,
        source: str = "memory",
        meta: RunMeta | None = None,
        _owned: bool = False,
    ) -> FieldRun:
        """Build a FieldRun from a DataFrame indexed by ``t`` [s] (or with a ``t`` column).

        ``dt`` defaults to the median step of the index. Values are converted to float64; the
        frame is copied, never shared (``_owned``: the caller built the frame for this run and
        hands it over, as the importers do, so no copy is made). No validation beyond the
        index is done here: call `validate` for the checks a task needs.
        """
        if not isinstance(df, pd.DataFrame):
            raise FieldRunError(f"{source}: expected a pandas DataFrame, got {type(df).__name__}")
        frame = df if _owned else df.copy()
        if frame.index.name != "t":
            if "t" in frame.columns:
                frame = frame.set_index("t")
            else:
                raise FieldRunError(
                    f"{source}: the frame needs a time index named 't' [s] (or a 't' column); "
                    f"index is {frame.index.name!r}"
                )
        try:
            frame.index = pd.Index(np.asarray(frame.index, dtype=np.float64), name="t")
            frame = frame.astype(np.float64)
        except (TypeError, ValueError) as err:
            raise FieldRunError(f"{source}: columns and index must be numeric: {err}") from err
        frame.columns = [str(c) for c in frame.columns]
        if len(frame) < 2:
            raise FieldRunError(f"{source}: a run needs at least 2 samples, got {len(frame)}")
        if dt is None:
            steps = np.diff(frame.index.to_numpy())
            dt = float(np.median(steps))
        if not (math.isfinite(dt) and dt > 0):
            raise FieldRunError(f"{source}: control period dt must be finite and > 0, got {dt!r}")
        if meta is None:
            meta = RunMeta(source=source, format="memory", dt=float(dt))
        else:
            meta = dataclasses.replace(meta, dt=float(dt))
        return cls(frame, meta)

    # -- access -------------------------------------------------------------------------------

    @property
    def t(self) -> np.ndarray:
        """Time [s] as a float64 array."""
        return self.data.index.to_numpy(dtype=np.float64)

    @property
    def dt(self) -> float:
        """Control period [s]."""
        return self.meta.dt

    @property
    def duration(self) -> float:
        """Span of the time index [s]."""
        t = self.t
        return float(t[-1] - t[0]) if len(t) else 0.0

    def side(self, side: str, signal: str) -> np.ndarray:
        """The column ``<side>.<signal>`` as a float64 array (raises `FieldRunError` if absent)."""
        col = f"{side}.{signal}"
        if col not in self.data.columns:
            raise FieldRunError(f"{self.meta.source}: column {col!r} is missing")
        return self.data[col].to_numpy(dtype=np.float64)

    def window(self, t0: float | None = None, t1: float | None = None) -> FieldRun:
        """The samples with ``t0 <= t <= t1`` (copy), same meta."""
        t = self.t
        lo = -math.inf if t0 is None else t0
        hi = math.inf if t1 is None else t1
        keep = (t >= lo) & (t <= hi)
        return FieldRun(self.data.loc[keep].copy(), self.meta)

    # -- checks -------------------------------------------------------------------------------

    def validate(
        self,
        require: Iterable[str] = (),
        *,
        sides: Sequence[str] = SIDES,
        drive: bool = False,
    ) -> FieldRun:
        """Check the run and return it; raise `FieldRunError` naming column, time and problem.

        Checks: time index strictly increasing and uniform (every step within ``TIME_RTOL``·dt
        of ``dt``), finite time; the required columns present (``drive=True`` adds
        ``omega, omega_ref, u`` for each of ``sides``), finite in every sample and within the
        physical range of `ABSURD`.
        """
        src = self.meta.source
        t = self.t
        if len(t) < 2:
            raise FieldRunError(f"{src}: a run needs at least 2 samples, got {len(t)}")
        if not np.all(np.isfinite(t)):
            k = int(np.flatnonzero(~np.isfinite(t))[0])
            raise FieldRunError(f"{src}: time index is not finite at sample {k}")
        steps = np.diff(t)
        _check_increasing(src, t, steps)
        dt = self.meta.dt
        off = np.flatnonzero(np.abs(steps - dt) > TIME_RTOL * dt)
        if off.size:
            k = int(off[0])
            raise FieldRunError(
                f"{src}: time is not uniform at {_fmt_t(t[k + 1])}: step {steps[k]:.6g} s "
                f"vs dt = {dt:.6g} s (tolerance {TIME_RTOL:g}·dt); {off.size} such step(s) "
                "— gaps must be split or re-aligned first"
            )
        cols = list(require)
        if drive:
            cols += [f"{s}.{g}" for s in sides for g in DRIVE_SIGNALS]
        missing = [c for c in cols if c not in self.data.columns]
        if missing:
            raise FieldRunError(
                f"{src}: missing column(s) {', '.join(missing)}; present: "
                f"{', '.join(self.data.columns) or '(none)'}"
            )
        for c in dict.fromkeys(cols):
            v = self.data[c].to_numpy(dtype=np.float64)
            nf = np.flatnonzero(~np.isfinite(v))
            if nf.size:
                k = int(nf[0])
                raise FieldRunError(
                    f"{src}: column {c!r} is not finite ({v[k]!r}) at {_fmt_t(t[k])}; "
                    f"{nf.size} non-finite sample(s)"
                )
            limit = ABSURD.get(c, ABSURD_DEFAULT)
            ab = np.flatnonzero(np.abs(v) > limit)
            if ab.size:
                k = int(ab[0])
                raise FieldRunError(
                    f"{src}: column {c!r} holds an absurd value ({v[k]:.3g}, beyond ±{limit:g})"
                    f" at {_fmt_t(t[k])}; {ab.size} such sample(s)"
                )
        return self

    def on_tick(self) -> FieldRun:
        """The run on its uniform control grid ``t0 + k·dt``: itself when its time is uniform
        already (every step within ``TIME_RTOL``·dt), else a copy aligned onto the grid.

        Timestamps that jitter about a tick are what a real logger writes. ``t0`` is the first
        sample's time, ``dt`` the run's period (`RunMeta.dt`: the stored one, or the median
        step), and the grid ends at the last sample. Continuous signals are interpolated
        linearly onto it; commands (``omega_ref``, ``u``: held between ticks) take the nearest
        sample. The jitter (max and rms distance of the samples from the tick [ms], the share
        of steps off it) is said in a warning of the import report. What cannot be aligned is
        refused with a `FieldRunError`: time that does not increase, or a step longer than
        `ALIGN_MAX_STEP`·dt (a gap: the data inside it are not in the run).
        """
        src = self.meta.source
        t = self.t
        dt = self.meta.dt
        if len(t) < 2 or not np.all(np.isfinite(t)):
            return self  # validate says what is wrong
        steps = np.diff(t)
        off = np.abs(steps - dt) > TIME_RTOL * dt
        if not off.any():
            return self
        _check_increasing(src, t, steps, " — a run is aligned onto its tick only when its time "
                          "increases")
        gap = np.flatnonzero(steps > ALIGN_MAX_STEP * dt)
        if gap.size:
            k = int(gap[0])
            raise FieldRunError(
                f"{src}: time is not uniform at {_fmt_t(t[k + 1])}: step {steps[k]:.6g} s "
                f"vs dt = {dt:.6g} s, more than {ALIGN_MAX_STEP:g}·dt; {gap.size} such step(s)"
                f" — jitter shorter than that is aligned onto the tick, gaps must be split "
                "first")
        n = int(np.floor((t[-1] - t[0]) / dt + 1e-9)) + 1
        grid = t[0] + dt * np.arange(n)
        near = np.clip(np.searchsorted(t, grid), 1, len(t) - 1)
        near -= ((grid - t[near - 1]) < (t[near] - grid)).astype(near.dtype)  # the nearer one
        cols = {}
        for c in self.data.columns:
            v = self.data[c].to_numpy(dtype=np.float64)
            cols[c] = v[near] if c in _HELD else np.interp(grid, t, v)
        frame = pd.DataFrame(cols, index=pd.Index(grid, name="t"), columns=self.data.columns)
        dev = t - t[0] - dt * np.round((t - t[0]) / dt)
        dev -= np.median(dev)
        rep = self.meta.import_report
        line = (f"time jitters about its {dt * 1e3:.4g} ms tick (max {np.abs(dev).max() * 1e3:.3g}"
                f" ms, rms {float(np.sqrt(np.mean(dev**2))) * 1e3:.3g} ms from it; "
                f"{off.mean():.0%} of {steps.size} steps off it by more than "
                f"{TIME_RTOL:g}·dt): aligned onto t0 + k·{dt * 1e3:.4g} ms ({len(t)} samples → "
                f"{n}), continuous signals interpolated linearly, commands (references, "
                "voltages) from the nearest sample")
        meta = dataclasses.replace(self.meta, import_report=dataclasses.replace(
            rep, warnings=(*rep.warnings, line)))
        return FieldRun(frame, meta)

    # -- Parquet ------------------------------------------------------------------------------

    def to_parquet(self, path: str | Path) -> Path:
        """Write data and meta to a Parquet file (meta as JSON in the schema metadata)."""
        import pyarrow as pa  # lazy: pyarrow only for Parquet
        import pyarrow.parquet as pq  # lazy: pyarrow only for Parquet


        table = pa.Table.from_pandas(self.data, preserve_index=True)
        md = dict(table.schema.metadata or {})
        md[_META_KEY] = self.meta.to_json().encode()
        table = table.replace_schema_metadata(md)
        # pyarrow deletes its target when a write fails: write beside it, then rename
        return atomic_write(path, lambda tmp: pq.write_table(table, tmp, compression="zstd"))

    @classmethod
    def read_parquet(cls, path: str | Path, *, max_memory: int = 1 << 30) -> FieldRun:
        """Read a FieldRun written by `to_parquet`, or any Parquet table with a ``t`` column.

        The footer is checked first: a table whose rows × columns as float64 exceed
        ``max_memory`` [bytes] is refused before anything is read. A datetime index (or ``t``
        column) becomes seconds from its first row (its start the run's start time), and an
        index out of order is sorted; both are said in the import report's warnings. Raises
        `LogReadError` naming the file when it is missing, not Parquet, or malformed. Time that
        jitters about the run's tick is aligned onto it (`on_tick`, said in a warning); a gap
        longer than `ALIGN_MAX_STEP`·dt or time that does not increase is refused.
        """

        import pyarrow as pa  # lazy: pyarrow only for Parquet
        import pyarrow.parquet as pq  # lazy: pyarrow only for Parquet

        p = Path(path)
        try:
            st = p.stat()
        except OSError as err:
            raise LogReadError(p, "no such file") from err
        if not stat_mod.S_ISREG(st.st_mode):
            raise LogReadError(p, "not a regular file")
        if st.st_size == 0:
            raise LogReadError(p, "empty file (0 bytes)")
        try:
            pf = pq.ParquetFile(p)
            rows, ncol = pf.metadata.num_rows, pf.metadata.num_columns
            raw = (pf.schema_arrow.metadata or {}).get(_META_KEY)
        except (pa.ArrowException, OSError, UnicodeDecodeError) as err:  # a damaged footer
            raise LogReadError(p, f"not a readable Parquet file ({str(err)[:200]})",
                               detail=str(err)) from err
        need = 2 * rows * max(ncol, 1) * 8
        if need > max_memory:
            raise LogReadError(p, f"the table holds {rows} rows × {ncol} columns ({need / 1e9:.3g}"
                                  f" GB as float64), beyond the reading budget of "
                                  f"{max_memory / 1e9:.3g} GB (max_memory); not read")
        if raw is not None and len(raw) > 16 << 20:
            raise LogReadError(p, f"trackan metadata is {len(raw)} bytes, more than a run's "
                                  "metadata can be")
        meta: RunMeta | None = None
        if raw is not None:
            try:
                meta = RunMeta.from_json(raw.decode())
            except (ValueError, UnicodeDecodeError, ModelError) as err:
                raise LogReadError(p, f"trackan metadata is malformed ({str(err)[:200]})",
                                   detail=str(err)) from err
            meta = dataclasses.replace(meta, source=str(p), format="parquet")
        try:
            table = pf.read()
            df = table.to_pandas()
        except (pa.ArrowException, OSError, ValueError) as err:
            raise LogReadError(p, f"Parquet table cannot be converted: {str(err)[:200]}",
                               detail=str(err)) from err
        if df.index.name != "t":
            if "t" not in df.columns:
                raise LogReadError(p, "no time column 't' in the Parquet table")
            df = df.set_index("t")
        notes: list[str] = []
        idx = df.index
        if isinstance(idx, pd.DatetimeIndex):
            t0 = idx[0] if len(idx) else None
            secs: object = (idx - idx.min()).total_seconds() if len(idx) else []
            df.index = pd.Index(np.asarray(secs, dtype=np.float64), name="t")
            notes.append(f"the time index was datetimes; converted to seconds from "
                         f"{idx.min()}")
            if meta is not None and meta.start_time is None and t0 is not None:
                start = idx.min().to_pydatetime()
                meta = dataclasses.replace(meta, start_time=start)
        elif not (pd.api.types.is_numeric_dtype(idx.dtype) or idx.dtype == object):
            raise LogReadError(p, f"the time column 't' is {idx.dtype}, not seconds")
        if len(df) > 1 and not df.index.is_monotonic_increasing:
            try:
                df = df.sort_index(kind="stable")
            except TypeError as err:
                raise LogReadError(p, f"the time column 't' cannot be ordered ({err})") from err
            notes.append("the time index was out of order; rows sorted by t")
        if notes:
            base = meta or RunMeta(source=str(p), format="parquet")
            rep = dataclasses.replace(base.import_report,
                                      warnings=base.import_report.warnings + tuple(notes))
            meta = dataclasses.replace(base, import_report=rep)
        try:
            return cls.from_frame(df, dt=meta.dt if meta and raw is not None else None,
                                  source=str(p), meta=meta, _owned=True).on_tick()
        except FieldRunError as err:
            raise LogReadError(p, str(err).removeprefix(f"{p}: ")) from err

    def equals(self, other: FieldRun, *, rtol: float = 0.0, atol: float = 0.0) -> bool:
        """Same columns, same index and values within tolerance, same meta."""
        if list(self.data.columns) != list(other.data.columns) or self.meta != other.meta:
            return False
        if self.data.shape != other.data.shape:
            return False
        return bool(
            np.allclose(self.t, other.t, rtol=rtol, atol=atol)
            and np.allclose(self.data.to_numpy(), other.data.to_numpy(), rtol=rtol, atol=atol,
                            equal_nan=True)
        )

