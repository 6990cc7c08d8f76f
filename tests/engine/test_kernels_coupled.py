"""The kernels' coupled mode against the plain-Python oracle (`replay_ref_coupled`), for every
controller in the registry.

Random gains (each spec's ``sample``), references, residuals d_L, d_R, R, Mz, coupled plants
(drives, thrust, body, lag, substeps), noise and limits: both sides' traces agree to 1e-9
relative, divergence happens at the oracle's sample on each side, and the in-kernel metric
accumulators agree with `trackan.metrics` on the oracle's traces.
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
from trackan.engine import kernels as kern
from trackan.engine.reference import replay_ref_coupled
from trackan.metrics import compute_metrics
from trackan.model.plant import N_PLANT, CoupledPlant

SIDES = ("left", "right")


@st.composite
def scenarios(draw: Any) -> dict[str, Any]:
    n = draw(st.integers(60, 300))
    dt = draw(st.sampled_from([0.01, 0.005]))
    t = np.arange(n) * dt
    refs, res = {}, np.zeros((n, 4))
    for i, side in enumerate(SIDES):
        ref = draw(st.floats(-1, 6)) + draw(st.floats(0, 2)) * np.sin(
            2 * np.pi * draw(st.floats(0.1, 3)) * t + draw(st.floats(0, 6)))
        ref[draw(st.integers(0, n - 1)):] += draw(st.floats(-2, 2))
        refs[side] = ref
        res[:, i] = draw(st.floats(-0.5, 1.0)) + draw(st.floats(0, 0.5)) * np.sin(
            draw(st.floats(0.2, 5)) * t)
    res[:, 2] = draw(st.floats(-0.2, 0.4)) * (1 + 0.3 * np.sin(t))
    res[:, 3] = draw(st.floats(-0.02, 0.02)) * np.cos(2 * t)
    sigma = draw(st.sampled_from([0.0, 0.005, 0.02]))
    rng = np.random.default_rng(draw(st.integers(0, 99)))
    noise = {s: sigma * rng.standard_normal(n) for s in SIDES}
    drive = [ta.DriveParams(draw(st.floats(0.02, 0.2)), draw(st.floats(0.0, 3.0)))
             for _ in SIDES]
    plant = CoupledPlant(drive[0], drive[1], thrust_max=draw(st.floats(0.3, 3.0)),
                         slip_scale=draw(st.floats(3.0, 40.0)),
                         body_mass=draw(st.floats(0.1, 1.0)),
                         body_inertia=draw(st.floats(0.005, 0.05)),
                         lag=draw(st.sampled_from([0.0, 0.4])) * dt,
                         substeps=draw(st.sampled_from([1, 2, 3])),
                         sensor=draw(st.sampled_from(["sample", "mean"])))
    x0 = np.array([refs["left"][0] + draw(st.floats(-0.5, 0.5)),
                   refs["right"][0] + draw(st.floats(-0.5, 0.5)),
                   draw(st.floats(-0.1, 0.7)), draw(st.floats(-0.3, 0.3))])
    u_max = draw(st.sampled_from([24.0, 6.0, math.inf]))
    return {"t": t, "dt": dt, "ref": refs, "res": res, "noise": noise, "plant": plant,
            "x0": x0, "u_max": u_max}


def _run(sc: dict[str, Any]) -> ta.FieldRun:
    """A run with the references and the start state (ω, v, yaw rate at the first sample)."""
    n = sc["t"].size
    cols: dict[str, np.ndarray] = {f"{s}.omega_ref": sc["ref"][s] for s in SIDES}
    for i, s in enumerate(SIDES):
        cols[f"{s}.omega"] = np.full(n, sc["x0"][i])
    cols["v"] = np.full(n, sc["x0"][2])
    cols["yaw_rate"] = np.full(n, sc["x0"][3])
    df = pd.DataFrame(cols, index=pd.Index(sc["t"], name="t"))
    return ta.FieldRun.from_frame(df, dt=sc["dt"])


def _given(sc: dict[str, Any]) -> dict[str, np.ndarray]:
    return {"left": sc["res"][:, 0], "right": sc["res"][:, 1], "R": sc["res"][:, 2],
            "Mz": sc["res"][:, 3]}


def _oracle(g: Any, sc: dict[str, Any]) -> tuple[list[dict[str, list[float]]], list[int]]:
    dref = [np.gradient(sc["ref"][s], sc["dt"]) for s in SIDES]
    return replay_ref_coupled(g, [list(sc["ref"][s]) for s in SIDES], [list(d) for d in dref],
                              [tuple(r) for r in sc["res"]], [list(sc["noise"][s]) for s in SIDES],
                              sc["plant"], sc["dt"], sc["u_max"], sc["x0"], DEFAULT_OMEGA_BOUND)


@pytest.mark.parametrize("name", list(CONTROLLERS))
@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), sc=scenarios())
def test_coupled_kernel_equals_reference(name: str, seed: int, sc: dict[str, Any]) -> None:
    g = CONTROLLERS[name].sample(np.random.default_rng(seed))
    res = ta.replay(_run(sc), controllers=[name], gains={name: g}, plant=sc["plant"],
                    disturbance=_given(sc), noise=sc["noise"], u_max=sc["u_max"], logged=False)
    assert res.plant_model == "coupled"
    ref_tr, dks = _oracle(g, sc)
    for i, side in enumerate(SIDES):
        tr = res.trace(name, side)
        assert len(tr) == len(ref_tr[i]["u"]), (side, g)
        for col, vals in ref_tr[i].items():
            np.testing.assert_allclose(tr[col].to_numpy(), np.asarray(vals), rtol=1e-9,
                                       atol=1e-12, err_msg=f"{name} {side} {col} {g}")
        np.testing.assert_allclose(tr["d"].to_numpy(), sc["res"][:len(tr), i])
        got = res.metrics.loc[(name, side), "diverged_at"]
        if dks[i] < 0:
            assert got is None
        else:
            assert got is not None and math.isclose(got, sc["t"][0] + dks[i] * sc["dt"])


@pytest.mark.parametrize("name", list(CONTROLLERS))
@settings(max_examples=15, deadline=None)
@given(seeds=st.lists(st.integers(0, 2**32 - 1), min_size=1, max_size=5), sc=scenarios(),
       w=st.tuples(st.floats(0, 0.6), st.floats(0.3, 1.0)))
def test_coupled_batch_metrics_equal_metrics_of_reference_traces(
    name: str, seeds: list[int], sc: dict[str, Any], w: tuple[float, float]
) -> None:
    gl = [CONTROLLERS[name].sample(np.random.default_rng(s)) for s in seeds]
    span = sc["t"][-1]
    lo, hi = sorted(w)
    window = (lo * span, max(hi, lo + 0.2) * span)
    out = ta.replay_batch(_run(sc), name, gl, plant=sc["plant"], disturbance=_given(sc),
                          noise=sc["noise"], u_max=sc["u_max"], window=window)
    for i, g in enumerate(gl):
        ref_tr, dks = _oracle(g, sc)
        for sd, side in enumerate(SIDES):
            n = len(ref_tr[sd]["u"])
            div = None if dks[sd] < 0 else sc["t"][0] + dks[sd] * sc["dt"]
            m = compute_metrics(sc["t"][:n], np.asarray(ref_tr[sd]["e"]),
                                np.asarray(ref_tr[sd]["u"]), dt=sc["dt"], u_max=sc["u_max"],
                                window=window, diverged_at=div,
                                ref=np.asarray(sc["ref"][side])[:n])
            row = out[(out["set"] == i) & (out["side"] == side)].iloc[0]
            for c in ("rmse", "maxe", "iae", "energy", "tv_rate", "reversal_rate",
                      "saturated_share"):
                assert math.isclose(row[c], getattr(m, c), rel_tol=1e-9, abs_tol=1e-12), (c, g)
            assert math.isclose(row["hf_share"], m.hf_share, rel_tol=1e-6, abs_tol=1e-9), g
            assert row["verdict"] == m.verdict


def test_table1_aitsm_diverges_on_both_sides_where_the_oracle_does() -> None:
    """Table 1's AITSM without a voltage limit blows up: both sides end at the oracle's sample
    (a state that leaves the bound ends the pair)."""
    n, dt = 300, 0.01
    t = np.arange(n) * dt
    sc = {"t": t, "dt": dt, "ref": {"left": 3.0 + 0 * t, "right": 2.0 + np.sin(t)},
          "res": np.tile([0.3, 0.2, 0.1, 0.0], (n, 1)),
          "noise": {s: np.zeros(n) for s in SIDES}, "u_max": math.inf,
          "plant": CoupledPlant(ta.DriveParams.nominal(), ta.DriveParams.nominal(), 1.8, 20.0,
                                0.4, 0.02),
          "x0": np.array([3.0, 2.0, 0.3, -0.1])}
    g = ta.AITSMGains()
    res = ta.replay(_run(sc), ["aitsm"], plant=sc["plant"], disturbance=_given(sc),
                    u_max=math.inf, logged=False)
    _, dks = _oracle(g, sc)
    assert dks[0] > 0 and dks[0] == dks[1]
    for i, side in enumerate(SIDES):
        row = res.metrics.loc[("aitsm", side)]
        assert row["verdict"] == "diverged"
        assert math.isclose(row["diverged_at"], dks[i] * dt)
        assert len(res.trace("aitsm", side)) == dks[i]
        assert all(np.isfinite(row[c]) for c in ("rmse", "maxe", "tv_rate"))


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_a_side_with_a_bad_command_ends_at_k_and_its_partner_at_k_plus_1(name: str) -> None:
    """At the kernel interface: an infinite noise sample on the left at k = 40 makes the left
    command non-finite there; the right side's sample 40 still counts, its next state does
    not (they share the body). Checked against the oracle, both sides, with the per-state
    rounding slot of the residuals in use."""
    n, dt, k_bad = 120, 0.01, 40
    t = np.arange(n) * dt
    refs = [2.0 + 0.5 * np.sin(t), 1.5 + 0 * t]
    noise = np.zeros((2, n))
    noise[0, k_bad] = math.inf
    plant = CoupledPlant(ta.DriveParams.nominal(), ta.DriveParams(0.05, 0.9), 1.8, 20.0, 0.4,
                         0.02, lag=0.002)
    res = np.tile([0.3, 0.2, 0.1, 0.01], (n, 1))
    # the per-state rounding slot, exercised with values far above rounding
    rounding = 1e-3 * np.random.default_rng(7).standard_normal((n, 4))
    x0 = np.array([2.0, 1.5, 0.2, -0.05])
    sp = CONTROLLERS[name]
    g = sp.gains() if name != "ardupilot-wrc" else sp.gains(WRC_RATE_P=8.0, WRC_RATE_I=20.0)
    G = np.ascontiguousarray(np.tile(np.asarray(g.as_row(), dtype=np.float64), (kern.BLOCK, 1)))
    ref = np.ascontiguousarray(np.stack(refs))
    drive = kern.DriveInputs(ref, np.ascontiguousarray(np.gradient(ref, dt, axis=1)), noise,
                             np.zeros(2), np.ascontiguousarray(x0[:2]))
    row = plant.row(dt)
    pin = kern.PlantInputs(np.zeros((kern.BLOCK, len(kern.PLANT_FIELDS))),
                           np.ascontiguousarray(res[:, :2].T[None]),
                           np.zeros(kern.BLOCK, dtype=np.int64),
                           np.ascontiguousarray(np.tile(row, (kern.BLOCK, 1))),
                           np.ascontiguousarray(np.concatenate([res, rounding], 1).T[None]),
                           np.ascontiguousarray(x0[2:]),
                           True)
    hb, ha, hzi = ta.metrics.highpass_coeffs(dt, 10.0)
    cfg = kern.AccConfig(dt, 24.0, DEFAULT_OMEGA_BOUND, 0, n, hb, ha, hzi, False)
    tr = np.full((2, len(sp.trace), n), np.nan)
    out = np.zeros((kern.BLOCK, 2, kern.N_ACC))
    kern.kernel_of(sp.kernel, coupled=True)(G, drive, pin, cfg, True, tr, out)
    ref_tr, dks = replay_ref_coupled(g, [r.tolist() for r in refs],
                                     [np.gradient(r, dt).tolist() for r in refs],
                                     res.tolist(), noise.tolist(), plant, dt, 24.0, x0.tolist(),
                                     DEFAULT_OMEGA_BOUND, rounding=rounding.tolist())
    assert dks == [k_bad, k_bad + 1]
    for sd in range(2):
        assert out[0, sd, kern.ACC_DIV] == dks[sd]
        assert out[0, sd, kern.ACC_N] == dks[sd]  # samples counted before the divergence
        np.testing.assert_allclose(tr[sd, 0, :dks[sd]], ref_tr[sd]["omega"], rtol=1e-9)
        np.testing.assert_allclose(tr[sd, 1, :dks[sd]], ref_tr[sd]["u"], rtol=1e-9)
    assert row.size == N_PLANT
