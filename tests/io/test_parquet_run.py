"""A trackan Parquet run read back: timestamps that jitter about the tick are aligned onto it
(gaps are still refused), and a vehicle file given for it takes effect (the stored geometry
overridden, speeds derived from a body twist derived again); a vehicle file with a zero, NaN
or huge length is refused on every format."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

import trackan as ta
from tests.io.test_detect import _mcap
from trackan.cli import app
from trackan.io import open_run
from trackan.io.write import write_run

TICK = 0.02


def _jittered(n: int = 500, seed: int = 4) -> tuple[np.ndarray, pd.DataFrame]:
    """A run whose timestamps are a 20 ms tick plus uniform noise of ±1 ms, its signals a
    smooth function of the true sample time."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * TICK + rng.uniform(-1e-3, 1e-3, n)
    df = pd.DataFrame({"left.omega": 3.0 * np.sin(1.5 * t), "v": np.cos(0.7 * t),
                       "left.u": np.where(t < 4.0, 2.0, 5.0)}, index=pd.Index(t, name="t"))
    return t, df


def test_a_jittered_run_is_aligned_onto_its_tick(tmp_path: Path) -> None:
    t, df = _jittered()
    meta = ta.RunMeta(source="logger", format="memory", dt=TICK)
    p = ta.FieldRun(df, meta).to_parquet(tmp_path / "jitter.parquet")
    run = open_run(p)
    run.validate(["left.omega", "v", "left.u"])  # uniform now: validate stays strict
    assert run.dt == TICK
    steps = np.diff(run.t)
    np.testing.assert_allclose(steps, TICK, rtol=1e-9)
    assert run.t[0] == t[0] and run.t[-1] <= t[-1]
    # the signals are the smooth ones at the tick, to the accuracy of linear interpolation
    # (h²/8·max|f''| with h = 22 ms: 3·1.5²·0.022²/8 ≈ 4e-4)
    np.testing.assert_allclose(run.data["left.omega"], 3.0 * np.sin(1.5 * run.t), atol=5e-4)
    np.testing.assert_allclose(run.data["v"], np.cos(0.7 * run.t), atol=1e-4)
    # a command takes the nearest sample: a step stays a step
    assert set(np.unique(run.data["left.u"])) == {2.0, 5.0}
    line = next(w for w in run.meta.import_report.warnings if "jitters" in w)
    dev = t - np.arange(t.size) * TICK
    dev -= np.median(dev)
    assert f"max {np.abs(dev).max() * 1e3:.3g} ms" in line
    assert f"rms {np.sqrt(np.mean(dev**2)) * 1e3:.3g} ms" in line
    assert "20 ms tick" in line and "% of 499 steps off it" in line
    # FieldRun.read_parquet (the batch reads runs with it) aligns the same way
    assert ta.FieldRun.read_parquet(p).equals(run)


def test_a_jittered_plain_parquet_is_aligned_on_its_median_step(tmp_path: Path) -> None:
    _, df = _jittered(seed=5)
    p = tmp_path / "plain.parquet"
    df.to_parquet(p)
    run = open_run(p)
    assert run.dt == pytest.approx(TICK, rel=0.02)
    run.validate()
    assert any("jitters" in w for w in run.meta.import_report.warnings)


def test_a_gap_or_time_that_repeats_is_still_refused(tmp_path: Path) -> None:
    t, df = _jittered()
    t = t.copy()
    t[200:] += 0.1  # a 100 ms gap
    p = ta.FieldRun(df.set_axis(pd.Index(t, name="t")), ta.RunMeta(dt=TICK)).to_parquet(
        tmp_path / "gap.parquet")
    with pytest.raises(ta.LogReadError) as ei:
        open_run(p)
    msg = str(ei.value)
    assert msg.startswith(f"{p}: time is not uniform at t = ") and "\n" not in msg
    assert "more than 1.5·dt" in msg and "gaps must be split" in msg
    res = CliRunner().invoke(app, ["identify", str(p)])
    assert res.exit_code == 2 and len(res.stderr.strip().splitlines()) == 1
    t2 = np.arange(50) * TICK + np.where(np.arange(50) % 2, 5e-4, 0.0)
    t2[20] = t2[19]
    q = ta.FieldRun(pd.DataFrame({"v": np.ones(50)}, index=pd.Index(t2, name="t")),
                    ta.RunMeta(dt=TICK)).to_parquet(tmp_path / "repeat.parquet")
    with pytest.raises(ta.LogReadError, match=r"not strictly increasing at t = 0\.3805 s"):
        open_run(q)


