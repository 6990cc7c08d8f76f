"""The one-track drive with a dead time and its exact inversion, checked against a
plain-Python integration of the continuous drive."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from trackan.control import coerce_gains, make_step
from trackan.engine import replay
from trackan.errors import ModelError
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
