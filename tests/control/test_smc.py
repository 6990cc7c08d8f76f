"""SMC's predicted stability (docs/controllers.md §7)."""

from __future__ import annotations

import pytest

import trackan as ta


def test_smc_pole() -> None:
    a, b = ta.DriveParams.nominal().zoh(0.01)
    r = ta.predict_stability(ta.SMCGains())
    assert r.poles[0].real == pytest.approx(a - b * 3.2)
    assert r.band == pytest.approx(b * 0.51)


