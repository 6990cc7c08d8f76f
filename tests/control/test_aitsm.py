"""AITSM's predicted stability (docs/controllers.md §7): Table 1, the terminal band's closed
form."""

from __future__ import annotations

import math

import pytest

import trackan as ta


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


