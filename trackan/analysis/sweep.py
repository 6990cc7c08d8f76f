"""Gain sweeps: search a controller's gain space through the batched replay kernels.

A `Space` is axes (linear or log, a range or a list of values) plus fixed values, for one
controller, from Python, from ``--grid`` specs or from a TOML file::

    [aitsm]
    k1 = { min = 0.1, max = 10, scale = "log" }      # an axis (count = … for grids)
    k2 = [0.5, 1.0, 2.0]                             # an axis of listed values
    eta2 = 10.0                                      # fixed
    variant = "corrected"                            # fixed

`sweep` draws gain sets (``grid``, ``random``, ``lhs`` — scipy's Latin hypercube — or
``optuna``, optional, with batched ask/tell), replays them all with `trackan.engine.replay_batch`
(chunked, with a rich progress bar when it takes a while), and returns a `SweepResult`: one row
per gain set with the metrics of each side (``left.rmse``, …), the predicted stability per side
(docs/controllers.md §7), the objective and chattering index as the worst side, feasibility under
the constraints (``"tv_rate<=20"``: parsed, never evaluated; every side must pass, and a
diverged set is never feasible), the best feasible set and the Pareto front of the objective vs
the chattering index. The controller's default gains (for AITSM and SMC, the paper's Table 1)
are included as row 0 unless ``include_defaults=False``, so a sweep's table says how they fare.
With ``base`` (a gains file's set), the gains the space leaves alone come from it rather than
from the defaults, and it is replayed as a reference row too. Ties for the best are flagged
(`SweepResult.ties`, `tied_rows`). `default_space` is the space of a sweep given none: each gain
that tunes the controller (`TUNED_GAINS`) ×0.25 … ×4 of its unswept value, log-spaced. When the
best set lies on an edge of the space in any gain, `SweepResult.warnings` says which and how to
widen it (`edge_warnings`); what the replays noted (a gap skipped) is in `SweepResult.notes`.
With a coupled plant (`trackan.model.plant.CoupledPlant`,
what `trackan.analysis.analyse` identifies from a log with the body's speed and yaw rate) both sides
run together on it in every gain set, as the replay does; the stability is predicted on each
side's drive alone.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import re
import sys
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy.stats import qmc

from trackan._atomic import atomic_write
from trackan._toml import read_toml
from trackan.analysis.files import gains_toml
from trackan.control import predict_stability, spec
from trackan.control._gains import gains_from_mapping
from trackan.engine import replay_batch
from trackan.errors import ConfigError
from trackan.model.drive import DriveParams
from trackan.model.plant import CoupledPlant
from trackan.run import SIDES, FieldRun

__all__ = ["DEFAULT_SPAN", "METHODS", "TUNED_GAINS", "Axis", "Space", "SweepResult",
           "default_space", "edge_warnings", "parse_constraint", "parse_grid", "sweep",
           "tied_rows"]

METHODS = ("grid", "random", "lhs", "optuna")
_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_CONSTRAINT = re.compile(rf"^\s*([a-z_]+)\s*(<=|>=|<|>|==)\s*({_NUM})\s*$")
_OPS: dict[str, Callable[[Any, float], Any]] = {
    "<=": np.less_equal, ">=": np.greater_equal, "<": np.less, ">": np.greater,
    "==": np.equal}
NUMERIC_METRICS = ("rmse", "maxe", "iae", "energy", "tv_rate", "hf_share", "reversal_rate",
                   "saturated_share", "projection_share")
DEFAULT_GRID_COUNT = 5
#: Most gain sets one sweep draws (grid product, ``--samples``). Each set costs about 3.3 kB
#: (its gains, both sides' metrics in the long and the wide table, its gain object and
#: stability reports; measured: 200,000 sets peak at 1.05 GB RSS), so this keeps a sweep near
#: 1 GB; past it the sweep is refused before anything is allocated.
MAX_SETS = 200_000
#: Most optuna trials: the study keeps every trial in memory and its sampler looks at all
#: of them for each new one.
MAX_TRIALS = 50_000
#: The gains a default space (`default_space`) sweeps, per controller: those its design rule
#: and the paper tune; exponents, model terms (m0, n0), bounds, filters and limits keep their
#: values. A controller not listed has no default space (a space must then be given).
TUNED_GAINS: Mapping[str, tuple[str, ...]] = {
    "aitsm": ("k1", "k2", "lambda0", "eta2"),
    "smc": ("k", "eta"),
    "pid": ("kp", "ki", "kd"),
    "ardupilot-wrc": ("WRC_RATE_FF", "WRC_RATE_P", "WRC_RATE_I", "WRC_RATE_D"),
}
#: A default axis spans its gain's unswept value times these factors, log-spaced (the grid's
#: 5 points are ×0.25, ×0.5, ×1, ×2, ×4).
DEFAULT_SPAN = (0.25, 4.0)
#: On a sampled axis (random, lhs, optuna) the best counts as on an edge when it lies within
#: this share of the axis (on its scale) from the end; on a grid or a list, at the end itself.
EDGE_SHARE = 0.05


def _controller_cls(controller: str) -> Any:

    return spec(controller).gains


@dataclass(frozen=True)
class Axis:
    """One swept gain: ``lo``..``hi`` on a ``"linear"`` or ``"log"`` scale (``count`` points on
    a grid), or the listed ``values``."""

    name: str
    lo: float = math.nan
    hi: float = math.nan
    scale: str = "linear"
    count: int | None = None
    values: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if self.values is not None:
            if not self.values or not all(math.isfinite(v) for v in self.values):
                raise ConfigError(f"axis {self.name}: values must be finite numbers")
            return
        if self.scale not in ("linear", "log"):
            raise ConfigError(f"axis {self.name}: scale must be 'linear' or 'log', got "
                              f"{self.scale!r}")
        if not (math.isfinite(self.lo) and math.isfinite(self.hi) and self.lo < self.hi):
            raise ConfigError(f"axis {self.name}: needs finite min < max, got {self.lo!r}, "
                              f"{self.hi!r}")
        if self.scale == "log" and self.lo <= 0:
            raise ConfigError(f"axis {self.name}: a log axis needs min > 0, got {self.lo!r}")
        if self.count is not None and self.count < 1:
            raise ConfigError(f"axis {self.name}: count must be >= 1")

    def grid(self, count: int) -> np.ndarray:
        if self.values is not None:
            return np.array(self.values, dtype=np.float64)
        c = self.count or count
        if self.scale == "log":
            return np.geomspace(self.lo, self.hi, c)
        return np.linspace(self.lo, self.hi, c)

    def from_unit(self, u: np.ndarray) -> np.ndarray:
        """Map points of [0, 1) onto the axis (listed values: picked by index)."""
        if self.values is not None:
            idx = np.minimum((u * len(self.values)).astype(int), len(self.values) - 1)
            return np.asarray(np.array(self.values, dtype=np.float64)[idx])
        if self.scale == "log":
            return np.asarray(np.exp(np.log(self.lo) + u * (np.log(self.hi) - np.log(self.lo))))
        return np.asarray(self.lo + u * (self.hi - self.lo))


def parse_grid(spec: str) -> Axis:
    """``NAME=LO:HI:COUNT``, ``NAME=LO:HI:log:COUNT`` or ``NAME=V1,V2,V3``."""
    m = re.fullmatch(r"\s*([A-Za-z_][A-Za-z0-9_]*)\s*=\s*(.+?)\s*", spec)
    if not m:
        raise ConfigError(f"--grid {spec!r}: expected NAME=LO:HI:COUNT, NAME=LO:HI:log:COUNT "
                          "or NAME=V1,V2,...")
    name, rhs = m.group(1), m.group(2)
    try:
        if ":" in rhs:
            parts = rhs.split(":")
            if len(parts) == 3:
                return Axis(name, float(parts[0]), float(parts[1]), "linear", int(parts[2]))
            if len(parts) == 4 and parts[2] in ("log", "linear"):
                return Axis(name, float(parts[0]), float(parts[1]), parts[2], int(parts[3]))
            raise ValueError
        return Axis(name, values=tuple(float(x) for x in rhs.split(",")))
    except ValueError:
        raise ConfigError(f"--grid {spec!r}: expected NAME=LO:HI:COUNT, NAME=LO:HI:log:COUNT "
                          "or NAME=V1,V2,... with numbers") from None


@dataclass(frozen=True)
class Space:
    """Axes and fixed values of one controller's gains."""

    controller: str
    axes: tuple[Axis, ...]
    fixed: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        cls = _controller_cls(self.controller)
        names = {f.name: f for f in dataclasses.fields(cls)}
        for ax in self.axes:
            if ax.name not in names or ax.name not in cls.KERNEL_FIELDS:
                raise ConfigError(f"{self.controller}: {ax.name!r} is not a numeric gain; "
                                  f"known: {', '.join(cls.KERNEL_FIELDS)}")
        dup = {a.name for a in self.axes if sum(b.name == a.name for b in self.axes) > 1}
        if dup:
            raise ConfigError(f"{self.controller}: axis {', '.join(sorted(dup))} given twice")
        bad = sorted(set(self.fixed) - set(names))
        if bad:
            raise ConfigError(f"{self.controller}: unknown gain(s) {', '.join(bad)}")
        clash = sorted(set(self.fixed) & {a.name for a in self.axes})
        if clash:
            raise ConfigError(f"{self.controller}: {', '.join(clash)} both fixed and swept")
        if not self.axes:
            raise ConfigError(f"{self.controller}: the space has no axis to sweep")

    @classmethod
    def from_toml(cls, path: str | Path, controller: str | None = None) -> Space:
        p = Path(path)
        doc = read_toml(p, "space")
        if controller is None:
            if len(doc) != 1:
                raise ConfigError(f"{p}: give one controller table, or name the controller")
            controller = next(iter(doc))
        tab = doc.get(controller)
        if not isinstance(tab, Mapping):
            raise ConfigError(f"{p}: no [{controller}] table")
        return cls.from_mapping(controller, tab, where=str(p))

    @classmethod
    def from_mapping(cls, controller: str, tab: Mapping[str, Any], where: str = "space"
                     ) -> Space:
        axes: list[Axis] = []
        fixed: dict[str, Any] = {}
        for k, v in tab.items():
            if isinstance(v, Mapping):
                bad = sorted(set(v) - {"min", "max", "scale", "count"})
                if bad or "min" not in v or "max" not in v:
                    raise ConfigError(f"{where}: {controller}.{k} needs min and max (and "
                                      f"optionally scale, count); got {sorted(v)}")
                lo, hi, cnt = v["min"], v["max"], v.get("count")
                if any(isinstance(x, bool) or not isinstance(x, int | float) for x in (lo, hi)):
                    raise ConfigError(f"{where}: {controller}.{k}: min and max must be numbers")
                if cnt is not None and (isinstance(cnt, bool) or not isinstance(cnt, int)):
                    raise ConfigError(f"{where}: {controller}.{k}: count must be an integer")
                axes.append(Axis(k, float(lo), float(hi), str(v.get("scale", "linear")), cnt))
            elif isinstance(v, list):
                if any(isinstance(x, bool) or not isinstance(x, int | float) for x in v):
                    raise ConfigError(f"{where}: {controller}.{k}: listed values must be numbers")
                axes.append(Axis(k, values=tuple(float(x) for x in v)))
            else:
                fixed[k] = v
        return cls(controller, tuple(axes), fixed)

    def size(self, method: str, n: int | None) -> int:
        """How many gain sets ``sample(method, n, …)`` (or optuna with ``n`` trials) draws,
        checked against `MAX_SETS` / `MAX_TRIALS` before anything is allocated: a
        `ConfigError` with the size and the budget past it."""
        if n is not None and (isinstance(n, bool) or not isinstance(n, numbers.Integral)
                              or n < 1):
            raise ConfigError(f"the sample count (n / --samples) must be a whole number >= 1, "
                              f"got {n!r}")
        if method == "grid":
            per = self._per_axis(n)
            counts = [len(a.values) if a.values is not None else (a.count or per)
                      for a in self.axes]
            total = math.prod(counts)
            if total > MAX_SETS:
                shape = " × ".join(f"{a.name} {c:,}" for a, c in zip(self.axes, counts,
                                                                    strict=True))
                raise ConfigError(f"{self.controller}: the grid has {total:,} gain sets "
                                  f"({shape}); a sweep may draw at most {MAX_SETS:,}")
            return total
        if n is None:
            return 0  # refused by the method itself (it needs a count)
        budget, what = (MAX_TRIALS, "trials") if method == "optuna" else (MAX_SETS, "gain sets")
        if n > budget:
            raise ConfigError(f"{self.controller}: {n:,} {what} asked for (n / --samples); "
                              f"method {method!r} may draw at most {budget:,}")
        return int(n)

    def _per_axis(self, n: int | None) -> int:
        """Grid points of an axis without a count: n^(1/d), at least 2."""
        if n is None:
            return DEFAULT_GRID_COUNT
        return max(2, round(math.pow(n, 1 / len(self.axes))))

    def sample(self, method: str, n: int | None, seed: int) -> pd.DataFrame:
        """Gain columns of the drawn sets (``grid``: the full product; ``n`` sets the count of
        axes without one, ≈ n^(1/d)); the size is checked first (`size`)."""
        d = len(self.axes)
        self.size(method, n)
        if method == "grid":
            per = self._per_axis(n)
            grids = [a.grid(per) for a in self.axes]
            mesh = np.meshgrid(*grids, indexing="ij")
            cols = {a.name: m.ravel() for a, m in zip(self.axes, mesh, strict=True)}
        elif method in ("random", "lhs"):
            if n is None or n < 1:
                raise ConfigError(f"method {method!r} needs a sample count (n / --samples)")
            if method == "random":
                unit = np.random.default_rng(seed).random((n, d))
            else:

                unit = qmc.LatinHypercube(d=d, seed=seed).random(n)
            cols = {a.name: a.from_unit(unit[:, i]) for i, a in enumerate(self.axes)}
        else:
            raise ConfigError(f"method must be one of {METHODS}, got {method!r}")
        df = pd.DataFrame(cols)
        for k, v in self.fixed.items():
            df[k] = v
        return df


