"""PID's predicted stability (docs/controllers.md §7) against its closed forms."""

from __future__ import annotations

import numpy as np
import pytest

import trackan as ta


def test_pid_table1_root_and_kd_zero() -> None:
    r = ta.predict_stability(ta.PIDGains())
    assert not r.stable and r.spectral_radius == pytest.approx(3.56, abs=0.005)
    r0 = ta.predict_stability(ta.PIDGains(kd=0.0))
    assert r0.stable and r0.spectral_radius == pytest.approx(0.999, abs=0.0005)


def test_pid_poles_match_companion_matrix_of_the_loop() -> None:
    # independent check: the closed loop as a state-space matrix on (ω, I, e_prev)
    g = ta.PIDGains(kp=2.0, ki=5.0, kd=0.01)
    p = ta.DriveParams(0.05, 0.9)
    dt = 0.01
    a, b = p.zoh(dt)
    # u = −Kp ω + Ki I − (Kd/dt)(ω − ω_prev) with e = −ω (reference 0); I += dt·e
    A = np.array([
        [a - b * (g.kp + g.kd / dt), b * g.ki, b * g.kd / dt],
        [-dt, 1.0, 0.0],
        [1.0, 0.0, 0.0],
    ])
    rho = max(abs(np.linalg.eigvals(A)))
    assert ta.predict_stability(g, p, dt).spectral_radius == pytest.approx(rho, rel=1e-9)


