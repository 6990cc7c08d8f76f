"""Nothing made up: replayed rows that rest on a plant the log does not determine are marked,
never ``ok`` (`trackan.analysis.analyse.not_from_log_of`), the log's own tracking is measured
without a voltage, and a batch lists such a file as not analysable."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import trackan as ta
from tests.io.test_detect import _bag
from trackan.analysis.analyse import NOMINAL_MARK, UNDETERMINED_MARK, analyse
from trackan.engine.core import LOGGED, U_METRICS

SAMPLES = Path(__file__).resolve().parents[1] / "data_samples"


@pytest.fixture
def no_voltage_bag(tmp_path: Path) -> Path:
    """A ROS 1 bag with a body odometry and a velocity command: ω and ω_ref, no u."""
    return _bag(tmp_path / "turtle.bag", {"odom": "/turtle1/odom", "cmd": "/turtle1/cmd_vel"})


def _flat_run() -> ta.FieldRun:
    """30 s at constant speed and voltage: nothing in it excites the drive's inertia."""
    dt = 0.01
    t = np.arange(3000) * dt
    rng = np.random.default_rng(0)
    d = {}
    for s in ("left", "right"):
        d[f"{s}.omega_ref"] = np.full_like(t, 2.0)
        d[f"{s}.omega"] = 2.0 + 1e-3 * rng.standard_normal(t.size)
        d[f"{s}.u"] = 1.025 * 2.0 + 0.3 + 1e-3 * rng.standard_normal(t.size)
    return ta.FieldRun.from_frame(pd.DataFrame(d, index=pd.Index(t, name="t")), dt=dt)


def _verdicts(an: ta.Analysis) -> dict[tuple[str, str], str]:
    assert an.result is not None
    return {k: str(v) for k, v in an.result.metrics["verdict"].items()}


def test_a_log_without_voltage_replays_on_a_marked_nominal_plant(no_voltage_bag: Path) -> None:
    an = analyse(no_voltage_bag)
    assert an.plant_source == "nominal" and an.mark == NOMINAL_MARK and not an.determined
    assert "nominal TR400 drive" in an.not_from_log[0]
    assert "no left.u signal" in an.not_from_log[0]  # why the log could not be identified
    assert any(line.startswith("load: none") for line in an.not_from_log)
    verdicts = _verdicts(an)
    replayed = {k: v for k, v in verdicts.items() if k[0] != LOGGED}
    assert len(replayed) == 6
    assert all(v == NOMINAL_MARK or v.endswith(f", {NOMINAL_MARK}") for v in replayed.values())
    # the log's own tracking is measured (ω against ω_ref); what rests on u is not known
    met = an.result.metrics.loc[LOGGED]
    assert (met["rmse"] > 0).all() and (met["maxe"] >= met["rmse"]).all()
    assert all(math.isnan(float(met.loc[s, k])) for s in ("left", "right") for k in U_METRICS)
    assert set(met["verdict"]) <= {"ok", "off-track"}


def test_an_identified_log_is_not_marked(sample_path: Path) -> None:
    an = analyse(sample_path, interval_draws=0)
    assert an.plant_source == "identified" and an.determined and an.mark is None
    assert not any("plant" in v for v in _verdicts(an).values())


def test_a_given_plant_is_the_callers_not_an_assumption(no_voltage_bag: Path) -> None:
    an = analyse(no_voltage_bag, plant=ta.DriveParams(m=0.05, n=1.1), identify=False)
    assert an.plant_source == "given" and an.determined and an.mark is None


def test_a_plant_the_identification_did_not_determine_is_marked() -> None:
    """Constant speed and voltage: nothing excites m, the fit does not determine the drives,
    the replays stand on the nominal drive and say so."""
    an = analyse(_flat_run(), interval_draws=0)
    assert an.fit is not None and all(f.verdict != "ok" for f in an.fit.sides.values())
    assert an.mark == UNDETERMINED_MARK
    assert "did not determine the drive of left" in an.not_from_log[0]
    replayed = [v for k, v in _verdicts(an).items() if k[0] != LOGGED]
    assert replayed and all(UNDETERMINED_MARK in v and v != "ok" for v in replayed)


