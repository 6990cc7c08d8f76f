"""Prediction intervals for replayed metrics: what a controller would show, and how sure that is.

`predict` replays every controller on the point plant (the prediction, `trackan.engine.replay`
as it is) and on plant draws that express how well the log determines the plant (any plant
`replay` accepts: side → `DriveParams` from `drive_draws`, or a coupled plant's own draws), and
returns the metrics table with a ``<metric>_lo`` / ``<metric>_hi`` column for each of
`INTERVAL_METRICS` at ``level`` (default 90 %). The predicted metrics are whatever the replay
computes (with the same options); the interval is about the same quantity.

The rule, per controller, side and metric, in log space around the point value ``c = log(p)``
(all metrics here are >= 0, and their errors are relative):

1. **Plant and noise draws** — the lower and upper distances from c to the ``(1 ∓ level)/2``
   quantiles (Weibull plotting positions, ``i/(N + 1)``, so an interval between order
   statistics covers its share of draws) of the metric over the N plant draws. With a noise
   level (``noise`` σ [rad/s]) every draw, and the point, gets its own realisation of the
   measurement noise the controller sees: a log is one realisation, and the chattering indices
   of a controller that reacts to the encoder (a PID's tv_rate) move with it, so the draws
   hold both spreads at the cost of one replay each. Without a noise level the replay is
   deterministic and identical draws give exactly the point. A draw whose replay *runs away*
   from the point's — it diverges, or its RMSE is `RUNAWAY_FACTOR` (10) times the point's or
   more — is information, not a bound: the share of such draws is the row's ``runaway``
   column, a note says the log does not rule that regime out, and the quantiles are taken over
   the other draws (none when fewer than 2 remain).
2. **The log's own noise in the load** (with a noise level, when the load comes from the
   log) — the load a replay takes from a log carries that log's sensor noise, which every
   replayed controller then rejects as if it were load. Replaying the first ``noise_draws``
   draws again on the log with a second realisation of σ added to its ω (same plant, same
   controller noise: a paired difference) shifts the metric by about as much as the first
   realisation did (effects that add in variance); the mean log shift δ_s is that bias, and
   the interval is widened by |δ_s| on the side of the metric without it.
3. **Model error** (when the logged controller is given, ``logged=(name, gains)``, or the
   caller measured it, ``model_term``) — the
   self-replay: that controller, with its gains, replayed on the point plant with the same
   options, against the log's own metrics (both of the measured ω: the replay's plant ω plus its
   noise realisation, against the logged ω). Whatever the plant draws and the noise miss —
   structure the model lacks, a smoothed load, the exogenous-load assumption — shows up here
   as δ_m = |log(self / logged)| per side and metric. It is one realisation of the model
   error, taken as its scale: every controller's interval on that side gets ``z·δ_m``
   (z the normal quantile of ``level``). A self-consistent replay (``disturbance="exact"``,
   which reproduces the log) makes this term vanish by construction, so it is measured with the
   smooth ``"reconstructed"`` load unless the caller asks otherwise (``model_disturbance``):
   a check that cannot fail measures nothing. Without ``logged`` there is no such term and a
   note says so. On the coupled plant the caller measures it (``model_term``): per controller,
   the replay on the residual's slow part plus a fresh sensor noise against the replay on the
   exact residual (`trackan.predict.model_error`).

4. **Model error the log cannot show** (`FAMILY_TERM`, per metric, in log units) — what a
   replay misses on robots it was not written for, beyond what the terms above measure on the
   log: structure no log of one controller reveals (a wheel-ground compliance, a motor's
   electrical lag that a dead time only approximates). It is calibrated, split-conformal, on
   the robot families of ``benchmarks/bench_family.py`` (two physics trackan's replay does not
   share: the plain-Python independent robot and the MuJoCo rigid-body robot): on the
   calibration members (seed 1: 3 + 3 robots, 72 cross-controller predictions per metric) the
   smallest term, in steps of 0.05, whose intervals cover 90 % of what the controllers really
   did; tested on members it did not see (seed 2: 5 + 5 robots, 112 predictions per metric:
   benchmarks/README.md). ``family_term=None`` leaves it out.

The terms are independent and add in quadrature: ``half_lo = sqrt(d_lo² + (z·δ_m)² [+ δ_s²]
+ δ_f²)`` and ``half_hi`` alike (d: term 1); ``lo = p·exp(−half_lo)``, ``hi = p·exp(half_hi)``.
The one constant is `FAMILY_TERM`, calibrated on robots other than trackan's own simulator;
the rest are the level's quantiles, z and the spreads measured on the log. `Prediction.terms`
lists each term, and the notes say which one dominates and when the draws disagree about a
verdict or divergence (then the metric's interval mixes two regimes).

What is not covered: a load that would change because the controller drives differently (the
replay re-applies the logged load; the coupled plant addresses it), references a path follower
would have changed, and quantisation (the noise is Gaussian σ). Cost: ``1 + N + K`` replays
(+1 for a logged controller not among ``controllers``) of every controller. The engine's
``replay`` is looped: one call of 3 controllers on a 60 s log at 100 Hz costs 25–70 ms (idle
to loaded 2-core machine), about half of three `replay_batch` calls of one gain set each
(`benchmarks/bench_predict.py` prints the ratio); the kernels share a block's load row, so
draws whose loads differ cannot share one kernel call.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from statistics import NormalDist
from typing import Any, cast

import numpy as np
import pandas as pd

from trackan._numba import side_by_side
from trackan.control import CONTROLLERS, coerce_gains
from trackan.engine import ReplayResult, replay
from trackan.errors import IdentificationError, ReplayError
from trackan.metrics import maxe, rmse, tv_rate, window_slice
from trackan.model.drive import DriveParams
from trackan.run import SIDES, FieldRun

__all__ = ["DEFAULT_NOISE_DRAWS", "FAMILY_TERM", "INTERVAL_METRICS", "RUNAWAY_FACTOR",
           "Prediction", "drive_draws", "drive_point", "predict"]

#: the metrics that get an interval
INTERVAL_METRICS: tuple[str, ...] = ("rmse", "maxe", "tv_rate")
#: noise realisations per prediction when a noise level is given
DEFAULT_NOISE_DRAWS = 8
#: the terms of `Prediction.terms`, in log units (relative half-widths)
TERMS: tuple[str, ...] = ("draws_lo", "draws_hi", "sensor_shift", "model")
_Z95 = 1.959963984540054
_TINY = 1e-300  # floor of a metric before its log (a metric of exactly 0 stays 0)


@dataclass(frozen=True)
class Prediction:
    """What `predict` returns.

    Attributes:
        metrics: DataFrame indexed by (controller, side): the point replay's metric columns
            (with the log's own row ``logged`` first when the replay gave one, without an
            interval), ``<m>_lo`` / ``<m>_hi`` for each of `INTERVAL_METRICS`, ``runaway``
            (the share of plant draws whose replay ran away, rule 1) and ``interval_note``
            (None, or why the interval of that row deserves a look).
        terms: DataFrame indexed by (controller, side, metric): the point value, each term of
            the rule (module docstring; log units, i.e. relative half-widths) and lo, hi.
        result: the point replay (`trackan.engine.ReplayResult`).
        level: the intervals' coverage (0.9: 90 %).
        n_draws: plant draws; noise_draws: the draws replayed again with the log's noise
            doubled (term 2; 0 without a noise level or a load from the log).
        notes: what the intervals include and leave out, one line each.
    """

    metrics: pd.DataFrame
    terms: pd.DataFrame
    result: ReplayResult
    level: float
    n_draws: int
    noise_draws: int
    notes: tuple[str, ...] = field(default=())

    def rows(self) -> list[dict[str, Any]]:
        """The ``--json`` metrics rows: controller, side, every column, NaN as None."""
        out = []
        for key, row in self.metrics.iterrows():
            c, s = cast(tuple[str, str], key)
            rec: dict[str, Any] = {"controller": c, "side": s}
            for k, v in row.items():
                rec[str(k)] = (None if isinstance(v, float) and math.isnan(v) else
                               v.item() if isinstance(v, np.generic) else v)
            out.append(rec)
        return out


# -- one-track plant draws ----------------------------------------------------------------------


def _side_moments(fit: Any, side: str) -> tuple[np.ndarray, np.ndarray]:
    """(mean, covariance) of (m, n) of one side of a `DriveFit`: the estimate, and the 95 %
    intervals the fit prints (HAC, widened by the load-model hint, or bootstrap) read back as
    standard errors (half-width / 1.96) with the fit's m–n correlation."""
    f = fit.sides[side]
    names = list(f.names)
    if names[:2] != ["m", "n"]:  # pragma: no cover - the fit's parameter order
        raise IdentificationError(f"{side}: the fit's parameters start {names[:2]}, not m, n")
    mu = np.array([f.estimate["m"], f.estimate["n"]], dtype=np.float64)
    se = np.array([(f.ci[k][1] - f.ci[k][0]) / (2 * _Z95) for k in ("m", "n")])
    if not (np.isfinite(mu).all() and np.isfinite(se).all() and (se >= 0).all()):
        raise IdentificationError(
            f"{side}: the fit has no finite estimate and interval of m and n (verdict "
            f"{f.verdict}); there is nothing to draw plants from")
    corr = np.asarray(f.corr, dtype=np.float64)[:2, :2]
    return mu, corr * np.outer(se, se)


