"""Each signal's source rate in the import report: recorded as a structured field (the median
interval of its source's samples), kept through a Parquet run, and said in a warning when the
source is much slower than the control clock it was resampled onto."""

from __future__ import annotations

from pathlib import Path

import pytest

import trackan as ta
from trackan.io import open_run
from trackan.io._report import SLOW_PERIODS
from trackan.io.write import write_run


def test_a_slow_source_is_recorded_and_said(field_run: ta.FieldRun, tmp_path: Path) -> None:
    p = write_run(field_run, tmp_path / "slow.mcap", "mcap", odom_every=50)  # /odom at 2 Hz
    run = open_run(p)
    rep = run.meta.import_report
    assert rep.source_interval("v") == pytest.approx(0.5)
    assert rep.source_interval("yaw_rate") == pytest.approx(0.5)
    assert rep.source_interval("left.omega") == pytest.approx(0.01)
    assert {k for k, _ in rep.source_intervals} == set(run.data.columns)
    slow = [w for w in rep.warnings if "resampled to 100 Hz" in w]
    assert any(w.startswith("v from /odom at 2 Hz (median interval 500 ms), resampled to "
                            "100 Hz") for w in slow)
    assert not any(w.startswith("left.omega") for w in slow)  # at the control rate
    # the field survives the Parquet round trip
    back = open_run(run.to_parquet(tmp_path / "slow.parquet"))
    assert back.meta.import_report.source_intervals == rep.source_intervals


def test_a_source_a_little_slower_than_the_clock_is_not_warned(field_run: ta.FieldRun,
                                                                tmp_path: Path) -> None:
    p = write_run(field_run, tmp_path / "ok.mcap", "mcap", odom_every=int(SLOW_PERIODS))
    rep = open_run(p).meta.import_report
    assert rep.source_interval("v") == pytest.approx(SLOW_PERIODS * 0.01)
    assert not any("resampled to" in w for w in rep.warnings)


def test_malformed_source_intervals_in_a_run_file_are_refused() -> None:
    meta = ta.RunMeta(import_report=ta.ImportReport(source_intervals=(("v", 0.5),)))
    assert ta.RunMeta.from_json(meta.to_json()) == meta
    for bad in ('[["v", -1.0]]', '[["v", "x"]]', '[[1, 0.5]]', '{"v": 0.5}'):
        text = meta.to_json().replace('[["v", 0.5]]', bad)
        with pytest.raises(ValueError, match="source_intervals"):
            ta.RunMeta.from_json(text)
