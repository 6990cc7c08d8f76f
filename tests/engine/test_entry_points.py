"""The kernels' entry points agree: the serial ``run`` on threads, the serial ``run`` in one
call and the parallel ``prun`` give the same accumulators and traces, on both plants.

The serial entry points are what a replay compiles first (seconds); the parallel ones are
taken for large batches or once cached (`trackan.engine.kernels.choose_kernel`). The
parallel ones take about a minute each to compile, so one law (PID, the smallest) is checked
on both plants; every law's serial entry point is checked against the plain-Python oracle in
test_kernels.py and test_kernels_coupled.py.
"""

from __future__ import annotations

import numpy as np
import pytest

import trackan as ta
import trackan._numba as tn
import trackan.engine.kernels as kern
from trackan.control import CONTROLLERS
from trackan.model.plant import N_PLANT, CoupledPlant


def _inputs(coupled: bool, sets: int, n: int = 400, dt: float = 0.01
            ) -> tuple[np.ndarray, kern.DriveInputs, kern.PlantInputs, kern.AccConfig]:
    rng = np.random.default_rng(3)
    t = np.arange(n) * dt
    ref = np.ascontiguousarray(np.stack([2.0 + 0.5 * np.sin(2 * t), 1.5 + 0.3 * np.cos(3 * t)]))
    noise = np.ascontiguousarray(0.01 * rng.standard_normal((2, n)))
    drive = kern.DriveInputs(ref, np.ascontiguousarray(np.gradient(ref, dt, axis=1)), noise,
                             np.zeros(2), np.ascontiguousarray(ref[:, 0]))
    sp = CONTROLLERS["pid"]
    gains = [sp.gains(kp=float(kp), ki=float(ki)) for kp, ki in
             zip(rng.uniform(0.5, 8.0, sets), rng.uniform(0.0, 30.0, sets), strict=True)]
    G = np.ascontiguousarray([np.asarray(g.as_row(), dtype=np.float64) for g in gains])
    a, b, bd = ta.DriveParams.nominal().zoh_lag(dt)
    P = np.ascontiguousarray(np.tile([a, b, bd, a, b, bd], (sets, 1)))
    res = np.ascontiguousarray(0.2 * rng.standard_normal((1, 2, n)))
    if coupled:
        plant = CoupledPlant(ta.DriveParams.nominal(), ta.DriveParams(0.05, 0.9), 1.8, 20.0,
                             0.4, 0.02, lag=0.002)
        C = np.ascontiguousarray(np.tile(plant.row(dt), (sets, 1)))
        body = np.zeros((1, 10, n))
        body[0, :2] = res[0]
        body[0, 2] = 0.1
        pin = kern.PlantInputs(P, res, np.zeros(sets, dtype=np.int64), C,
                               np.ascontiguousarray(body), np.array([0.2, -0.05]), True)
    else:
        pin = kern.PlantInputs(P, res, np.zeros(sets, dtype=np.int64), np.zeros((1, N_PLANT)),
                               np.zeros((1, 10, 1)), np.zeros(2), False)
    hb, ha, hzi = ta.metrics.highpass_coeffs(dt, 10.0)
    cfg = kern.AccConfig(dt, 24.0, 1e4, 20, n, hb, ha, hzi, False)
    return G, drive, pin, cfg


def _go(kernel: object, parallel: bool, threads: int | None, coupled: bool,
        monkeypatch: pytest.MonkeyPatch) -> tuple[np.ndarray, np.ndarray]:
    G, drive, pin, cfg = _inputs(coupled, 5 * kern.BLOCK)
    tr = np.full((2, 3, drive.ref.shape[1]), np.nan)
    out = np.zeros((G.shape[0], 2, kern.N_ACC))
    if threads is not None:
        monkeypatch.setattr(tn, "threads", lambda: threads)
    kern.run_blocks(kernel, parallel, G, drive, pin, cfg, True, tr, out)
    return out, tr


