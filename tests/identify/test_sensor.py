"""The log's measurement noise and quantisation (`trackan.identify.sensor`), against sensors
whose truth is known: a plain-Python open-loop drive measured through a lattice, the drive
bench (closed loop: the controller reacts to the noise), and the field simulator."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy.stats import binom

from trackan.analysis.simulate import (
    SensorModel,
    bench_noise,
    drive_bench_run,
    simulate_field_run,
    wave_reference,
)
from trackan.errors import IdentificationError
from trackan.identify.sensor import estimate_sensor, estimate_sensors, state_filter
from trackan.run import FieldRun

DT = 0.01
LEVEL = 0.9


def _least_hits(n: int) -> int:
    """The fewest hits of n honest 90 % intervals, failing with probability < 0.1 %."""
    return int(binom.ppf(0.001, n, LEVEL))


def _lattice(x: np.ndarray, q: float, offset: float) -> np.ndarray:
    return offset + q * np.round((x - offset) / q) if q > 0 else x


def _open_loop(seed: int, *, sigma: float, q: float, offset: float = 0.0,
               duration: float = 10.0, dt: float = DT, chatter: bool = True
               ) -> tuple[FieldRun, dict[str, np.ndarray]]:
    """An independent plain-Python run: both tracks driven open loop by steps, a ramp and a
    ±3 V square wave at 25 Hz (real fast motion: "chatter"; ``chatter=False``: a sine and a
    ramp only, a smooth speed), a slow load, exact ZOH steps;
    the logged ω is the lattice of the true ω plus Gaussian noise. Returns the run and the
    true ω per side."""
    rng = np.random.default_rng(seed)
    n = round(duration / dt)
    t = np.arange(n) * dt
    cols: dict[str, np.ndarray] = {}
    truth: dict[str, np.ndarray] = {}
    for i, side in enumerate(("left", "right")):
        m, nn = 0.05 + 0.01 * i, 0.9 + 0.1 * i
        a = math.exp(-nn * dt / m)
        b = (1 - a) / nn
        wave = np.sin(2 * np.pi * t / (3.0 + i))
        u = 4.0 + 2.0 * (np.sign(wave) if chatter else wave) + 0.3 * t
        fast = (t % 4.0) > 2.5 if chatter else np.zeros(n, dtype=bool)
        u = u + np.where(fast, 3.0 * np.sign(np.sin(2 * np.pi * 25.0 * t + i)), 0.0)
        d = 0.3 + 0.1 * np.sin(0.5 * t + i)
        w = np.zeros(n)
        for k in range(n - 1):
            w[k + 1] = a * w[k] + b * (u[k] - d[k])
        cols[f"{side}.omega"] = _lattice(w + sigma * rng.standard_normal(n), q, offset)
        cols[f"{side}.omega_ref"] = w
        cols[f"{side}.u"] = u
        truth[side] = w
    df = pd.DataFrame(cols, index=pd.Index(t, name="t"))
    return FieldRun.from_frame(df, dt=dt), truth


# -- quantisation: hand cases ------------------------------------------------------------------


def test_pure_lattice_gives_its_step_exactly() -> None:
    q = 2 * math.pi / (4096 * 30 * DT)  # the simulator's encoder, differenced per period
    run, _ = _open_loop(1, sigma=0.0, q=q)
    est = estimate_sensor(run, "left")
    assert est.q_verdict == "quantised"
    assert est.q == pytest.approx(q, rel=1e-9)
    assert est.q_ci[0] <= q <= est.q_ci[1]
    assert est.offset == 0.0
    # no noise beyond the lattice: σ is not resolved above half a step
    assert est.sigma_verdict == "within-quantisation"
    assert est.sigma_ci[0] == 0.0


def test_lattice_with_offset() -> None:
    q = 0.02
    run, _ = _open_loop(2, sigma=0.01, q=q, offset=0.3 * q)
    est = estimate_sensor(run, "right")
    assert est.q == pytest.approx(q, rel=1e-9)
    assert est.offset == pytest.approx(0.3 * q, rel=1e-6)
    assert est.sigma == pytest.approx(0.01, rel=0.1)


def test_geared_encoder_at_1khz() -> None:
    """A 4096-count encoder behind a 30:1 gear read at 1 kHz: q = 2π/(4096·30·1 ms)."""
    q = 2 * math.pi / (4096 * 30 * 0.001)
    run, _ = _open_loop(3, sigma=0.02, q=q, duration=3.0, dt=0.001)
    est = estimate_sensor(run, "left")
    assert est.q == pytest.approx(q, rel=1e-9)
    assert est.sigma == pytest.approx(0.02, rel=0.1)


def test_white_noise_only_has_no_lattice() -> None:
    run, _ = _open_loop(4, sigma=0.005, q=0.0)
    est = estimate_sensor(run, "left")
    assert (est.q_verdict, est.q, est.offset) == ("none", 0.0, 0.0)
    assert est.sigma_verdict == "ok"
    assert est.sigma == pytest.approx(0.005, rel=0.1)


def test_float32_storage_is_not_a_lattice() -> None:
    run, _ = _open_loop(5, sigma=0.005, q=0.0)
    df = run.data.astype(np.float32).astype(np.float64)
    est = estimate_sensor(FieldRun.from_frame(df, dt=DT), "left")
    assert est.q == 0.0


def test_noise_free_and_its_filter_is_the_identity() -> None:
    run, truth = _open_loop(6, sigma=0.0, q=0.0)
    ests = estimate_sensors(run)
    assert set(ests) == {"left", "right"}
    for e in ests.values():
        assert e.noise_free, e
        assert e.sigma == 0.0
    f = state_filter(ests)
    x = np.column_stack([truth["left"], truth["right"], np.ones(truth["left"].size),
                         np.zeros(truth["left"].size)])
    assert f(x) is x


# -- noise: many seeds, coverage as a binomial bound --------------------------------------------


@pytest.mark.parametrize(("sigma", "q", "offset"), [
    (0.005, 0.0, 0.0),          # white noise only
    (0.005, 0.0051, 0.0),       # the simulator's default: σ ≈ q
    (0.01, 0.0051, 0.002),      # noise above a lattice with an offset
])
def test_open_loop_coverage(sigma: float, q: float, offset: float) -> None:
    hits = q_hits = n = 0
    errs = []
    for seed in range(30):
        run, _ = _open_loop(100 + seed, sigma=sigma, q=q, offset=offset, duration=8.0)
        for side in ("left", "right"):
            e = estimate_sensor(run, side)
            n += 1
            hits += e.sigma_ci[0] <= sigma <= e.sigma_ci[1]
            errs.append(e.sigma / sigma - 1)
            if q:
                q_hits += e.q_ci[0] <= q <= e.q_ci[1]
                assert e.offset == pytest.approx(offset, abs=1e-9)
            else:
                assert e.q == 0.0
    assert hits >= _least_hits(n), (hits, n)
    assert abs(float(np.mean(errs))) < 0.02  # no bias beyond 2 %
    if q:
        assert q_hits == n


def test_closed_loop_chatter_is_not_noise() -> None:
    """SMC on the drive bench: the controller reacts to the noise and ω chatters for real; the
    estimate still covers the σ the bench added, at the binomial bound."""
    hits = n = 0
    for seed in range(30):
        run = drive_bench_run(6.0, controller="smc", noise=0.005, seed=200 + seed)
        for side in ("left", "right"):
            e = estimate_sensor(run, side)
            n += 1
            hits += e.sigma_ci[0] <= 0.005 <= e.sigma_ci[1]
        y = run.data["left.omega"].to_numpy()
    # the chatter is far larger than the noise: its step-to-step spread is many σ
    assert float(np.std(np.diff(y))) > 5 * 0.005
    assert hits >= _least_hits(n), (hits, n)


def test_field_run_default_sensor() -> None:
    """The field simulator with its default sensor: σ = 0.005 rad/s, an encoder lattice
    q = 2π/(4096·30·dt), v noise 0.02 m/s."""
    sm = SensorModel()
    run = simulate_field_run(reference=wave_reference(10.0), controller="aitsm", seed=7,
                             noise=sm)
    q = 2 * math.pi / (sm.omega_counts * DT)
    ests = estimate_sensors(run)
    assert set(ests) == {"left", "right", "v", "yaw_rate"}
    for side in ("left", "right"):
        assert ests[side].q == pytest.approx(q, rel=1e-9)
        assert ests[side].sigma == pytest.approx(sm.omega, rel=0.1)
    assert ests["v"].q == 0.0
    assert ests["v"].sigma == pytest.approx(sm.v, rel=0.1)
    assert ests["yaw_rate"].sigma == pytest.approx(sm.yaw_rate, rel=0.15)


# -- the filter ---------------------------------------------------------------------------------


def _mse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.mean((a - b) ** 2))


@pytest.mark.parametrize("q", [0.0, 0.0051])
def test_filter_brings_a_smooth_speed_closer_to_the_truth(q: float) -> None:
    run, truth = _open_loop(11, sigma=0.005, q=q, chatter=False)
    ests = estimate_sensors(run)
    assert all(e.cutoff_hz is not None for e in ests.values())
    raw = np.column_stack([run.data["left.omega"], run.data["right.omega"],
                           np.zeros(len(run.data)), np.zeros(len(run.data))])
    out = state_filter(ests)(raw)
    for i, side in enumerate(("left", "right")):
        assert _mse(out[:, i], truth[side]) < 0.5 * _mse(raw[:, i], truth[side])
    assert np.array_equal(out[:, 2:], raw[:, 2:])  # no estimate: unchanged


@pytest.mark.parametrize("controller", ["aitsm", "smc", "pid"])
def test_filter_never_worsens_a_closed_loop_speed(controller: str) -> None:
    """The drive bench: the logged ω minus the bench's noise is the true ω. Where the
    controller's reaction to the noise fills the band (chatter), the filter passes ω."""
    run = drive_bench_run(15.0, controller=controller, noise=0.005, seed=3)
    nz = bench_noise(len(run.data), 0.005, 3)
    ests = estimate_sensors(run)
    raw = np.column_stack([run.data["left.omega"], run.data["right.omega"],
                           np.zeros(len(run.data)), np.zeros(len(run.data))])
    out = state_filter(ests)(raw)
    for i, side in enumerate(("left", "right")):
        true = raw[:, i] - nz[side]
        assert _mse(out[:, i], true) <= _mse(raw[:, i], true)


