"""Shared pieces of the io tests: a simulated run, the real logs beside the repository."""

from __future__ import annotations

from pathlib import Path

import pytest

import trackan as ta
from trackan.analysis.simulate import simulate_field_run

DRIVE = [f"{s}.{g}" for s in ("left", "right") for g in ("omega", "omega_ref", "u", "current")]
ODOM = ["x", "y", "v", "yaw_rate", "sinkage"]
#: format → (file name, tolerance of the drive signals on the way back)
FORMATS = {"mcap": ("run.mcap", 1e-12), "ros2": ("run_ros2", 1e-12),
           "ros2-mcap": ("run_ros2m", 1e-12), "bag": ("run.bag", 1e-12),
           "tlog": ("run.tlog", 1e-6), "bin": ("run.bin", 1e-6), "parquet": ("run.pq", 0.0)}
#: shared/ sits beside the repository, in the work tree and in CI's clone alike
LOGS = Path(__file__).resolve().parents[3] / "shared" / "logs"
SAMPLES = Path(__file__).resolve().parents[2] / "data_samples"
needs_logs = pytest.mark.skipif(not LOGS.is_dir(), reason=f"real logs not found at {LOGS}")


@pytest.fixture(scope="module")
def field_run() -> ta.FieldRun:
    return simulate_field_run("U", "dry-sand", duration=8.0, seed=2)