def drive_point(fit: Any) -> dict[str, DriveParams]:
    """side → the one-track plant at the fit's estimate (also where m, n are "not
    determined": their draws then carry the wide intervals)."""
    out = {}
    for s in fit.sides:
        mu, _ = _side_moments(fit, s)
        if not (mu > 0).all():
            raise IdentificationError(f"{s}: the estimate m = {mu[0]:.4g}, n = {mu[1]:.4g} is "
                                      "not a drive with m, n > 0")
        out[s] = DriveParams(float(mu[0]), float(mu[1]))
    return out


def drive_draws(fit: Any, n: int, seed: int = 0, *, scale: float = 1.0
                ) -> list[dict[str, DriveParams]]:
    """``n`` one-track plants (side → DriveParams) drawn from an `identify_drive` result.

    Per side (m, n) ~ N(estimate, scale²·Σ), Σ from the fit's 95 % intervals and correlation
    (`_side_moments`), truncated to m, n > 0 by rejection; the sides are independent (they are
    fitted separately). ``scale`` inflates the spread (1: as identified).
    """
    if n < 1:
        raise IdentificationError(f"drive_draws needs n >= 1, got {n}")
    if not (math.isfinite(scale) and scale >= 0):
        raise IdentificationError(f"scale must be finite and >= 0, got {scale!r}")
    rng = np.random.default_rng(seed)
    per: dict[str, np.ndarray] = {}
    for s in fit.sides:
        mu, cov = _side_moments(fit, s)
        got = np.empty((0, 2))
        tries = 0
        while got.shape[0] < n:
            x = rng.multivariate_normal(mu, cov * scale**2, size=2 * n, method="cholesky"
                                        if np.all(np.linalg.eigvalsh(cov) > 0) else "svd")
            got = np.vstack([got, x[(x > 0).all(axis=1)]])
            tries += 1
            if tries > 50:
                raise IdentificationError(
                    f"{s}: fewer than 1 % of the (m, n) draws are positive (m = {mu[0]:.4g}, "
                    f"n = {mu[1]:.4g}): the fit does not say enough about the drive to draw "
                    "plants from")
        per[s] = got[:n]
    return [{s: DriveParams(float(per[s][i, 0]), float(per[s][i, 1])) for s in per}
            for i in range(n)]


