"""A drive's ω or u resampled from a source too slow to show its dynamics: the fit's m (and,
in the coupled fit, m_eff) is not determined, with the reason, never ok; the same data from a
fast enough source fit as before (`trackan.identify._rates`)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import trackan as ta
from tests.identify.test_coupled import _run as _coupled_run
from tests.identify.test_drive import TRUE, _bench
from trackan.analysis.simulate import simulate_field_run
from trackan.errors import IdentificationError
from trackan.identify import identify_coupled, identify_drive
from trackan.identify._rates import SLOW_SOURCE_SHARE
from trackan.io import open_run
from trackan.io.write import write_run


def _resampled(run: ta.FieldRun, every: int, signals: tuple[str, ...] = ("left.omega",)
               ) -> ta.FieldRun:
    """``run`` with ``signals`` as the alignment makes them from a source at 1/every of the
    control rate (interpolated between its samples), and the source interval recorded."""
    t = run.t
    data = run.data.copy()
    for sig in signals:
        data[sig] = np.interp(t, t[::every], run.data[sig].to_numpy()[::every])
    rep = dataclasses.replace(run.meta.import_report, source_intervals=tuple(
        (c, run.dt * (every if c in signals else 1)) for c in run.data.columns))
    return ta.FieldRun(data, dataclasses.replace(run.meta, import_report=rep))


@pytest.fixture(scope="module")
def bench() -> ta.FieldRun:
    return _bench(1, 30.0)


def test_omega_from_a_10_hz_source_does_not_determine_m(bench: ta.FieldRun) -> None:
    tau = TRUE.m / TRUE.n  # 75 ms: a 100 ms source interval is more than half of it
    assert SLOW_SOURCE_SHARE * tau < 0.1
    fit = identify_drive(_resampled(bench, 10), side="left", hint=False)["left"]
    assert fit.m is None and "m" in fit.unknown
    assert fit.verdict == "slow-source"
    note = next(n for n in fit.notes if n.startswith("m not determined"))
    assert "left.omega comes from a source at 10 Hz (median interval 100 ms)" in note
    assert "time constant m/n ≈" in note and " ms " in note
    assert fit.n == pytest.approx(TRUE.n, rel=0.02)  # the steady state stands
    assert fit.to_dict()["m"] is None and fit.to_dict()["m_ci"] is None
    with pytest.raises(IdentificationError, match="slow-source"):
        fit.params()
    # a slow voltage counts the same, and the pooled fit inherits it
    both = identify_drive(_resampled(bench, 10, ("right.u",)), hint=False, pooled=True)
    assert both["left"].verdict == "ok" and both["right"].m is None
    assert both["right"].verdict != "ok"  # not-excited here: the reason is still said
    assert any("right.u comes from a source at 10 Hz" in n for n in both["right"].notes)
    assert both.pooled is not None and both.pooled.m is None
    assert set(both.params()) == {"left"}


def test_the_same_data_from_a_fast_enough_source_still_fit(bench: ta.FieldRun) -> None:
    fit = identify_drive(_resampled(bench, 2), side="left", hint=False)["left"]  # 50 Hz
    assert fit.verdict == "ok" and fit.m == pytest.approx(TRUE.m, rel=0.05)
    plain = identify_drive(bench, side="left", hint=False)["left"]  # no record: not judged
    assert plain.verdict == "ok" and not any("m not determined" in n for n in plain.notes)


def test_a_slow_source_through_the_importer(tmp_path: Path) -> None:
    """ω made from a 2 Hz odometry by a signal map: the import warns, the fit does not give
    m."""
    run0 = simulate_field_run("U", "dry-sand", duration=12.0, seed=2)
    p = write_run(run0, tmp_path / "slow.mcap", "mcap", odom_every=50)
    m = tmp_path / "map.toml"
    m.write_text('[signals]\n'
                 '"left.omega" = { source = "/odom:twist.twist.linear.x", derive = "skid_left",'
                 ' with = "/odom:twist.twist.angular.z" }\n'
                 '"left.u" = "/motor_voltage:data[0]"\n')
    run = open_run(p, signal_map=m)
    assert run.meta.import_report.source_interval("left.omega") == pytest.approx(0.5)
    assert any(w.startswith("left.omega from /odom at 2 Hz") for w in
               run.meta.import_report.warnings)
    fit = identify_drive(run, side="left", hint=False)["left"]
    assert fit.m is None and fit.verdict != "ok"
    assert any("left.omega comes from a source at 2 Hz" in n for n in fit.notes)


def test_the_coupled_fit_does_not_determine_m_from_a_slow_source() -> None:
    run = _coupled_run("aitsm")
    fast = identify_coupled(run)
    assert fast.status["left.m_eff"] == "ok"
    fit = identify_coupled(_resampled(run, 10, ("left.omega",)))
    assert fit.status["left.m"] == fit.status["left.m_eff"] == "not determined"
    assert fit.value("left.m_eff") is None
    assert fit.verdict != "ok"
    assert any(n.startswith("left: m not determined: left.omega comes from a source at 10 Hz")
               for n in fit.notes)
    assert not any(n.startswith("right: m not determined") for n in fit.notes)  # fast there
