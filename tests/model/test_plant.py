"""The coupled plant: thrust against Janosi and its own derivatives, the discrete period against
an independent integration of the ODE, and the residual inversion round trip."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import trackan as ta
from trackan.model import terrain
from trackan.model.plant import CoupledPlant, invert, simulate, thrust

PLANT = CoupledPlant(ta.DriveParams(0.043, 1.025), ta.DriveParams(0.05, 0.95), thrust_max=1.78,
                     slip_scale=20.0, body_mass=0.4, body_inertia=0.02)


def test_thrust_shape_is_janosi_within_2_5_percent() -> None:
    s = terrain.soil("sandy-loam")
    W, b, L = 245.0, 0.1, 0.5
    fmax = terrain.max_thrust(W, b, L, s)
    for slip in (0.001, 0.01, 0.05, 0.1, 0.3, 0.8):
        janosi = terrain.tractive_effort(slip, W, b, L, s) / fmax
        ours, _, _ = thrust.py_func(1.0 / 0.12, (1 - slip) * 1.0, 1.0, L / s.K, 0.12, 0.2)
        assert ours == pytest.approx(janosi, rel=0.025), slip


@pytest.mark.parametrize(("w", "vs"), [(5.0, 0.58), (5.0, 0.62), (-3.0, -0.3), (0.5, 0.01),
                                       (0.01, 0.0), (2.0, -0.1)])
def test_thrust_derivatives_match_finite_differences(w: float, vs: float) -> None:
    f = thrust.py_func
    t, dw, dv = f(w, vs, 1.7, 18.0, 0.12, 0.2)
    h = 1e-7
    assert dw == pytest.approx((f(w + h, vs, 1.7, 18.0, 0.12, 0.2)[0] - f(w - h, vs, 1.7, 18.0,
                                0.12, 0.2)[0]) / (2 * h), rel=1e-5, abs=1e-6)
    assert dv == pytest.approx((f(w, vs + h, 1.7, 18.0, 0.12, 0.2)[0] - f(w, vs - h, 1.7, 18.0,
                                0.12, 0.2)[0]) / (2 * h), rel=1e-5, abs=1e-6)
    assert abs(t) <= 1.7


def _ode(plant: CoupledPlant, ul: float, ur: float, d: np.ndarray):  # type: ignore[no-untyped-def]
    half = plant.track_gauge / 2

    def rhs(_t: float, x: np.ndarray) -> list[float]:
        wl, wr, v, r = x
        tl = thrust.py_func(wl, v - half * r, plant.thrust_max, plant.slip_scale,
                            plant.sprocket_radius, plant.slip_eps)[0]
        tr = thrust.py_func(wr, v + half * r, plant.thrust_max, plant.slip_scale,
                            plant.sprocket_radius, plant.slip_eps)[0]
        return [(ul - plant.left.n * wl - tl - d[0]) / plant.left.m,
                (ur - plant.right.n * wr - tr - d[1]) / plant.right.m,
                (tl + tr - d[2]) / plant.body_mass,
                ((tr - tl) * half - d[3]) / plant.body_inertia]
    return rhs


def test_period_converges_to_the_ode_with_substeps() -> None:
    """An independent check: scipy's Radau on the continuous equations, one period."""
    x0 = np.array([4.8, 5.3, 0.57, 0.05])
    u = np.array([6.0, 7.0])
    d = np.array([0.2, 0.1, 0.3, 0.02])
    dt = 0.01
    ref = solve_ivp(_ode(PLANT, *u, d), (0, dt), x0, method="Radau", rtol=1e-10,
                    atol=1e-12).y[:, -1]
    errs = []
    for n in (1, 2, 4, 16, 64):
        p = PLANT.with_(substeps=n)
        x = simulate(x0, np.array([u, u]), np.array([d, d]), p, dt)[1]
        errs.append(float(np.max(np.abs(x - ref))))
    # first order in the substep: 64× finer, about 40× closer
    assert errs[-1] < 0.05 * errs[0] and errs[-1] < 2e-4
    assert all(a > b for a, b in itertools.pairwise(errs))  # monotone


