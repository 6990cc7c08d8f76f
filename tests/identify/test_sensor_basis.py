"""The noise estimate's projection (`trackan.identify.sensor._basis`: Cholesky–QR twice where
the regressors allow it) against the SVD it replaced, on the bundled field log and on
ill-conditioned and rank-deficient regressors. Tolerance: every figure of `estimate_sensor`
within 1e-10 relative (the two bases differ at rounding, ~1e-14)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.conftest import SAMPLES
from trackan.identify import sensor
from trackan.io import open_run

RTOL = 1e-10


def _basis_reference(X: np.ndarray) -> np.ndarray:
    """The old formulation: the SVD's left singular vectors above the `RCOND` cut."""
    scale = np.linalg.norm(X, axis=0)
    scale[scale == 0] = 1.0
    U, sv, _ = np.linalg.svd(X / scale, full_matrices=False)
    return np.asarray(U[:, sv > sv[0] * sensor.RCOND])


def _projector(Q: np.ndarray) -> np.ndarray:
    return Q @ Q.T


@pytest.mark.parametrize("cond", [1.0, 1e3, 1e6, 1e9])
def test_the_basis_spans_what_the_svd_spans(cond: float) -> None:
    rng = np.random.default_rng(3)
    A = rng.standard_normal((400, 30)) @ np.diag(np.logspace(0, -math.log10(cond), 30))
    A = A @ np.linalg.qr(rng.standard_normal((30, 30)))[0]
    Q, Qr = sensor._basis(A), _basis_reference(A)
    assert Q.shape == Qr.shape
    np.testing.assert_allclose(_projector(Q), _projector(Qr), atol=1e-9)


def test_a_rank_deficient_basis_falls_back_to_the_svd_cut() -> None:
    rng = np.random.default_rng(4)
    A = rng.standard_normal((300, 12))
    A[:, 5] = A[:, 2] - 2 * A[:, 7]  # rank 11
    A[:, 9] = 0.0  # rank 10
    Q = sensor._basis(A)
    Qr = _basis_reference(A)
    assert Q.shape == Qr.shape == (300, 10)
    np.testing.assert_allclose(_projector(Q), _projector(Qr), atol=1e-12)


def _figures(e: sensor.SensorEstimate) -> list[float]:
    vals = [e.q, *e.q_ci, e.offset, e.sigma, *e.sigma_ci, e.sigma_total, *e.sigma_total_ci,
            e.cutoff_hz if e.cutoff_hz is not None else -1.0, float(e.n_samples)]
    return [float(v) for v in vals]


def test_the_field_logs_sensor_estimate_is_the_old_one(monkeypatch: pytest.MonkeyPatch) -> None:
    run = open_run(SAMPLES / "field_L_sandy_loam_aitsm.parquet")
    new = sensor.estimate_sensors(run)
    monkeypatch.setattr(sensor, "_basis", _basis_reference)
    old = sensor.estimate_sensors(run)
    assert set(new) == set(old)
    for ch in old:
        assert new[ch].sigma_verdict == old[ch].sigma_verdict, ch
        assert new[ch].q_verdict == old[ch].q_verdict, ch
        assert new[ch].notes == old[ch].notes, ch
        np.testing.assert_allclose(_figures(new[ch]), _figures(old[ch]), rtol=RTOL, atol=0,
                                   err_msg=ch)
