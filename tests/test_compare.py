"""`trackan.analysis.compare`: Table 2 across runs equals the logged columns computed with plain
numpy,
the audit's errors equal (replayed − measured) / measured from an independent replay, the
ranking follows the numbers, references are checked, unknown controllers and intervals."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from trackan.analysis.analyse import analyse
from trackan.analysis.compare import (
    AUDITED,
    CRITERIA,
    SCHEMA,
    Comparison,
    compare_runs,
    logged_controller,
    references_agree,
)
from trackan.analysis.simulate import simulate_field_run, wave_reference
from trackan.errors import ConfigError
from trackan.run import SIDES, FieldRun

#: The issue's tuned AITSM and PID; SMC has Table 1's gains.
GAINS = {"aitsm": {"k1": 0.5, "k2": 2.0, "lambda0": 5.0, "eta2": 10.0},
         "pid": {"kp": 2.0, "ki": 20.0, "kd": 0.01}}
CTRLS = ("aitsm", "smc", "pid")


def _sim(controller: str, ref: dict[str, np.ndarray]) -> FieldRun:
    return simulate_field_run(soil="sandy-loam", controller=controller,
                              gains=GAINS.get(controller), seed=3, reference=ref)


@pytest.fixture(scope="module")
def runs() -> list[FieldRun]:
    ref = wave_reference(10.0, 0.01)
    return [_sim(c, ref) for c in CTRLS]


@pytest.fixture(scope="module")
def cmp(runs: list[FieldRun]) -> Comparison:
    return compare_runs(runs)


def _numpy_metrics(run: FieldRun, side: str) -> dict[str, float]:
    """The logged metrics from the logged columns, plain numpy (trackan.metrics' rules)."""
    ref, w, u = (run.data[f"{side}.{g}"].to_numpy() for g in ("omega_ref", "omega", "u"))
    e = ref - w
    n, dt = e.size, run.dt
    du = np.sign(np.diff(u))
    du = du[du != 0]
    return {"rmse": float(np.sqrt(np.mean(e ** 2))), "maxe": float(np.max(np.abs(e))),
            "iae": float(np.sum(np.abs(e)) * dt), "energy": float(np.sum(u ** 2) * dt),
            "tv_rate": float(np.sum(np.abs(np.diff(u))) / (n * dt)),
            "reversal_rate": float(np.count_nonzero(du[1:] != du[:-1]) / (n * dt)),
            "saturated_share": float(np.mean(np.abs(u) >= 24.0))}


def test_runs_know_their_controller(cmp: Comparison, runs: list[FieldRun]) -> None:
    assert [r.controller for r in cmp.runs] == list(CTRLS)
    assert all(r.controller_source == "the run's metadata (simulate)" for r in cmp.runs)
    assert cmp.runs[0].gains.k1 == 0.5 and cmp.runs[2].gains.ki == 20.0
    assert cmp.baseline == cmp.runs[0].name
    assert logged_controller(FieldRun.from_frame(runs[0].data)) is None


def test_table2_equals_the_logged_columns(cmp: Comparison, runs: list[FieldRun]) -> None:
    t2 = cmp.table2()
    assert set(t2["criterion"]) == set(CRITERIA)
    assert len(t2) == len(SIDES) * len(CRITERIA) * len(runs)
    got = t2.set_index(["side", "criterion", "run"])
    for r, fr in zip(cmp.runs, runs, strict=True):
        for s in SIDES:
            ref = _numpy_metrics(fr, s)
            base = _numpy_metrics(runs[0], s)
            for k, v in ref.items():
                row = got.loc[(s, k, r.name)]
                assert row["value"] == pytest.approx(v, rel=1e-9, abs=1e-12), (r.name, s, k)
                want = 0.0 if base[k] == v == 0 else 100 * (base[k] - v) / base[k]
                assert row["improvement_pct"] == pytest.approx(want, rel=1e-9, abs=1e-9)
    wide = cmp.table2(wide=True)
    names = [r.name for r in cmp.runs]
    assert list(wide.columns) == ["unit", *names, *[f"improvement_pct {n}" for n in names[1:]]]
    assert wide.loc[("left", "rmse"), names[1]] == pytest.approx(
        _numpy_metrics(runs[1], "left")["rmse"])


def test_audit_errors_are_replay_against_measured(cmp: Comparison, runs: list[FieldRun]
                                                   ) -> None:
    aud = cmp.audit()
    assert len(aud) == len(runs) * len(runs) * len(SIDES)
    names = [r.name for r in cmp.runs]
    for i, src in enumerate(runs):
        for j, tgt in enumerate(cmp.runs):
            own = cmp.runs[i]
            # what `trackan replay` does, told which controller made the log
            an = analyse(src, controllers=[tgt.controller],
                         gains={tgt.controller: tgt.gains}, logged=(own.controller, own.gains))
            src_name, drives = names[i], cmp.plants[names[i]][1]
            if an.plant_model == "coupled":  # the drives the replays ran on, not one-track's
                assert cmp.plant_models[src_name].startswith("coupled, dead time")
                assert all(drives[s] == an.coupled_plant.drive(s) for s in SIDES)
            else:
                assert cmp.plant_models[src_name] == "one-track"
            for s in SIDES:
                row = aud[(aud["from_run"] == names[i]) & (aud["run"] == names[j])
                          & (aud["side"] == s)].iloc[0]
                assert row["status"] == ("self" if i == j else "prediction")
                assert row["plant_source"] == an.plant_source
                meas = _numpy_metrics(runs[j], s)
                for m in AUDITED:
                    pred = float(an.result.metrics.loc[(tgt.controller, s), m])
                    assert row[f"predicted_{m}"] == pytest.approx(pred, rel=1e-12)
                    assert row[f"measured_{m}"] == pytest.approx(meas[m], rel=1e-9)
                    assert row[f"{m}_err"] == pytest.approx((pred - meas[m]) / meas[m],
                                                            rel=1e-8)
                    lo = an.result.metrics.loc[(tgt.controller, s)].get(f"{m}_lo")
                    hi = an.result.metrics.loc[(tgt.controller, s)].get(f"{m}_hi")
                    if lo is None or not math.isfinite(lo):  # a one-track replay
                        assert row[f"{m}_inside"] is None
                    else:  # the coupled plant's interval, judged
                        assert row[f"predicted_{m}_lo"] == pytest.approx(lo, rel=1e-12)
                        assert row[f"predicted_{m}_hi"] == pytest.approx(hi, rel=1e-12)
                        assert row[f"{m}_inside"] is not None and bool(
                            row[f"{m}_inside"]) == bool(
                            row[f"predicted_{m}_lo"] <= row[f"measured_{m}"]
                            <= row[f"predicted_{m}_hi"])


def test_ranking_follows_the_numbers(cmp: Comparison) -> None:
    aud = cmp.audit()
    rk = cmp.ranking()
    assert len(rk) == len(cmp.runs) * len(SIDES)
    ctrl = {r.name: r.controller for r in cmp.runs}
    for rec in rk.to_dict(orient="records"):
        sub = aud[(aud["from_run"] == rec["from_run"]) & (aud["side"] == rec["side"])]
        meas = " < ".join(ctrl[n] for n in sub.sort_values("measured_rmse")["run"])
        pred = " < ".join(ctrl[n] for n in sub.sort_values("predicted_rmse")["run"])
        assert (rec["measured"], rec["predicted"]) == (meas, pred)
        assert rec["agrees"] == (meas == pred)


def test_references_agree() -> None:
    ref = wave_reference(4.0, 0.01)
    frame = pd.DataFrame({f"{s}.omega_ref": ref[s] for s in SIDES},
                         index=pd.Index(np.arange(400) * 0.01, name="t"))
    a = FieldRun.from_frame(frame, dt=0.01)
    assert references_agree(a, FieldRun.from_frame(frame * 1.01, dt=0.01)) == (True, "")
    ok, why = references_agree(a, FieldRun.from_frame(frame * 1.1, dt=0.01))
    assert not ok and "left ω_ref differs by 10.0% RMS" in why
    ok, why = references_agree(a, FieldRun.from_frame(frame.iloc[:300], dt=0.01))
    assert not ok and "durations" in why


def test_other_references_and_unknown_controller(runs: list[FieldRun]) -> None:
    other = simulate_field_run(soil="sandy-loam", controller="pid", gains=GAINS["pid"], seed=4,
                               reference=wave_reference(10.0, 0.01, speed=0.8))
    anon = FieldRun.from_frame(runs[1].data, dt=0.01, source="anon")  # says nothing of SMC
    c = compare_runs([runs[0], other, anon])
    assert [r.status for r in c.runs] == ["ok", "ok", "controller unknown"]
    aud = c.audit()
    cross = aud[(aud["from_run"] == c.runs[0].name) & (aud["run"] == c.runs[1].name)]
    assert len(cross) == 2 and all(s.startswith("other references: ") for s in cross["status"])
    assert cross["rmse_err"].isna().all()
    unknown = aud[aud["status"] == "controller unknown"]
    assert list(unknown["run"]) == ["anon"] and unknown["side"].isna().all()
    # the unknown run is still in Table 2, and its log still predicts the others
    assert "anon" in set(c.table2()["run"])
    assert set(aud[aud["from_run"] == "anon"]["status"]) == {"prediction", "other references: "
                                                             "left ω_ref differs by 33.3% RMS "
                                                             "(tolerance 2.0%)"}
    assert len(c.ranking()) == 0  # no log has two comparable known runs


def test_gains_for(runs: list[FieldRun], tmp_path: Path) -> None:
    anon = FieldRun.from_frame(runs[2].data, dt=0.01, source="anon")
    g = tmp_path / "pid.toml"
    g.write_text("[pid]\nkp = 2.0\nki = 20.0\nkd = 0.01\n")
    c = compare_runs([runs[0], anon], {"anon": g}, baseline="anon")
    assert c.runs[1].controller == "pid" and c.runs[1].controller_source == f"gains file {g}"
    assert c.baseline == "anon"
    c2 = compare_runs([runs[0]], {runs[0].meta.source: {"smc": {}}})
    assert c2.runs[0].controller == "smc"
    assert any("says aitsm; using smc" in n for n in c2.notes)
    with pytest.raises(ConfigError, match="names a log not given"):
        compare_runs([runs[0]], {"elsewhere.parquet": g})
    two = tmp_path / "two.toml"
    two.write_text("[pid]\nkp = 2.0\n[smc]\nk = 3.0\n")
    with pytest.raises(ConfigError, match="name one controller"):
        compare_runs([runs[0]], {runs[0].meta.source: two})
    with pytest.raises(ConfigError, match="baseline nope: names a log not given"):
        compare_runs([runs[0]], baseline="nope")


def test_intervals_say_whether_the_measured_value_is_inside(cmp: Comparison) -> None:
    """A replay whose metrics carry ``<m>_lo``/``<m>_hi`` (the interval work of issue 13)
    gets ``<m>_inside``: the measured value within the interval."""
    pr = cmp.predictions.drop(columns=[c for c in cmp.predictions.columns
                                       if c.endswith(("_lo", "_hi"))])
    pr["rmse_lo"] = pr["rmse"] * 0.9
    pr["rmse_hi"] = pr["rmse"] * 1.1
    aud = dataclasses.replace(cmp, predictions=pr).audit()
    meas, lo, hi = aud["measured_rmse"], aud["predicted_rmse_lo"], aud["predicted_rmse_hi"]
    assert list(aud["rmse_inside"]) == [bool(a <= m <= b) for m, a, b in zip(meas, lo, hi,
                                                                              strict=True)]
    assert any(aud["rmse_inside"]) and not all(aud["rmse_inside"])
    assert aud["maxe_inside"].isna().all()


def test_to_dict_schema(cmp: Comparison) -> None:
    doc = json.loads(json.dumps(cmp.to_dict(), allow_nan=False))
    assert doc["schema"] == SCHEMA
    assert set(doc) == {"schema", "baseline", "ref_tol", "runs", "table2", "audit", "ranking",
                        "plants", "notes"}
    assert set(doc["runs"][0]) == {"name", "path", "controller", "controller_source", "gains",
                                   "status", "error", "samples", "duration_s", "dt_s"}
    assert set(doc["table2"][0]) == {"side", "criterion", "unit", "run", "controller", "value",
                                     "baseline_value", "improvement_pct"}
    audit_keys = {"from_run", "run", "side", "controller", "status", "plant_source"}
    for m in AUDITED:
        audit_keys |= {f"measured_{m}", f"predicted_{m}", f"predicted_{m}_lo",
                       f"predicted_{m}_hi", f"{m}_err", f"{m}_inside"}
    assert all(set(r) == audit_keys for r in doc["audit"])
    a0 = doc["audit"][0]
    assert a0["predicted_rmse_lo"] is None or (
        a0["predicted_rmse_lo"] <= a0["predicted_rmse"] <= a0["predicted_rmse_hi"])
    assert set(doc["ranking"][0]) == {"from_run", "side", "by", "measured", "predicted",
                                      "agrees", "runs"}
    assert doc["runs"][0]["gains"]["k1"] == 0.5
    assert {p["plant_source"] for p in doc["plants"]} <= {"identified", "nominal"}
    assert all(p["plant_model"] == "one-track" or p["plant_model"].startswith("coupled")
               for p in doc["plants"])
    assert all(math.isfinite(r["value"]) for r in doc["table2"])


def test_html_holds_the_tables(cmp: Comparison) -> None:
    from trackan.report.compare import build_compare_report
    from trackan.report.page import build_report

    page = build_compare_report(cmp)
    for text in ("Table 2 across runs", "prediction audit", "ranking of the controllers",
                 "measured RMSE [rad/s]", cmp.runs[1].name.replace("'", "&#x27;"),
                 f"{float(cmp.runs[1].measured.loc['left', 'rmse']):.4g}"):
        assert text in page, text
    assert build_report(cmp, title="x").count("<table") == page.count("<table")
