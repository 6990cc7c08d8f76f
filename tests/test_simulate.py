"""The drive-bench simulator and the bundled samples."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import trackan as ta
from trackan.analysis.simulate import BENCH_PLANT, drive_bench_run, make_samples, reference_profile

GAINS = Path(__file__).resolve().parent / "data" / "tuned_gains.toml"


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
        from trackan.analysis.simulate import bench_load

        d = bench_load(run.t, side)
        np.testing.assert_allclose(w[1:], a * w[:-1] + b * (u[:-1] - d[:-1]), rtol=1e-12,
                                   atol=1e-12)


def _files(p: Path) -> dict[str, bytes]:
    if p.is_dir():
        return {str(f.relative_to(p)): f.read_bytes() for f in sorted(p.rglob("*")) if f.is_file()}
    return {p.name: p.read_bytes()}


def test_bundled_samples_regenerate_byte_for_byte(tmp_path: Path) -> None:
    repo = Path(__file__).resolve().parents[1] / "data_samples"
    made = make_samples(tmp_path)
    assert len(made) == 1 + 4 * 6
    for p in made:
        assert _files(p) == _files(repo / p.name), p.name
    total = sum(f.stat().st_size for f in repo.rglob("*") if f.is_file())
    assert total < 10 * 2**20, total
    run = ta.FieldRun.read_parquet(repo / "bench_mixed_aitsm.parquet")
    assert run.duration == pytest.approx(59.99)


SAMPLES = sorted(p for p in (Path(__file__).resolve().parents[1] / "data_samples").iterdir()
                 if p.name != "README.md")


@pytest.mark.parametrize("path", SAMPLES, ids=lambda p: p.name)
def test_replay_works_on_every_sample(path: Path) -> None:
    from typer.testing import CliRunner

    from trackan.cli import app

    r = CliRunner().invoke(app, ["replay", str(path), "--controllers", "aitsm,smc", "--gains",
                                 str(GAINS), "--json"])
    assert r.exit_code == 0, r.output
    import json

    recs = {(m["controller"], m["side"]): m for m in json.loads(r.stdout)["metrics"]}
    assert recs[("aitsm", "left")]["verdict"] == "ok"
    assert recs[("aitsm", "left")]["rmse"] < 0.1


def test_the_bundled_rover_sample_regenerates_byte_for_byte(tmp_path: Path) -> None:
    """data_samples/rover_L_sandy_loam_wrc.bin is what tools/make_rover_sample.py writes."""
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    subprocess.run([sys.executable, str(root / "tools" / "make_rover_sample.py"), str(tmp_path)],
                   check=True, capture_output=True, timeout=600)
    name = "rover_L_sandy_loam_wrc.bin"
    assert (tmp_path / name).read_bytes() == (root / "data_samples" / name).read_bytes()
