"""`--gains auto`: each registered controller's design rule gives gains that its stability
check calls stable and that, replayed on that plant with no load (the plain-Python step loop,
not the analysis), settle a speed step without saturating, over plants and rates a field log
can have."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from trackan.control import CONTROLLERS, design_gains, make_step, spec
from trackan.model.drive import DriveParams, zoh

PLANTS = ((0.043, 1.025), (0.065, 1.04), (0.02, 2.0), (0.3, 0.4))
RATES = (20.0, 50.0, 100.0, 400.0, 1000.0)


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_designed_gains_are_stable_and_track_a_ramp_and_a_wave(name: str) -> None:
    for (m, n), rate in itertools.product(PLANTS, RATES):
        dt = 1.0 / rate
        g, rule = design_gains(name, m, n, dt)
        assert rule and spec(name).stability(g, *zoh(m, n, dt), dt).stable, (m, n, rate, rule)
        plant = DriveParams(m, n)
        step = make_step(g, dt, 24.0)
        t = np.arange(int(4.0 * rate)) * dt  # a 0.5 s ramp to 5 rad/s, then a 1 Hz wave
        ref = 5.0 * np.minimum(t / 0.5, 1.0) + np.where(t > 2.0, np.sin(2 * np.pi * t), 0.0)
        dref = np.gradient(ref, dt)
        w = 0.0
        us, es = [], []
        for k in range(t.size):
            _, u = step.step(w, float(ref[k]), float(dref[k]))
            w = plant.step(w, u, 0.3, dt)  # a constant 0.3 V load
            us.append(u)
            es.append(ref[k] - w)
        e = np.asarray(es[int(rate):])
        rmse = float(np.sqrt(np.mean(e * e)))
        # 6 % of the 5 rad/s amplitude; 10 % at 20 Hz, where a 1 Hz wave is 20 samples long
        assert rmse < (0.3 if rate >= 50 else 0.5), (name, m, n, rate, rmse)
        assert np.mean(np.abs(us) >= 24.0) < 0.01, (name, m, n, rate)


def test_a_controller_without_a_rule_gets_its_defaults_said_so() -> None:
    from dataclasses import replace

    from trackan.control import registry as control  # the registry's own mapping

    sp = replace(spec("pid"), design=None)
    saved = dict(control.CONTROLLERS)
    try:
        control.CONTROLLERS = {**saved, "pid": sp}  # type: ignore[assignment]
        g, rule = design_gains("pid", 0.05, 1.0, 0.01)
    finally:
        control.CONTROLLERS = saved  # type: ignore[assignment]
    assert g == sp.gains() and "defaults" in rule