# -- the prediction -----------------------------------------------------------------------------


def _clock(run: FieldRun, rate_hz: float | None) -> int:
    """Samples on the replay clock (as `trackan.engine.replay` builds it)."""
    t = run.t
    if rate_hz is None:
        return int(t.size)
    return int((t[-1] - t[0]) * rate_hz + 1e-9) + 1  # floor: the span is >= 0


def _noise(sides: Sequence[str], n: int, sigma: float, seed: int, k: int
           ) -> dict[str, np.ndarray]:
    return {s: sigma * np.random.default_rng([seed, k, i]).standard_normal(n)
            for i, s in enumerate(sides)}


def _values(res: ReplayResult, controllers: Sequence[str], sides: Sequence[str]
            ) -> dict[tuple[str, str], dict[str, Any]]:
    out = {}
    for c in controllers:
        for s in sides:
            row = cast("pd.Series[Any]", res.metrics.loc[(c, s)])
            out[(c, s)] = {**{m: float(row[m]) for m in INTERVAL_METRICS},
                           "verdict": str(row["verdict"]),
                           "diverged": bool(row["verdict"] == "diverged")}
    return out


def _measured(t: np.ndarray, ref: np.ndarray, w: np.ndarray, u: np.ndarray, dt: float,
              window: tuple[float, float] | None) -> dict[str, float]:
    sl = window_slice(t, window)
    e = (w - ref)[sl]
    return {"rmse": rmse(e), "maxe": maxe(e), "tv_rate": tv_rate(u[sl], dt)}