@pytest.mark.slow
def test_a_batch_lists_the_file_as_not_analysable(no_voltage_bag: Path, tmp_path: Path
                                                   ) -> None:
    from trackan.batch.campaign import run_batch

    good = tmp_path / "field.parquet"
    shutil.copy(SAMPLES / "bench_mixed_aitsm.parquet", good)
    seen: list[tuple[str, bool, str]] = []
    res = run_batch([no_voltage_bag, good], tmp_path / "out", workers=1,
                    on_done=lambda p, ok, msg: seen.append((Path(p).name, ok, msg)))
    assert res.ok  # nothing failed ...
    bad = dict(res.not_analysable)  # ... but one file was not analysed as asked
    assert list(bad) == [str(no_voltage_bag.resolve())]
    assert "nominal TR400 drive" in bad[str(no_voltage_bag.resolve())]
    msgs = {name: msg for name, _, msg in seen}
    assert msgs["turtle.bag"].startswith("not analysable (plant: trackan's nominal")
    table = pd.read_parquet(tmp_path / "out" / "results.parquet")
    mine = table[table["file"] == str(no_voltage_bag.resolve())]
    assert not (mine[mine["controller"] != LOGGED]["verdict"] == "ok").any()
    assert (table[table["file"] == str(good.resolve())]["not_from_log"] == "").all()


def test_the_cli_exits_3_and_says_why(no_voltage_bag: Path, tmp_path: Path) -> None:
    """replay, sweep and report write their output, mark the rows, say on stderr what the
    results rest on, and exit 3 (`trackan.cli._common.EXIT_NOT_FROM_LOG`)."""
    import json

    from typer.testing import CliRunner

    from trackan.cli import app
    from trackan.cli._common import EXIT_NOT_FROM_LOG

    r = CliRunner().invoke(app, ["replay", str(no_voltage_bag), "-q"])
    assert r.exit_code == EXIT_NOT_FROM_LOG == 3, r.output
    rows = [ln for ln in r.stdout.splitlines() if ln.startswith(("│ aitsm", "│ smc", "│ pid"))]
    assert len(rows) == 6 and all("nominal plant" in ln and "│ ok " not in ln for ln in rows)
    assert "rest on what the log does not determine" in r.stderr
    r = CliRunner().invoke(app, ["replay", str(no_voltage_bag), "-q", "--json"])
    assert r.exit_code == 3
    doc = json.loads(r.stdout)  # stdout stays one JSON document
    assert "nominal TR400 drive" in doc["not_from_log"][0]
    flat = tmp_path / "flat.parquet"
    _flat_run().to_parquet(flat)
    r = CliRunner().invoke(app, ["sweep", str(flat), "--controller", "pid", "-q",
                                 "--samples", "16", "-o", str(tmp_path / "s.parquet")])
    assert r.exit_code == 3, r.output
    assert (tmp_path / "s.parquet").is_file() and "plant not determined" in r.stderr
    r = CliRunner().invoke(app, ["sweep", str(no_voltage_bag), "--controller", "pid", "-q"])
    assert r.exit_code == 2 and "missing column(s) left.u" in r.stderr  # refused, not made up
    page = tmp_path / "r.html"
    r = CliRunner().invoke(app, ["report", str(no_voltage_bag), "-q", "-o", str(page)])
    assert r.exit_code == 3, r.output
    assert page.is_file() and "nominal" in page.read_text(encoding="utf-8")


def test_an_identified_log_exits_0(sample_path: Path) -> None:
    from typer.testing import CliRunner

    from trackan.cli import app

    r = CliRunner().invoke(app, ["replay", str(sample_path), "-q", "--controllers", "pid"])
    assert r.exit_code == 0, r.output


def test_what_the_import_did_is_said_by_the_commands_that_read_a_log(tmp_path: Path) -> None:
    """Options take effect or say why not, and what the import did to the data (timestamp
    jitter aligned) is on stderr of replay, not only in `trackan import`'s report."""
    from typer.testing import CliRunner

    from trackan.cli import app

    base = ta.FieldRun.read_parquet(SAMPLES / "bench_mixed_aitsm.parquet")
    rng = np.random.default_rng(3)
    t = base.t + rng.uniform(-1e-3, 1e-3, base.t.size)  # ±1 ms about the 10 ms tick
    t[0] = base.t[0]
    jittered = tmp_path / "jitter.parquet"
    ta.FieldRun(base.data.set_axis(pd.Index(t, name="t")), base.meta).to_parquet(jittered)
    r = CliRunner().invoke(app, ["replay", str(jittered), "--controllers", "pid", "-q",
                                 "--preset", "ros-diff-drive"])
    assert r.exit_code == 0, r.output
    assert "trackan: warning: time jitters about its 10 ms tick" in r.stderr
    assert "preset 'ros-diff-drive' not used: the file is a trackan run" in r.stderr