def parse_constraint(text: str) -> tuple[str, str, float]:
    """``"tv_rate<=20"`` → (metric, operator, bound); parsed, never evaluated."""
    m = _CONSTRAINT.match(text)
    if not m or m.group(1) not in NUMERIC_METRICS:
        raise ConfigError(f"constraint {text!r}: expected METRIC OP NUMBER with METRIC one of "
                          f"{', '.join(NUMERIC_METRICS)} and OP one of <=, >=, <, >, ==")
    return m.group(1), m.group(2), float(m.group(3))


@dataclass
class SweepResult:
    """The sweep table (one row per gain set) and what was chosen from it."""

    table: pd.DataFrame
    controller: str
    objective: str
    chatter: str
    constraints: tuple[tuple[str, str, float], ...]
    sides: tuple[str, ...]
    gain_names: tuple[str, ...]
    best: int | None
    steps_per_s: float = math.nan
    #: what the replays said about the run (a gap skipped), once each
    notes: tuple[str, ...] = ()
    #: where the best set lies on an edge of the space (`edge_warnings`)
    warnings: tuple[str, ...] = ()

    @property
    def n(self) -> int:
        return len(self.table)

    def gains_of(self, row: int) -> Any:

        rec = self.table.loc[row, list(self.gain_names)].to_dict()
        clean = {str(k): (v.item() if isinstance(v, np.generic) else v) for k, v in rec.items()}
        return gains_from_mapping(_controller_cls(self.controller), clean, where="sweep row")

    def metrics_of(self, row: int) -> dict[str, dict[str, Any]]:
        out: dict[str, dict[str, Any]] = {}
        for s in self.sides:
            out[s] = {}
            for k in (*NUMERIC_METRICS, "verdict", "diverged_at", "stable"):
                v = self.table.loc[row, f"{s}.{k}"]
                out[s][k] = v.item() if isinstance(v, np.generic) else v
        return out

    @property
    def ties(self) -> list[int]:
        """Feasible rows other than `best` with the same objective and chattering index
        (`tied_rows`): the best is then one of several, picked by row order."""
        return tied_rows(self.table)[1]

    def pareto(self) -> pd.DataFrame:
        return self.table[self.table["pareto"]].sort_values("objective")

    def to_parquet(self, path: str | Path) -> Path:

        return atomic_write(path, lambda tmp: self.table.to_parquet(tmp, index=True))

    def gains_toml(self, row: int | None = None) -> str:
        """A gains file (for ``trackan replay --gains``) of the best set or of ``row``."""
        r = self.best if row is None else row
        if r is None:
            raise ConfigError("no gain set satisfies the constraints; nothing to emit")

        return gains_toml(self.controller, self.gains_of(r),
                          f"trackan sweep: row {r}, objective {self.objective}")

    def summary(self, table_path: str | None = None) -> dict[str, Any]:
        """The ``trackan sweep --json`` document."""
        best = None
        if self.best is not None:
            best = {"row": int(self.best), "gains": self.gains_of(self.best).to_dict(),
                    "metrics": self.metrics_of(self.best)}
        pareto = [{"row": int(i), "gains": {k: _py(self.table.loc[i, k])
                                            for k in self.gain_names},
                   "objective": float(self.table.loc[i, "objective"]),
                   "chatter": float(self.table.loc[i, "chatter"])}
                  for i in self.pareto().index]
        return {"n": self.n, "controller": self.controller, "objective": self.objective,
                "chatter": self.chatter,
                "constraints": [f"{m}{o}{b:g}" for m, o, b in self.constraints],
                "best": best, "ties": self.ties, "pareto": pareto, "table": table_path,
                "steps_per_s": self.steps_per_s, "notes": list(self.notes),
                "warnings": list(self.warnings)}