def _log(x: np.ndarray | float) -> np.ndarray:
    return np.log(np.maximum(np.asarray(x, dtype=np.float64), _TINY))


#: term 4 of the module docstring: the model error the log cannot show, per metric, in log
#: units (a relative half-width), calibrated split-conformal on benchmarks/bench_family.py's
#: seed-1 members (cross-controller coverage there: RMSE 93 %, MAXE 93 %, tv_rate 86 %)
FAMILY_TERM: Mapping[str, float] = {"rmse": 0.15, "maxe": 0.10, "tv_rate": 0.20}
_Z90 = NormalDist().inv_cdf(0.95)

#: a draw whose RMSE is this many times the point's (or that diverges) has left the point's
#: regime: an order of magnitude is a different behaviour, not a spread around it
RUNAWAY_FACTOR = 10.0


def _runaway(d: Mapping[str, Any], point: Mapping[str, Any]) -> bool:
    """Whether a draw's replay ran away from the point's (module docstring, rule 1)."""
    if d["diverged"] and not point["diverged"]:
        return True
    r, p = d["rmse"], point["rmse"]
    return bool(not math.isfinite(r) or (p > 0 and r >= RUNAWAY_FACTOR * p))


def _spread(c: float, xs: np.ndarray, q: tuple[float, float]) -> tuple[float, float]:
    """Distances (below, above) from log-point c to the quantiles of the log values xs."""
    lo, hi = np.quantile(_log(xs), q, method="weibull")
    return max(0.0, c - float(lo)), max(0.0, float(hi) - c)