def test_filter_on_the_body_signals_of_a_field_run() -> None:
    """Noise on v and yaw rate only does not change the closed loop (fixed references), so the
    same run with `SensorModel.none()` is the truth."""
    ref = wave_reference(10.0)
    noisy = simulate_field_run(reference=ref, controller="aitsm", seed=4,
                               noise=SensorModel(omega=0.0, omega_counts=0))
    clean = simulate_field_run(reference=ref, controller="aitsm", seed=4,
                               noise=SensorModel.none())
    assert np.array_equal(noisy.data["left.omega"], clean.data["left.omega"])
    ests = estimate_sensors(noisy)
    assert ests["left"].noise_free and ests["right"].noise_free
    cols = ["left.omega", "right.omega", "v", "yaw_rate"]
    raw = noisy.data[cols].to_numpy()
    out = state_filter(ests)(raw)
    truth = clean.data[cols].to_numpy()
    assert np.array_equal(out[:, :2], raw[:, :2])  # noise-free columns pass exactly
    assert _mse(out[:, 2], truth[:, 2]) < 0.5 * _mse(raw[:, 2], truth[:, 2])
    assert _mse(out[:, 3], truth[:, 3]) <= _mse(raw[:, 3], truth[:, 3])


def test_filter_keeps_gaps_and_checks_shape() -> None:
    run, _ = _open_loop(8, sigma=0.01, q=0.0)
    f = state_filter(estimate_sensors(run))
    x = np.column_stack([run.data["left.omega"], run.data["right.omega"],
                         np.zeros(len(run.data)), np.zeros(len(run.data))])
    x[300:320, 0] = np.nan
    out = f(x)
    assert np.isnan(out[300:320, 0]).all()
    assert np.isfinite(out[:300, 0]).all() and np.isfinite(out[320:, 0]).all()
    with pytest.raises(IdentificationError, match=r"\(N, 4\)"):
        f(x[:, :3])


