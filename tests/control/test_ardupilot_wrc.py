"""ArduPilot's wheel-rate controller against hand cases worked from AC_PID's equations
(``update_all``, ``update_i``, ``get_ff``, ``calc_lowpass_alpha_dt``; AP_WheelRateControl's
limit flags at ±100 %). The expected figures are computed here by hand, open loop: the
measured rate is given, so each case is a closed form, not a call of the code under test."""

from __future__ import annotations

import math

import numpy as np
import pytest

import trackan as ta
from trackan.control.ardupilot_wrc import (
    ArduPilotWRCGains,
    ArduPilotWRCStep,
    gains_from_params,
    to_params,
)

DT = 0.02  # Rover's 50 Hz loop

OFF = {"WRC_RATE_FF": 0.0, "WRC_RATE_P": 0.0, "WRC_RATE_I": 0.0, "WRC_RATE_D": 0.0,
       "WRC_RATE_IMAX": 100.0, "WRC_RATE_FLTT": 0.0, "WRC_RATE_FLTE": 0.0,
       "WRC_RATE_FLTD": 0.0, "WRC_RATE_MAX": 12.0, "battery_v": 12.0}


def _ctl(**kw: float) -> ArduPilotWRCStep:
    c = ArduPilotWRCStep(ArduPilotWRCGains(**{**OFF, **kw}), DT, u_max=24.0)
    c.reset(0.0)
    return c


def test_step_ff_p_i_d() -> None:
    """Desired 0 then 5 rad/s, wheel still: FF·5 + P·5 + I·5·dt·k, D's kick (5/dt)·D once."""
    c = _ctl(WRC_RATE_FF=2.0, WRC_RATE_P=3.0, WRC_RATE_I=4.0, WRC_RATE_D=0.1)
    assert c.update(0.0, 0.0) == 0.0  # the first call: T = 0, E = 0, D = 0, I = 0
    out = [c.update(0.0, 5.0) for _ in range(5)]
    # k = 1: 10 + 15 + 0.4 + 0.1·250 = 50.4; then the derivative is 0 and I grows 0.4 a step
    assert out[0] == pytest.approx(10 + 15 + 0.4 + 25.0, abs=1e-12)
    for k in range(1, 5):
        assert out[k] == pytest.approx(25 + 0.4 * (k + 1), abs=1e-12)
    ff, p, i, d = c.used
    assert (ff, p, i, d) == pytest.approx((10.0, 15.0, 2.0, 0.0), abs=1e-12)
    # volts: out/100 of the battery voltage
    u_raw, u = c.step(0.0, 5.0, 0.0)
    assert u_raw == pytest.approx((25 + 2.4) / 100 * 12.0, abs=1e-12) and u == u_raw


def test_ramp() -> None:
    """Desired r·k·dt, wheel still: E = r·k·dt, D = r from k = 1, I = I_gain·r·dt²·k(k+1)/2."""
    r = 3.0
    c = _ctl(WRC_RATE_P=1.0, WRC_RATE_I=2.0, WRC_RATE_D=0.5)
    for k in range(30):
        out = c.update(0.0, r * k * DT)
        e = r * k * DT
        integ = 2.0 * r * DT * DT * k * (k + 1) / 2
        dterm = 0.5 * r if k >= 1 else 0.0
        assert out == pytest.approx(e + integ + dterm, abs=1e-12), k


def test_desired_rate_is_clipped_to_rate_max() -> None:
    c = _ctl(WRC_RATE_FF=5.0, WRC_RATE_MAX=4.0)
    assert c.update(0.0, 10.0) == pytest.approx(20.0)  # 5 × 4, not 5 × 10


def test_saturation_imax_and_the_limit_flag() -> None:
    """P·E alone is 150 %: the first step integrates (no limit yet) and sets the flag; while
    the output stays ≥ 100 the integrator is frozen; once the error turns against the
    integrator it may shrink; IMAX clamps it."""
    c = _ctl(WRC_RATE_P=30.0, WRC_RATE_I=100.0, WRC_RATE_IMAX=20.0)
    assert c.update(0.0, 5.0) == pytest.approx(150 + 10.0)  # I = 100·5·0.02
    for _ in range(5):  # limited: frozen at 10
        assert c.update(0.0, 5.0) == pytest.approx(160.0)
        assert c.used[2] == pytest.approx(10.0)
    u_raw, u = c.step(0.0, 5.0, 0.0)
    assert u_raw == pytest.approx(1.6 * 12.0) and u == 12.0  # the servo's 100 % = battery
    # the wheel overshoots to 8 rad/s: E = −3 opposes I > 0, which may shrink though limited
    assert c.update(8.0, 5.0) == pytest.approx(-90 + (10 - 100 * 3 * DT))
    # IMAX: a small P keeps the output under 100 %; I climbs 10 a step and stops at 20
    c2 = _ctl(WRC_RATE_P=1.0, WRC_RATE_I=100.0, WRC_RATE_IMAX=20.0)
    got = [c2.update(0.0, 5.0) - 5.0 for _ in range(4)]
    assert got == pytest.approx([10.0, 20.0, 20.0, 20.0])
    # the lower flag: −160 % freezes a negative integrator the same way
    c3 = _ctl(WRC_RATE_P=30.0, WRC_RATE_I=100.0, WRC_RATE_IMAX=20.0)
    assert c3.update(0.0, -5.0) == pytest.approx(-160.0)
    assert c3.update(0.0, -5.0) == pytest.approx(-160.0)
    # no I gain: ArduPilot clears the integrator
    c4 = _ctl(WRC_RATE_P=1.0)
    c4.integ = 7.0
    c4.update(0.0, 1.0)
    assert c4.used[2] == 0.0


