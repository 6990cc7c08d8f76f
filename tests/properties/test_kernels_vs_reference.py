"""The numba kernels against the plain-Python oracle (`replay/_reference.py`) and `metrics`.

Random gains (every variant, cheap and general exponents mixed), references, loads, plants,
noise, windows and rates: traces agree to 1e-9 relative, and the in-kernel metric accumulators
agree with `trackan.metrics` computed on the oracle's traces.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd
from hypothesis import given, settings
from hypothesis import strategies as st

import trackan as ta
from trackan.engine import DEFAULT_OMEGA_BOUND
from trackan.engine.reference import replay_ref
from trackan.metrics import compute_metrics


def _mu(cheap: tuple[float, ...], lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.one_of(st.sampled_from(cheap), st.floats(lo, hi))


aitsm_gains = st.builds(
    ta.AITSMGains,
    k1=st.floats(0.0, 3.0), k2=st.floats(0.0, 5.0), lambda0=st.floats(0.5, 20.0),
    eta0=st.floats(0.0, 300.0), eta1=st.floats(0.0, 60.0), eta2=st.floats(0.0, 300.0),
    mu1=_mu((2.5, 1.5, 2.0, 1.0, 3.0), 1.05, 3.0), mu2=_mu((0.5, 0.25, 0.75), 0.1, 0.95),
    mu3=_mu((0.25, 0.5), 0.1, 0.95), xi1=st.floats(0.0, 80.0), xi2=st.floats(0.0, 10.0),
    eps1=st.floats(0.0, 3.0), eps2=st.floats(0.0, 0.01),
    variant=st.sampled_from(["corrected", "paper"]),
)
smc_gains = st.builds(ta.SMCGains, k=st.floats(0.0, 8.0), eta=st.floats(0.0, 2.0),
                      variant=st.sampled_from(["paper", "model"]),
                      boundary=st.one_of(st.just(0.0), st.floats(0.01, 1.0)))
pid_gains = st.builds(ta.PIDGains, kp=st.floats(0.0, 10.0), ki=st.floats(0.0, 5.0),
                      kd=st.floats(0.0, 0.05), anti_windup=st.booleans(),
                      d_filter_tau=st.one_of(st.just(0.0), st.floats(0.001, 0.1)))
GAINS = {"aitsm": aitsm_gains, "smc": smc_gains, "pid": pid_gains}


@st.composite
def scenarios(draw: Any) -> dict[str, Any]:
    n = draw(st.integers(60, 400))
    dt = draw(st.sampled_from([0.01, 0.005, 0.002]))
    t = np.arange(n) * dt
    ref = draw(st.floats(-2, 5)) + draw(st.floats(0, 3)) * np.sin(
        2 * np.pi * draw(st.floats(0.1, 3)) * t + draw(st.floats(0, 6)))
    k_step = draw(st.integers(0, n - 1))
    ref[k_step:] += draw(st.floats(-2, 2))
    load = draw(st.floats(-0.5, 1.0)) + draw(st.floats(0, 0.5)) * np.sin(
        draw(st.floats(0.2, 5)) * t)
    sigma = draw(st.sampled_from([0.0, 0.005, 0.02]))
    noise = sigma * np.random.default_rng(draw(st.integers(0, 99))).standard_normal(n)
    plant = ta.DriveParams(draw(st.floats(0.02, 0.2)), draw(st.floats(0.0, 3.0)))
    u_max = draw(st.sampled_from([24.0, 6.0, math.inf]))
    return {"t": t, "dt": dt, "ref": ref, "load": load, "noise": noise, "plant": plant,
            "u_max": u_max}


def _run(sc: dict[str, Any]) -> ta.FieldRun:
    df = pd.DataFrame({"left.omega_ref": sc["ref"]}, index=pd.Index(sc["t"], name="t"))
    return ta.FieldRun.from_frame(df, dt=sc["dt"])


def _oracle(name: str, g: Any, sc: dict[str, Any]) -> tuple[dict[str, list[float]], int]:
    a, b = sc["plant"].zoh(sc["dt"])
    dref = np.gradient(sc["ref"], sc["dt"])
    return replay_ref(g, list(sc["ref"]), list(dref), list(sc["load"]), list(sc["noise"]), a, b,
                     sc["dt"], sc["u_max"], float(sc["ref"][0]), DEFAULT_OMEGA_BOUND)


def _check_one(name: str, g: Any, sc: dict[str, Any]) -> None:
    res = ta.replay(_run(sc), controllers=[name], gains={name: g}, plant=sc["plant"],
                    disturbance={"left": sc["load"]}, noise={"left": sc["noise"]},
                    u_max=sc["u_max"], sides="left")
    tr = res.trace(name, "left")
    ref_tr, dk = _oracle(name, g, sc)
    assert len(tr) == len(ref_tr["u"])
    for col, vals in ref_tr.items():
        np.testing.assert_allclose(tr[col].to_numpy(), np.asarray(vals), rtol=1e-9, atol=1e-12,
                                   err_msg=f"{name} {col} {g}")
    got = res.metrics.loc[(name, "left"), "diverged_at"]
    if dk < 0:
        assert got is None
    else:
        assert got is not None and math.isclose(got, sc["t"][0] + dk * sc["dt"])
    for c in ("rmse", "maxe", "iae", "energy", "tv_rate", "hf_share", "reversal_rate",
              "saturated_share"):
        assert np.isfinite(res.metrics.loc[(name, "left"), c]), c


@settings(max_examples=150)
@given(g=aitsm_gains, sc=scenarios())
def test_aitsm_kernel_equals_reference(g: ta.AITSMGains, sc: dict[str, Any]) -> None:
    _check_one("aitsm", g, sc)


@settings(max_examples=150)
@given(g=smc_gains, sc=scenarios())
def test_smc_kernel_equals_reference(g: ta.SMCGains, sc: dict[str, Any]) -> None:
    _check_one("smc", g, sc)


@settings(max_examples=150)
@given(g=pid_gains, sc=scenarios())
def test_pid_kernel_equals_reference(g: ta.PIDGains, sc: dict[str, Any]) -> None:
    _check_one("pid", g, sc)


@st.composite
def batches(draw: Any) -> tuple[str, list[Any]]:
    name = draw(st.sampled_from(["aitsm", "smc", "pid"]))
    return name, draw(st.lists(GAINS[name], min_size=1, max_size=7))


@given(batch=batches(), sc=scenarios(), w=st.tuples(st.floats(0, 0.6), st.floats(0.3, 1.0)))
def test_batch_metrics_equal_metrics_of_reference_traces(
    batch: tuple[str, list[Any]], sc: dict[str, Any], w: tuple[float, float]
) -> None:
    name, gl = batch
    span = sc["t"][-1]
    lo, hi = sorted(w)
    window = (lo * span, max(hi, lo + 0.2) * span)
    out = ta.replay_batch(_run(sc), name, gl, side="left", plant=sc["plant"],
                          disturbance={"left": sc["load"]}, noise={"left": sc["noise"]},
                          u_max=sc["u_max"], window=window)
    assert list(out["set"]) == list(range(len(gl)))
    for i, g in enumerate(gl):
        ref_tr, dk = _oracle(name, g, sc)
        n = len(ref_tr["u"])
        m = compute_metrics(sc["t"][:n], np.asarray(ref_tr["e"]), np.asarray(ref_tr["u"]),
                            dt=sc["dt"], u_max=sc["u_max"], window=window,
                            diverged_at=None if dk < 0 else sc["t"][0] + dk * sc["dt"])
        row = out.iloc[i]
        for c in ("rmse", "maxe", "iae", "energy", "tv_rate", "reversal_rate", "saturated_share"):
            assert math.isclose(row[c], getattr(m, c), rel_tol=1e-9, abs_tol=1e-12), (c, g)
        assert math.isclose(row["hf_share"], m.hf_share, rel_tol=1e-6, abs_tol=1e-9), g
        assert row["verdict"] == m.verdict


def test_batch_groups_mixed_modes_and_keeps_order(mixed_run: ta.FieldRun) -> None:
    """Sets with different exponent modes and variants, more than one block, in given order."""
    from tests.conftest import paper_load

    rng = np.random.default_rng(3)
    rows = []
    for i in range(150):
        rows.append({"k1": rng.uniform(0.2, 1), "k2": rng.uniform(1, 3), "lambda0": 5.0,
                     "eta2": 10.0, "mu2": [0.4, 0.5, 0.37][i % 3],
                     "variant": ["corrected", "paper"][i % 2]})
    table = pd.DataFrame(rows)
    run = mixed_run.window(0, 10)
    out = ta.replay_batch(run, "aitsm", table, side="right", disturbance=paper_load(run))
    for i in (0, 1, 2, 77, 149):
        single = ta.replay(run, controllers=["aitsm"], gains={"aitsm": dict(rows[i])},
                           disturbance=paper_load(run), sides="right")
        assert math.isclose(out.iloc[i]["rmse"], single.metrics.loc[("aitsm", "right"), "rmse"],
                            rel_tol=1e-12)
