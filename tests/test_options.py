"""The analysis' choices: `ReplayOptions` (typed, defaults in one place) and the plant chosen
once (`trackan.analysis.plant_choice.choose_plant`)."""

from __future__ import annotations

import pytest

import trackan as ta
from trackan.analysis.options import ReplayOptions
from trackan.analysis.plant_choice import choose_drives, choose_plant
from trackan.analysis.simulate import drive_bench_run
from trackan.errors import ConfigError
from trackan.model.drive import DriveParams


def test_replay_options_are_typed_with_one_set_of_defaults() -> None:
    assert ReplayOptions.of(None) == ReplayOptions()
    o = ReplayOptions.of({"u_max": 12.0, "disturbance": "none", "window": None})
    assert o.u_max == 12.0 and o.load == "none" and not o.load_from_log
    assert ReplayOptions().load_from_log and ReplayOptions().log_clock_both_sides
    assert not ReplayOptions(rate_hz=1000.0).log_clock_both_sides
    kw = ReplayOptions(u_max=12.0).replay_kwargs()
    assert kw["u_max"] == 12.0 and kw["disturbance"] == "reconstructed" and kw["sides"] == "both"
    fixed = ReplayOptions(u_max=12.0).replay_kwargs(plant_fixed=True)
    assert "disturbance" not in fixed and "rate_hz" not in fixed and "sides" not in fixed
    with pytest.raises(ConfigError, match="unknown option"):
        ReplayOptions.of({"u_maks": 12.0})
    with pytest.raises(ConfigError, match="the load must be"):
        ReplayOptions.of({"disturbance": "smoothed"})


def test_the_plant_is_chosen_once_with_its_reasons() -> None:
    """A log without the body's signals: not the coupled plant (said why), the one-track
    fallback with its fast dynamics; a given plant is used as it is; one-track on request."""
    run = drive_bench_run(duration=20.0, seed=4)
    fit = ta.identify_drive(run)
    ch = choose_plant(run, fit, ReplayOptions())
    assert ch.model == "one-track" and ch.fast is not None and ch.coupled is None
    assert any("one-track plant: the log has no v" in n for n in ch.notes), ch.notes
    assert ch.design == ch.drives and ch.exact
    given = choose_plant(run, fit, ReplayOptions(), given=DriveParams(0.05, 1.0))
    assert given.source == "given" and not given.exact and not given.notes
    plain = choose_plant(run, fit, ReplayOptions(), plant_model="one-track")
    assert plain.fast is None and plain.drives == choose_drives(None, fit)[0]
    mine = choose_plant(run, fit, ReplayOptions(load="none"))
    assert mine.fast is None  # a load of the caller's: nothing to fall back from


def test_the_page_renders_an_analysis_only() -> None:
    from trackan.report.page import build_report

    run = drive_bench_run(duration=5.0, seed=1)
    with pytest.raises(ConfigError, match="renders an Analysis"):
        build_report(run)
