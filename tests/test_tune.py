"""Gain sweeps: spaces, sampling, constraints, Pareto front, and what they find on a sample."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import trackan as ta
from trackan.analysis.sweep import Axis, Space, parse_constraint, parse_grid, sweep
from trackan.cli import app
from trackan.control import SMCGains
from trackan.engine import replay

SAMPLE = Path(__file__).resolve().parents[1] / "data_samples" / "field_L_sandy_loam_aitsm.parquet"
SPACE = Space("aitsm", (Axis("k1", 0.1, 5.0, "log"), Axis("k2", 0.3, 10.0, "log"),
                        Axis("lambda0", 0.5, 20.0, "log"), Axis("eta2", 1.0, 100.0, "log")),
              {"variant": "corrected"})


@pytest.fixture(scope="module")
def run() -> ta.FieldRun:
    return ta.FieldRun.read_parquet(SAMPLE)


@pytest.fixture(scope="module")
def result(run: ta.FieldRun):  # type: ignore[no-untyped-def]
    return sweep(run, "aitsm", SPACE, method="lhs", n=200, seed=1, progress=False)


def test_sweep_beats_smc_and_marks_table1_aitsm(run: ta.FieldRun, result) -> None:  # type: ignore[no-untyped-def]
    """Corrected AITSM: a set with RMSE < 0.02 rad/s per side and less chattering than SMC with
    Table 1 gains; the Table 1 AITSM set (row 0) is predicted unstable and chatters."""
    smc = replay(run, controllers=("smc",), gains={"smc": SMCGains()}).metrics
    best = result.best
    assert best is not None
    m = result.metrics_of(best)
    for s in ("left", "right"):
        assert m[s]["rmse"] < 0.02
        assert m[s]["tv_rate"] < smc.loc[("smc", s), "tv_rate"]
        assert m[s]["hf_share"] < smc.loc[("smc", s), "hf_share"]
        row0 = result.table.loc[0]
        assert row0["origin"] == "defaults" and row0["k1"] == 20.0
        assert not row0[f"{s}.stable"] and row0[f"{s}.verdict"] != "ok"
    assert not result.table.loc[0, "feasible"] or result.table.loc[0, "objective"] > 1.0


def test_sweep_rows_equal_a_plain_replay(run: ta.FieldRun, result) -> None:  # type: ignore[no-untyped-def]
    """Independent path: the one-set replay (its own engine call) gives the row's metrics."""
    for row in (result.best, 7):
        g = result.gains_of(row)
        met = replay(run, controllers=("aitsm",), gains={"aitsm": g}).metrics
        for s in ("left", "right"):
            for k in ("rmse", "maxe", "tv_rate", "hf_share"):
                assert result.table.loc[row, f"{s}.{k}"] == pytest.approx(
                    met.loc[("aitsm", s), k], rel=1e-9, abs=1e-12)


def test_pareto_front_is_the_non_dominated_set(result) -> None:  # type: ignore[no-untyped-def]
    t = result.table
    ok = t["feasible"].to_numpy() & np.isfinite(t["objective"]) & np.isfinite(t["chatter"])
    o, c = t["objective"].to_numpy(), t["chatter"].to_numpy()
    brute = np.array([bool(ok[i]) and not np.any(ok & (o <= o[i]) & (c <= c[i])
                                                  & ((o < o[i]) | (c < c[i])))
                      for i in range(len(t))])
    np.testing.assert_array_equal(t["pareto"].to_numpy(), brute)
    assert result.best in set(t.index[t["pareto"]])


def test_constraints_are_parsed_not_evaluated(run: ta.FieldRun) -> None:
    assert parse_constraint("tv_rate<=20") == ("tv_rate", "<=", 20.0)
    assert parse_constraint(" rmse < 1e-1 ") == ("rmse", "<", 0.1)
    for bad in ("__import__('os').system('x')", "tv_rate <= abc", "speed<=1", "rmse=<1"):
        with pytest.raises(ta.ConfigError, match="constraint"):
            parse_constraint(bad)
    res = sweep(run, "aitsm", SPACE, method="random", n=40, seed=3, constraints=["tv_rate<=17"],
                progress=False)
    feas = res.table[res.table["feasible"]]
    assert len(feas) and len(feas) < len(res.table)
    assert (feas["left.tv_rate"] <= 17).all() and (feas["right.tv_rate"] <= 17).all()


