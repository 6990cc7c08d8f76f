"""``trackan replay``: JSON keys, gains/params/window/rate options, the table, one-line
errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from trackan.cli import app

runner = CliRunner()


def _ok(args: list[str]) -> str:
    r = runner.invoke(app, args)
    assert r.exit_code == 0, r.output
    return r.stdout


def _bad(args: list[str], match: str) -> str:
    r = runner.invoke(app, args)
    assert r.exit_code == 2, r.output
    err = r.stderr.strip()
    assert match in err, err
    assert "Traceback" not in r.output
    assert len(err.splitlines()) == 1, err
    return err


def test_replay_json_has_the_metric_keys(sample_path: Path) -> None:
    doc = json.loads(_ok(["replay", str(sample_path), "--gains", "paper", "--json"]))
    recs = doc["metrics"]
    assert {(r["controller"], r["side"]) for r in recs} == {
        (c, s) for c in ("logged", "aitsm", "smc", "pid") for s in ("left", "right")}
    keys = {"controller", "side", "rmse", "maxe", "iae", "energy", "tv_rate", "hf_share",
            "reversal_rate", "verdict", "diverged_at", "saturated_share"}
    # the bench log has no body signals: the one-track fallback gives every prediction its
    # 90 % interval and its noise-free metrics (issue 13, items 1, 3 and 4)
    extra = {f"{k}_{e}" for k in ("rmse", "maxe", "tv_rate")
             for e in ("lo", "hi", "noise_free")} | {"interval_note", "runaway"}
    assert all(set(r) == keys | extra for r in recs)
    assert doc["plant_model"] == "one-track" and doc["one_track_fast"]["left"]["status"]
    assert all(r[f"{k}_lo"] <= r[k] <= r[f"{k}_hi"] for r in recs if r["controller"] != "logged"
               for k in ("rmse", "maxe", "tv_rate") if r[f"{k}_lo"] is not None)
    by = {(r["controller"], r["side"]): r for r in recs}
    assert by[("aitsm", "left")]["verdict"] == "chattering"  # Table 1 at 100 Hz
    assert {r["predicted"] for r in doc["stability"] if r["controller"] == "pid"} == {"unstable"}


def test_replay_with_gains_params_window_rate(sample_path: Path, tmp_path: Path) -> None:
    gains = tmp_path / "g.toml"
    gains.write_text('[aitsm]\nk1 = 0.5\nk2 = 2.0\nlambda0 = 5.0\neta2 = 10.0\n'
                     '[smc]\nvariant = "model"\n')
    params = tmp_path / "p.toml"
    params.write_text("[left]\nm = 0.05\nn = 0.95\n[right]\nm = 0.047\nn = 1.0\n")
    doc = json.loads(_ok(["replay", str(sample_path), "--gains", str(gains), "--params",
                          str(params), "--controllers", "aitsm,smc", "--window", "5:55",
                          "--json"]))
    by = {(r["controller"], r["side"]): r for r in doc["metrics"]}
    assert by[("aitsm", "left")]["verdict"] == "ok" and by[("aitsm", "left")]["rmse"] < 0.05
    assert len(doc["metrics"]) == 6  # logged, aitsm, smc × 2 sides
    doc2 = json.loads(_ok(["replay", str(sample_path), "--plant", "0.05,0.95", "--rate-hz",
                           "200", "--controllers", "pid", "--json"]))
    assert doc2["rate_hz"] == pytest.approx(200.0)


def test_replay_table_output(sample_path: Path) -> None:
    out = _ok(["replay", str(sample_path), "--controllers", "aitsm", "--gains", "paper"])
    assert "rmse" in out and "chattering" in out and "predicted aitsm left: unstable" in out
    assert "[rad/s]" in out and "gains aitsm: paper (Table 1)" in out


def test_replay_defaults_design_gains_for_the_identified_plant(sample_path: Path) -> None:
    """`--gains auto` (the default): each controller's gains come from its design rule for the
    plant the replay uses, predicted stable, and the log's run is the first row."""
    doc = json.loads(_ok(["replay", str(sample_path), "--json"]))
    assert doc["plant_source"] == "identified"
    assert all(src.startswith("auto: ") for src in doc["gains_source"].values())
    assert {r["predicted"] for r in doc["stability"]} == {"stable"}
    assert doc["metrics"][0]["controller"] == "logged"
    by = {(r["controller"], r["side"]): r for r in doc["metrics"]}
    for side in ("left", "right"):  # designed AITSM and PID track about as well as the log
        assert by[("aitsm", side)]["verdict"] == "ok"
        assert by[("aitsm", side)]["rmse"] < 2 * by[("logged", side)]["rmse"]
        assert by[("pid", side)]["saturated_share"] == 0
    m = doc["gains"]["pid"]
    left = doc["plant"]["left"]
    right = doc["plant"]["right"]
    assert m["kp"] == pytest.approx((left["m"] + right["m"]) / 2 / (4 * 0.01))
    out = _ok(["replay", str(sample_path), "--plant", "0.043,1.025"])
    assert "given (--plant/--params)" in out


def test_bad_inputs_are_one_line_exit_2(sample_path: Path, tmp_path: Path) -> None:
    _bad(["replay", str(tmp_path / "nope.parquet")], "no such file")
    empty = tmp_path / "empty.parquet"
    empty.write_bytes(b"")
    _bad(["replay", str(empty)], "empty file")
    txt = tmp_path / "run.parquet"
    txt.write_text("t,left.omega\n0,1\n")
    _bad(["replay", str(txt)], "unrecognised content")
    garbled = tmp_path / "garbled.parquet"
    garbled.write_bytes(b"PAR1" + b"\x00" * 64)
    _bad(["replay", str(garbled)], "garbled.parquet")
    g = tmp_path / "g.toml"
    g.write_text("[aitsm]\nk1 = \n")
    _bad(["replay", str(sample_path), "--gains", str(g)], "not valid TOML")
    g.write_text("[lqr]\nk = 1\n")
    _bad(["replay", str(sample_path), "--gains", str(g)], "unknown table(s) lqr")
    g.write_text("[aitsm]\nkappa = 1\n")
    _bad(["replay", str(sample_path), "--gains", str(g)], "unknown key(s) kappa")
    _bad(["replay", str(sample_path), "--gains", str(tmp_path / "missing.toml")], "not found")
    p = tmp_path / "p.toml"
    p.write_text("[left]\nm = 0.05\nn = 0.9\n")
    _bad(["replay", str(sample_path), "--params", str(p)], "missing table [right]")
    p.write_text("[left]\nm = -1\nn = 0.9\n[right]\nm = 0.05\nn = 0.9\n")
    _bad(["replay", str(sample_path), "--params", str(p)], "m must be finite and > 0")
    _bad(["replay", str(sample_path), "--plant", "0.05"], "--plant expects M,N")
    _bad(["replay", str(sample_path), "--window", "9:3"], "T0 < T1")
    _bad(["replay", str(sample_path), "--window", "100:200"], "holds no sample")
    _bad(["replay", str(sample_path), "--controllers", "lqr"], "unknown controller")
    _bad(["replay", str(sample_path), "--plant", "1,1", "--params", str(p)], "not both")


