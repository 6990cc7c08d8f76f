"""``trackan compare``: the JSON schema and its numbers, the text tables, the HTML page, a
corrupt log listed while the rest are compared, and one-line errors (exit 2)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from trackan.analysis.compare import AUDITED, SCHEMA
from trackan.analysis.simulate import simulate_field_run, wave_reference
from trackan.cli import app

runner = CliRunner()
GAINS = {"aitsm": {"k1": 0.5, "k2": 2.0, "lambda0": 5.0, "eta2": 10.0},
         "pid": {"kp": 2.0, "ki": 20.0, "kd": 0.01}}


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Three simulated runs on the same references, one per controller, as Parquet; the PID
    log without its import report (so only --gains-for says what made it), a gains file for
    it, and a corrupt log."""
    d = tmp_path_factory.mktemp("compare")
    ref = wave_reference(10.0, 0.01)
    out = {}
    for c in ("aitsm", "smc", "pid"):
        run = simulate_field_run(soil="sandy-loam", controller=c, gains=GAINS.get(c), seed=3,
                                 reference=ref)
        if c == "pid":
            from trackan.run import FieldRun

            run = FieldRun.from_frame(run.data, dt=0.01)
        out[c] = run.to_parquet(d / f"{c}.parquet")
    (d / "pid.toml").write_text("[pid]\nkp = 2.0\nki = 20.0\nkd = 0.01\n")
    (d / "bad.toml").write_text("[pid\nkp = 2.0\n")
    (d / "corrupt.parquet").write_bytes(b"PAR1" + bytes(range(200)) + b"PAR1")
    out.update(gains=d / "pid.toml", bad_gains=d / "bad.toml", corrupt=d / "corrupt.parquet")
    return out


@pytest.fixture(scope="module")
def doc(logs: dict[str, Path]) -> dict:
    r = runner.invoke(app, ["compare", str(logs["aitsm"]), str(logs["smc"]), str(logs["pid"]),
                            str(logs["corrupt"]), "--gains-for",
                            f"{logs['pid']}={logs['gains']}", "--json"])
    assert r.exit_code == 0, r.output
    return json.loads(r.stdout)


def _bad(args: list[str], match: str) -> None:
    r = runner.invoke(app, args)
    assert r.exit_code == 2, r.output
    err = r.stderr.strip()
    assert match in err, err
    assert "Traceback" not in r.output and len(err.splitlines()) == 1, err


def test_json_schema_and_numbers(doc: dict, logs: dict[str, Path]) -> None:
    from trackan.run import FieldRun

    assert doc["schema"] == SCHEMA and doc["baseline"] == "aitsm.parquet"
    runs = {r["name"]: r for r in doc["runs"]}
    assert [r["controller"] for r in doc["runs"]] == ["aitsm", "smc", "pid", None]
    assert runs["pid.parquet"]["controller_source"] == f"gains file {logs['gains']}"
    assert runs["pid.parquet"]["gains"]["ki"] == 20.0
    # the corrupt log is listed, and the others are compared without it
    assert runs["corrupt.parquet"]["status"].startswith("unreadable: ")
    assert {r["run"] for r in doc["table2"]} == {"aitsm.parquet", "smc.parquet", "pid.parquet"}
    by = {(r["side"], r["criterion"], r["run"]): r for r in doc["table2"]}
    for c in ("aitsm", "smc", "pid"):
        run = FieldRun.read_parquet(logs[c])
        for s in ("left", "right"):
            e = run.data[f"{s}.omega_ref"].to_numpy() - run.data[f"{s}.omega"].to_numpy()
            u = run.data[f"{s}.u"].to_numpy()
            row = by[(s, "rmse", f"{c}.parquet")]
            assert row["value"] == pytest.approx(np.sqrt(np.mean(e ** 2)), rel=1e-9)
            assert by[(s, "maxe", f"{c}.parquet")]["value"] == pytest.approx(
                np.max(np.abs(e)), rel=1e-9)
            assert by[(s, "tv_rate", f"{c}.parquet")]["value"] == pytest.approx(
                np.sum(np.abs(np.diff(u))) / (u.size * 0.01), rel=1e-9)
            b = by[(s, "rmse", "aitsm.parquet")]["value"]
            assert row["improvement_pct"] == pytest.approx(100 * (b - row["value"]) / b)
    assert len(doc["audit"]) == 3 * 3 * 2
    for a in doc["audit"]:
        assert a["status"] == ("self" if a["from_run"] == a["run"] else "prediction")
        for m in AUDITED:
            want = (a[f"predicted_{m}"] - a[f"measured_{m}"]) / a[f"measured_{m}"]
            assert a[f"{m}_err"] == pytest.approx(want, rel=1e-9)
            lo, hi = a[f"predicted_{m}_lo"], a[f"predicted_{m}_hi"]
            if lo is None or hi is None:  # a one-track replay gives no interval
                assert a[f"{m}_inside"] is None
            else:  # the coupled plant's (the default): judged against the interval
                assert lo <= a[f"predicted_{m}"] <= hi
                assert a[f"{m}_inside"] is (lo <= a[f"measured_{m}"] <= hi)
    assert len(doc["ranking"]) == 3 * 2
    assert all(isinstance(r["agrees"], bool) for r in doc["ranking"])


def test_text_tables_and_html(logs: dict[str, Path], tmp_path: Path) -> None:
    page = tmp_path / "cmp.html"
    r = runner.invoke(app, ["compare", str(logs["aitsm"]), str(logs["smc"]), "--baseline",
                            str(logs["smc"]), "--html", str(page)], env={"COLUMNS": "200"})
    assert r.exit_code == 0, r.output
    out = r.stdout
    for text in ("Table 2 across runs", "improvement over smc.parquet", "prediction audit",
                 "ranking by RMSE", "self", "prediction", "plant on aitsm.parquet",
                 f"wrote {page}"):
        assert text in out, text
    html = page.read_text()
    assert "Table 2 across runs" in html and "prediction audit" in html
    assert "aitsm.parquet" in html and html.count("<table") >= 4


def test_bad_inputs_are_one_line(logs: dict[str, Path], tmp_path: Path) -> None:
    a, s = str(logs["aitsm"]), str(logs["smc"])
    _bad(["compare", a, str(tmp_path / "missing.parquet")], "missing.parquet: no such file")
    _bad(["compare", a, "--gains-for", f"{s}={logs['gains']}"], "names a log not given")
    _bad(["compare", a, "--gains-for", f"{a}={logs['bad_gains']}"], "not valid TOML")
    _bad(["compare", a, "--gains-for", f"{a}={tmp_path / 'no.toml'}"], "gains file not found")
    _bad(["compare", a, "--gains-for", a], "expects LOG=G.toml")
    _bad(["compare", a, "--baseline", s], "--baseline")
    _bad(["compare", str(logs["corrupt"])], "no log could be read")
    _bad(["compare", a, "--html", str(tmp_path / "nofolder" / "x.html")], "does not exist")