def test_grid_specs_and_space_files(tmp_path: Path) -> None:
    a = parse_grid("k1=0.2:2:log:4")
    np.testing.assert_allclose(a.grid(9), [0.2, 0.2 * 10 ** (1 / 3), 0.2 * 10 ** (2 / 3), 2.0])
    assert parse_grid("k2=0.5,1,2").values == (0.5, 1.0, 2.0)
    np.testing.assert_allclose(parse_grid("eta2=1:3:3").grid(9), [1, 2, 3])
    for bad in ("k1", "k1=1:2", "k1=a,b", "k1=1:2:cubic:3", "k1=-1:2:log:3"):
        with pytest.raises(ta.ConfigError):
            Space("aitsm", (parse_grid(bad),))
    p = tmp_path / "space.toml"
    p.write_text('[aitsm]\nk1 = { min = 0.1, max = 10, scale = "log", count = 3 }\n'
                 'k2 = [0.5, 1.0]\neta2 = 10.0\nvariant = "corrected"\n')
    sp = Space.from_toml(p)
    df = sp.sample("grid", None, 0)
    assert len(df) == 6 and set(df["eta2"]) == {10.0} and set(df["k2"]) == {0.5, 1.0}
    lhs = sp.sample("lhs", 50, 0)
    assert lhs["k1"].between(0.1, 10).all() and set(lhs["k2"]) <= {0.5, 1.0}
    for text, match in (('[aitsm]\nspeed = { min = 1, max = 2 }\n', "not a numeric gain"),
                        ('[aitsm]\nk1 = { min = 1 }\n', "needs min and max"),
                        ('[aitsm]\nk1 = { min = 1, max = 2 }\nk2 = 3\nk2x = 1\n', "unknown")):
        p.write_text(text)
        with pytest.raises(ta.ConfigError, match=match):
            Space.from_toml(p)


def test_optuna_batches_through_the_kernel(run: ta.FieldRun) -> None:
    pytest.importorskip("optuna", reason="optuna is an optional dependency")
    res = sweep(run, "aitsm", SPACE, method="optuna", n=64, seed=0, optuna_batch=32,
                progress=False)
    assert res.n == 64 and res.best is not None
    assert res.table.loc[res.best, "objective"] < 0.05


def test_sweep_cli_json_and_emitted_gains(tmp_path: Path) -> None:
    out, gains = tmp_path / "sweep.parquet", tmp_path / "best.toml"
    r = CliRunner().invoke(app, ["sweep", str(SAMPLE), "--controller", "aitsm",
                                 "--grid", "k1=0.2:2:log:3", "--grid", "k2=0.5,1,2",
                                 "--grid", "lambda0=1,5", "--constraint", "tv_rate<=40",
                                 "-o", str(out), "--emit-gains", str(gains), "--json"])
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    # 18 grid sets + the Table 1 row + the unswept gains' own row (designed for the plant)
    assert doc["n"] == 20 and doc["table"] == str(out) and doc["pareto"]
    assert set(doc["best"]["metrics"]) == {"left", "right"}
    import pandas as pd

    assert len(pd.read_parquet(out)) == 20
    rep = CliRunner().invoke(app, ["replay", str(SAMPLE), "--gains", str(gains),
                                   "--controllers", "aitsm", "--json"])
    assert rep.exit_code == 0, rep.output
    rm = {m["side"]: m for m in json.loads(rep.stdout)["metrics"]}
    assert rm["left"]["rmse"] == pytest.approx(doc["best"]["metrics"]["left"]["rmse"])
    bad = CliRunner().invoke(app, ["sweep", str(SAMPLE), "--grid", "k1=1:2:3",
                                   "--constraint", "exec('x')"])
    assert bad.exit_code == 2 and "constraint" in bad.output


@pytest.mark.slow
def test_sweep_chunks_on_a_dask_cluster_equal_the_local_sweep(run: ta.FieldRun) -> None:
    from distributed import Client, LocalCluster

    local = sweep(run, "aitsm", SPACE, method="lhs", n=90, seed=5, chunk=32, progress=False)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=":0") as cluster, Client(cluster) as client:
        dist = sweep(run, "aitsm", SPACE, method="lhs", n=90, seed=5, chunk=32,
                     progress=False, client=client)
    cols = [c for c in local.table.columns if c.endswith((".rmse", ".tv_rate", ".verdict"))]
    pd_eq = local.table[cols].equals(dist.table[cols])
    assert pd_eq and local.best == dist.best
