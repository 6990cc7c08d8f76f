"""Identification: the drive plant and the soil, against simulations with known truth."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import trackan as ta
from trackan.analysis.simulate import BENCH_PLANT, drive_bench_run
from trackan.cli import app
from trackan.identify import identify_drive
from trackan.model.drive import DriveParams
from trackan.model.vehicle import VehicleParams

SAMPLES = Path(__file__).resolve().parents[2] / "data_samples"
TRUE = DriveParams(0.06, 0.8)
SIDES = ("left", "right")


def _bench(seed: int, duration: float = 20.0) -> ta.FieldRun:
    n = round(duration / 0.01)
    return drive_bench_run(duration, plant=TRUE, load={s: np.full(n, 0.3) for s in SIDES},
                           seed=seed, noise=0.005)


def _open_loop_coulomb(seed: int) -> tuple[ta.FieldRun, float, float]:
    """An independent plain-Python simulation: square-wave voltage that reverses the track,
    load d0 + dc·sgn(ω_true), exact ZOH steps."""
    m, n, d0, dc, dt = 0.05, 0.9, 0.2, 0.4, 0.01
    a = math.exp(-n * dt / m)
    b = (1 - a) / n
    rng = np.random.default_rng(seed)
    k_total = 4000
    u = np.empty(k_total)
    level, k = 3.0, 0
    while k < k_total:
        span = int(rng.integers(40, 160))
        u[k:k + span] = level * rng.uniform(0.5, 1.5)
        level = -level
        k += span
    w = np.zeros(k_total)
    for k in range(k_total - 1):
        d = d0 + dc * (1.0 if w[k] > 0 else -1.0 if w[k] < 0 else 0.0)
        w[k + 1] = a * w[k] + b * (u[k] - d)
    meas = w + 0.005 * rng.standard_normal(k_total)
    import pandas as pd

    t = np.arange(k_total) * dt
    df = pd.DataFrame({"left.omega": meas, "left.u": u}, index=pd.Index(t, name="t"))
    return ta.FieldRun.from_frame(df, dt=dt, source="coulomb-test"), d0, dc


def test_recovers_m_n_and_intervals_cover_the_truth_over_50_seeds() -> None:
    """m = 0.06, n = 0.8 (off nominal), constant load 0.3 V, 5 mrad/s speed noise, closed loop
    under AITSM: within 2 %, and the 95 % intervals cover the truth in >= 90 % of 50 seeds."""
    cover = {"m": 0, "n": 0}
    for seed in range(50):
        fit = identify_drive(_bench(seed), side="left", load_model="constant")["left"]
        assert fit.verdict == "ok"
        assert fit.m is not None and fit.n is not None
        assert abs(fit.m / TRUE.m - 1) < 0.02 and abs(fit.n / TRUE.n - 1) < 0.02
        cover["m"] += fit.ci["m"][0] <= TRUE.m <= fit.ci["m"][1]
        cover["n"] += fit.ci["n"][0] <= TRUE.n <= fit.ci["n"][1]
    assert cover["m"] >= 45 and cover["n"] >= 45, cover


def test_coulomb_load_is_separated_when_the_track_reverses() -> None:
    run, d0, dc = _open_loop_coulomb(3)
    fit = identify_drive(run, side="left", load_model="coulomb")["left"]
    assert fit.verdict == "ok"
    assert fit.m == pytest.approx(0.05, rel=0.02) and fit.n == pytest.approx(0.9, rel=0.02)
    assert fit.load["d0"] == pytest.approx(d0, abs=0.03)
    assert fit.load["dc"] == pytest.approx(dc, abs=0.03)


def test_constant_speed_is_not_excited_and_prints_no_confident_m(tmp_path: Path) -> None:
    n = 2000
    run = drive_bench_run(20.0, plant=TRUE, load={s: np.full(n, 0.3) for s in SIDES},
                          reference={s: np.full(n, 3.0) for s in SIDES}, seed=1,
                          noise=0.005).window(3.0, 20.0)  # after the start-up step
    fit = identify_drive(run)
    for s in SIDES:
        assert fit[s].verdict == "not-excited" and fit[s].m is None
        assert "m" in fit[s].unknown
        assert any("does not excite" in x for x in fit[s].notes)
    p = tmp_path / "flat.parquet"
    run.to_parquet(p)
    res = CliRunner().invoke(app, ["identify", str(p)])
    assert res.exit_code == 0, res.output
    assert "m = not determined" in res.output and "not-excited" in res.output
    js = json.loads(CliRunner().invoke(app, ["identify", str(p), "--json"]).stdout)
    assert js["left"]["m"] is None and js["left"]["m_ci"] is None
    assert js["left"]["verdict"] == "not-excited"


def test_too_short_and_saturated_runs_say_so() -> None:
    short = _bench(0).window(0.0, 1.5)
    fit = identify_drive(short, side="left", load_model="constant")["left"]
    assert fit.verdict == "too-short" and fit.m is None
    sat = drive_bench_run(10.0, plant=TRUE, u_max=1.0, seed=0,
                          reference={s: np.full(1000, 5.0) for s in SIDES}, noise=0.005,
                          load={s: np.full(1000, 0.3) for s in SIDES})
    assert identify_drive(sat, side="left")["left"].verdict == "saturated"


def test_gaps_split_the_fit_and_are_reported() -> None:
    run = _bench(5)
    df = run.data.copy()
    df.iloc[800:850, df.columns.get_loc("left.omega")] = np.nan
    gappy = ta.FieldRun(df, run.meta)
    fit = identify_drive(gappy, side="left", load_model="constant")["left"]
    assert fit.verdict == "ok" and fit.m == pytest.approx(TRUE.m, rel=0.02)
    assert any("50 sample(s) without ω or u" in x and "2 segment(s)" in x for x in fit.notes)


def test_bootstrap_intervals_bracket_the_estimate() -> None:
    fit = identify_drive(_bench(7, 10.0), side="left", load_model="constant",
                         bootstrap=20)["left"]
    assert fit.ci["m"][0] < fit.estimate["m"] < fit.ci["m"][1]
    assert fit.ci["m"][0] <= TRUE.m * 1.02 and fit.ci["m"][1] >= TRUE.m * 0.98
    assert any("bootstrap" in x for x in fit.notes)


def test_bench_sample_recovers_the_simulators_plant(tmp_path: Path) -> None:
    """The bundled drive-bench run: its load (0.3 + 0.2·sin t) changes along the run, which the
    drift model follows; m and n come back within 2 % of BENCH_PLANT, and replay uses them."""
    run = ta.FieldRun.read_parquet(SAMPLES / "bench_mixed_aitsm.parquet")
    fit = identify_drive(run, load_model="drift")
    for s in SIDES:
        assert fit[s].verdict == "ok"
        assert fit[s].m == pytest.approx(BENCH_PLANT[s].m, rel=0.02), s
        assert fit[s].n == pytest.approx(BENCH_PLANT[s].n, rel=0.02), s
    out = tmp_path / "params.toml"
    res = CliRunner().invoke(app, ["identify", str(SAMPLES / "bench_mixed_aitsm.parquet"),
                                   "--load-model", "drift", "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert "m = 0.05" in res.output
    rep = CliRunner().invoke(app, ["replay", str(SAMPLES / "bench_mixed_aitsm.parquet"),
                                   "--params", str(out), "--controllers", "pid", "--json"])
    assert rep.exit_code == 0, rep.output
    plant = json.loads(rep.stdout)["plant"]
    assert plant["left"]["m"] == pytest.approx(fit["left"].m)
    assert plant["right"]["n"] == pytest.approx(fit["right"].n)


def test_field_samples_identify_the_effective_drive() -> None:
    """On a driving log the track also accelerates the body: the drive sees
    m_eff = m + G·M·r_s/2 (0.043 + 0.024 for the TR400-like vehicle) and n unchanged. The
    terrain load changes along the run, which the constant model lacks: its residual is coloured,
    so the honest (HAC) interval of m is wider than ±25 % (m not determined, issue 14 §5) while
    the estimate stays within 10 % of m_eff, whose interval holds it, and the fit points to the
    drift model. n's interval is not checked against 1.025: the terrain load depends on the
    speed, so part of it is n to first order (benchmarks/bench_coverage.py lists the figures)."""
    vp = VehicleParams()
    m_eff = 0.043 + vp.load_gain * vp.mass * vp.sprocket_radius / 2
    run = ta.FieldRun.read_parquet(SAMPLES / "field_U_dry_sand_aitsm.parquet")
    fit = identify_drive(run, load_model="constant")
    for s in SIDES:
        f = fit[s]
        assert f.verdict == "not-excited" and f.m is None and f.n is not None, s
        assert f.estimate["m"] == pytest.approx(m_eff, rel=0.1), s
        assert f.n == pytest.approx(1.025, rel=0.05), s
        assert f.ci["m"][0] <= m_eff <= f.ci["m"][1], s
        assert any(x.startswith("--load-model drift cuts the residual by") for x in f.notes)


def test_bench_sample_default_fit_is_honest_and_points_to_drift() -> None:
    """Issue 14 §5: the coulomb fit of the bench sample said ok with intervals that excluded the
    truth; now its intervals hold the truth, m is not determined, the bootstrap agrees, and the
    note names the drift model, under which m is within 1 % and determined."""
    run = ta.FieldRun.read_parquet(SAMPLES / "bench_mixed_aitsm.parquet")
    fit = identify_drive(run)
    boot = identify_drive(run, side="left", bootstrap=30)["left"]
    for s in SIDES:
        f = fit[s]
        true = BENCH_PLANT[s]
        assert f.ci["m"][0] <= true.m <= f.ci["m"][1], s
        assert f.ci["n"][0] <= true.n <= f.ci["n"][1], s
        assert f.verdict == "not-excited" and f.m is None, s
        assert any("residuals are coloured" in x for x in f.notes), s
        hint = [x for x in f.notes if x.startswith("--load-model drift cuts the residual by")]
        assert hint, f.notes
        assert f"m = {true.m:.2g}" in hint[0] or f"m = {true.m * 0.99:.3g}"[:8] in hint[0], hint
    assert boot.verdict == fit["left"].verdict
    assert any("moving-block bootstrap" in x and "the HAC lag" in x for x in boot.notes)


def test_condition_number_is_named_so_and_the_old_name_still_works() -> None:
    f = identify_drive(_bench(2, 10.0), side="left", load_model="constant")["left"]
    with pytest.warns(DeprecationWarning, match="condition_number"):
        assert f.condition == f.condition_number
    d = f.to_dict()
    assert d["condition_number"] == d["condition"] == f.condition_number
    res = CliRunner().invoke(app, ["identify", str(SAMPLES / "bench_mixed_aitsm.parquet")])
    assert "condition number" in res.output and "excitation" not in res.output


def test_jacobian_intervals_on_coloured_residuals_say_so() -> None:
    run = ta.FieldRun.read_parquet(SAMPLES / "bench_mixed_aitsm.parquet")
    f = identify_drive(run, side="left", interval="jacobian", hint=False)["left"]
    assert any("Jacobian intervals are too narrow" in x for x in f.notes)
    with pytest.raises(ta.TrackanError, match="interval must be one of"):
        identify_drive(run, interval="magic")


# -- soil ---------------------------------------------------------------------------------------


def test_bad_options_are_one_line_errors() -> None:
    p = str(SAMPLES / "bench_mixed_aitsm.parquet")
    for args in (["--load-model", "magic"], ["--side", "middle"], ["--window", "500:600"]):
        res = CliRunner().invoke(app, ["identify", p, *args])
        assert res.exit_code == 2, (args, res.output)
        assert "Traceback" not in res.output


def test_auto_load_model_takes_the_hint() -> None:
    run = ta.FieldRun.read_parquet(SAMPLES / "bench_mixed_aitsm.parquet")
    fit = identify_drive(run, load_model="auto")
    assert fit.load_model == "drift"
    for s in SIDES:
        assert fit[s].verdict == "ok" and fit[s].notes[0].startswith(
            "load model chosen automatically: 'drift' cuts the residual by"), fit[s].notes
        assert fit[s].m == pytest.approx(BENCH_PLANT[s].m, rel=0.02), s
        assert fit[s].ci["m"][0] <= BENCH_PLANT[s].m <= fit[s].ci["m"][1], s
    white = identify_drive(_bench(3, 10.0), side="left", load_model="auto")
    assert white.load_model == "coulomb" and white["left"].verdict == "ok"