def predict(
    run: FieldRun,
    controllers: Sequence[str],
    gains: Mapping[str, Any] | None,
    plant_draws: Sequence[Any],
    *,
    point_plant: Any,
    level: float = 0.9,
    noise: float | None = None,
    noise_draws: int = DEFAULT_NOISE_DRAWS,
    logged: tuple[str, Any] | None = None,
    model_disturbance: str | None = None,
    model_term: Mapping[Any, Mapping[str, float]] | None = None,
    seed: int = 0,
    family_term: Mapping[str, float] | None = FAMILY_TERM,
    **replay_kwargs: Any,
) -> Prediction:
    """Replay ``controllers`` on ``point_plant`` and on each of ``plant_draws``, and return the
    metrics with ``level`` intervals (module docstring for the rule).

    Args:
        run: the log (gap-free over the signals the replay needs).
        controllers, gains: as `trackan.engine.replay`.
        plant_draws: plants `replay` accepts (e.g. `drive_draws`), at least 2.
        point_plant: the plant of the prediction (e.g. `drive_point`).
        level: coverage of the intervals, in (0, 1).
        noise: the log's speed-noise σ [rad/s] (None: a noise-free replay, no noise terms).
        noise_draws: K, the draws replayed again on the log with its noise doubled for term 2
            (with ``noise``; at most N), at least 2.
        logged: (controller, gains) that made the log, for the model-error term.
        family_term: metric → the model error the log cannot show (term 4, calibrated for a
            90 % level and scaled by the level's normal quantile), None for none.
        model_disturbance: the load of the self-replay (default: the replay's own unless that
            is ``"exact"``, then ``"reconstructed"``).
        model_term: δ_m measured by the caller, (controller, side) or side → metric → δ
            (term 3 for a plant whose check needs more than `replay` options:
            `trackan.analysis.analyse` measures it per controller on the coupled plant); instead of
            ``logged``.
        seed: seed of the noise realisations.
        replay_kwargs: further options of `replay` (``disturbance``, ``u_max``, ``window``,
            ``rate_hz``, ``sides``, …), the same for every replay.
    """
    if not (0.0 < level < 1.0):
        raise ReplayError(f"level must lie in (0, 1), got {level!r}")
    if len(plant_draws) < 2:
        raise ReplayError(f"predict needs at least 2 plant draws, got {len(plant_draws)}")
    for bad in ("noise", "seed", "plant", "logged"):
        if bad in replay_kwargs:
            raise ReplayError(f"predict sets the replay's {bad!r} itself (give noise as σ)")
    if noise is not None and not (isinstance(noise, int | float) and math.isfinite(noise)
                                  and noise >= 0):
        raise ReplayError(f"noise must be a standard deviation >= 0 [rad/s], got {noise!r}")
    sigma = float(noise or 0.0)
    if sigma > 0 and noise_draws < 2:
        raise ReplayError(f"noise_draws must be >= 2 with a noise level, got {noise_draws}")
    controllers = tuple(controllers)
    side_opt = replay_kwargs.pop("sides", "both")
    sides = SIDES if side_opt == "both" else ((side_opt,) if isinstance(side_opt, str)
                                               else tuple(side_opt))
    disturbance = replay_kwargs.get("disturbance", "reconstructed")
    window = replay_kwargs.get("window")
    need = [f"{s}.{g}" for s in sides for g in ("omega_ref", "omega", "u")
            if f"{s}.{g}" in run.data.columns]
    if need and not np.isfinite(run.data[need].to_numpy(np.float64)).all():
        raise ReplayError(f"{run.meta.source}: predict needs a gap-free run, and {', '.join(need)} "
                          "have missing samples; window it to a gap-free stretch first")
    n_clock = _clock(run, replay_kwargs.get("rate_hz"))
    z = NormalDist().inv_cdf(0.5 + level / 2)
    q = ((1 - level) / 2, (1 + level) / 2)
    kw: dict[str, Any] = dict(replay_kwargs, sides=list(sides))

    def noise_k(k: int) -> dict[str, np.ndarray] | None:
        return _noise(sides, n_clock, sigma, seed, k) if sigma > 0 else None

    point = replay(run, controllers, gains, plant=point_plant, noise=noise_k(0), **kw)
    pv = _values(point, controllers, sides)

    def one(i: int, p: Any) -> dict[tuple[str, str], dict[str, Any]]:
        return _values(replay(run, controllers, gains, plant=p, noise=noise_k(i), logged=False,
                              **kw), controllers, sides)

    draws = side_by_side(one, list(enumerate(plant_draws, 1)))
    nd = min(noise_draws, len(plant_draws)) if sigma > 0 else 0
    from_log = isinstance(disturbance, str) and disturbance != "none"
    shifted: list[dict[tuple[str, str], dict[str, Any]]] = []
    if nd and from_log:
        for i, p in enumerate(plant_draws[:nd], 1):
            extra = _noise(sides, run.t.size, sigma, seed, 10_000 + i)
            data = run.data.copy()
            for s in sides:
                data[f"{s}.omega"] = data[f"{s}.omega"].to_numpy(np.float64) + extra[s]
            shifted.append(_values(replay(FieldRun(data, run.meta), controllers, gains,
                                          plant=p, noise=noise_k(i), logged=False, **kw),
                                   controllers, sides))
    notes: list[str] = [f"{level:.0%} intervals from {len(plant_draws)} plant draws"
                        + (f", each with its own noise realisation (σ = {sigma:g} rad/s)"
                           if sigma > 0 else "; no noise level given, so no noise terms")]
    if model_term is not None:
        if logged is not None:
            raise ReplayError("predict takes logged= or model_term=, not both")
        model = {k: dict(v) for k, v in model_term.items()}
    else:
        model = _model_term(run, point, controllers, gains, sides, point_plant, logged,
                            model_disturbance, disturbance, noise_k(0), window, kw, notes)
    rows, term_rows = [], []
    row_notes: dict[tuple[str, str], list[str]] = {}
    for (c, s), v in pv.items():
        rec: dict[str, Any] = {}
        away = [_runaway(d[(c, s)], v) for d in draws]
        stable = [d for d, a in zip(draws, away, strict=True) if not a]
        rec["runaway"] = sum(away) / len(away)
        if any(away):
            row_notes.setdefault((c, s), []).append(
                f"{sum(away)} of {len(away)} plant draws run away (diverge, or an RMSE "
                f"{RUNAWAY_FACTOR:g}× the point's or more): the log does not determine the plant "
                "enough to rule that regime out; the interval is over the other draws")
        for m in INTERVAL_METRICS:
            p = v[m]
            cl = float(_log(p))
            if len(stable) < 2:  # nearly every draw runs away: no interval to give
                rec[f"{m}_lo"] = rec[f"{m}_hi"] = math.nan
                term_rows.append({"controller": c, "side": s, "metric": m, "point": p,
                                  "draws_lo": math.nan, "draws_hi": math.nan,
                                  "sensor_shift": math.nan, "model": math.nan,
                                  "family": math.nan,
                                  "lo": math.nan, "hi": math.nan})
                continue
            xs = np.array([d[(c, s)][m] for d in stable])
            d_lo, d_hi = _spread(cl, xs, q)
            pairs = [(a[(c, s)][m], b[(c, s)][m]) for a, b, r
                     in zip(shifted, draws, away, strict=False)
                     if not r and not _runaway(a[(c, s)], v)]
            shift = (float(np.mean([_log(a) - _log(b) for a, b in pairs])) if pairs else 0.0)
            mod = model.get((c, s), model.get(s, {})).get(m, 0.0)
            fam = (float(family_term.get(m, 0.0)) * z / _Z90 if family_term is not None
                   else 0.0)
            half_lo = math.sqrt(d_lo**2 + (z * mod)**2 + max(shift, 0.0)**2 + fam**2)
            half_hi = math.sqrt(d_hi**2 + (z * mod)**2 + max(-shift, 0.0)**2 + fam**2)
            lo, hi = p * math.exp(-half_lo), p * math.exp(half_hi)
            rec[f"{m}_lo"], rec[f"{m}_hi"] = lo, hi
            term_rows.append({"controller": c, "side": s, "metric": m, "point": p,
                              "draws_lo": d_lo, "draws_hi": d_hi, "sensor_shift": shift,
                              "model": z * mod, "family": fam,
                              "lo": lo, "hi": hi})
        verdicts = [d[(c, s)]["verdict"] for d in stable]
        other = sum(x != v["verdict"] for x in verdicts)
        if other:
            div = sum(x == "diverged" for x in verdicts)
            kinds = ", ".join(sorted(set(verdicts) - {v["verdict"]}))
            row_notes.setdefault((c, s), []).append(
                f"{other} of {len(verdicts)} draws end {kinds} (point: {v['verdict']})"
                + (f"; {div} diverge, so the interval mixes a diverged regime" if div else "")
                + ": the metric's interval spans two regimes")
        rows.append(((c, s), rec))
    table = point.metrics.copy()
    for col in (f"{m}_{e}" for m in INTERVAL_METRICS for e in ("lo", "hi")):
        table[col] = np.nan
    table["runaway"] = np.nan
    table["interval_note"] = None
    for key, rec in rows:
        for col, val in rec.items():
            table.loc[key, col] = val
        if key in row_notes:
            table.loc[key, "interval_note"] = "; ".join(row_notes[key])
    terms = pd.DataFrame(term_rows).set_index(["controller", "side", "metric"])
    notes += _dominant(terms)
    notes += [f"{c} {s}: {'; '.join(x)}" for (c, s), x in row_notes.items()]
    return Prediction(table, terms, point, level, len(plant_draws), nd,
                      tuple(dict.fromkeys(notes)))