@pytest.mark.parametrize("coupled", [False, True])
def test_threads_split_blocks_as_one_call(coupled: bool, monkeypatch: pytest.MonkeyPatch
                                          ) -> None:
    """The serial entry point on 1, 2 and 3 threads (5 blocks: uneven runs) gives the
    accumulators and traces of one call, bit for bit; every set ran (no row left zero)."""
    run = kern.kernel_of("trackan.engine.kernels.pid", coupled)
    one, tr1 = _go(run, False, 1, coupled, monkeypatch)
    assert np.all(one[:, :, kern.ACC_N] > 0)
    assert np.isfinite(tr1).all()
    for nth in (2, 3):
        many, trn = _go(run, False, nth, coupled, monkeypatch)
        np.testing.assert_array_equal(many, one)
        np.testing.assert_array_equal(trn, tr1)


@pytest.mark.parametrize("coupled", [False, True])
def test_parallel_entry_point_equals_serial(coupled: bool, monkeypatch: pytest.MonkeyPatch
                                            ) -> None:
    """``prun`` (parallel=True) and ``run`` give the same accumulators and traces."""
    ser, trs = _go(kern.kernel_of("trackan.engine.kernels.pid", coupled), False, 2, coupled,
                   monkeypatch)
    par, trp = _go(kern.kernel_of("trackan.engine.kernels.pid", coupled, parallel=True), True,
                   None, coupled, monkeypatch)
    np.testing.assert_allclose(par, ser, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(trp, trs, rtol=1e-12, atol=1e-12)


def test_choose_kernel_takes_serial_when_cold_and_small() -> None:
    """A small replay on an entry point that is neither compiled nor cached takes the serial
    one; a job of PARALLEL_STEPS takes the parallel one."""
    mod = "trackan.engine.kernels.smc"
    par = kern.kernel_of(mod, True, parallel=True)
    k, is_par = kern.choose_kernel(mod, True, 1e5)
    assert is_par == kern._cached(par)
    assert k is (par if is_par else kern.kernel_of(mod, True))
    k, is_par = kern.choose_kernel(mod, True, kern.PARALLEL_STEPS)
    assert is_par and k is par


def test_side_by_side_keeps_order_and_raises_the_first_error(monkeypatch: pytest.MonkeyPatch
                                                             ) -> None:
    """`side_by_side` returns in the items' order on any thread count, and raises the error of
    the first failing item; the inversions run through it equal the one-by-one ones."""
    from trackan.model.plant import invert, invert_many

    for nth in (1, 2, 3):
        monkeypatch.setattr(tn, "threads", lambda n=nth: n)
        assert tn.side_by_side(lambda a, b: a * b, [(i, 2) for i in range(7)]) == [
            2 * i for i in range(7)]

        def bad(i: int) -> int:
            if i in (3, 5):
                raise ValueError(f"item {i}")
            return i

        with pytest.raises(ValueError, match="item 3"):
            tn.side_by_side(bad, [(i,) for i in range(7)])
    rng = np.random.default_rng(5)
    n, dt = 300, 0.01
    X = np.cumsum(0.01 * rng.standard_normal((n, 4)), axis=0) + np.array([2.0, 1.8, 0.4, 0.05])
    U = 6.0 + 0.3 * rng.standard_normal((n, 2))
    base = CoupledPlant(ta.DriveParams.nominal(), ta.DriveParams(0.05, 0.9), 1.8, 20.0, 0.4,
                        0.02, lag=0.002)
    plants = [base, None, base.with_(lag=0.004), base.with_(lag=0.0)]
    monkeypatch.setattr(tn, "threads", lambda: 2)
    many = invert_many(X, U, plants, dt)
    assert many[1] is None
    for p, got in zip(plants, many, strict=True):
        if p is not None:
            assert got is not None
            D, defect = invert(X, U, p, dt)
            np.testing.assert_array_equal(got[0], D)
            assert got[1] == defect