def test_a_uniform_run_is_read_as_it_was_written(field_run: ta.FieldRun,
                                                 tmp_path: Path) -> None:
    p = field_run.to_parquet(tmp_path / "u.parquet")
    back = open_run(p)
    pd.testing.assert_frame_equal(back.data, field_run.data)
    assert not any("jitters" in w for w in back.meta.import_report.warnings)


# -- --vehicle on a stored run ---------------------------------------------------------------


def _twist_run(tmp_path: Path) -> Path:
    """A run imported from odometry and commands (speeds derived from the body twists with the
    default geometry), stored as Parquet."""
    p = _mcap(tmp_path / "r.mcap", {"odom": "/crawler_velocity_controller/odom",
                                    "cmd": "/crawler/cmd_vel"})
    return open_run(p).to_parquet(tmp_path / "twist.parquet")


def test_a_vehicle_file_overrides_the_stored_geometry(tmp_path: Path) -> None:
    p = _twist_run(tmp_path)
    veh = tmp_path / "V.toml"
    veh.write_text("[vehicle]\ntrack_gauge = 0.40\nsprocket_radius = 0.10\n")
    before = open_run(p)
    run = open_run(p, vehicle=veh)
    assert run.meta.vehicle == ta.VehicleGeometry(track_gauge=0.40, sprocket_radius=0.10)
    assert before.meta.vehicle == ta.VehicleGeometry()
    rep = run.meta.import_report
    note = next(w for w in rep.warnings if w.startswith(f"vehicle from {veh} overrides"))
    assert "track gauge 0.55 → 0.4 m" in note and "sprocket radius 0.12 → 0.1 m" in note
    assert "left.omega, right.omega, left.omega_ref, right.omega_ref" in note
    # the speeds derived from the body twist are derived again with the new geometry
    v, r = run.data["v"].to_numpy(), run.data["yaw_rate"].to_numpy()
    np.testing.assert_allclose(run.data["left.omega"], (v - r * 0.40 / 2) / 0.10, atol=1e-9)
    np.testing.assert_allclose(run.data["right.omega"], (v + r * 0.40 / 2) / 0.10, atol=1e-9)
    assert not np.allclose(run.data["left.omega"], before.data["left.omega"])
    assert any("B = 0.4 m, r_s = 0.1 m" in d for d in rep.derived)
    assert not any("default TR400 geometry" in w for w in rep.warnings)  # no longer true
    # stored and read again with the same file: nothing changes twice
    again = open_run(run.to_parquet(tmp_path / "again.parquet"), vehicle=veh)
    np.testing.assert_allclose(again.data["left.omega"], run.data["left.omega"], atol=1e-12)
    assert any("the same lengths as stored" in w for w in again.meta.import_report.warnings)


def test_a_vehicle_file_on_a_simulated_run_changes_its_geometry(field_run: ta.FieldRun,
                                                                tmp_path: Path) -> None:
    p = field_run.to_parquet(tmp_path / "sim.parquet")
    veh = tmp_path / "V.toml"
    veh.write_text("track_gauge = 0.70\nbattery_v = 24.0\n")
    run = open_run(p, vehicle=veh)
    assert run.meta.vehicle.track_gauge == 0.70
    pd.testing.assert_frame_equal(run.data, field_run.data)  # measured speeds stay as they are
    warns = run.meta.import_report.warnings
    assert any("track gauge 0.55 → 0.7 m" in w for w in warns)
    assert any("battery_v = 24 V" in w and "not used" in w for w in warns)


@pytest.mark.parametrize("text", ["track_gauge = 0.0", "track_gauge = nan",
                                  "sprocket_radius = 1e9", "track_width = inf"])
@pytest.mark.parametrize("fmt", ["parquet", "mcap", "bin"])
def test_a_vehicle_file_with_absurd_sizes_is_refused_on_every_format(
        field_run: ta.FieldRun, tmp_path: Path, text: str, fmt: str) -> None:
    log = write_run(field_run, tmp_path / f"r.{fmt}", fmt)
    veh = tmp_path / "V.toml"
    veh.write_text(f"[vehicle]\n{text}\n")
    field = text.split(" ", maxsplit=1)[0]
    with pytest.raises(ta.ConfigError) as ei:
        open_run(log, vehicle=veh)
    msg = str(ei.value)
    assert msg.startswith(f"{veh}: ") and field in msg and "\n" not in msg
