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
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

import numpy as np
import pandas as pd

from trackan.errors import FieldRunError, LogReadError, ModelError

__all__ = [
    "ABSURD",
    "ABSURD_DEFAULT",
    "DRIVE_SIGNALS",
    "OPTIONAL_SIGNALS",
    "SIDES",
    "SIGNAL_UNITS",
    "TIME_RTOL",
    "FieldRun",
    "ImportReport",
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
    """

    source: str = "memory"
    format: str = "memory"
    start_time: datetime | None = None
    dt: float = 0.01
    vehicle: VehicleGeometry = field(default_factory=VehicleGeometry)
    signal_map: tuple[tuple[str, str], ...] = ()
    import_report: ImportReport = field(default_factory=ImportReport)

    def to_json(self) -> str:
        """Serialise to JSON (used in Parquet metadata)."""
        d = dataclasses.asdict(self)
        d["start_time"] = self.start_time.isoformat() if self.start_time else None
        d["schema_version"] = _SCHEMA_VERSION
        return json.dumps(d, allow_nan=True)

    @classmethod
    def from_json(cls, text: str) -> RunMeta:
        """Inverse of `to_json`. Raises ``ValueError``/``KeyError``/``TypeError`` if malformed."""
        d = json.loads(text)
        if not isinstance(d, dict):
            raise TypeError("run metadata is not a JSON object")
        st = d.get("start_time")
        rep = d.get("import_report") or {}
        return cls(
            source=str(d.get("source", "memory")),
            format=str(d.get("format", "memory")),
            start_time=datetime.fromisoformat(st) if st else None,
            dt=float(d["dt"]),
            vehicle=VehicleGeometry(**d.get("vehicle", {})),
            signal_map=tuple((str(k), str(v)) for k, v in d.get("signal_map", ())),
            import_report=ImportReport(
                sources=tuple(SourceReport(**s) for s in rep.get("sources", ())),
                gaps=tuple((str(g[0]), float(g[1]), float(g[2])) for g in rep.get("gaps", ())),
                derived=tuple(rep.get("derived", ())),
                missing=tuple(rep.get("missing", ())),
                warnings=tuple(rep.get("warnings", ())),
            ),
        )


def _fmt_t(t: float) -> str:
    return f"t = {t:.6g} s"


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
        bad = np.flatnonzero(steps <= 0)
        if bad.size:
            k = int(bad[0])
            raise FieldRunError(
                f"{src}: time is not strictly increasing at {_fmt_t(t[k + 1])} "
                f"(previous sample {_fmt_t(t[k])}); {bad.size} such step(s)"
            )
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

    # -- Parquet ------------------------------------------------------------------------------

    def to_parquet(self, path: str | Path) -> Path:
        """Write data and meta to a Parquet file (meta as JSON in the schema metadata)."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        from trackan._atomic import atomic_write

        table = pa.Table.from_pandas(self.data, preserve_index=True)
        md = dict(table.schema.metadata or {})
        md[_META_KEY] = self.meta.to_json().encode()
        table = table.replace_schema_metadata(md)
        # pyarrow deletes its target when a write fails: write beside it, then rename
        return atomic_write(path, lambda tmp: pq.write_table(table, tmp, compression="zstd"))

    @classmethod
    def read_parquet(cls, path: str | Path) -> FieldRun:
        """Read a FieldRun written by `to_parquet`, or any Parquet table with a ``t`` column.

        Raises `LogReadError` naming the file when it is missing, not Parquet, or malformed.
        """
        import pyarrow as pa
        import pyarrow.parquet as pq

        p = Path(path)
        if not p.is_file():
            raise LogReadError(p, "no such file" if not p.exists() else "not a regular file")
        if p.stat().st_size == 0:
            raise LogReadError(p, "empty file (0 bytes)")
        try:
            table = pq.read_table(p)
        except (pa.ArrowException, OSError) as err:
            raise LogReadError(p, f"not a readable Parquet file ({err})") from err
        raw = (table.schema.metadata or {}).get(_META_KEY)
        try:
            df = table.to_pandas()
        except (pa.ArrowException, ValueError, TypeError, KeyError, IndexError) as err:
            raise LogReadError(p, f"Parquet table cannot be converted: {err}") from err
        if df.index.name != "t" and "t" not in df.columns:
            raise LogReadError(p, "no time column 't' in the Parquet table")
        meta: RunMeta | None = None
        if raw is not None:
            try:
                meta = RunMeta.from_json(raw.decode())
            except (ValueError, KeyError, TypeError, UnicodeDecodeError) as err:
                raise LogReadError(p, f"trackan metadata is malformed ({err})") from err
            meta = dataclasses.replace(meta, source=str(p), format="parquet")
        try:
            return cls.from_frame(df, dt=meta.dt if meta else None, source=str(p), meta=meta)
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

