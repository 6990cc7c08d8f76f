"""The default intervals of `identify_drive` cover the truth under model error.

Scenarios: ``benchmarks/bench_coverage.py`` (the bench profile with a slowly wandering load,
a field-like profile with a load that changes along the travelled distance; neither load shape
is in the default ``coulomb`` model). 30 seeds × 2 sides = 60 intervals per sample and
parameter, 20 s runs. At a true coverage of 95 % the count of hits is Binomial(60, 0.95): mean
57, sd 1.7; the threshold 51/60 (85 %) is 3.5 sd below, P(X ≤ 50) ≈ 0.001, so a pass is
not luck of the seeds and a fail means the intervals under-cover. The median relative
half-width must stay below the verdict's own threshold `REL_CI_MAX` (25 %) for m and 5 % for
n: intervals that wide still tell the plant apart from nominal (m 0.043 vs 0.050 is 16 %).
The old Jacobian intervals fail the same check (< 50 %), which is what issue 14 §5 reported.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest

from trackan.identify.drive import REL_CI_MAX

SEEDS = range(30)
MIN_COVER = 0.85


def _bench_coverage() -> ModuleType:
    path = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_coverage.py"
    spec = importlib.util.spec_from_file_location("bench_coverage", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


BC = _bench_coverage()


@pytest.mark.parametrize("sample", ["bench", "field"])
def test_default_intervals_cover_the_truth_under_model_error(sample: str) -> None:
    cov = BC.coverage(sample, SEEDS, 20.0)
    print(BC.HEADER, cov.row(), sep="\n")
    assert cov.fits == 60
    assert cov.cover_m >= MIN_COVER and cov.cover_n >= MIN_COVER, cov
    assert cov.half_m < REL_CI_MAX and cov.half_n < 0.05, cov


def test_white_noise_intervals_under_coloured_residuals_undercover() -> None:
    """The reason for the change: s²·(JᵀJ)⁻¹ on the same runs holds the truth far too rarely."""
    cov = BC.coverage("bench", range(10), 20.0, hint=False, interval="jacobian")
    assert cov.cover_m < 0.5 and cov.cover_n < 0.5, cov
