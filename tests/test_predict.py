"""Prediction intervals (`trackan.predict.intervals`): they collapse when nothing is uncertain,
widen with
the plant's uncertainty, and cover what a controller really does when it drives."""

from __future__ import annotations

import math

import numpy as np
import pytest

import trackan as ta
from trackan.analysis.simulate import BENCH_GAINS, bench_noise, drive_bench_run, reference_profile
from trackan.control import PIDGains, SMCGains
from trackan.errors import IdentificationError, ReplayError
from trackan.identify import identify_drive
from trackan.metrics import compute_metrics
from trackan.predict.intervals import (
    FAMILY_TERM,
    INTERVAL_METRICS,
    drive_draws,
    drive_point,
    predict,
)

SIDES = ("left", "right")
GAINS = {"aitsm": BENCH_GAINS, "smc": SMCGains(), "pid": PIDGains(2.0, 20.0, 0.01)}
SIGMA = 0.005
DT = 0.01


def _fit(run: ta.FieldRun) -> ta.DriveFit:
    # the bench load 0.3 + 0.2·sin t is a drift to a constant-load model ("auto" picks it)
    return identify_drive(run, load_model="drift", hint=False)


@pytest.fixture(scope="module")
def quiet_log() -> ta.FieldRun:
    """10 s of the bench under AITSM, without sensor noise."""
    return drive_bench_run(10.0, noise=0.0, seed=0)


def test_identical_draws_collapse_to_the_point(quiet_log: ta.FieldRun) -> None:
    fit = _fit(quiet_log)
    point = drive_point(fit)
    pr = predict(quiet_log, ("smc", "pid"), GAINS, [point] * 4, point_plant=point,
                 family_term=None)
    for c in ("smc", "pid"):
        for s in SIDES:
            row = pr.metrics.loc[(c, s)]
            for m in INTERVAL_METRICS:
                assert row[f"{m}_lo"] == row[m] == row[f"{m}_hi"], (c, s, m)
    assert any("no model-error term" in n for n in pr.notes)
    # with the family-calibrated term (term 4) alone the interval is p·exp(±δ_f)
    fam = predict(quiet_log, ("smc", "pid"), GAINS, [point] * 4, point_plant=point)
    for c in ("smc", "pid"):
        for s in SIDES:
            row = fam.metrics.loc[(c, s)]
            for m in INTERVAL_METRICS:
                assert row[f"{m}_lo"] == pytest.approx(row[m] * math.exp(-FAMILY_TERM[m]))
                assert row[f"{m}_hi"] == pytest.approx(row[m] * math.exp(FAMILY_TERM[m]))
    # the logged row passes through without an interval
    assert math.isnan(pr.metrics.loc[("logged", "left"), "rmse_lo"])


def test_self_consistent_replay_has_no_model_error(quiet_log: ta.FieldRun) -> None:
    """The exact residual reproduces the log, so the self-replay's model-error term is ~0 (and
    with the smoothed load it is not: the term measures something)."""
    fit = _fit(quiet_log)
    point = drive_point(fit)
    exact = predict(quiet_log, ("smc",), GAINS, [point] * 2, point_plant=point,
                    logged=("aitsm", BENCH_GAINS), disturbance="exact",
                    model_disturbance="exact")
    assert exact.terms["model"].max() < 1e-6
    smooth = predict(quiet_log, ("smc",), GAINS, [point] * 2, point_plant=point,
                     logged=("aitsm", BENCH_GAINS))
    assert smooth.terms["model"].min() > 1e-4
    row = smooth.metrics.loc[("smc", "left")]
    assert row["rmse_lo"] < row["rmse"] < row["rmse_hi"]


def test_more_parameter_uncertainty_is_wider(quiet_log: ta.FieldRun) -> None:
    fit = _fit(quiet_log)
    point = drive_point(fit)
    widths = []
    for scale in (1.0, 3.0):
        pr = predict(quiet_log, ("smc", "pid"), GAINS, drive_draws(fit, 20, seed=1, scale=scale),
                     point_plant=point)
        widths.append(pr.terms["draws_lo"] + pr.terms["draws_hi"])
    assert (widths[0] > 0).all()
    assert (widths[1] > widths[0]).all(), (widths[1] / widths[0]).to_string()
    assert widths[1].sum() > 1.5 * widths[0].sum()


def test_drive_draws_follow_the_fit(quiet_log: ta.FieldRun) -> None:
    """Sample moments of the draws against the fit's estimate and 95 % interval read as
    ±1.96 standard errors (an independent reading of the same numbers)."""
    fit = _fit(quiet_log)
    draws = drive_draws(fit, 4000, seed=3)
    for s in SIDES:
        f = fit.sides[s]
        for k in ("m", "n"):
            x = np.array([getattr(d[s], k) for d in draws])
            se = (f.ci[k][1] - f.ci[k][0]) / (2 * 1.959963984540054)
            assert abs(x.mean() - f.estimate[k]) < 4 * se / math.sqrt(x.size)
            assert x.std(ddof=1) == pytest.approx(se, rel=0.06)
    assert all(d[s].m > 0 and d[s].n > 0 for d in draws for s in SIDES)