#: Relative difference under which two sets' objectives (and chattering indices) count as tied.
TIE_RTOL = 1e-9


def tied_rows(table: pd.DataFrame) -> tuple[int | None, list[int]]:
    """The best feasible row of a sweep table (lowest objective, then chattering index, then
    row order) and the other feasible rows tied with it: objective and chattering index equal
    within `TIE_RTOL`."""
    feas = table["feasible"].to_numpy(bool)
    obj = table["objective"].to_numpy(np.float64)
    chat = table["chatter"].to_numpy(np.float64)
    if not feas.any():
        return None, []
    cand = np.flatnonzero(feas)
    b = int(cand[np.lexsort((chat[cand], obj[cand]))[0]])
    same = feas & np.isclose(obj, obj[b], rtol=TIE_RTOL, atol=0.0) & np.isclose(
        chat, chat[b], rtol=TIE_RTOL, atol=0.0)
    labels = list(table.index)
    return int(labels[b]), [int(labels[i]) for i in np.flatnonzero(same) if i != b]


def default_space(controller: str, base: Any) -> tuple[Space, str]:
    """The space of a sweep given none: each of the controller's `TUNED_GAINS` from ×0.25 to
    ×4 (`DEFAULT_SPAN`) of its value in ``base`` (the unswept gains: designed or given),
    log-spaced; a gain at 0 stays 0 (no factor moves it). Returns the space and a line that
    says what it is. A `ConfigError` when the controller has no tuned gains listed or all of
    them are 0."""
    names = TUNED_GAINS.get(controller)
    if names is None:
        raise ConfigError(f"{controller}: no default gain space; give --space SPACE.toml or "
                          "--grid NAME=LO:HI:COUNT")
    vals = base.to_dict()
    lo_f, hi_f = DEFAULT_SPAN
    axes = tuple(Axis(k, lo_f * float(vals[k]), hi_f * float(vals[k]), "log")
                 for k in names if k in vals and float(vals[k]) > 0)
    if not axes:
        raise ConfigError(f"{controller}: every gain a default space sweeps "
                          f"({', '.join(names)}) is 0 in the unswept gains; give --space or "
                          "--grid")
    zero = [k for k in names if k in vals and not float(vals[k]) > 0]
    line = (f"default space: {', '.join(f'{a.name} {a.lo:.4g}–{a.hi:.4g}' for a in axes)} "
            f"(×{lo_f:g} to ×{hi_f:g} of the unswept gains, log-spaced)"
            + (f"; {', '.join(zero)} = 0 not swept" if zero else ""))
    return Space(controller, axes), line