@pytest.mark.parametrize("fc", [1.0, 5.0, 20.0])
def test_filter_step_responses_against_their_closed_forms(fc: float) -> None:
    """First-order low-pass, alpha = dt/(dt + 1/(2π·fc)): after a unit step from the first
    sample the filtered value is 1 − (1 − alpha)^k; the D filter on a ramp's derivative
    (r from k = 1) is r·(1 − (1 − alpha)^k)."""
    al = DT / (DT + 1.0 / (2 * math.pi * fc))
    ce = _ctl(WRC_RATE_P=1.0, WRC_RATE_FLTE=fc)  # out = P·E
    ct = _ctl(WRC_RATE_FF=1.0, WRC_RATE_FLTT=fc)  # out = FF·T
    ce.update(0.0, 0.0)
    ct.update(0.0, 0.0)
    for k in range(1, 60):
        closed = 1.0 - (1.0 - al) ** k
        assert ce.update(0.0, 1.0) == pytest.approx(closed, abs=1e-12), k
        assert ct.update(0.0, 1.0) == pytest.approx(closed, abs=1e-12), k
    r = 2.0
    cd = _ctl(WRC_RATE_D=1.0, WRC_RATE_FLTD=fc)  # out = D
    for k in range(60):
        closed = r * (1.0 - (1.0 - al) ** k)
        assert cd.update(0.0, r * k * DT) == pytest.approx(closed, rel=1e-9, abs=1e-12), k
    # the continuous-time view: on a fast loop (1 kHz) the code's filtered error reaches
    # 1 − 1/e after one time constant 1/(2π·fc), as a first-order lag does
    dt = 0.001
    fast = ArduPilotWRCStep(ArduPilotWRCGains(**{**OFF, "WRC_RATE_P": 1.0,
                                                 "WRC_RATE_FLTE": fc}), dt, u_max=24.0)
    fast.reset(0.0)
    fast.update(0.0, 0.0)
    n = round(1.0 / (2 * math.pi * fc) / dt)
    out = [fast.update(0.0, 1.0) for _ in range(n)]
    assert out[-1] == pytest.approx(1 - math.exp(-1), abs=0.03)


def test_stability_matches_the_companion_matrix_of_the_loop() -> None:
    """The linear loop as a state-space map on (ω, E_prev, D_prev, I_prev), reference 0."""
    g = ArduPilotWRCGains(WRC_RATE_FF=3.0, WRC_RATE_P=6.0, WRC_RATE_I=40.0, WRC_RATE_D=0.05,
                          WRC_RATE_FLTE=15.0, WRC_RATE_FLTD=10.0, WRC_RATE_IMAX=100.0,
                          battery_v=24.0)
    plant = ta.DriveParams(0.05, 0.9)
    dt = 0.01
    a, b = plant.zoh(dt)
    ae = dt / (dt + 1 / (2 * math.pi * 15.0))
    ad = dt / (dt + 1 / (2 * math.pi * 10.0))
    K = 24.0 / 100

    def step(s: np.ndarray) -> np.ndarray:
        w, e_prev, d_prev, i_prev = s
        e = e_prev + ae * ((0.0 - w) - e_prev)
        d = d_prev + ad * ((e - e_prev) / dt - d_prev)
        i = i_prev + 40.0 * e * dt
        u = K * (6.0 * e + i + 0.05 * d)
        return np.array([a * w + b * u, e, d, i])

    A = np.column_stack([step(col) for col in np.eye(4)])
    rho = max(abs(np.linalg.eigvals(A)))
    rep = ta.predict_stability(g, plant, dt)
    assert rep.spectral_radius == pytest.approx(rho, rel=1e-9)
    assert rep.stable is bool(rho < 1)


def test_defaults_and_the_param_round_trip() -> None:
    g = ArduPilotWRCGains()
    assert (g.WRC_RATE_FF, g.WRC_RATE_P, g.WRC_RATE_I, g.WRC_RATE_IMAX, g.WRC_RATE_D,
            g.WRC_RATE_MAX) == (8.0, 2.0, 2.0, 1.0, 0.01, 12.0)  # AP_WheelRateControl.h
    g2 = ArduPilotWRCGains(WRC_RATE_P=0.7, WRC_RATE_FLTE=4.0, battery_v=14.8)
    p = to_params(g2)
    assert p["WRC_RATE_P"] == p["WRC2_RATE_P"] == 0.7 and "WRC2_RATE_MAX" not in p
    back, notes = gains_from_params(p, 1, battery_v=14.8)
    assert back == g2 and notes == []
    legacy, notes = gains_from_params({"WRC_RATE_FILT": 3.0, "WRC_RATE_P": 1.0})
    assert legacy.WRC_RATE_FLTE == 3.0 and any("FILT" in n for n in notes)
    assert any("defaults used" in n for n in notes)
    with pytest.raises(ta.ConfigError, match="WRC_RATE_MAX"):
        ArduPilotWRCGains(WRC_RATE_MAX=0.0)
