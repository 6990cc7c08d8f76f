"""The compiled kernels against the plain-Python oracle (`trackan.engine.reference`) and
`trackan.metrics`, for every controller in the registry.

Random gains (drawn by each spec's ``sample``: every variant, cheap and general exponents
mixed), references, loads, plants, noise, windows and rates: traces agree to 1e-9 relative, and
the in-kernel metric accumulators agree with `trackan.metrics` computed on the oracle's traces.
A controller added to the registry is checked here with no new test.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import trackan as ta
from trackan.control import CONTROLLERS
from trackan.engine import DEFAULT_OMEGA_BOUND
from trackan.engine.reference import replay_ref
from trackan.metrics import compute_metrics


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


@pytest.mark.parametrize("name", list(CONTROLLERS))
@settings(max_examples=150)
@given(seed=st.integers(0, 2**32 - 1), sc=scenarios())
def test_kernel_equals_reference(name: str, seed: int, sc: dict[str, Any]) -> None:
    """Every registered controller's kernel against its plain-Python step (the oracle), on
    gain sets its spec draws (every variant and exponent form)."""
    _check_one(name, CONTROLLERS[name].sample(np.random.default_rng(seed)), sc)


@pytest.mark.parametrize("name", list(CONTROLLERS))
@given(seeds=st.lists(st.integers(0, 2**32 - 1), min_size=1, max_size=7), sc=scenarios(),
       w=st.tuples(st.floats(0, 0.6), st.floats(0.3, 1.0)))
def test_batch_metrics_equal_metrics_of_reference_traces(
    name: str, seeds: list[int], sc: dict[str, Any], w: tuple[float, float]
) -> None:
    gl = [CONTROLLERS[name].sample(np.random.default_rng(s)) for s in seeds]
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
                            diverged_at=None if dk < 0 else sc["t"][0] + dk * sc["dt"],
                            ref=np.asarray(sc["ref"])[:n])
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