# -- bad inputs: a verdict, not a traceback -----------------------------------------------------


def _frame(values: np.ndarray) -> FieldRun:
    t = np.arange(values.size) * DT
    return FieldRun.from_frame(pd.DataFrame({"left.omega": values, "left.u": np.ones(values.size)},
                                            index=pd.Index(t, name="t")), dt=DT)


@pytest.mark.parametrize("values", [
    np.full(500, np.nan),        # all NaN
    np.full(500, 2.5),           # constant
    np.array([1.0, 2.0, 3.0]),   # 3 samples
])
def test_bad_input_gives_a_verdict(values: np.ndarray) -> None:
    e = estimate_sensor(_frame(values), "left")
    assert e.sigma_verdict == "not-determined"
    assert e.q_verdict == "not-determined"
    assert e.notes
    assert not e.noise_free
    # the filter of an undetermined estimate leaves the states alone
    x = np.zeros((values.size, 4))
    assert state_filter([e])(x) is x


def test_gaps_are_left_out() -> None:
    run, _ = _open_loop(9, sigma=0.005, q=0.0)
    df = run.data.copy()
    df.iloc[200:260, 0] = np.nan
    e = estimate_sensor(FieldRun.from_frame(df, dt=DT), "left")
    assert any("not finite" in n for n in e.notes)
    assert e.sigma == pytest.approx(0.005, rel=0.1)


def test_unknown_or_missing_channel() -> None:
    run, _ = _open_loop(10, sigma=0.005, q=0.0)
    with pytest.raises(IdentificationError, match="unknown sensor channel"):
        estimate_sensor(run, "middle")
    with pytest.raises(IdentificationError, match="no column 'v'"):
        estimate_sensor(run, "v")
