"""The coupled plant's period-mean sensor (`CoupledPlant.sensor = "mean"`): what encoder counts
differenced per period give.

A log is made here in plain Python: the coupled plant integrated on a fine step
(`coupled_period` on a one-substep plant, 8 calls per control period), each track's ω logged
as its mean over the period just ended (the trapezoid over the fine steps), the body's v and
yaw rate as samples, all with noise, under a controller of the registry stepping on the logged
ω. Replayed on the exact residual of a plant whose sensor is the mean, the logged controller
gives its own commands back (the engine moves the log's means onto the samples, inverts the
plant there and keeps what the means hold beyond the kernels' trapezoid as the sensor's own
residual); on the sample sensor it does too (the residual then holds the difference). The
kernels agree with the plain-Python oracle on this sensor in
``tests/engine/test_kernels_coupled.py``.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import trackan as ta
from trackan.control import coerce_gains, make_step
from trackan.engine.core import mean_sensor_residual, mean_sensor_states
from trackan.model.plant import CoupledPlant, coupled_period

SIDES = ("left", "right")
FINE = 8
GAINS = {"aitsm": {"k1": 0.5, "k2": 2.0, "lambda0": 5.0, "eta2": 10.0}, "smc": {},
         "pid": {"kp": 2.0, "ki": 20.0, "kd": 0.01}}


def _plant(**kw: object) -> CoupledPlant:
    base = {"left": ta.DriveParams(0.05, 1.0), "right": ta.DriveParams(0.055, 1.1),
            "thrust_max": 2.5, "slip_scale": 20.0, "body_mass": 0.35,
            "body_inertia": 0.02, "lag": 0.0, "substeps": 2}
    base.update(kw)
    return CoupledPlant(**base)  # type: ignore[arg-type]


def _log(controller: str, seed: int, dt: float = 0.01, n: int = 800) -> ta.FieldRun:
    """A log of ``controller`` on the fine-stepped plant, ω as period means (module docstring)."""
    truth = _plant(substeps=1)
    row = truth.row(dt / FINE)
    period = coupled_period.py_func
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    ref = 4.0 + 1.5 * np.sin(2 * np.pi * 0.2 * t) + np.where(t > 3.0, 1.0, 0.0)
    refs = {"left": ref, "right": ref * (1.0 + 0.1 * np.sin(2 * np.pi * 0.1 * t))}
    dref = {s: np.gradient(refs[s], dt) for s in SIDES}
    load = 0.3 + 0.2 * np.sin(2 * np.pi * 0.05 * t)
    g = coerce_gains(controller, GAINS[controller])
    ctl = [make_step(g, dt, 24.0) for _ in SIDES]
    w, v, r = [0.0, 0.0], 0.0, 0.0
    seen = [0.0, 0.0]
    u_prev = [0.0, 0.0]
    rows = []
    for k in range(n):
        meas = [seen[i] + 0.01 * rng.standard_normal() for i in range(2)]
        if k == 0:
            for i, s in enumerate(SIDES):
                ctl[i].reset(meas[i] - refs[s][0])
        us = [ctl[i].step(meas[i], float(refs[s][k]), float(dref[s][k]))[1]
              for i, s in enumerate(SIDES)]
        rows.append((meas[0], refs["left"][k], us[0], meas[1], refs["right"][k], us[1],
                     v + 0.005 * rng.standard_normal(), r + 0.002 * rng.standard_normal()))
        acc = [0.0, 0.0]
        for j in range(FINE):
            up = u_prev if j == 0 else us  # the previous command for the first fine step
            wl, wr, v, r = period(w[0], w[1], v, r, us[0], us[1], up[0], up[1], load[k],
                                  load[k], 0.1, 0.0, row)
            acc = [acc[0] + 0.5 * (w[0] + wl) / FINE, acc[1] + 0.5 * (w[1] + wr) / FINE]
            w = [wl, wr]
        seen = acc
        u_prev = us
    df = pd.DataFrame(rows, columns=["left.omega", "left.omega_ref", "left.u", "right.omega",
                                     "right.omega_ref", "right.u", "v", "yaw_rate"],
                      index=pd.Index(t, name="t"))
    return ta.FieldRun.from_frame(df, dt=dt)


def test_mean_states_and_residual_give_the_log_back() -> None:
    run = _log("pid", 1)
    y = np.stack([run.side(s, "omega") for s in SIDES], axis=1)
    X = np.stack([y[:, 0], y[:, 1], run.data["v"].to_numpy(), run.data["yaw_rate"].to_numpy()],
                 axis=1)
    Xh = mean_sensor_states(X)
    # the samples sit half a period past the means: y + Δy/2; v and r untouched
    np.testing.assert_array_equal(Xh[1:, :2], y[1:] + 0.5 * (y[1:] - y[:-1]))
    np.testing.assert_array_equal(Xh[:, 2:], X[:, 2:])
    eps = mean_sensor_residual(run, Xh)
    np.testing.assert_array_equal(0.5 * (Xh[:-1, :2] + Xh[1:, :2]) + eps[1:], y[1:])


@pytest.mark.parametrize("controller", ["aitsm", "smc", "pid"])
@pytest.mark.parametrize("sensor", ["mean", "sample"])
def test_logged_controller_replays_its_commands_on_either_sensor(controller: str,
                                                                 sensor: str) -> None:
    run = _log(controller, 3)
    plant = _plant(sensor=sensor, lag=0.001)
    res = ta.replay(run, controllers=[controller], gains={controller: GAINS[controller]},
                    plant=plant, disturbance="exact", logged=False)
    for s in SIDES:
        tr = res.trace(controller, s)
        assert len(tr) == run.t.size
        np.testing.assert_allclose(tr["u"].to_numpy(), run.side(s, "u"), rtol=0, atol=1e-9)
        np.testing.assert_allclose(tr["omega"].to_numpy(), run.side(s, "omega"), rtol=0,
                                   atol=1e-9)
        logged = float(np.sqrt(np.mean((run.side(s, "omega") - run.side(s, "omega_ref"))**2)))
        assert res.metrics.loc[(controller, s), "rmse"] == pytest.approx(logged, rel=1e-9)


def test_the_sensor_choice_is_checked() -> None:
    with pytest.raises(ta.TrackanError, match="sensor"):
        _plant(sensor="average")