def _model_term(run: FieldRun, point: ReplayResult, controllers: Sequence[str],
                gains: Mapping[str, Any] | None, sides: Sequence[str], point_plant: Any,
                logged: tuple[str, Any] | None, model_disturbance: str | None,
                disturbance: Any, nz0: Mapping[str, np.ndarray] | None,
                window: tuple[float, float] | None, kw: Mapping[str, Any], notes: list[str]
                ) -> dict[str, dict[str, float]]:
    """side → metric → δ_m of the self-replay (term 4 of the module docstring)."""
    if logged is None:
        notes.append("no model-error term: the logged controller is not given (logged=), so "
                     "the intervals cover the plant's uncertainty and the noise only")
        return {}
    name, g = logged
    if name not in CONTROLLERS:
        raise ReplayError(f"logged controller {name!r} is unknown; choose from "
                          f"{list(CONTROLLERS)}")
    if not all(f"{s}.{x}" in run.data.columns for s in sides for x in ("omega", "u")):
        notes.append("no model-error term: the log lacks ω or u of a side")
        return {}
    dist = model_disturbance or ("reconstructed" if disturbance == "exact" else disturbance)
    g_used = coerce_gains(name, g)
    same = (name in controllers and dist == disturbance
            and coerce_gains(name, (gains or {}).get(name)) == g_used)
    opts: dict[str, Any] = {**kw, "disturbance": dist}
    res = point if same else replay(run, (name,), {name: g_used}, plant=point_plant,
                                    noise=nz0, logged=False, **opts)
    out: dict[str, dict[str, float]] = {}
    for s in sides:
        tr = res.trace(name, s)
        t = tr.index.to_numpy(np.float64)
        w = tr["omega"].to_numpy(np.float64)
        if nz0 is not None:
            w = w + nz0[s][:w.size]
        mine = _measured(t, tr["omega_ref"].to_numpy(np.float64), w,
                         tr["u"].to_numpy(np.float64), res.dt, window)
        theirs = _measured(run.t, run.side(s, "omega_ref"), run.side(s, "omega"),
                           run.side(s, "u"), run.dt, window)
        out[s] = {m: abs(float(_log(mine[m]) - _log(theirs[m]))) for m in INTERVAL_METRICS}
    worst = max((v, s, m) for s, d in out.items() for m, v in d.items())
    notes.append(f"model-error term from the self-replay of the logged {name} on the point "
                 f"plant ({dist} load) against the log: largest |log ratio| {worst[0]:.3f} "
                 f"({worst[1]} {worst[2]})")
    return out


def _dominant(terms: pd.DataFrame) -> list[str]:
    """Which term sets the width, summed over the table (one line)."""
    if terms.empty:
        return []
    share = {
        "the plant (and noise) draws": float((np.maximum(terms["draws_lo"], terms["draws_hi"])
                                              ** 2).sum()),
        "the log's noise in the load": float((terms["sensor_shift"] ** 2).sum()),
        "the model error": float((terms["model"] ** 2).sum()),
    }
    tot = sum(share.values())
    if tot <= 0:
        return ["the intervals have zero width: identical draws, no noise, no model error"]
    parts = ", ".join(f"{k} {v / tot:.0%}" for k, v in sorted(share.items(),
                                                                key=lambda kv: -kv[1]) if v > 0)
    return [f"share of the intervals' squared width: {parts}"]
