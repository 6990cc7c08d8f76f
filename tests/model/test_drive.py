"""The drive model: exact ZOH against independent discretisations and integrators."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal
from scipy.integrate import solve_ivp

import trackan as ta
from trackan.model.drive import sg_window_samples


def test_nominal_is_the_paper() -> None:
    assert ta.DriveParams.nominal() == ta.DriveParams(0.043, 1.025)


@pytest.mark.parametrize(("m", "n", "dt"), [(0.043, 1.025, 0.01), (0.06, 0.8, 0.001),
                                           (0.2, 3.0, 0.05)])
def test_zoh_matches_scipy_cont2discrete(m: float, n: float, dt: float) -> None:
    # dω/dt = −(n/m)·ω + (1/m)·(u − d)
    sys = (np.array([[-n / m]]), np.array([[1 / m]]), np.eye(1), np.zeros((1, 1)))
    ad, bd, *_ = signal.cont2discrete(sys, dt,
                                      method="zoh")
    a, b = ta.DriveParams(m, n).zoh(dt)
    assert a == pytest.approx(float(ad[0, 0]), rel=1e-12)
    assert b == pytest.approx(float(bd[0, 0]), rel=1e-12)


def test_zoh_step_matches_ode_integration() -> None:
    p = ta.DriveParams(0.05, 0.9)
    u, d, w0, dt = 6.0, 0.4, 1.0, 0.01
    sol = solve_ivp(lambda _t, w: [(u - d - p.n * w[0]) / p.m], (0, dt), [w0], rtol=1e-12,
                    atol=1e-12)
    assert p.step(w0, u, d, dt) == pytest.approx(sol.y[0, -1], rel=1e-9)


def test_zoh_zero_and_tiny_damping() -> None:
    a, b = ta.DriveParams(0.04, 0.0).zoh(0.01)
    assert a == 1.0 and b == pytest.approx(0.01 / 0.04)
    a, b = ta.DriveParams(0.04, 1e-12).zoh(0.01)
    assert b == pytest.approx(0.01 / 0.04, rel=1e-9)


def test_from_physical_matches_eq_12_13() -> None:
    kw = dict(J_L=0.5, J_m=1e-4, B_L=0.05, B_m=1e-4, k_t=0.05, k_e=0.05, R_d=0.5,
              gear_ratio=30.0, efficiency=0.9)
    p = ta.DriveParams.from_physical(**kw)  # type: ignore[arg-type]
    i, sg, kt, ke, R = 30.0, 0.9, 0.05, 0.05, 0.5
    g = R / (i * sg * kt)
    assert p.m == pytest.approx((0.5 + i * i * sg * 1e-4) * g)
    assert p.n == pytest.approx((0.05 + i * i * sg * 1e-4 + i * i * sg * kt * ke / R) * g)
    assert ta.DriveParams.load_from_torque(2.0, k_t=kt, R_d=R, gear_ratio=i,
                                           efficiency=sg) == pytest.approx(2.0 * g)


@pytest.mark.parametrize(("m", "n"), [(0.0, 1.0), (-1.0, 1.0), (math.nan, 1.0), (1.0, math.inf)])
def test_invalid_plants(m: float, n: float) -> None:
    with pytest.raises(ValueError, match="DriveParams"):
        ta.DriveParams(m, n)


def test_invalid_dt() -> None:
    with pytest.raises(ValueError, match="dt must be"):
        ta.DriveParams.nominal().zoh(0.0)


def test_steady_state_speed() -> None:
    p = ta.DriveParams.nominal()
    w = 0.0
    for _ in range(5000):
        w = p.step(w, 12.0, 0.5, 0.01)
    assert w == pytest.approx((12.0 - 0.5) / p.n, rel=1e-9)
    assert np.isfinite(w)


# -- load reconstruction (reconstruct_load) against a known load on a simulated drive --


def _simulate_drive(plant: ta.DriveParams, dt: float, t: np.ndarray, u: np.ndarray, d: np.ndarray
              ) -> np.ndarray:
    a, b = plant.zoh(dt)
    w = np.empty_like(t)
    w[0] = 0.0
    for k in range(t.size - 1):
        w[k + 1] = a * w[k] + b * (u[k] - d[k])
    return w


def test_reconstructs_a_smooth_load() -> None:
    dt = 0.01
    t = np.arange(3000) * dt
    plant = ta.DriveParams(0.05, 0.9)
    u = 4.0 + 2.0 * np.sin(0.7 * t)
    d = 0.3 + 0.2 * np.sin(t)
    w = _simulate_drive(plant, dt, t, u, d)
    est = ta.reconstruct_load(w, u, dt, plant)
    core = slice(20, -20)
    # ZOH holds u over each period; the estimate sits half a period off: error O(m·du/dt·dt/2m)
    assert np.max(np.abs(est[core] - d[core])) < 0.02


def test_noise_gain_is_as_documented() -> None:
    dt, sigma = 0.01, 0.01
    rng = np.random.default_rng(0)
    w = sigma * rng.standard_normal(200_000)
    plant = ta.DriveParams.nominal()
    est = ta.reconstruct_load(w, np.zeros_like(w), dt, plant)
    n = sg_window_samples(dt)
    g_d = np.sqrt(12 / (n * (n * n - 1))) / dt
    g_s = np.sqrt(3 * (3 * n * n - 7) / (4 * n * (n * n - 4)))
    expected = sigma * np.hypot(plant.m * g_d, plant.n * g_s)
    assert expected == pytest.approx(0.62 * sigma, rel=0.01)  # the docstring's figure
    assert np.std(est[50:-50]) == pytest.approx(expected, rel=0.03)


def test_window_rules_and_bad_input() -> None:
    assert sg_window_samples(0.01) == 11
    assert sg_window_samples(0.001) == 111
    assert sg_window_samples(0.1) == 5
    with pytest.raises(ValueError, match="fewer than"):
        ta.reconstruct_load(np.zeros(5), np.zeros(5), 0.01, ta.DriveParams.nominal())
    with pytest.raises(ValueError, match="equal length"):
        ta.reconstruct_load(np.zeros(50), np.zeros(40), 0.01, ta.DriveParams.nominal())
