"""Shared fixtures: small runs built from closed-form references and loads."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, settings

import trackan as ta
from trackan.analysis.simulate import reference_profile

settings.register_profile(
    "trackan", deadline=None, suppress_health_check=[HealthCheck.too_slow], max_examples=40
)
settings.load_profile("trackan")

REPO = Path(__file__).resolve().parents[1]
SAMPLES = REPO / "data_samples"


def make_run(duration: float = 60.0, dt: float = 0.01) -> ta.FieldRun:
    t = np.arange(round(duration / dt)) * dt
    df = pd.DataFrame({f"{s}.omega_ref": reference_profile(t, s) for s in ("left", "right")},
                      index=pd.Index(t, name="t"))
    return ta.FieldRun.from_frame(df, dt=dt)


def paper_load(run: ta.FieldRun) -> dict[str, np.ndarray]:
    return {s: 0.3 + 0.2 * np.sin(run.t) for s in ("left", "right")}


@pytest.fixture(scope="session")
def mixed_run() -> ta.FieldRun:
    """60 s of steps, ramps and sinusoids in [0, 6] rad/s at 100 Hz (references only)."""
    return make_run()


@pytest.fixture(scope="session")
def sample_path() -> Path:
    return SAMPLES / "bench_mixed_aitsm.parquet"