def test_bad_requests_say_so(quiet_log: ta.FieldRun) -> None:
    fit = _fit(quiet_log)
    point = drive_point(fit)
    with pytest.raises(ReplayError, match="level"):
        predict(quiet_log, ("pid",), GAINS, [point] * 2, point_plant=point, level=1.5)
    with pytest.raises(ReplayError, match="at least 2 plant draws"):
        predict(quiet_log, ("pid",), GAINS, [point], point_plant=point)
    with pytest.raises(ReplayError, match="give noise as σ"):
        predict(quiet_log, ("pid",), GAINS, [point] * 2, point_plant=point, seed=1,
                **{"plant": point})
    with pytest.raises(ReplayError, match="standard deviation"):
        predict(quiet_log, ("pid",), GAINS, [point] * 2, point_plant=point, noise=-1.0)
    with pytest.raises(ReplayError, match="logged controller 'nope'"):
        predict(quiet_log, ("pid",), GAINS, [point] * 2, point_plant=point,
                logged=("nope", None))
    gappy = ta.FieldRun(quiet_log.data.copy(), quiet_log.meta)
    gappy.data.iloc[50, 0] = np.nan
    with pytest.raises(ReplayError, match="gap-free"):
        predict(gappy, ("pid",), GAINS, [point] * 2, point_plant=point)
    with pytest.raises(IdentificationError, match="n >= 1"):
        drive_draws(fit, 0)


def test_rows_carry_the_interval_keys(quiet_log: ta.FieldRun) -> None:
    fit = _fit(quiet_log)
    point = drive_point(fit)
    pr = predict(quiet_log, ("pid",), GAINS, drive_draws(fit, 4), point_plant=point)
    rows = [r for r in pr.rows() if r["controller"] == "pid"]
    assert len(rows) == 2
    for r in rows:
        for k in ("rmse_lo", "rmse_hi", "maxe_lo", "maxe_hi", "tv_rate_lo", "tv_rate_hi"):
            assert isinstance(r[k], float) and r[k] > 0
        assert r["rmse_lo"] <= r["rmse"] <= r["rmse_hi"]


SEEDS = 14
DURATION = 12.0


def _driven(controller: str, ref: dict[str, np.ndarray], seed: int) -> dict[str, dict[str, float]]:
    """Really drive ``controller`` on the bench (same references and load, its own noise
    seed): side → rmse, tv_rate of the plant's ω and the applied u (what the replay reports)."""
    run = drive_bench_run(DURATION, controller=controller, gains=GAINS[controller], seed=seed,
                          reference=ref, noise=SIGMA)
    nz = bench_noise(run.t.size, SIGMA, seed)
    out = {}
    for s in SIDES:
        w = run.side(s, "omega") - nz[s]
        m = compute_metrics(run.t, ref[s] - w, run.side(s, "u"), dt=DT, u_max=24.0)
        out[s] = {"rmse": m.rmse, "tv_rate": m.tv_rate}
    return out


def test_intervals_cover_the_driven_run() -> None:
    """Log AITSM on the bench (the one-track model is the truth there, the load exogenous),
    identify, predict SMC and PID with 90 % intervals, then drive them with another noise seed.

    14 seeds × 2 sides × 2 controllers = 56 intervals per metric. Were the intervals honest
    (coverage 0.9) and the trials independent, fewer than 45 hits (80 %) has probability
    about 1 % (binomial: mean 50.4, sd 2.2); the sides and controllers of a seed share a log,
    so the trials are fewer in effect and the chance somewhat larger. The median width must
    stay within 60 % of the value (issue 13's bar), so a wide interval cannot buy the
    coverage."""
    hits = {"rmse": [], "tv_rate": []}
    widths: dict[str, list[float]] = {"rmse": [], "tv_rate": []}
    n = round(DURATION / DT)
    t = np.arange(n) * DT
    for seed in range(SEEDS):
        start = np.random.default_rng(seed).uniform(0.0, 60.0)
        ref = {s: reference_profile(t + start, s) for s in SIDES}
        log = drive_bench_run(DURATION, controller="aitsm", seed=seed, reference=ref,
                              noise=SIGMA)
        fit = _fit(log)
        pr = predict(log, ("smc", "pid"), GAINS, drive_draws(fit, 16, seed), noise=SIGMA,
                     noise_draws=4, point_plant=drive_point(fit), logged=("aitsm", BENCH_GAINS),
                     seed=seed)
        for c in ("smc", "pid"):
            truth = _driven(c, ref, 5000 + seed)
            for s in SIDES:
                row = pr.metrics.loc[(c, s)]
                for m, got in hits.items():
                    got.append(row[f"{m}_lo"] <= truth[s][m] <= row[f"{m}_hi"])
                    widths[m].append((row[f"{m}_hi"] - row[f"{m}_lo"]) / row[m])
    for m, got in hits.items():
        cover = float(np.mean(got))
        width = float(np.median(widths[m]))
        assert cover >= 0.8, f"{m}: coverage {cover:.0%} of {len(got)}"
        assert width <= 0.6, f"{m}: median width {width:.0%} of the value"
