"""Compare field runs: the paper's Table 2 across runs, and the prediction audit.

`compare_runs(runs, gains_for=...)` takes several logs of the same robot, each driven by one
controller, and returns a `Comparison`:

* **the runs** (`Comparison.runs_table`): each run's logged controller and gains — from
  ``gains_for`` (a gains file or mapping naming one controller), else from what the run's
  metadata says made it (`trackan.run.LoggedController`), else from an ArduPilot log's own
  ``WRC_*`` parameters; a run whose controller is not known is still compared on its measured
  metrics and listed as ``controller unknown``; a log that cannot be read is listed with its reason
  and left out of the rest;
* **Table 2 across runs** (`Comparison.table2`): each run's measured metrics (the engine's
  ``logged`` rows: `trackan.engine.replay` with ``logged=True``) per side and criterion, with
  the improvement over a baseline run (`trackan.metrics.improvement`: ``(baseline − run) /
  baseline``, positive when the run does better; every criterion here is lower-is-better);
* **the prediction audit** (`Comparison.audit`): from every log i, the replay of every run j's
  controller with run j's gains — through `trackan.analysis.analyse.analyse`, the code path of
  ``trackan replay``, so the plant is the one `trackan.analysis.plant_choice.choose_plant`
  picks — against run j's measured metrics: the relative error ``(predicted − measured) /
  measured`` of RMSE, MAXE and tv_rate per side, and, where the replay's metrics carry
  intervals (columns ``rmse_lo``/``rmse_hi``, …), whether the measured value lies inside. The
  pair i = j is the replay of the logged controller on its own log (status ``self``). A replay
  predicts a controller on the *logged* references: a pair whose references differ (RMS
  difference above ``ref_tol`` of the reference's RMS on a side, or durations that differ) is
  marked ``other references`` and carries no errors;
* **the ranking** (`Comparison.ranking`): per log i and side, the runs ordered by RMSE as
  measured and as predicted from log i (the self-replay standing for run i), and whether the
  orders agree.

``Comparison.to_dict()`` is the ``trackan compare --json`` document, schema `SCHEMA`::

    {"schema": "trackan.analysis.compare/1", "baseline": NAME, "ref_tol": float,
     "runs":    [{"name", "path", "controller", "controller_source", "gains", "status",
                  "error", "samples", "duration_s", "dt_s"}],
     "table2":  [{"side", "criterion", "unit", "run", "controller", "value",
                  "baseline_value", "improvement_pct"}],
     "audit":   [{"from_run", "run", "side", "controller", "status", "plant_source",
                  "measured_<m>", "predicted_<m>", "predicted_<m>_lo", "predicted_<m>_hi",
                  "<m>_err", "<m>_inside"  for <m> in rmse, maxe, tv_rate}],
     "ranking": [{"from_run", "side", "by", "measured", "predicted", "agrees", "runs"}],
     "plants":  [{"from_run", "plant_source", "plant_model", "plant": {side: {"m", "n"}}}],
     "notes":   [str]}

Every key is always present; a value that does not exist is null (an error where the measured
value is 0, an interval the replay does not give, a run with no controller). ``status`` of a
run: ``ok``, ``controller unknown``, ``no measured metrics (...)`` or ``unreadable: ...``; of an
audit row: ``prediction``, ``self``, ``other references: ...``, ``controller unknown``,
``no replay: ...``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np
import pandas as pd

from trackan.analysis.analyse import analyse
from trackan.analysis.files import read_gains
from trackan.control import CONTROLLERS, coerce_gains, spec_of
from trackan.engine.core import _logged_rows, fit_cutoff
from trackan.errors import ConfigError, LogReadError, TrackanError
from trackan.io import open_run
from trackan.metrics import DEFAULT_THRESHOLDS, METRIC_COLUMNS, improvement
from trackan.run import SIDES, FieldRun

__all__ = ["AUDITED", "CRITERIA", "DEFAULT_REF_TOL", "SCHEMA", "ComparedRun", "Comparison",
           "compare_runs", "logged_controller", "references_agree"]

#: The ``--json`` schema name and version.
SCHEMA = "trackan.analysis.compare/1"
#: The criteria of Table 2 across runs (the logged rows' numeric metrics), all lower-is-better.
CRITERIA: tuple[str, ...] = ("rmse", "maxe", "iae", "energy", "tv_rate", "hf_share",
                             "reversal_rate", "saturated_share")
#: The metrics the prediction audit checks.
AUDITED: tuple[str, ...] = ("rmse", "maxe", "tv_rate")
#: RMS difference of two runs' references, as a share of the reference's RMS, under which
#: they count as the same references.
DEFAULT_REF_TOL = 0.02
UNITS: Mapping[str, str] = {"rmse": "rad/s", "maxe": "rad/s", "iae": "rad", "energy": "V²·s",
                            "tv_rate": "V/s", "hf_share": "–", "reversal_rate": "1/s",
                            "saturated_share": "–"}

@dataclass(frozen=True)
class ComparedRun:
    """One run of a comparison.

    Attributes:
        name: short unique name (the file name; the whole label when names repeat).
        label: the run as given (its path, or a FieldRun's ``meta.source``).
        run: the FieldRun (None when it could not be read).
        controller: its logged controller (None: not known).
        gains: that controller's gains dataclass (None when unknown).
        controller_source: where controller and gains came from.
        error: why the log could not be read, else None.
        measured: its measured metrics, indexed by side (the engine's ``logged`` rows), or
            None when the log lacks ω, ω_ref or u.
        measured_note: why there are no measured metrics.
    """

    name: str
    label: str
    run: FieldRun | None
    controller: str | None
    gains: Any
    controller_source: str
    error: str | None = None
    measured: pd.DataFrame | None = None
    measured_note: str | None = None

    @property
    def status(self) -> str:
        """``ok``, ``unreadable: …``, ``no measured metrics (…)`` or ``controller unknown``."""
        if self.error is not None:
            return f"unreadable: {self.error}"
        if self.measured is None:
            return f"no measured metrics ({self.measured_note or 'the log lacks ω, ω_ref or u'})"
        if self.controller is None:
            return "controller unknown"
        return "ok"


# -- what made a run -----------------------------------------------------------------------------


def logged_controller(run: FieldRun, path: str | Path | None = None
                      ) -> tuple[str, Any, str] | None:
    """(controller, gains, where it was found) of the controller that made ``run``, when the
    run says: its metadata (`trackan.run.LoggedController`, as the simulator and the importers
    record it), or an ArduPilot log's own ``WRC_*`` parameters (``path``, the log). None when
    nothing says."""

    lc = run.meta.logged_controller
    if lc is not None and lc.name in CONTROLLERS:
        try:
            gains = coerce_gains(lc.name, lc.gains_dict(), where="the run's metadata")
        except (ValueError, TypeError, ConfigError):
            gains = None
        if gains is not None:
            return lc.name, gains, f"the run's metadata ({lc.source})"
    if path is not None:
        from trackan.analysis.firmware import read_log_wrc  # lazy: a rover log only

        try:
            info = read_log_wrc(path)
        except (OSError, ValueError, TrackanError):
            return None
        if info is not None and info.found:
            return "ardupilot-wrc", info.gains["left"], "the log's WRC_* parameters"
    return None


def _gains_of(value: Any, where: str) -> tuple[str, Any]:
    """A ``gains_for`` value (a gains file, a mapping controller → gains of one controller,
    or a gains dataclass) → (controller, gains)."""

    if isinstance(value, str | Path):

        doc: Mapping[str, Any] = read_gains(Path(value))
        where = str(value)
    elif isinstance(value, Mapping):
        doc = value
    else:
        sp = spec_of(value)
        return sp.name, value
    if len(doc) != 1:
        raise ConfigError(f"{where}: the gains of one run name one controller (one table); "
                          f"found {len(doc)}: {', '.join(map(str, doc)) or 'none'}")
    (name, g), = doc.items()
    return str(name), coerce_gains(str(name), g, where=f"{where} [{name}]")


# -- references -----------------------------------------------------------------------------------


def references_agree(a: FieldRun, b: FieldRun, tol: float = DEFAULT_REF_TOL
                     ) -> tuple[bool, str]:
    """Do ``a`` and ``b`` run the same per-side references? (agree, why not).

    They agree when their durations differ by at most two periods (or ``tol`` of the longer),
    and on each side the RMS difference of ω_ref (``b``'s interpolated onto ``a``'s clock over
    the common span) is at most ``tol`` times the RMS of ``a``'s ω_ref."""
    for r in (a, b):
        missing = [s for s in SIDES if f"{s}.omega_ref" not in r.data.columns]
        if missing:
            return False, f"{r.meta.source} has no ω_ref on the {', '.join(missing)} side"
    ta, tb = a.t - a.t[0], b.t - b.t[0]
    da, db = a.duration, b.duration
    if abs(da - db) > max(2 * max(a.dt, b.dt), tol * max(da, db)):
        return False, f"durations {da:.4g} s and {db:.4g} s"
    end = min(da, db)
    keep = ta <= end + 1e-9
    for s in SIDES:
        ra = a.side(s, "omega_ref")[keep]
        rb = np.interp(ta[keep], tb, b.side(s, "omega_ref"))
        ok = np.isfinite(ra) & np.isfinite(rb)
        if not ok.any():
            return False, f"no finite ω_ref on the {s} side"
        diff = float(np.sqrt(np.mean((ra[ok] - rb[ok]) ** 2)))
        scale = float(np.sqrt(np.mean(ra[ok] ** 2)))
        if diff > tol * scale + 1e-12:
            share = diff / scale if scale > 0 else math.inf
            return False, f"{s} ω_ref differs by {share:.1%} RMS (tolerance {tol:.1%})"
    return True, ""


# -- the comparison -------------------------------------------------------------------------------


def _rel(pred: float, meas: float) -> float | None:
    if not (math.isfinite(pred) and math.isfinite(meas)):
        return None
    if meas == 0.0:
        return 0.0 if pred == 0.0 else None
    return (pred - meas) / meas


def _num(v: Any) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return math.nan
    return x


def _order(values: Mapping[str, float]) -> list[str]:
    return [k for k, _ in sorted(values.items(), key=lambda kv: (kv[1], kv[0]))]


@dataclass(frozen=True)
class Comparison:
    """The result of `compare_runs` (module docstring).

    Attributes:
        runs: the runs, in the order given.
        baseline: the name of the baseline run of Table 2.
        predictions: one row per (from_run, run, side) replay: ``controller``, ``status``,
            ``plant_source`` and the replay's metric columns (any ``<m>_lo``/``<m>_hi``
            intervals it carries included).
        plants: from_run → (plant source, side → DriveParams) of its replays: the coupled
            plant's drives when the replays ran on it (`plant_models` says which).
        plant_models: from_run → the plant its replays ran on (``"coupled, dead time …"`` or
            ``"one-track"``).
        ref_tol: the reference tolerance used.
        notes: what could not be done and why.
    """

    runs: tuple[ComparedRun, ...]
    baseline: str | None
    predictions: pd.DataFrame
    plants: Mapping[str, tuple[str, Mapping[str, Any]]] = field(default_factory=dict)
    plant_models: Mapping[str, str] = field(default_factory=dict)
    ref_tol: float = DEFAULT_REF_TOL
    notes: tuple[str, ...] = ()

    def run(self, name: str) -> ComparedRun:
        """The run named ``name``."""
        for r in self.runs:
            if r.name == name:
                return r
        raise KeyError(f"no run {name!r}; have {[r.name for r in self.runs]}")

    def runs_table(self) -> pd.DataFrame:
        """One row per run: name, path, controller, controller_source, status, samples,
        duration_s, dt_s."""
        rows = []
        for r in self.runs:
            rows.append({"name": r.name, "path": r.label, "controller": r.controller,
                         "controller_source": r.controller_source, "status": r.status,
                         "samples": None if r.run is None else len(r.run.data),
                         "duration_s": None if r.run is None else r.run.duration,
                         "dt_s": None if r.run is None else r.run.dt})
        return pd.DataFrame(rows, dtype=object)

    def _measured(self) -> list[ComparedRun]:
        return [r for r in self.runs if r.measured is not None]

    def table2(self, wide: bool = False) -> pd.DataFrame:
        """Table 2 across runs. Long form (default): one row per (side, criterion, run) with
        ``controller, unit, value, baseline_value, improvement_pct`` (100 ×
        `trackan.metrics.improvement`, positive when the run beats the baseline). ``wide``:
        indexed by (side, criterion) with ``unit``, one column per run and one
        ``improvement_pct <run>`` per run other than the baseline."""
        runs = self._measured()
        base = next((r for r in runs if r.name == self.baseline), None)
        rows = []
        for side in SIDES:
            for crit in CRITERIA:
                b = (_num(base.measured.loc[side, crit])
                     if base is not None and base.measured is not None
                     and side in base.measured.index else math.nan)
                for r in runs:
                    if r.measured is None or side not in r.measured.index:
                        continue
                    v = _num(r.measured.loc[side, crit])
                    imp = (100.0 * float(improvement(b, v))  # type: ignore[arg-type]
                           if math.isfinite(b) and math.isfinite(v) else math.nan)
                    rows.append({"side": side, "criterion": crit, "unit": UNITS[crit],
                                 "run": r.name, "controller": r.controller, "value": v,
                                 "baseline_value": b, "improvement_pct": imp})
        long = pd.DataFrame(rows, columns=["side", "criterion", "unit", "run", "controller",
                                           "value", "baseline_value", "improvement_pct"])
        if not wide:
            return long
        out = long.pivot_table(index=["side", "criterion"], columns="run", values="value",
                               sort=False)
        names = [r.name for r in runs]
        out = out[[n for n in names if n in out.columns]]
        out.columns.name = None
        for n in names:
            if n == self.baseline:
                continue
            sub = long[long["run"] == n].set_index(["side", "criterion"])["improvement_pct"]
            out[f"improvement_pct {n}"] = sub
        out.insert(0, "unit", [UNITS[c] for c in out.index.get_level_values("criterion")])
        return out

    def audit(self) -> pd.DataFrame:
        """The prediction audit: one row per (from_run, run, side) replay, and one per run
        whose controller is not known (module docstring; columns of the ``audit`` records)."""
        cols = ["from_run", "run", "side", "controller", "status", "plant_source"]
        for m in AUDITED:
            cols += [f"measured_{m}", f"predicted_{m}", f"predicted_{m}_lo",
                     f"predicted_{m}_hi", f"{m}_err", f"{m}_inside"]
        rows: list[dict[str, Any]] = []
        by_name = {r.name: r for r in self.runs}
        for rec in self.predictions.to_dict(orient="records"):
            tgt = by_name[rec["run"]]
            row = {k: rec.get(k) for k in cols[:6]}
            judged = rec["status"] in ("prediction", "self")
            for m in AUDITED:
                meas = (_num(tgt.measured.loc[rec["side"], m]) if tgt.measured is not None
                        else math.nan)
                pred = _num(rec.get(m))
                lo, hi = _num(rec.get(f"{m}_lo")), _num(rec.get(f"{m}_hi"))
                row[f"measured_{m}"] = meas
                row[f"predicted_{m}"] = pred
                row[f"predicted_{m}_lo"] = lo
                row[f"predicted_{m}_hi"] = hi
                row[f"{m}_err"] = _rel(pred, meas) if judged else None
                row[f"{m}_inside"] = (bool(lo <= meas <= hi) if judged and math.isfinite(lo)
                                      and math.isfinite(hi) and math.isfinite(meas) else None)
            rows.append(row)
        for r in self.runs:
            if r.run is not None and r.controller is None:
                rows.append({**dict.fromkeys(cols), "run": r.name,
                             "status": "controller unknown"})
        return pd.DataFrame(rows, columns=cols)

    def ranking(self, by: str = "rmse") -> pd.DataFrame:
        """Per log and side: the runs (by controller; ``controller (run)`` when two runs share
        one) ordered by ``by`` as measured
        and as predicted from that log, and whether the orders agree; over the runs whose
        pair with the log is a prediction (or self) with a finite predicted and measured
        value, when there are at least two."""
        aud = self.audit()
        ok = aud[aud["status"].isin(["prediction", "self"])]
        rows = []
        by_name = {r.name: r for r in self.runs}
        for (src, side), grp in ok.groupby(["from_run", "side"], sort=False):
            meas: dict[str, float] = {}
            pred: dict[str, float] = {}
            for rec in grp.to_dict(orient="records"):
                mv, pv = _num(rec[f"measured_{by}"]), _num(rec[f"predicted_{by}"])
                if not (math.isfinite(mv) and math.isfinite(pv)):
                    continue
                meas[rec["run"]], pred[rec["run"]] = mv, pv
            if len(meas) < 2:
                continue
            ctrl = [by_name[n].controller for n in meas]
            tag = ({n: str(by_name[n].controller) for n in meas} if len(set(ctrl)) == len(ctrl)
                   else {n: f"{by_name[n].controller} ({n})" for n in meas})
            mo = [tag[n] for n in _order(meas)]
            po = [tag[n] for n in _order(pred)]
            rows.append({"from_run": src, "side": side, "by": by, "measured": " < ".join(mo),
                         "predicted": " < ".join(po), "agrees": mo == po, "runs": len(mo)})
        return pd.DataFrame(rows, columns=["from_run", "side", "by", "measured", "predicted",
                                           "agrees", "runs"])

    def to_dict(self) -> dict[str, Any]:
        """The ``--json`` document (schema in the module docstring)."""
        runs = []
        for r, rec in zip(self.runs, self.runs_table().to_dict(orient="records"), strict=True):
            runs.append({**rec, "gains": None if r.gains is None else r.gains.to_dict(),
                         "error": r.error})
        plants = [{"from_run": k, "plant_source": src,
                   "plant_model": self.plant_models.get(k),
                   "plant": {s: {"m": p.m, "n": p.n} for s, p in pl.items()}}
                  for k, (src, pl) in self.plants.items()]
        return {"schema": SCHEMA, "baseline": self.baseline, "ref_tol": self.ref_tol,
                "runs": runs, "table2": _records(self.table2()),
                "audit": _records(self.audit()), "ranking": _records(self.ranking()),
                "plants": plants, "notes": list(self.notes)}


def _records(df: pd.DataFrame) -> list[dict[str, Any]]:
    out = []
    for rec in df.to_dict(orient="records"):
        out.append({str(k): _plain(v) for k, v in rec.items()})
    return out


def _plain(v: Any) -> Any:
    if v is None:
        return None
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


# -- building it ----------------------------------------------------------------------------------


def _names(labels: Sequence[str]) -> list[str]:
    """Short unique names: the file name; the whole label when file names repeat; ``#k``
    after a label given more than once."""
    short = [Path(x).name or x for x in labels]
    names = [s if short.count(s) == 1 else lab for s, lab in zip(short, labels, strict=True)]
    out: list[str] = []
    for nm in names:
        out.append(nm if nm not in out and names.count(nm) == 1 else f"{nm}#{len(out) + 1}")
    return out


def _find(key: Any, labels: Sequence[str], names: Sequence[str], what: str) -> int:
    k = str(key)
    for i, (lab, nm) in enumerate(zip(labels, names, strict=True)):
        if k in (lab, nm):
            return i
    kp = Path(k).absolute()
    for i, lab in enumerate(labels):
        if Path(lab).absolute() == kp:
            return i
    raise ConfigError(f"{what} {k}: names a log not given (logs: {', '.join(labels)})")


def _logged_frame(metrics: pd.DataFrame) -> pd.DataFrame | None:
    if "logged" not in metrics.index.get_level_values("controller"):
        return None
    out = metrics.loc["logged"]
    return out if isinstance(out, pd.DataFrame) else None


def _measured_only(run: FieldRun, opts: Mapping[str, Any]) -> pd.DataFrame | None:
    """A log's measured metrics when no replay ran on it: the engine's logged rows (the one
    definition of them), on the same window and limit."""

    rows = _logged_rows(run, SIDES, float(opts.get("u_max", 24.0)), opts.get("window"),
                        fit_cutoff(10.0, run.dt)[0], DEFAULT_THRESHOLDS)
    if not rows:
        return None
    return pd.DataFrame(rows).set_index("side")[list(METRIC_COLUMNS)]


def _rounds(targets: Sequence[tuple[int, str, Any]]) -> list[dict[str, tuple[Any, list[int]]]]:
    """Replays of one log, grouped so each round gives each controller one gain set
    (``analyse`` replays one set per controller): round → controller → (gains, run indices).
    Runs with equal gain sets share a replay."""
    rounds: list[dict[str, tuple[Any, list[int]]]] = []
    for j, c, g in targets:
        placed = False
        for rd in rounds:
            if c in rd and rd[c][0] == g:
                rd[c][1].append(j)
                placed = True
                break
        if placed:
            continue
        for rd in rounds:
            if c not in rd:
                rd[c] = (g, [j])
                placed = True
                break
        if not placed:
            rounds.append({c: (g, [j])})
    return rounds


def compare_runs(
    runs: Sequence[FieldRun | str | Path],
    gains_for: Mapping[Any, Any] | None = None,
    *,
    baseline: Any = None,
    plant: Any = None,
    identify: bool = True,
    ref_tol: float = DEFAULT_REF_TOL,
    u_max: float = 24.0,
    window: tuple[float, float] | None = None,
    preset: str | None = None,
    signal_map: Any = None,
    vehicle: Any = None,
    plant_model: str = "auto",
) -> Comparison:
    """Compare field runs (module docstring).

    Args:
        runs: FieldRuns or log paths (any supported format), in the order shown.
        gains_for: run (its path as given, its file name, or a FieldRun's ``meta.source``) →
            its logged controller's gains: a gains TOML path, a mapping ``{controller:
            gains}`` with one controller, or a gains dataclass. Takes precedence over what
            the run itself says.
        baseline: the run Table 2's improvements are relative to (default the first run
            with measured metrics).
        plant: a plant for every replay instead of `trackan.analysis.analyse.choose_plant`'s rule
            (DriveParams or side → DriveParams).
        plant_model: the replays' plant model (`trackan.analysis.analyse.analyse`: ``"one-track"``,
            ``"auto"`` or ``"coupled"``).
        identify: identify the plant on each log (the default plant rule needs it).
        ref_tol: references tolerance (`references_agree`).
        u_max: command limit [V]; window: (t0, t1) [s] of the metrics.
        preset, signal_map, vehicle: how to read raw logs (`trackan.io.open_run`).

    Raises:
        ConfigError: no runs, a ``gains_for`` or ``baseline`` naming a run not given, a bad
            gains file, or a baseline that has no measured metrics. A log that cannot be
            read is not an error: it is listed with its reason.
    """

    if not runs:
        raise ConfigError("compare needs at least one run")
    if not (math.isfinite(ref_tol) and ref_tol >= 0):
        raise ConfigError(f"ref_tol must be finite and >= 0, got {ref_tol!r}")
    labels = [r.meta.source if isinstance(r, FieldRun) else str(r) for r in runs]
    names = _names(labels)
    given: dict[int, tuple[str, Any, str]] = {}
    for key, value in (gains_for or {}).items():
        i = _find(key, labels, names, "gains_for")
        c, g = _gains_of(value, f"gains_for {key}")
        src = f"gains file {value}" if isinstance(value, str | Path) else "given"
        given[i] = (c, g, src)
    notes: list[str] = []
    loaded: list[tuple[FieldRun | None, str | None]] = []
    for r in runs:
        if isinstance(r, FieldRun):
            loaded.append((r, None))
            continue

        try:
            loaded.append((open_run(Path(r), preset=preset, signal_map=signal_map,
                                    vehicle=vehicle), None))
        except LogReadError as err:
            loaded.append((None, err.reason))
    made: list[tuple[str | None, Any, str]] = []
    paths = [None if isinstance(r, FieldRun) else r for r in runs]
    for i, (fr, _err) in enumerate(loaded):
        if i in given:
            c, g, src = given[i]
            if fr is not None:
                said = logged_controller(fr, paths[i])
                if said is not None and said[0] != c:
                    notes.append(f"{names[i]}: {src} names {c}, but {said[2]} says {said[0]};"
                                 f" using {c}")
            made.append((c, g, src))
            continue
        said = logged_controller(fr, paths[i]) if fr is not None else None
        made.append(said if said is not None else (None, None, "unknown"))
    opts = {"u_max": u_max, "window": window}
    # each log's own controller and gains, when known: the coupled replay calibrates on them
    own = [(c, g) if c is not None else None for c, g, _ in made]
    targets = [(j, c, g) for j, (c, g, _) in enumerate(made)
               if c is not None and loaded[j][0] is not None]
    readable = {j: fr for j, (fr, _err) in enumerate(loaded) if fr is not None}
    measured: dict[int, pd.DataFrame | None] = {}
    pred_rows: list[dict[str, Any]] = []
    plants: dict[str, tuple[str, Mapping[str, Any]]] = {}
    models: dict[str, str] = {}
    agree: dict[tuple[int, int], tuple[bool, str]] = {}
    for i, (fr, _err) in enumerate(loaded):
        if fr is None:
            continue
        for j, _c, _g in targets:
            if i == j:
                agree[(i, j)] = (True, "")
            else:
                agree[(i, j)] = references_agree(fr, readable[j], ref_tol)
        for rd in _rounds(targets):
            gains = {c: g for c, (g, _) in rd.items()}
            try:
                an = analyse(fr, identify=identify and plant is None, controllers=list(gains),
                             gains=gains, plant=plant, replay_options=opts,
                             logged=own[i], plant_model=plant_model)
            except TrackanError as err:
                for c, (_g, js) in rd.items():
                    for j in js:
                        pred_rows += [{"from_run": names[i], "run": names[j], "side": s,
                                       "controller": c, "status": f"no replay: {err}",
                                       "plant_source": None} for s in SIDES]
                continue
            res = an.result
            if res is None:
                why = "; ".join(an.notes) or "nothing to replay"
                for c, (_g, js) in rd.items():
                    for j in js:
                        pred_rows += [{"from_run": names[i], "run": names[j], "side": s,
                                       "controller": c, "status": f"no replay: {why}",
                                       "plant_source": an.plant_source} for s in SIDES]
                continue
            cp = an.coupled_plant if an.plant_model == "coupled" else None
            plants.setdefault(names[i], (an.plant_source, dict(an.plant) if cp is None else
                                         {s: cp.drive(s) for s in SIDES}))
            fast = getattr(an, "fast_fit", None)
            models.setdefault(names[i], (
                f"coupled, dead time {cp.lag * 1e3:.2f} ms" if cp is not None else
                "one-track, dead time " + ", ".join(
                    f"{s} {an.plant[s].lag * 1e3:.2f} ms ({fast.status[s]})" for s in SIDES)
                if fast is not None else "one-track"))
            if i not in measured:
                measured[i] = _logged_frame(res.metrics)
            for note in (*an.notes, *res.notes):
                notes.append(f"from {names[i]}: {note}")
            for c, (_g, js) in rd.items():
                for j in js:
                    ok, why = agree[(i, j)]
                    status = "self" if i == j else ("prediction" if ok else
                                                    f"other references: {why}")
                    for s in SIDES:
                        if (c, s) not in res.metrics.index:
                            continue
                        met = cast(pd.Series, res.metrics.loc[(c, s)])
                        pred_rows.append({"from_run": names[i], "run": names[j], "side": s,
                                          "controller": c, "status": status,
                                          "plant_source": an.plant_source,
                                          **{str(k): v for k, v in met.items()}})
        if i not in measured:
            measured[i] = _measured_only(fr, opts)
    out_runs = []
    for i, ((fr, load_err), (ctl, gs, src)) in enumerate(zip(loaded, made, strict=True)):
        m = measured.get(i)
        out_runs.append(ComparedRun(
            name=names[i], label=labels[i], run=fr, controller=ctl, gains=gs,
            controller_source=src, error=load_err, measured=m,
            measured_note=None if m is not None or fr is None else
            "the log lacks a finite ω, ω_ref or u on a side"))
    with_metrics = [r for r in out_runs if r.measured is not None]
    if baseline is not None:
        b = out_runs[_find(baseline, labels, names, "baseline")]
        if b.measured is None:
            raise ConfigError(f"baseline {b.name}: has no measured metrics ({b.status})")
        base_name: str | None = b.name
    else:
        base_name = with_metrics[0].name if with_metrics else None
        if out_runs and base_name != out_runs[0].name and base_name is not None:
            notes.append(f"baseline {base_name}: the first run has no measured metrics "
                         f"({out_runs[0].status})")
    preds = pd.DataFrame(pred_rows)
    if preds.empty:
        preds = pd.DataFrame(columns=["from_run", "run", "side", "controller", "status",
                                      "plant_source"])
    return Comparison(runs=tuple(out_runs), baseline=base_name, predictions=preds,
                      plants=plants, plant_models=models, ref_tol=ref_tol,
                      notes=tuple(dict.fromkeys(notes)))