def _axis_place(ax: Axis, v: float) -> tuple[float, float, float]:
    """(lo, hi, where v lies between them on the axis' scale, 0 … 1)."""
    if ax.values is not None:
        lo, hi = min(ax.values), max(ax.values)
        scale = "linear"
    else:
        lo, hi, scale = ax.lo, ax.hi, ax.scale
    if not hi > lo:
        return lo, hi, 0.5
    if scale == "log":
        return lo, hi, math.log(v / lo) / math.log(hi / lo) if v > 0 else 0.0
    return lo, hi, (v - lo) / (hi - lo)


def edge_warnings(space: Space, table: pd.DataFrame, best: int | None, method: str
                  ) -> list[str]:
    """One line per gain in which the best set (a drawn one, not a reference row) lies on an
    edge of the searched space: the gain, its value, the edge and how to widen it. On a grid
    or a list of values the edge is the axis' end; on a sampled axis, within `EDGE_SHARE` of
    it. An edge at 0 of a linear axis is the gain's own bound and not warned about. When the
    best is a reference row (the defaults, the unswept gains), one line says no drawn set
    beat it."""
    if best is None:
        return []
    origin = str(table.loc[best, "origin"])
    if origin != "sweep":
        return [f"the best set is row {best}, the {origin} replayed as a reference, not a set "
                "of the space: no set of the searched space beats it; move or widen the space "
                "around it"]
    share = 1e-9 if method == "grid" else EDGE_SHARE
    out = []
    for ax in space.axes:
        v = float(np.asarray(table.loc[best, ax.name], dtype=np.float64))
        lo, hi, u = _axis_place(ax, v)
        if not hi > lo or share < u < 1 - share:
            continue
        low = u <= share
        edge = lo if low else hi
        if low and edge == 0:
            continue
        how = ""
        if ax.values is None:
            wider = ((lo / 4 if low else hi * 4) if ax.scale == "log"
                     else (lo - (hi - lo) if low else hi + (hi - lo)))
            how = f" (e.g. {'down' if low else 'up'} to {wider:.4g})"
        out.append(f"the best set's {ax.name} = {v:.4g} sits on the "
                   f"{'lower' if low else 'upper'} edge of the searched {lo:.4g}–{hi:.4g}: "
                   f"the best may lie beyond it; widen {ax.name} {'below' if low else 'above'} "
                   f"{edge:.4g}{how}")
    return out


