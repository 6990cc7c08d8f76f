"""Predicted stability through the registry, as a table and against the replays."""

from __future__ import annotations

import trackan as ta


def test_table_form() -> None:
    df = ta.predict_stability_table([ta.PIDGains(), ta.PIDGains(kd=0.0)])
    assert list(df["stable"]) == [False, True]


def test_replay_cross_checks_prediction(mixed_run: ta.FieldRun) -> None:
    from tests.conftest import paper_load

    res = ta.replay(mixed_run, disturbance=paper_load(mixed_run), noise=0.005, sides="left")
    st = res.stability
    assert st.loc[("aitsm", "left"), "predicted"] == "unstable"
    assert st.loc[("pid", "left"), "predicted"] == "unstable"
    assert st.loc[("smc", "left"), "predicted"] == "stable"
    assert st["agrees"].all()
