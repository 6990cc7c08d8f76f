"""Predicted stability against CONTROLLERS.md §7's numbers and against the replays."""

from __future__ import annotations

import math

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


def test_smc_pole() -> None:
    a, b = ta.DriveParams.nominal().zoh(0.01)
    r = ta.predict_stability(ta.SMCGains())
    assert r.poles[0].real == pytest.approx(a - b * 3.2)
    assert r.band == pytest.approx(b * 0.51)


def test_aitsm_table1_unstable_and_tuned_band_closed_form() -> None:
    assert ta.predict_stability(ta.AITSMGains()).stable is False
    g = ta.AITSMGains(k1=0.0, k2=2.0, lambda0=5.0, eta2=10.0)
    r = ta.predict_stability(g)
    # with k1 = 0 the band is (dt·λ·k2/2)^(1/(1−μ2)) exactly and nothing escapes
    assert r.stable and r.band == pytest.approx((0.01 * 5 * 2 / 2) ** (1 / 0.6), rel=1e-9)
    assert math.isinf(r.escape)
    r2 = ta.predict_stability(ta.AITSMGains(k1=0.5, k2=2.0, lambda0=5.0, eta2=10.0))
    assert r2.stable and r2.escape == pytest.approx((2 / (0.01 * 5 * 0.5)) ** (1 / 1.5), rel=0.02)
    # 1 kHz: Table 1 contracts into a band of about 0.068 rad/s
    r3 = ta.predict_stability(ta.AITSMGains(), dt=0.001)
    assert r3.stable and r3.band == pytest.approx((0.001 * 20 * 20 / 2) ** (1 / 0.6), rel=0.05)
    assert ta.predict_stability(ta.AITSMGains(variant="paper")).stable is None


def test_table_form() -> None:
    df = ta.predict_stability_table([ta.PIDGains(), ta.PIDGains(kd=0.0)])
    assert list(df["stable"]) == [False, True]


def test_replay_cross_checks_prediction(mixed_run: ta.FieldRun) -> None:
    from tests.conftest import paper_load

    res = ta.replay(mixed_run, disturbance=paper_load(mixed_run), noise=0.005, sides="left")
    st = res.stability
    assert st.loc[("aitsm", "left"), "predicted"] == "unstable"
    assert st.loc[("pid", "left"), "predicted"] == "unstable"
    assert st.loc[("smc", "left"), "predicted"] == "stable"
    assert st["agrees"].all()