def _caught(caught: Sequence[warnings.WarningMessage], notes: list[str]) -> None:
    """The replays' own warnings (UserWarning: a gap skipped, …) become ``notes``, once
    each; any other warning is raised again as it was."""
    for w in caught:
        if issubclass(w.category, UserWarning):
            text = str(w.message)
            if text not in notes:
                notes.append(text)
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)


def _py(v: Any) -> Any:
    return v.item() if isinstance(v, np.generic) else v


def _pareto_mask(obj: np.ndarray, chat: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """Non-dominated rows (minimising both) among ``ok``."""
    idx = np.flatnonzero(ok)
    order = idx[np.lexsort((chat[idx], obj[idx]))]
    mask = np.zeros(obj.size, dtype=bool)
    best_chat = math.inf
    for i in order:
        if chat[i] < best_chat:
            mask[i] = True
            best_chat = chat[i]
    return mask


def _plant_for(plant: Any, side: str) -> DriveParams:
    """The drive (m, n) a side's stability is predicted on: on the coupled plant its drive
    alone (the fast dynamics that set chatter and stability; the thrust only damps it)."""
    if plant is None:
        return DriveParams.nominal()
    if isinstance(plant, DriveParams):
        return plant
    if isinstance(plant, CoupledPlant):
        return plant.drive(side)
    drive: DriveParams = plant[side]
    return drive


def sweep(
    run: FieldRun,
    controller: str,
    space: Space,
    *,
    side: str = "both",
    objective: str = "rmse",
    chatter: str = "tv_rate",
    constraints: Sequence[str | tuple[str, str, float]] | None = None,
    method: str = "grid",
    n: int | None = None,
    seed: int = 0,
    include_defaults: bool = True,
    plant: DriveParams | Mapping[str, DriveParams] | CoupledPlant | None = None,
    u_max: float = 24.0,
    window: tuple[float, float] | None = None,
    chunk: int = 2048,
    progress: bool | None = None,
    optuna_batch: int = 256,
    client: Any = None,
    base: Any = None,
    disturbance: str | None = None,
    ref_derivative: str = "central",
) -> SweepResult:
    """Sweep ``controller``'s gains over ``space`` on ``run`` (module docstring).

    ``ref_derivative``: how the replays take dω_ref/dt (`trackan.engine.replay`; an analysis
    passes the rule it found the logged controller to run).

    ``base``: a gain set of ``controller`` (e.g. from a gains file) that the gains neither
    swept nor fixed by the space take their values from, instead of the defaults; it is also
    replayed as it is, as a reference row of origin ``"gains"`` (after the defaults row).
    ``disturbance``: the load of `trackan.engine.replay_batch` (None: its default; the
    one-track fallback of `trackan.analysis.analyse` sweeps on ``"exact"``, as it replays).

    ``chunk`` gain sets go to the kernel at a time; with a `distributed.Client` as ``client``
    the chunks run as Dask tasks on its cluster (for sweeps larger than one machine)."""


    if space.controller != controller:
        raise ConfigError(f"the space is for {space.controller}, the sweep for {controller}")
    if objective not in NUMERIC_METRICS or chatter not in NUMERIC_METRICS:
        raise ConfigError(f"objective and chatter must be among {', '.join(NUMERIC_METRICS)}")
    if method not in METHODS:
        raise ConfigError(f"method must be one of {METHODS}, got {method!r}")
    cons = tuple(parse_constraint(c) if isinstance(c, str) else c for c in constraints or ())
    sides = tuple(SIDES) if side == "both" else (side,)
    if any(s not in SIDES for s in sides):
        raise ConfigError(f"side must be left, right or both, got {side!r}")
    cls = _controller_cls(controller)
    if base is not None and not isinstance(base, cls):
        raise ConfigError(f"the base gains are {type(base).__name__}, the sweep is for "
                          f"{controller} ({cls.__name__})")
    base_vals: dict[str, Any] = {} if base is None else base.to_dict()
    gain_names = tuple(f.name for f in dataclasses.fields(cls))
    n_steps = len(run.data) if window is None else int(
        ((run.t >= window[0]) & (run.t <= window[1])).sum())

    kw: dict[str, Any] = {"side": side, "plant": plant, "u_max": u_max, "window": window,
                          "ref_derivative": ref_derivative,
                          "disturbance": disturbance}
    notes: list[str] = []

    def evaluate(table: pd.DataFrame, bar: Any = None) -> pd.DataFrame:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", UserWarning)
            out = _evaluate(table, bar)
        _caught(caught, notes)
        return out

    def _evaluate(table: pd.DataFrame, bar: Any = None) -> pd.DataFrame:
        starts = list(range(0, len(table), chunk))
        chunks = [table.iloc[a:a + chunk].reset_index(drop=True) for a in starts]
        if client is not None:  # chunks as Dask tasks; the run is shipped once
            from distributed import as_completed  # lazy: Dask only for a batch

            run_f = client.scatter(run, broadcast=True)
            futs = {client.submit(replay_batch, run_f, controller, c, pure=False, **kw): a
                    for a, c in zip(starts, chunks, strict=True)}
            done: dict[int, pd.DataFrame] = {}
            for fut in as_completed(list(futs)):  # type: ignore[no-untyped-call]
                done[futs[fut]] = fut.result()
                if bar is not None:
                    bar(len(chunks[starts.index(futs[fut])]))
            results = [done[a] for a in starts]
        else:
            results = []
            for c in chunks:
                results.append(replay_batch(run, controller, c, **kw))
                if bar is not None:
                    bar(len(c))
        for a, df in zip(starts, results, strict=True):
            df["set"] += a
        return pd.concat(results, ignore_index=True)

    t0 = time.perf_counter()
    with _progress(progress, "sweep") as bar:
        if method == "optuna":
            long = _optuna_rounds(space, n, seed, objective, sides, cons, evaluate, bar,
                                  optuna_batch, base_vals)
        else:
            table = space.sample(method, n, seed)
            for k, v in base_vals.items():
                if k not in table.columns:
                    table[k] = v
            refs = [r for _, r in _reference_rows(cls, include_defaults, base_vals)]
            if refs:
                table = pd.concat([pd.DataFrame(refs)[list(table.columns)], table],
                                  ignore_index=True)
            bar.total(len(table))
            long = evaluate(table, bar.advance)
    elapsed = time.perf_counter() - t0
    n_sets = int(long["set"].max()) + 1
    wide = long[long["side"] == sides[0]].set_index("set")[list(gain_names)].copy()
    origins = ([] if method == "optuna" else
               [o for o, _ in _reference_rows(cls, include_defaults, base_vals)])
    wide.insert(0, "origin", origins + ["sweep"] * (n_sets - len(origins)))
    wide.attrs.update(objective=objective, chatter=chatter)
    metric_cols = (*NUMERIC_METRICS, "verdict", "diverged_at")
    feasible = np.ones(n_sets, dtype=bool)
    obj = np.full(n_sets, -np.inf)
    chat = np.full(n_sets, -np.inf)
    gl = None
    for s in sides:
        part = long[long["side"] == s].set_index("set").sort_index()
        for k in metric_cols:
            wide[f"{s}.{k}"] = part[k].to_numpy()
        if gl is None:
            gl = _gain_objects(cls, wide[list(gain_names)])
        dp = _plant_for(plant, s)
        dt = run.dt
        pred = [predict_stability(g, dp, dt) for g in gl]
        wide[f"{s}.stable"] = [p.stable for p in pred]
        diverged = part["diverged_at"].notna().to_numpy()
        feasible &= ~diverged
        for m_name, op, bound in cons:
            feasible &= np.asarray(_OPS[op](part[m_name].to_numpy(np.float64), bound))
        o = part[objective].to_numpy(np.float64)
        c = part[chatter].to_numpy(np.float64)
        obj = np.maximum(obj, np.where(diverged, np.inf, o))
        chat = np.maximum(chat, np.where(diverged, np.inf, c))
    wide["objective"] = obj
    wide["chatter"] = chat
    wide["feasible"] = feasible
    wide["pareto"] = _pareto_mask(obj, chat, feasible & np.isfinite(obj) & np.isfinite(chat))
    best = None
    if feasible.any():
        cand = np.flatnonzero(feasible)
        best = int(cand[np.lexsort((chat[cand], obj[cand]))[0]])
    return SweepResult(wide, controller, objective, chatter, cons, sides, gain_names, best,
                       n_sets * len(sides) * n_steps / elapsed if elapsed > 0 else math.nan,
                       tuple(notes), tuple(edge_warnings(space, wide, best, method)))


def _reference_rows(cls: Any, include_defaults: bool, base_vals: Mapping[str, Any]
                    ) -> list[tuple[str, dict[str, Any]]]:
    """The rows replayed before the drawn sets: (origin, gains) of the defaults and of the
    base gains."""
    out = [("defaults", cls().to_dict())] if include_defaults else []
    if base_vals:
        out.append(("gains", dict(base_vals)))
    return out


def _gain_objects(cls: Any, table: pd.DataFrame) -> list[Any]:
    """One validated gain dataclass per table row."""

    out = []
    for i, rec in enumerate(table.to_dict(orient="records")):
        clean = {str(k): _py(v) for k, v in rec.items()}
        out.append(gains_from_mapping(cls, clean, where=f"sweep row {i}"))
    return out


def _optuna_rounds(space: Space, n: int | None, seed: int, objective: str,
                   sides: Sequence[str], cons: Sequence[tuple[str, str, float]],
                   evaluate: Callable[..., pd.DataFrame], bar: Any, batch: int,
                   base_vals: Mapping[str, Any]) -> pd.DataFrame:
    """Optuna's TPE sampler in batches: ask ``batch`` trials, replay them in one kernel call,
    tell the worst-side objective (inf when diverged or infeasible)."""
    try:
        import optuna  # lazy: optuna is an optional dependency
    except ImportError:
        raise ConfigError("method 'optuna' needs the optional dependency optuna "
                          "(pip install 'trackan[optuna]')") from None
    if n is None or n < 1:
        raise ConfigError("method 'optuna' needs a trial count (n / --samples)")
    space.size("optuna", n)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="minimize",
                                sampler=optuna.samplers.TPESampler(seed=seed))
    bar.total(n)
    parts: list[pd.DataFrame] = []
    done = 0
    while done < n:
        k = min(batch, n - done)
        trials = [study.ask() for _ in range(k)]
        rows = []
        for tr in trials:
            row = {**base_vals, **space.fixed}
            for ax in space.axes:
                if ax.values is not None:
                    row[ax.name] = tr.suggest_categorical(ax.name, list(ax.values))
                else:
                    row[ax.name] = tr.suggest_float(ax.name, ax.lo, ax.hi,
                                                    log=ax.scale == "log")
            rows.append(row)
        df = evaluate(pd.DataFrame(rows), bar.advance)
        for i, tr in enumerate(trials):
            val = -math.inf
            for s in sides:
                r = df[(df["set"] == i) & (df["side"] == s)].iloc[0]
                ok = pd.isna(r["diverged_at"]) and all(
                    bool(_OPS[op](float(r[m]), b)) for m, op, b in cons)
                val = max(val, float(r[objective]) if ok else math.inf)
            study.tell(tr, val if math.isfinite(val) else 1e300)
        df["set"] += done
        parts.append(df)
        done += k
    return pd.concat(parts, ignore_index=True)


class _Bar:
    def __init__(self, prog: Any, label: str) -> None:
        self._prog = prog
        self._task = prog.add_task(label, total=None) if prog is not None else None

    def total(self, n: int) -> None:
        if self._prog is not None:
            self._prog.update(self._task, total=n)

    def advance(self, k: int) -> None:
        if self._prog is not None:
            self._prog.advance(self._task, k)


class _progress:  # noqa: N801 - used as a context manager like contextlib helpers
    """A rich progress bar on stderr (shown when ``enabled``, or by default when stderr is a
    terminal); transient, so nothing is left behind in logs."""

    def __init__(self, enabled: bool | None, label: str) -> None:
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self.label = label
        self._prog: Any = None

    def __enter__(self) -> _Bar:
        if self.enabled:
            from rich.console import Console  # lazy: rich only when a terminal shows progress
            from rich.progress import Progress  # lazy: rich only when a terminal shows progress

            self._prog = Progress(console=Console(stderr=True), transient=True)
            self._prog.start()
        return _Bar(self._prog, self.label)

    def __exit__(self, *exc: object) -> None:
        if self._prog is not None:
            self._prog.stop()
