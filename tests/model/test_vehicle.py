"""The skid-steer vehicle, pure pursuit and the closed-loop field-run simulator."""

from __future__ import annotations

import numpy as np
import pytest

import trackan as ta
from trackan.analysis.simulate import SensorModel, simulate_field_run
from trackan.model import terrain as tr
from trackan.model.vehicle import (
    PurePursuit,
    VehicleParams,
    VehicleState,
    path_l,
    path_u,
    track_forces,
    vehicle_step,
)

SOIL = tr.SOIL_PRESETS["sandy-loam"]


def test_paths_have_field_scale() -> None:
    pl, pu = PurePursuit(path_l()), PurePursuit(path_u())
    assert pl.length == pytest.approx(20 + 15 + np.pi * 3 / 2, rel=0.01)
    assert pu.length == pytest.approx(30 + np.pi * 3, rel=0.01)
    assert tuple(path_l()[-1]) == pytest.approx((23.0, 18.0))
    assert tuple(path_u()[-1]) == pytest.approx((0.0, 6.0))


def test_steady_turn_needs_more_thrust_on_the_outer_track() -> None:
    """Drive both tracks at fixed speeds (right faster: a left turn) until steady."""
    vp = VehicleParams()
    st = VehicleState()
    for _ in range(20000):
        fl, fr, _, _ = track_forces(st, 4.0, 5.0, vp, SOIL)
        st = vehicle_step(st, fl, fr, vp, SOIL, 0.001)
    fl, fr, _sl, _sr = track_forces(st, 4.0, 5.0, vp, SOIL)
    assert st.r > 0 and st.v > 0
    assert fr > fl  # the outer (right) track pushes harder, against the turning resistance
    radius = st.v / st.r
    mr = tr.turning_resistance(vp.weight, vp.track_length, radius, vp.track_gauge)
    assert (fr - fl) * vp.track_gauge / 2 == pytest.approx(mr, rel=0.02)
    rc = 2 * tr.compaction_resistance(vp.weight / 2, vp.track_width, vp.track_length, SOIL)
    assert fl + fr == pytest.approx(rc, rel=0.02)


def test_l_run_follows_the_path() -> None:
    run = simulate_field_run("L", "sandy-loam", noise=SensorModel.none())
    d = run.data
    pp = PurePursuit(path_l())
    cte = np.array([pp.cross_track(x, y) for x, y in zip(d["x"], d["y"], strict=True)])
    assert np.sqrt(np.mean(cte**2)) < 0.06 and cte.max() < 0.2
    assert np.hypot(d["x"].iloc[-1] - 23.0, d["y"].iloc[-1] - 18.0) < 0.3
    # heading ends north, the tracks tracked their references
    assert d["yaw_rate"].max() > 0.1
    err = d["left.omega"] - d["left.omega_ref"]
    assert np.sqrt(np.mean(err[200:] ** 2)) < 0.1
    run.validate(drive=True, require=["x", "y", "v", "yaw_rate", "sinkage", "left.current"])


def test_u_run_and_determinism() -> None:
    a = simulate_field_run("U", "dry-sand", seed=5, duration=10.0)
    b = simulate_field_run("U", "dry-sand", seed=5, duration=10.0)
    c = simulate_field_run("U", "dry-sand", seed=6, duration=10.0)
    assert a.equals(b) and not a.equals(c)
    assert len(a.data) == 1000
    assert a.data["sinkage"].mean() == pytest.approx(
        tr.sinkage(VehicleParams().weight / 2, 0.1, 0.5, tr.SOIL_PRESETS["dry-sand"]), rel=0.01)


def test_quantised_speed_sensor() -> None:
    run = simulate_field_run("L", duration=3.0, noise=SensorModel(omega=0.0))
    q = 2 * np.pi / (4096 * 30 * 0.01)
    w = run.side("left", "omega")
    np.testing.assert_allclose(w / q, np.round(w / q), atol=1e-6)


def test_replay_of_a_field_run_works_end_to_end() -> None:
    run = simulate_field_run("L", duration=30.0, seed=1)
    res = ta.replay(run, gains={"aitsm": {"k1": 0.5, "k2": 2.0, "lambda0": 5.0, "eta2": 10.0}})
    assert res.metrics.loc[("aitsm", "left"), "verdict"] == "ok"
    assert res.metrics.loc[("aitsm", "left"), "rmse"] < 0.1


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match="path must be"):
        simulate_field_run("S")
    with pytest.raises(ValueError, match="unknown controller"):
        simulate_field_run("L", controller="lqr")
    with pytest.raises(ValueError, match="unknown soil"):
        simulate_field_run("L", soil="moon")
