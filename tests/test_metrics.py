"""Metrics against closed forms, scipy's frequency response and the paper's Table 2."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import signal

import trackan as ta
from trackan import metrics as tm


def test_rmse_maxe_iae_energy_closed_forms() -> None:
    dt = 0.01
    t = np.arange(10000) * dt
    e = 0.3 * np.sin(2 * np.pi * t)  # whole periods
    u = np.full_like(t, 2.0)
    m = tm.compute_metrics(t, e, u, dt=dt, u_max=24.0)
    assert m.rmse == pytest.approx(0.3 / np.sqrt(2), rel=1e-9)
    assert m.maxe == pytest.approx(0.3, rel=1e-6)
    # Σ_{k<N}|sin(2πk/N)| = 2·cot(π/N) for even N (N = 100 samples a period, 100 periods)
    assert m.iae == pytest.approx(0.3 * 2 / np.tan(np.pi / 100) * dt * 100, rel=1e-9)
    assert m.energy == pytest.approx(4.0 * 100, rel=1e-9)
    assert m.tv_rate == 0.0 and m.reversal_rate == 0.0 and m.hf_share == 0.0
    assert m.verdict == "ok" and m.diverged_at is None


def test_tv_and_reversals_of_a_square_wave() -> None:
    dt = 0.01
    u = np.tile([1.0, -1.0], 500)  # reverses every step
    assert tm.tv_rate(u, dt) == pytest.approx(2.0 * 999 / (1000 * dt))
    assert tm.reversal_rate(u, dt) == pytest.approx(998 / (1000 * dt))
    ramp = np.linspace(0, 10, 1000)
    assert tm.reversal_rate(ramp, dt) == 0.0


@pytest.mark.parametrize("f", [1.0, 5.0, 20.0, 40.0])
def test_hf_share_of_a_sine_matches_the_filter_gain(f: float) -> None:
    dt, fc = 0.01, 10.0
    t = np.arange(200_000) * dt
    u = 3.0 + np.sin(2 * np.pi * f * t)
    b, a = signal.butter(2, fc, btype="highpass", fs=1 / dt)
    _, h = signal.freqz(b, a, worN=[f], fs=1 / dt)
    assert tm.hf_share(u, dt, fc) == pytest.approx(abs(h[0]) ** 2, rel=2e-3, abs=1e-4)


def test_window_and_fallback() -> None:
    dt = 0.01
    t = np.arange(1000) * dt
    e = np.where(t < 1.0, 5.0, 0.01)
    m = tm.compute_metrics(t, e, np.zeros_like(t), dt=dt, u_max=24.0, window=(2.0, 9.0))
    assert m.maxe == pytest.approx(0.01)
    # a window with no samples that ran falls back to all of them
    m2 = tm.compute_metrics(t[:50], e[:50], np.zeros(50), dt=dt, u_max=24.0, window=(5.0, 9.0),
                           diverged_at=0.5)
    assert m2.maxe == 5.0 and m2.verdict == "diverged"


def test_verdict_order() -> None:
    def v(div: bool, sat: float, hf: float, rev: float) -> str:
        return tm.verdict(diverged=div, saturated_share=sat, hf_share=hf, reversal_rate=rev,
                          dt=0.01)

    assert v(True, 1, 1, 99) == "diverged"
    assert v(False, 1, 0.9, 50) == "chattering"
    assert v(False, 0.9, 0.0, 1) == "saturated"
    assert v(False, 0, 0.01, 80) == "ok"


def test_improvement_reproduces_table2() -> None:
    # Table 2, L-shaped path: RMSE AITSM vs SMC and vs PID, MAXE vs PID (as printed)
    assert ta.improvement(0.033, 0.023) == pytest.approx(0.303, abs=5e-4)
    assert ta.improvement(0.027, 0.025) == pytest.approx(0.074, abs=5e-4)
    assert ta.improvement(0.094, 0.023) == pytest.approx(0.755, abs=5e-4)
    assert ta.improvement(0.413, 0.058) == pytest.approx(0.859, abs=1e-3)
    assert ta.improvement(0.392, 0.047) == pytest.approx(0.880, abs=1e-3)
    assert ta.improvement(0.0, 0.0) == 0.0
    base = pd.DataFrame({"rmse": [0.1, 0.2]})
    prop = pd.DataFrame({"rmse": [0.05, 0.2]})
    out = ta.improvement(base, prop)
    assert list(out["rmse"]) == [0.5, 0.0]


def test_highpass_cutoff_must_be_below_nyquist() -> None:
    with pytest.raises(ValueError, match="cutoff"):
        tm.highpass_coeffs(0.01, 60.0)


def test_a_loop_that_does_not_follow_is_off_track_not_ok() -> None:
    """`ok` means tracking too: an RMSE above a quarter of the reference's RMS is off-track,
    below the verdicts that explain why (saturated here: pinned at the limit wins)."""
    from trackan.metrics import compute_metrics

    dt = 0.01
    t = np.arange(1000) * dt
    ref = 3.0 + np.sin(t)
    u = np.full(t.size, 5.0)
    far = compute_metrics(t, 0.9 * ref, u, dt=dt, u_max=24.0, ref=ref)
    near = compute_metrics(t, 0.1 * ref, u, dt=dt, u_max=24.0, ref=ref)
    assert far.verdict == "off-track" and near.verdict == "ok"
    assert compute_metrics(t, 0.9 * ref, u, dt=dt, u_max=24.0).verdict == "ok"  # no ref given
    pinned = compute_metrics(t, 0.9 * ref, np.full(t.size, 24.0), dt=dt, u_max=24.0, ref=ref)
    assert pinned.verdict == "saturated"
