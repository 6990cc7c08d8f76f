"""The log's own controller replays as the log (issue 13, item 2), and the log's own metrics
come first as controller ``logged`` (item 6).

With ``disturbance="exact"`` the load is the residual of the replay's own discrete model, so
replaying the logged controller with its gains must give back the logged ω and u: to 1e-6 on a
noise-free log of the simulator (a different model: substeps, slip, the body, a motor lag), and
also with encoder noise and quantisation (the residual is computed on what the controller saw).
Checked for every registered controller; the logged metrics are checked against plain numpy.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import trackan as ta
from trackan.analysis.simulate import SensorModel, SoilPatches, simulate_field_run, wave_reference
from trackan.control import CONTROLLERS
from trackan.model.drive import DriveParams, invert_load
from trackan.model.plant import CoupledPlant, invert

#: gains that drive the simulator at 100 Hz (Table 1's AITSM and PID do not)
GAINS = {"aitsm": {"k1": 0.5, "k2": 2.0, "lambda0": 5.0, "eta2": 10.0},
         "smc": {},
         "pid": {"kp": 2.0, "ki": 20.0, "kd": 0.01},
         "ardupilot-wrc": {"WRC_RATE_FF": 4.0, "WRC_RATE_P": 8.0, "WRC_RATE_I": 60.0,
                           "WRC_RATE_IMAX": 100.0, "WRC_RATE_D": 0.04, "WRC_RATE_FLTD": 20.0,
                           "WRC_RATE_MAX": 20.0}}


def test_every_registered_controller_has_a_case() -> None:
    assert set(GAINS) == set(CONTROLLERS)


def test_invert_load_is_the_inverse_of_the_drive_step() -> None:
    rng = np.random.default_rng(5)
    p = DriveParams(0.05, 0.9)
    dt = 0.01
    u = rng.uniform(-12, 12, 400)
    d = np.cumsum(rng.normal(0, 0.2, 400))
    w = np.empty(400)
    w[0] = 1.5
    for k in range(399):  # plain-Python loop of the closed-form ZOH step
        w[k + 1] = p.step(w[k], u[k], d[k], dt)
    got = invert_load(w, u, dt, p)
    np.testing.assert_allclose(got[:-1], d[:-1], atol=1e-9)
    assert got[-1] == got[-2]


@pytest.fixture(scope="module")
def reference() -> dict[str, np.ndarray]:
    return wave_reference(12.0)


@pytest.mark.parametrize("noisy", [False, True], ids=["clean", "noise+quantisation"])
@pytest.mark.parametrize("name", sorted(GAINS))
def test_the_logged_controller_replays_as_the_log(name: str, noisy: bool,
                                                  reference: dict[str, np.ndarray]) -> None:
    run = simulate_field_run("L", "sandy-loam", name, gains=GAINS[name] or None,
                             noise=None if noisy else SensorModel.none(), seed=4,
                             reference=reference, motor_lag=0.002, patches=SoilPatches())
    res = ta.replay(run, [name], gains={name: GAINS[name]} if GAINS[name] else None,
                    disturbance="exact")
    for side in ("left", "right"):
        tr = res.trace(name, side)
        assert len(tr) == len(run.data)
        np.testing.assert_allclose(tr["omega"].to_numpy(), run.side(side, "omega"), atol=1e-6)
        np.testing.assert_allclose(tr["u"].to_numpy(), run.side(side, "u"), atol=1e-6)
        pred = res.metrics.loc[(name, side), "rmse"]
        logged = res.metrics.loc[("logged", side), "rmse"]
        assert pred == pytest.approx(logged, rel=1e-6)
    # the smoothed default does not reproduce a chattering log: the identity is the exact load's
    if name == "smc":
        m = ta.replay(run, [name]).metrics
        assert abs(m.loc[(name, "left"), "rmse"] / m.loc[("logged", "left"), "rmse"] - 1) > 0.03


def test_logged_rows_are_the_logs_own_metrics(reference: dict[str, np.ndarray]) -> None:
    run = simulate_field_run("L", "sandy-loam", "pid", gains=GAINS["pid"], seed=1,
                             reference=reference)
    res = ta.replay(run, ["smc"], window=(2.0, 10.0))
    assert list(res.metrics.index.get_level_values("controller"))[:2] == ["logged", "logged"]
    for side in ("left", "right"):
        keep = (run.t >= 2.0) & (run.t <= 10.0)
        e = (run.side(side, "omega_ref") - run.side(side, "omega"))[keep]
        u = run.side(side, "u")[keep]
        row = res.metrics.loc[("logged", side)]
        assert row["rmse"] == pytest.approx(float(np.sqrt(np.mean(e * e))), rel=1e-12)
        assert row["maxe"] == pytest.approx(float(np.max(np.abs(e))), rel=1e-12)
        tv = float(np.sum(np.abs(np.diff(u)))) / (u.size * run.dt)
        assert row["tv_rate"] == pytest.approx(tv, rel=1e-12)
    assert ("logged", "left") not in res.stability.index
    bare = ta.replay(run, ["smc"], logged=False)
    assert "logged" not in bare.metrics.index.get_level_values("controller")


def test_a_run_without_omega_has_no_logged_row(reference: dict[str, np.ndarray]) -> None:
    run = simulate_field_run("L", "sandy-loam", "pid", gains=GAINS["pid"], seed=1,
                             reference=reference)
    refs = run.data[[c for c in run.data.columns if c.endswith("omega_ref")]]
    bare = ta.FieldRun.from_frame(refs, dt=run.dt)
    res = ta.replay(bare, ["pid"], gains={"pid": GAINS["pid"]}, disturbance="none")
    assert list(res.metrics.index.get_level_values("controller")) == ["pid", "pid"]


# -- the coupled plant (issue 13, items 1 and 2) ----------------------------------------------

#: a coupled plant near the simulator's (nominal drives; body mass and yaw inertia × the
#: vehicle's load gain; the thrust of sandy loam); any plant must do: the inversion is exact
COUPLED = CoupledPlant(DriveParams.nominal(), DriveParams.nominal(), thrust_max=1.6,
                       slip_scale=20.0, body_mass=0.4, body_inertia=0.02)


@pytest.fixture(scope="module")
def short_reference() -> dict[str, np.ndarray]:
    return wave_reference(15.0)


@pytest.mark.parametrize("lagged", [False, True], ids=["plain", "lag+patches"])
@pytest.mark.parametrize("name", sorted(GAINS))
def test_the_logged_controller_replays_as_the_log_on_the_coupled_plant(
        name: str, lagged: bool, short_reference: dict[str, np.ndarray]) -> None:
    run = simulate_field_run("L", "sandy-loam", name, gains=GAINS[name] or None,
                             noise=SensorModel.none(), seed=4, reference=short_reference,
                             motor_lag=0.002 if lagged else 0.0,
                             patches=SoilPatches() if lagged else None)
    res = ta.replay(run, [name], gains={name: GAINS[name]} if GAINS[name] else None,
                    plant=COUPLED)
    assert res.plant_model == "coupled" and res.disturbance == "exact"
    for side in ("left", "right"):
        tr = res.trace(name, side)
        assert len(tr) == len(run.data)
        np.testing.assert_allclose(tr["omega"].to_numpy(), run.side(side, "omega"), atol=1e-6)
        np.testing.assert_allclose(tr["u"].to_numpy(), run.side(side, "u"), atol=1e-6)
        assert res.metrics.loc[(name, side), "rmse"] == pytest.approx(
            res.metrics.loc[("logged", side), "rmse"], rel=1e-6)
    # the residuals are the inversion's: the model driven open-loop by them is the log
    states = np.stack([run.side("left", "omega"), run.side("right", "omega"),
                       run.data["v"].to_numpy(), run.data["yaw_rate"].to_numpy()], axis=1)
    d = np.stack([res.trace(name, s)["d"].to_numpy() for s in ("left", "right")], axis=1)
    D, _ = invert(states, run.data[["left.u", "right.u"]].to_numpy(), COUPLED, run.dt)
    np.testing.assert_array_equal(d, D[:, :2])


def test_coupled_replay_needs_the_body_signals(short_reference: dict[str, np.ndarray]) -> None:
    run = simulate_field_run("L", "sandy-loam", "pid", gains=GAINS["pid"], seed=1,
                             noise=SensorModel.none(), reference=short_reference)
    bare = ta.FieldRun(run.data.drop(columns=["v", "yaw_rate"]), run.meta)
    with pytest.raises(ta.ReplayError, match=r"coupled plant: .* has no v, yaw_rate"):
        ta.replay(bare, ["pid"], plant=COUPLED)
    with pytest.raises(ta.ReplayError, match="disturbance must be 'exact'"):
        ta.replay(run, ["pid"], plant=COUPLED, disturbance="reconstructed")
    with pytest.raises(ta.ReplayError, match="state_filter applies"):
        ta.replay(run, ["pid"], state_filter=lambda x: x)


def test_state_filter_is_applied_before_the_inversion(short_reference: dict[str, np.ndarray]
                                                      ) -> None:
    run = simulate_field_run("L", "sandy-loam", "pid", gains=GAINS["pid"], seed=2,
                             reference=short_reference)
    seen: list[tuple[int, ...]] = []

    def same(x: np.ndarray) -> np.ndarray:
        seen.append(x.shape)
        return x

    g = {"pid": GAINS["pid"]}
    exact = ta.replay(run, ["pid"], gains=g, plant=COUPLED)
    ident = ta.replay(run, ["pid"], gains=g, plant=COUPLED, state_filter=same)
    assert seen == [(len(run.data), 4)]
    pd.testing.assert_frame_equal(exact.metrics, ident.metrics)

    def smooth(x: np.ndarray) -> np.ndarray:  # a 5-sample moving average of every state
        k = np.ones(5) / 5
        return np.stack([np.convolve(np.pad(c, 2, mode="edge"), k, "valid") for c in x.T], 1)

    sm = ta.replay(run, ["pid"], gains=g, plant=COUPLED, state_filter=smooth)
    tr = sm.trace("pid", "left")
    assert tr["omega"].iloc[0] == pytest.approx(smooth(np.stack(
        [run.side("left", "omega"), run.side("right", "omega"), run.data["v"].to_numpy(),
         run.data["yaw_rate"].to_numpy()], 1))[0, 0])
    assert not np.allclose(tr["d"], exact.trace("pid", "left")["d"])
    with pytest.raises(ta.ReplayError, match="shape"):
        ta.replay(run, ["pid"], plant=COUPLED, state_filter=lambda x: x[:, :2])
    with pytest.raises(ta.ReplayError, match="non-finite"):
        ta.replay(run, ["pid"], plant=COUPLED, state_filter=lambda x: x * np.nan)


def test_one_side_of_the_coupled_plant_is_reported_from_the_pair(
        short_reference: dict[str, np.ndarray]) -> None:
    run = simulate_field_run("L", "sandy-loam", "smc", seed=3, reference=short_reference)
    both = ta.replay(run, ["smc"], plant=COUPLED)
    left = ta.replay(run, ["smc"], plant=COUPLED, sides="left")
    assert list(left.metrics.index) == [("logged", "left"), ("smc", "left")]
    pd.testing.assert_series_equal(left.metrics.loc[("smc", "left")],
                                   both.metrics.loc[("smc", "left")])
    batch = ta.replay_batch(run, "smc", [ta.SMCGains()], side="right", plant=COUPLED)
    assert list(batch["side"]) == ["right"]
    assert batch["rmse"].iloc[0] == pytest.approx(both.metrics.loc[("smc", "right"), "rmse"],
                                                  rel=1e-12)
    one_track = ta.replay(run, ["smc"])
    assert one_track.plant_model == "one-track"
