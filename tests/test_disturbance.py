"""Load reconstruction against a known load on a simulated drive."""

from __future__ import annotations

import numpy as np
import pytest

import trackan as ta
from trackan.model.drive import sg_window_samples


def _simulate(plant: ta.DriveParams, dt: float, t: np.ndarray, u: np.ndarray, d: np.ndarray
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
    w = _simulate(plant, dt, t, u, d)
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
