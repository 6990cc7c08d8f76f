"""The replay engine: the issue's acceptance scenario, divergence, windows, rates, errors."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import trackan as ta
from tests.conftest import make_run, paper_load

TUNED = ta.AITSMGains(k1=0.5, k2=2.0, lambda0=5.0, eta2=10.0)


def test_tuned_aitsm_tracks_steps_ramps_sines(mixed_run: ta.FieldRun) -> None:
    res = ta.replay(mixed_run, gains={"aitsm": TUNED}, disturbance=paper_load(mixed_run),
                    noise=0.005)
    for side in ("left", "right"):
        row = res.metrics.loc[("aitsm", side)]
        assert row["rmse"] < 0.02, row
        assert row["verdict"] == "ok" and row["diverged_at"] is None
        # and far better than the printed SMC and the Table 1 PID on the same run
        assert row["rmse"] < res.metrics.loc[("smc", side), "rmse"] / 3
        assert row["tv_rate"] < res.metrics.loc[("smc", side), "tv_rate"] / 3
    tr = res.trace("aitsm", "left")
    assert list(tr.columns) == ["omega_ref", "omega", "u", "e", "s", "lambda_hat", "d0_hat",
                                "d1_hat", "d"]
    assert len(tr) == len(mixed_run.data)
    assert res.metrics.index.names == ["controller", "side"]
    assert list(res.metrics.columns) == ["rmse", "maxe", "iae", "energy", "tv_rate", "hf_share",
                                         "reversal_rate", "verdict", "diverged_at",
                                         "saturated_share"]


def test_table1_aitsm_is_reported_not_hidden(mixed_run: ta.FieldRun) -> None:
    load = paper_load(mixed_run)
    res = ta.replay(mixed_run, controllers=["aitsm"], disturbance=load, noise=0.005)
    row = res.metrics.loc[("aitsm", "left")]
    assert row["verdict"] == "chattering" and row["saturated_share"] > 0.9
    assert res.stability.loc[("aitsm", "left"), "predicted"] == "unstable"
    assert any("ξ2 = 5" in n for n in res.notes)
    # without a voltage limit the same gains blow up: a time, finite metrics, a short trace
    res = ta.replay(mixed_run, controllers=["aitsm"], disturbance=load, u_max=math.inf)
    row = res.metrics.loc[("aitsm", "left")]
    assert row["verdict"] == "diverged" and 0.0 < row["diverged_at"] < 1.0
    assert all(np.isfinite(row[c]) for c in ("rmse", "maxe", "tv_rate", "hf_share"))
    assert len(res.trace("aitsm", "left")) < 100


def test_table1_aitsm_settles_into_its_band_at_1khz(mixed_run: ta.FieldRun) -> None:
    run = mixed_run.window(0, 20)
    res = ta.replay(run, controllers=["aitsm"], disturbance=paper_load(run), rate_hz=1000.0,
                    window=(2.0, 20.0))
    row = res.metrics.loc[("aitsm", "left")]
    band = ta.predict_stability(ta.AITSMGains(), dt=0.001).band
    assert res.rate_hz == pytest.approx(1000.0)
    assert row["saturated_share"] == 0.0 and row["maxe"] < 2.5 * band
    assert len(res.trace("aitsm", "left")) == 20001  # 0 to 20 s inclusive


def test_rate_hz_interpolates_reference_and_holds_load() -> None:
    run = make_run(2.0)
    load = {s: np.where(run.t < 1.0, 0.2, 0.6) for s in ("left", "right")}
    res = ta.replay(run, controllers=["pid"], gains={"pid": ta.PIDGains(kd=0)}, disturbance=load,
                    rate_hz=400.0, sides="left")
    tr = res.trace("pid", "left")
    assert tr.index[1] == pytest.approx(0.0025)
    np.testing.assert_allclose(tr["omega_ref"], np.interp(tr.index, run.t,
                                                          run.side("left", "omega_ref")))
    assert set(np.unique(tr["d"])) == {0.2, 0.6}
    assert tr.loc[tr.index < 0.999, "d"].eq(0.2).all()


def test_window_restricts_metrics(mixed_run: ta.FieldRun) -> None:
    load = paper_load(mixed_run)
    full = ta.replay(mixed_run, controllers=["aitsm"], gains={"aitsm": TUNED}, disturbance=load)
    part = ta.replay(mixed_run, controllers=["aitsm"], gains={"aitsm": TUNED}, disturbance=load,
                     window=(20.0, 30.0))
    tr = full.trace("aitsm", "left")
    e = tr.loc[(tr.index >= 20.0) & (tr.index <= 30.0), "e"]
    assert part.metrics.loc[("aitsm", "left"), "rmse"] == pytest.approx(
        float(np.sqrt(np.mean(e**2))), rel=1e-9)
    assert part.metrics.loc[("aitsm", "left"), "rmse"] != full.metrics.loc[("aitsm", "left"),
                                                                            "rmse"]


def test_noise_is_seeded(mixed_run: ta.FieldRun) -> None:
    run = mixed_run.window(0, 5)
    kw = dict(controllers=["smc"], disturbance="none", noise=0.01)
    a = ta.replay(run, seed=1, **kw).metrics
    b = ta.replay(run, seed=1, **kw).metrics
    c = ta.replay(run, seed=2, **kw).metrics
    pd.testing.assert_frame_equal(a, b)
    assert a.loc[("smc", "left"), "rmse"] != c.loc[("smc", "left"), "rmse"]


def test_replaying_the_logged_controller_reproduces_the_log(sample_path: Path) -> None:
    """Same controller, true plant, the noise it saw: with the true load the log comes back
    to round-off; with the reconstructed load, within a fraction of the tracking error."""
    from trackan.analysis.simulate import BENCH_GAINS, BENCH_PLANT, bench_load, bench_noise

    run = ta.FieldRun.read_parquet(sample_path)
    nz = bench_noise(len(run.data), 0.005, 0)
    true_load = {s: bench_load(run.t, s) for s in ("left", "right")}
    kw = dict(controllers=["aitsm"], gains={"aitsm": BENCH_GAINS}, plant=dict(BENCH_PLANT),
              noise=nz)
    exact = ta.replay(run, disturbance=true_load, **kw)
    rec = ta.replay(run, **kw)
    for side in ("left", "right"):
        truth = run.side(side, "omega") - nz[side]
        d_exact = exact.trace("aitsm", side)["omega"].to_numpy() - truth
        d_rec = rec.trace("aitsm", side)["omega"].to_numpy() - truth
        # the replay starts from the logged (noisy) ω[0] and e_I(0) remembers it a while
        assert np.max(np.abs(d_exact[50:])) < 1e-4
        assert np.sqrt(np.mean(d_exact[50:] ** 2)) < 1e-6
        assert np.sqrt(np.mean(d_rec**2)) < 0.015
        assert rec.metrics.loc[("aitsm", side), "verdict"] == "ok"
        load_err = rec.trace("aitsm", side)["d"].to_numpy() - true_load[side]
        assert np.sqrt(np.mean(load_err[20:-20] ** 2)) < 0.03


def test_replay_batch_table_and_defaults(mixed_run: ta.FieldRun) -> None:
    run = mixed_run.window(0, 10)
    table = pd.DataFrame({"k1": [0.5, 20.0], "k2": [2.0, 20.0], "lambda0": [5.0, 20.0],
                          "eta2": [10.0, 300.0]})
    out = ta.replay_batch(run, "aitsm", table, disturbance=paper_load(run))
    assert len(out) == 4 and set(out["side"]) == {"left", "right"}
    assert (out["xi1"] == 80.0).all()  # absent columns take Table 1
    by = out.set_index(["set", "side"])
    assert by.loc[(0, "left"), "verdict"] == "ok"
    assert by.loc[(1, "left"), "verdict"] in ("chattering", "diverged")
    with pytest.raises(ta.ConfigError, match="unknown column"):
        ta.replay_batch(run, "aitsm", pd.DataFrame({"kk": [1.0]}))
    with pytest.raises(ta.ReplayError, match="empty"):
        ta.replay_batch(run, "pid", pd.DataFrame({"kp": []}))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"controllers": ["lqr"]}, "unknown controller"),
        ({"gains": {"lqr": {}}}, "unknown controller"),
        ({"gains": {"aitsm": {"k9": 1}}}, "unknown key"),
        ({"window": (50.0, 70.0), "disturbance": "none"}, None),
        ({"window": (100.0, 110.0), "disturbance": "none"}, "holds no sample"),
        ({"window": (5.0, 1.0), "disturbance": "none"}, "t0 < t1"),
        ({"disturbance": "guess"}, "disturbance must be"),
        ({"disturbance": {"left": np.zeros(3)}}, "shape"),
        ({"plant": {"left": ta.DriveParams.nominal()}, "disturbance": "none"}, "no entry"),
        ({"u_max": 0.0}, "u_max"),
        ({"noise": -1.0, "disturbance": "none"}, "noise"),
        ({"rate_hz": -5.0, "disturbance": "none"}, "rate_hz"),
    ],
)
def test_bad_requests_say_what_is_wrong(mixed_run: ta.FieldRun, kwargs: dict[str, object],
                                        match: str | None) -> None:
    if match is None:
        ta.replay(mixed_run, **kwargs)  # type: ignore[arg-type]
        return
    with pytest.raises(ta.TrackanError, match=match):
        ta.replay(mixed_run, **kwargs)  # type: ignore[arg-type]


def test_reconstructed_load_needs_measured_signals(mixed_run: ta.FieldRun) -> None:
    with pytest.raises(ta.ReplayError, match=r"missing column\(s\) left\.omega"):
        ta.replay(mixed_run)


def test_nan_in_run_is_named(sample_path: Path) -> None:
    """A gap cannot be replayed across: the longest gap-free stretch is, and the note says
    which signals had the gap and what was skipped. A run with nothing finite is an error."""
    run = ta.FieldRun.read_parquet(sample_path)
    run.data.iloc[250, run.data.columns.get_loc("left.u")] = np.nan
    res = ta.replay(run)
    note = next(n for n in res.notes if "gap-free" in n)
    assert "1 sample(s) without" in note and "left.u" in note and "2.510" in note
    run.data["left.u"] = np.nan
    with pytest.raises(ta.ReplayError, match=r"'left\.u' is not finite"):
        ta.replay(run)


def test_table2_form(mixed_run: ta.FieldRun) -> None:
    res = ta.replay(mixed_run, gains={"aitsm": TUNED}, disturbance=paper_load(mixed_run))
    t2 = res.table2()
    assert list(t2.index.get_level_values("criterion")[:2]) == ["MAXE", "RMSE"]
    r = t2.loc[("left", "RMSE")]
    assert r["improvement_vs_smc_pct"] == pytest.approx(100 * (r["smc"] - r["aitsm"]) / r["smc"])
