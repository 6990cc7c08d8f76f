"""The drive-bench simulator and the bundled samples."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import trackan as ta
from trackan.simulate import BENCH_PLANT, drive_bench_run, make_samples, reference_profile


def test_reference_profile_shape() -> None:
    t = np.arange(12000) * 0.01
    for side in ("left", "right"):
        r = reference_profile(t, side)
        assert r.min() >= 0.0 and r.max() <= 6.0
    left = reference_profile(t, "left")
    jumps = np.flatnonzero(np.abs(np.diff(left)) > 0.5)
    assert list(t[jumps + 1]) == pytest.approx([14.0, 46.0, 74.0, 106.0])  # two steps a period


def test_bench_run_is_deterministic_and_complete() -> None:
    a = drive_bench_run(5.0, seed=3)
    b = drive_bench_run(5.0, seed=3)
    c = drive_bench_run(5.0, seed=4)
    assert a.equals(b) and not a.equals(c)
    a.validate(drive=True)
    assert "true plant m = 0.05" in " ".join(a.meta.import_report.derived)


def test_bench_run_obeys_the_plant() -> None:
    """Noise-free: the logged ω follows the exact ZOH step of the stated plant."""
    run = drive_bench_run(3.0, noise=0.0)
    for side in ("left", "right"):
        a, b = BENCH_PLANT[side].zoh(run.dt)
        w, u = run.side(side, "omega"), run.side(side, "u")
        from trackan.simulate import bench_load

        d = bench_load(run.t, side)
        np.testing.assert_allclose(w[1:], a * w[:-1] + b * (u[:-1] - d[:-1]), rtol=1e-12,
                                   atol=1e-12)


def test_bundled_samples_regenerate_byte_for_byte(tmp_path: Path) -> None:
    repo = Path(__file__).resolve().parents[1] / "data_samples"
    for p in make_samples(tmp_path):
        assert p.read_bytes() == (repo / p.name).read_bytes(), p.name
    run = ta.FieldRun.read_parquet(repo / "bench_mixed_aitsm.parquet")
    assert run.duration == pytest.approx(59.99)
