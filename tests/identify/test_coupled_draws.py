"""The coupled fit's draws (`CoupledFit.draws`, `CoupledFit.effective_draws`) with each
covariance factorised once (`trackan.identify.coupled._normal_factor`) against the old
formulation, ``Generator.multivariate_normal(method="svd")`` per draw (its SVD on every call),
on the bundled field log's fit. Tolerance: none — the same draws to the bit."""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import SAMPLES
from trackan.identify import coupled
from trackan.io import open_run


def _normal_reference(rng: np.random.Generator, mean: np.ndarray, cov: np.ndarray,
                      size: int | None = None) -> np.ndarray:
    """The old formulation: numpy's own multivariate normal, factorising ``cov`` per call."""
    return rng.multivariate_normal(mean, cov, size=size, method="svd", check_valid="ignore")


@pytest.fixture(scope="module")
def fit() -> coupled.CoupledFit:
    return coupled.identify_coupled(open_run(SAMPLES / "field_L_sandy_loam_aitsm.parquet"))


def test_the_draws_are_the_old_ones_to_the_bit(fit, monkeypatch: pytest.MonkeyPatch) -> None:
    new = fit.draws(48, seed=7)
    eff = fit.effective_draws(48, seed=11)
    monkeypatch.setattr(coupled, "_normal_factor", lambda cov: cov)
    monkeypatch.setattr(coupled, "_normal", _normal_reference)
    old = fit.draws(48, seed=7)
    eff_old = fit.effective_draws(48, seed=11)
    assert new == old
    assert np.array_equal(eff, eff_old)


def test_the_factor_reproduces_numpys_draws() -> None:
    rng_a, rng_b = np.random.default_rng(3), np.random.default_rng(3)
    a = np.random.default_rng(1).standard_normal((10, 10))
    cov = a @ a.T
    cov[0, 0] = 0.0  # not positive definite: still drawn alike (check_valid="ignore")
    mean = np.linspace(-1, 1, 10)
    f = coupled._normal_factor(cov)
    for size in (None, 1, 5):
        assert np.array_equal(coupled._normal(rng_a, mean, f, size),
                              _normal_reference(rng_b, mean, cov, size))
