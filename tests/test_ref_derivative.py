"""The reference's derivative as the robot took it: a controller fed one reference at a time
(a path follower) differences it backward, and its replay matches its log only with that rule
(`trackan.predict.logged.find_logged` tries each, `trackan.engine.core.REF_DERIVATIVES`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import trackan as ta
from trackan.analysis.analyse import analyse
from trackan.engine.core import _refs

SAMPLES = Path(__file__).resolve().parents[1] / "data_samples"
#: the logged controller's gains as data_samples/README.md documents them
DOCUMENTED = {"aitsm": {"k1": 0.5, "k2": 2.0, "lambda0": 5.0, "eta2": 10.0}}


def test_the_rules_against_their_closed_forms() -> None:
    dt = 0.01
    t = np.arange(50) * dt
    run = ta.FieldRun.from_frame(pd.DataFrame({"left.omega_ref": t * t},
                                              index=pd.Index(t, name="t")), dt=dt)
    _, central = _refs(run, "left", t, dt, None, "central")
    _, backward = _refs(run, "left", t, dt, None, "backward")
    np.testing.assert_allclose(central[1:-1], 2 * t[1:-1], atol=1e-9)  # exact on a parabola
    np.testing.assert_allclose(backward[1:], 2 * t[1:] - dt, atol=1e-9)  # half a period late
    assert backward[0] == 0.0
    with pytest.raises(ta.ReplayError, match="ref_derivative"):
        ta.replay(run, ["pid"], sides="left", disturbance="none", ref_derivative="forward")


@pytest.mark.parametrize("name", ["field_L_sandy_loam_aitsm.parquet",
                                  "field_U_dry_sand_aitsm.parquet"])
def test_a_field_sample_replays_its_own_controller_with_its_documented_gains(name: str) -> None:
    """The field samples' AITSM ran behind pure pursuit, which hands it one reference at a
    time: found as the logged controller under the backward rule, and its replay is its log."""
    an = analyse(SAMPLES / name, controllers=("aitsm",), gains=DOCUMENTED, interval_draws=0)
    assert an.logged_controller == "aitsm" and an.ref_derivative == "backward"
    assert any("backward difference" in n for n in an.notes)
    met = an.result.metrics
    for side in ("left", "right"):
        for k in ("rmse", "maxe", "tv_rate"):
            assert met.loc[("aitsm", side), k] == pytest.approx(met.loc[("logged", side), k],
                                                                rel=0.03)


def test_a_bench_run_keeps_the_central_rule(sample_path: Path) -> None:
    """The drive bench's AITSM had its whole reference ahead (the central rule)."""
    an = analyse(sample_path, controllers=("aitsm",), gains=DOCUMENTED, interval_draws=0)
    assert an.ref_derivative == "central"
