"""``trackan sweep`` from the user's gains, the ``--controllers`` alias, and flagged ties."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

import trackan as ta
from trackan.analysis.sweep import Axis, Space, sweep, tied_rows
from trackan.cli import app
from trackan.control import AITSMGains

SAMPLE = (Path(__file__).resolve().parents[2] / "data_samples"
          / "field_L_sandy_loam_aitsm.parquet")


@pytest.fixture(scope="module")
def run() -> ta.FieldRun:
    return ta.FieldRun.read_parquet(SAMPLE)


def test_base_gains_seed_the_unswept_gains(run: ta.FieldRun) -> None:
    base = AITSMGains(k1=1.0, k2=2.0, lambda0=5.0, eta2=7.0)
    space = Space("aitsm", (Axis("k1", values=(0.5, 1.0)),))
    res = sweep(run, "aitsm", space, method="grid", base=base, progress=False)
    t = res.table
    assert list(t["origin"]) == ["defaults", "gains", "sweep", "sweep"]
    assert t.loc[0, "eta2"] == AITSMGains().eta2  # Table 1 stays as the reference row
    assert (t.loc[1:, "eta2"] == 7.0).all() and (t.loc[1:, "lambda0"] == 5.0).all()
    assert list(t.loc[2:, "k1"]) == [0.5, 1.0]
    # the 'gains' row is the base set replayed as it is; the k1 = 1 row equals it
    assert t.loc[1, "left.rmse"] == pytest.approx(t.loc[3, "left.rmse"], rel=1e-12)
    with pytest.raises(ta.ConfigError, match="base gains"):
        sweep(run, "smc", Space("smc", (Axis("k", values=(1.0,)),)), base=base,
              progress=False)


def test_tied_rows_flags_equal_objective_and_chatter() -> None:
    t = pd.DataFrame({"objective": [0.2, 0.1, 0.1, 0.1 * (1 + 1e-6), 0.1],
                      "chatter": [1.0, 3.0, 3.0, 3.0, 3.0],
                      "feasible": [True, True, True, True, False]})
    assert tied_rows(t) == (1, [2])
    t["objective"] = [0.2, 0.1, 0.3, 0.4, 0.5]
    assert tied_rows(t) == (1, [])
    t["feasible"] = False
    assert tied_rows(t) == (None, [])


def test_sweep_cli_gains_file_alias_and_ties(tmp_path: Path) -> None:
    gains = tmp_path / "mine.toml"
    gains.write_text("[aitsm]\nk1 = 1.0\nk2 = 2.0\nlambda0 = 5.0\neta2 = 7.0\n")
    best = tmp_path / "best.toml"
    # k1 listed twice: two identical sets, tied for the best
    r = CliRunner().invoke(app, ["sweep", str(SAMPLE), "--controllers", "aitsm",
                                 "--gains", str(gains), "--grid", "k1=0.8,0.8",
                                 "--emit-gains", str(best), "--plant-model", "one-track"])
    assert r.exit_code == 0, r.output
    assert "tie: row(s) 3 have the same rmse and tv_rate as the best" in r.output
    assert f"unswept gains as they are (row 1, given ({gains}))" in r.output
    emitted = tomllib.loads(best.read_text())["aitsm"]
    assert emitted["eta2"] == 7.0 and emitted["lambda0"] == 5.0 and emitted["k1"] == 0.8
    j = CliRunner().invoke(app, ["sweep", str(SAMPLE), "--controller", "aitsm", "--gains",
                                 str(gains), "--grid", "k1=0.8,0.8", "--json",
                                 "--plant-model", "one-track"])
    assert j.exit_code == 0, j.output
    doc = json.loads(j.stdout)
    assert doc["best"]["row"] == 2 and doc["ties"] == [3]
    assert doc["best"]["gains"]["eta2"] == 7.0
    bad = CliRunner().invoke(app, ["sweep", str(SAMPLE), "--controller", "smc", "--gains",
                                   str(gains), "--grid", "k=1,2"])
    assert bad.exit_code == 2 and "no [smc] table" in bad.output
    assert np.isfinite(doc["best"]["metrics"]["left"]["rmse"])


def test_sweep_cli_runs_the_coupled_plant_replay_uses(tmp_path: Path) -> None:
    """By default the sweep runs on the plant the replay identifies — the coupled one, on a
    log with the body's v and yaw rate — and its rows equal that replay's metrics."""
    from trackan.analysis.analyse import analyse

    gains = tmp_path / "g.toml"
    gains.write_text("[aitsm]\nk1 = 1.0\nk2 = 2.0\nlambda0 = 5.0\neta2 = 7.0\n")
    j = CliRunner().invoke(app, ["sweep", str(SAMPLE), "--controller", "aitsm", "--gains",
                                 str(gains), "--grid", "k1=0.8,1.6", "--json"])
    assert j.exit_code == 0, j.output
    doc = json.loads(j.stdout)
    assert doc["plant_model"] == "coupled" and doc["coupled_plant"]["lag_s"] >= 0
    assert any("dead time" in n for n in doc["notes"])
    an = analyse(SAMPLE, controllers=("aitsm",),
                 gains={"aitsm": {**doc["best"]["gains"]}}, interval_draws=0)
    assert an.plant_model == "coupled"
    assert an.coupled_plant.lag == pytest.approx(doc["coupled_plant"]["lag_s"], rel=1e-12)
    for s in ("left", "right"):
        assert doc["best"]["metrics"][s]["rmse"] == pytest.approx(
            float(an.result.metrics.loc[("aitsm", s), "rmse"]), rel=1e-9)
    one = CliRunner().invoke(app, ["sweep", str(SAMPLE), "--controller", "aitsm", "--gains",
                                   str(gains), "--grid", "k1=0.8,1.6", "--json",
                                   "--plant-model", "one-track"])
    assert one.exit_code == 0, one.output
    assert json.loads(one.stdout)["plant_model"] == "one-track"
