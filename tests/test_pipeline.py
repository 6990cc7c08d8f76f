"""The one orchestration: the plant rule, notes for what cannot be done, and the report
rendering an Analysis without computing anything again."""

from __future__ import annotations

from pathlib import Path

import trackan as ta
from trackan.analysis.analyse import analyse, choose_drives
from trackan.analysis.simulate import BENCH_PLANT


def test_plant_rule_given_then_identified_then_nominal(sample_path: Path) -> None:
    run = ta.FieldRun.read_parquet(sample_path)
    given = ta.DriveParams(0.06, 0.9)
    an = analyse(run, plant=given, controllers=())
    assert an.plant_source == "given" and an.plant == {"left": given, "right": given}
    an = analyse(run, controllers=())
    assert an.plant_source == "identified" and an.plant == an.fit.params()
    assert set(an.plant) == set(BENCH_PLANT)
    an = analyse(run, identify=False, controllers=())
    assert an.plant_source == "nominal" and an.plant["left"] == ta.DriveParams.nominal()
    assert choose_drives(None, None)[1] == "nominal"


def test_what_cannot_be_done_is_a_note(mixed_run: ta.FieldRun) -> None:
    refs_only = mixed_run.window(0, 5)  # references, no ω or u
    an = analyse(refs_only, controllers=("pid",), plant=ta.DriveParams.nominal(),
                 replay_options={"disturbance": "none"})
    assert an.fit is None and an.identify_error and "identification not possible" in an.notes[0]
    assert an.result is not None and an.plant_source == "given"
    no_refs = ta.FieldRun.from_frame(refs_only.data.rename(
        columns={"left.omega_ref": "x", "right.omega_ref": "y"}))
    an = analyse(no_refs, identify=False)
    assert an.result is None and any("no per-side reference" in n for n in an.notes)


def test_report_renders_the_analysis_it_is_given(sample_path: Path) -> None:
    from trackan.report.page import build_report

    an = analyse(ta.FieldRun.read_parquet(sample_path), controllers=("pid",))
    html = build_report(an)
    # the report's plain headings (issue 25): the comparison and the identification sections
    compared = "Every controller against the logged run"
    assert compared in html and "Identification: the drive model" in html
    assert "No identification:" not in html
    an.result = None
    an.fit = None
    html = build_report(an)  # nothing recomputed: no comparison, no identification
    assert compared not in html and "No identification: it was not asked for" in html