def test_lag_holds_the_previous_command_for_its_share_of_the_period() -> None:
    dt = 0.01
    x0 = np.array([3.0, 3.0, 0.36, 0.0])
    U = np.array([[2.0, 2.0], [8.0, 8.0]])
    D = np.zeros((2, 4))
    lagged = simulate(x0, U, D, PLANT.with_(lag=0.004, substeps=5), dt)  # 2 of 5 substeps
    early = simulate(x0, U, D, PLANT.with_(lag=0.0, substeps=5), dt)
    assert lagged[1, 0] == early[1, 0]  # the first period has no previous command to hold
    prev = np.array([[2.0, 2.0], [8.0, 8.0], [8.0, 8.0]])
    a = simulate(x0, prev, np.zeros((3, 4)), PLANT.with_(lag=0.004, substeps=5), dt)[2]
    b = simulate(x0, prev, np.zeros((3, 4)), PLANT.with_(lag=0.0, substeps=5), dt)[2]
    assert a[0] < b[0]  # the rise to 8 V reaches the wheel later


@pytest.mark.parametrize("substeps", [1, 2, 4])
def test_inversion_reproduces_the_states(substeps: int) -> None:
    rng = np.random.default_rng(1)
    n, dt = 600, 0.01
    t = np.arange(n) * dt
    U = np.stack([5 + 2 * np.sin(2 * t) + rng.normal(0, 0.5, n),
                  5.5 + 2 * np.sin(2.3 * t) + rng.normal(0, 0.5, n)], axis=1)
    D = np.stack([0.2 + 0.1 * np.sin(t), 0.1 + 0.1 * np.cos(t), 0.3 + 0.0 * t,
                  0.02 * np.sin(0.5 * t)], axis=1)
    plant = PLANT.with_(substeps=substeps, lag=0.002)
    X = simulate(np.array([0.0, 0.0, 0.0, 0.0]), U, D, plant, dt)
    D2, defect = invert(X, U, plant, dt)
    assert defect < 1e-10
    np.testing.assert_allclose(D2[:-1], D[:-1], rtol=1e-7, atol=1e-8)
    X2 = simulate(X[0], U, D2, plant, dt)
    np.testing.assert_allclose(X2, X, rtol=1e-9, atol=1e-9)


def test_bad_parameters_are_named() -> None:
    with pytest.raises(ta.ModelError, match="body_mass"):
        PLANT.with_(body_mass=0.0)
    with pytest.raises(ta.ModelError, match="lag"):
        PLANT.with_(lag=0.02).row(0.01)
    assert PLANT.effective_inertia("left") == pytest.approx(0.043 + 0.4 * 0.12 / 2)
    assert PLANT.slip_stiffness == pytest.approx(1.78 * 20 / 2)
    assert math.isfinite(PLANT.row(0.01).sum())


def test_exact_inversion_gives_the_states_to_the_bit() -> None:
    """Noisy states (not reachable to the bit by any residual: ``u − d`` rounds at the command's
    last bit); residuals plus the rounding left reproduce every period exactly, and the
    rounding is a few ulps."""
    from trackan.model.plant import coupled_period, invert_exact

    rng = np.random.default_rng(2)
    n, dt = 400, 0.01
    t = np.arange(n) * dt
    U = np.stack([5 + np.sin(3 * t), 5.2 + np.cos(2 * t)], axis=1) + rng.normal(0, 0.3, (n, 2))
    D = np.tile([0.2, 0.15, 0.3, 0.01], (n, 1))
    plant = PLANT.with_(lag=0.003)
    X = simulate(np.array([0.5, 0.5, 0.05, 0.0]), U, D, plant, dt)
    X += rng.normal(0, [0.01, 0.01, 0.005, 0.002], X.shape)  # sensor noise
    D2, defect, E = invert_exact(X, U, plant, dt)
    assert defect < 1e-13
    assert np.all(np.abs(E) <= 8 * np.spacing(np.abs(X) + 1e-300)[1:].max())
    row = plant.row(dt)
    for k in range(n - 1):
        up = U[k - 1] if k else U[k]
        y = coupled_period.py_func(*X[k], *U[k], *up, *D2[k], row)
        assert tuple(np.asarray(y) + E[k]) == tuple(X[k + 1]), k
