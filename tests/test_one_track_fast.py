"""The one-track fallback: the drive with a dead time, its exact inversion, and the fast
dynamics calibrated from a log without the body's signals (`trackan.identify.one_track.
calibrate_one_track`), checked against a plain-Python integration of the continuous drive."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from trackan.analysis.analyse import analyse
from trackan.control import coerce_gains, make_step
from trackan.engine import replay
from trackan.errors import ModelError
from trackan.identify.one_track import calibrate_one_track
from trackan.model.drive import DriveParams, invert_load
from trackan.run import FieldRun

DT = 0.01


def _euler(m: float, n: float, lag: float, w: float, u_prev: float, u: float, d: float,
           steps: int = 2000) -> float:
    """One period of ``m·dω/dt + n·ω + d = u_applied`` by fine explicit Euler, the applied
    command the previous one for the first ``lag`` seconds (independent of `zoh_lag`)."""
    h = DT / steps
    for i in range(steps):
        ua = u_prev if (i + 0.5) * h < lag else u
        w += h * (ua - n * w - d) / m
    return w


def test_the_step_with_a_dead_time_matches_the_continuous_drive() -> None:
    p = DriveParams(0.043, 1.025, 0.006)
    a, b, bd = p.zoh_lag(DT)
    for w, up, u, d in ((2.0, 5.0, -3.0, 0.4), (0.0, -12.0, 12.0, 0.0), (5.0, 1.0, 1.0, 1.0)):
        want = _euler(p.m, p.n, p.lag, w, up, u, d)
        got = a * w + b * (u - d) - bd * (u - up)
        assert got == pytest.approx(want, abs=2e-4 * max(1.0, abs(want)))
    assert DriveParams(0.043, 1.025).zoh_lag(DT)[2] == 0.0
    with pytest.raises(ModelError):
        DriveParams(0.043, 1.025, DT).zoh_lag(DT)
    with pytest.raises(ModelError):
        DriveParams(0.043, 1.025, -1e-3)


def _log(controller: str, gains: dict[str, float], seed: int, *, m: float = 0.05,
         n: float = 1.05, lag: float = 0.006, noise: float = 0.01, seconds: float = 30.0,
         slope: float = 0.0) -> FieldRun:
    """A one-track log driven in plain Python: the continuous drive with a dead time (fine
    Euler, `_euler`), a slow exogenous load plus ``slope``·ω, white noise on the measured ω."""
    rng = np.random.default_rng(seed)
    k = np.arange(round(seconds / DT))
    t = k * DT
    cols: dict[str, np.ndarray] = {}
    for i, side in enumerate(("left", "right")):
        ref = 5.0 + 2.0 * np.sin(2 * math.pi * 0.2 * t + i) + 1.0 * np.sign(
            np.sin(2 * math.pi * 0.07 * t + 0.3 * i))
        dref = np.gradient(ref, DT)
        load = 1.0 + 0.5 * np.sin(2 * math.pi * 0.05 * t + i)  # the same terrain every run
        ctl = make_step(coerce_gains(controller, gains), DT, 24.0)
        w, u_prev = float(ref[0]), 0.0
        wm = np.empty(k.size)
        us = np.empty(k.size)
        for j in range(k.size):
            meas = w + noise * rng.standard_normal()
            if j == 0:
                ctl.reset(meas - ref[0])
            _, u = ctl.step(meas, ref[j], dref[j])
            wm[j], us[j] = meas, u
            w = _euler(m, n, lag, w, u if j == 0 else u_prev, u, load[j] + slope * w, 40)
            u_prev = u
        cols |= {f"{side}.omega_ref": ref, f"{side}.omega": wm, f"{side}.u": us}
    return FieldRun.from_frame(pd.DataFrame(cols, index=pd.Index(t, name="t")), dt=DT,
                               source=f"one-track {controller} seed {seed}")


def test_the_logged_controller_replays_its_log_with_a_dead_time() -> None:
    run = _log("smc", {}, 3, seconds=8.0)
    plant = {s: DriveParams(0.05, 1.05, 0.004) for s in ("left", "right")}
    res = replay(run, controllers=("smc",), gains={"smc": {}}, plant=plant,
                 disturbance="exact", logged=False)
    for s in ("left", "right"):
        tr = res.trace("smc", s)
        assert np.max(np.abs(tr["u"].to_numpy() - run.side(s, "u"))) < 1e-6
        # the replay's plant ω is the logged (measured) ω: the residual holds the noise
        assert np.max(np.abs(tr["omega"].to_numpy() - run.side(s, "omega"))) < 1e-6
    # and the residual is the model's: the replay of the residual with bd steps the log
    d = invert_load(run.side("left", "omega"), run.side("left", "u"), DT, plant["left"])
    a, b, bd = plant["left"].zoh_lag(DT)
    w, u = run.side("left", "omega"), run.side("left", "u")
    up = np.concatenate([[u[0]], u[:-1]])
    nxt = a * w[:-1] + b * (u[:-1] - d[:-1]) - bd * (u[:-1] - up[:-1])
    assert np.max(np.abs(nxt - w[1:])) < 1e-9


def test_the_fast_dynamics_of_chattering_logs_are_found_and_their_intervals_cover() -> None:
    """Over seeds, each side's 90 % interval of m and of the dead time covers the truth of the
    plain-Python drive at least 2 in 3 times (a claim of 90 % on 8 stretches), and the
    estimates sit within 10 % (m) and 1 ms (dead time)."""
    m_true, lag_true = 0.05, 0.006
    hit_m = hit_l = total = 0
    for seed in range(6):
        run = _log("smc", {}, seed, m=m_true, lag=lag_true, seconds=24.0)
        fit = calibrate_one_track(run, {s: DriveParams(0.07, 1.05) for s in ("left", "right")})
        for s in ("left", "right"):
            assert fit.status[s] == "ok", fit.notes
            p = fit.plant[s]
            assert abs(p.m / m_true - 1) < 0.1, (seed, s, p)
            assert abs(p.lag - lag_true) < 1e-3, (seed, s, p)
            assert p.n == 1.05
            lo, hi = fit.m_interval[s]
            hit_m += lo <= m_true <= hi
            lo, hi = fit.lag_interval[s]
            hit_l += lo <= lag_true <= hi
            total += 1
    assert hit_m >= 2 * total // 3, (hit_m, total)
    assert hit_l >= 2 * total // 3, (hit_l, total)


def test_a_log_that_does_not_determine_the_fast_inertia_draws_it_over_the_prior() -> None:
    """A noise-free PID log barely changes its command at the controller's frequencies: the
    instruments are weak, and m is drawn over the prior range, not claimed."""
    run = _log("pid", {"kp": 0.5, "ki": 2.0, "kd": 0.0}, 1, noise=0.0, seconds=12.0)
    fit = calibrate_one_track(run, {s: DriveParams(0.07, 1.05) for s in ("left", "right")})
    for s in ("left", "right"):
        if fit.status[s] == "ok":
            continue
        assert fit.m_interval[s] == pytest.approx((0.035, 0.07))
        assert fit.m_interval[s][0] <= fit.plant[s].m <= fit.m_interval[s][1]
        assert fit.lag_interval[s] == (0.0, pytest.approx(0.95 * DT))
    draws = fit.draws(16)
    for s in ("left", "right"):
        ms = [d[s].m for d in draws]
        assert fit.m_interval[s][0] <= min(ms) <= max(ms) <= fit.m_interval[s][1]


def test_the_fallback_predicts_another_controller_on_a_load_that_rises_with_speed() -> None:
    """The auto fallback on a log without body signals: the logged SMC replays as its log, the
    load's slope ∂d/∂ω = 0.3 shows in the identified damping (n + 0.3), and the prediction of
    PID from the SMC log is within 2 % of PID driven on the same drive and terrain."""
    gains = {"smc": {}, "pid": {"kp": 2.0, "ki": 20.0, "kd": 0.01}}
    smc = _log("smc", {}, 5, slope=0.3)
    pid = _log("pid", gains["pid"], 6, slope=0.3)
    an = analyse(smc, controllers=("smc", "pid"), gains=gains)
    assert an.plant_model == "one-track" and an.fast_fit is not None
    assert any("fast dynamics" in n for n in an.notes), an.notes
    m = an.result.metrics
    from trackan.metrics import rmse

    for s in ("left", "right"):
        assert an.plant[s].n == pytest.approx(1.05 + 0.3, rel=0.05)
        assert an.plant[s].lag == pytest.approx(0.006, abs=1e-3)
        assert m.loc[("smc", s), "rmse"] == pytest.approx(m.loc[("logged", s), "rmse"],
                                                          rel=1e-6)
        driven = rmse(pid.side(s, "omega") - pid.side(s, "omega_ref"))
        pred = float(m.loc[("pid", s), "rmse"])
        assert abs(pred / driven - 1) < 0.02, (s, pred, driven)
        assert float(m.loc[("pid", s), "rmse_lo"]) <= pred <= float(m.loc[("pid", s), "rmse_hi"])
    # an explicit one-track plant model keeps the plain one-track replay
    old = analyse(smc, controllers=("smc", "pid"), gains=gains, plant_model="one-track")
    assert old.fast_fit is None and all(p.lag == 0.0 for p in old.plant.values())


def test_a_sweep_of_a_log_without_body_signals_runs_on_the_fallback_plant() -> None:
    """`trackan sweep`'s plant (`trackan.analysis.analyse.coupled_plant`) on a log without body
    signals
    is the fallback's: its defaults row (Table 1 SMC, the logged controller) scores what the
    replay scores, the logged RMSE, so sweep and replay predict on one plant and one load."""
    from trackan.analysis.analyse import coupled_plant
    from trackan.analysis.sweep import Axis, Space, sweep

    run = _log("smc", {}, 7, seconds=24.0)
    an = coupled_plant(run)
    assert an.coupled_plant is None and an.fast_fit is not None
    assert all(p.lag > 0 for p in an.plant.values())
    res = sweep(run, "smc", Space("smc", (Axis("k", 2.0, 4.0),)), method="grid", n=2,
                plant=an.plant, disturbance="exact", progress=False)
    logged = replay(run, controllers=("smc",), gains={"smc": {}}, plant=an.plant,
                    disturbance="exact").metrics
    row0 = res.metrics_of(0)
    for s in ("left", "right"):
        assert float(row0[s]["rmse"]) == pytest.approx(float(logged.loc[("logged", s), "rmse"]),
                                                       rel=1e-6)


def test_a_dead_time_near_the_period_and_a_gap_in_the_log_are_handled() -> None:
    """A dead time close to the period stays under the replay's ceiling with its interval
    around it (a draw must be possible); a gap in u keeps the plain one-track replay, said."""
    run = _log("smc", {}, 2, lag=0.0097, seconds=24.0)
    an = analyse(run, controllers=("smc", "pid"), gains={"smc": {}, "pid": {"kp": 2.0}})
    assert an.fast_fit is not None and an.result is not None
    for s in ("left", "right"):
        lo, hi = an.fast_fit.lag_interval[s]
        assert 0.0 <= lo <= an.plant[s].lag <= hi <= 0.95 * DT
    df = run.data.copy()
    df.iloc[100, df.columns.get_loc("left.u")] = np.nan
    gap = FieldRun.from_frame(df, dt=DT, source="gap")
    an2 = analyse(gap, controllers=("pid",), gains={"pid": {"kp": 2.0}})
    assert an2.fast_fit is None and an2.result is not None
    assert any("no one-track fallback" in n and "gaps" in n for n in an2.notes), an2.notes
