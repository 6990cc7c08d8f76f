"""ardupilot-wrc from a rover log: gains and battery voltage from the log's parameters, and
the self-check of the logged wheel-rate PID terms, round-tripped through trackan's
ardupilot-rover writers (tlog PID_TUNING axes 7/8, DataFlash PIDW)."""

from __future__ import annotations

from pathlib import Path

import pytest

from trackan.analysis.firmware import read_log_wrc
from trackan.analysis.simulate import simulate_field_run
from trackan.control.ardupilot_log import self_check, wheel_pid_of
from trackan.control.ardupilot_wrc import ArduPilotWRCGains, to_params
from trackan.io.ardupilot_log import logged_terms
from trackan.io.write import RoverOutputs, write_run
from trackan.run import FieldRun

#: values exact in float32 (PARAM_VALUE and PARM carry float32), so the round trip is exact
G = ArduPilotWRCGains(WRC_RATE_FF=4.0, WRC_RATE_P=8.0, WRC_RATE_I=60.0, WRC_RATE_IMAX=50.0,
                      WRC_RATE_D=0.03125, WRC_RATE_FLTT=0.0, WRC_RATE_FLTE=25.0,
                      WRC_RATE_FLTD=10.0, WRC_RATE_MAX=20.0, battery_v=24.0)


@pytest.fixture(scope="module")
def rover_run() -> FieldRun:
    return simulate_field_run("L", "sandy-loam", "ardupilot-wrc", gains=G, seed=3,
                              duration=8.0)


@pytest.mark.parametrize("fmt", ["tlog", "bin"])
def test_logged_gains_and_the_self_check(fmt: str, rover_run: FieldRun, tmp_path: Path) -> None:
    terms = wheel_pid_of(rover_run, G)
    path = write_run(rover_run, tmp_path / f"rover.{fmt}", fmt, preset="ardupilot-rover",
                     rover=RoverOutputs(battery_v=24.0, extra_params=tuple(to_params(G).items()),
                                        wheel_pid=terms))
    info = read_log_wrc(path)
    assert info is not None and info.found
    assert info.battery_v == 24.0
    assert info.gains["left"] == G and info.gains["right"] == G
    logged = logged_terms(path)
    assert set(logged) == ({"left", "right"} if fmt == "tlog" else {"left"})
    for side, lt in logged.items():
        sc = self_check(lt, info.gains[side], side)
        assert sc.n == len(rover_run.data)
        assert sc.dt == pytest.approx(rover_run.dt, rel=1e-9)
        # float32 on the way back: the terms are tens of percent
        assert sc.scale > 10 and sc.largest < 1e-3, sc
        # wrong gains are caught
        wrong = self_check(lt, ArduPilotWRCGains(**{**G.to_dict(), "WRC_RATE_P": 9.0}), side)
        assert wrong.p > 1e-2


def test_a_log_without_wrc_parameters_says_so(rover_run: FieldRun, tmp_path: Path) -> None:
    path = write_run(rover_run, tmp_path / "plain.tlog", "tlog", preset="ardupilot-rover")
    info = read_log_wrc(path)
    assert info is not None and not info.found
    assert info.gains["left"] == ArduPilotWRCGains(battery_v=info.battery_v or 24.0)
    assert any("defaults used" in n for n in info.notes)
    # the plain writer's PID_TUNING has zero terms: the self-check with the defaults fails
    sc = self_check(logged_terms(path)["left"], info.gains["left"])
    assert sc.largest > 1.0


def test_the_report_shows_the_self_check(rover_run: FieldRun, tmp_path: Path) -> None:
    """Issue 15 item 3: the report of a rover log with the wheel-rate terms shows the
    comparison and its largest difference."""
    import re

    from trackan.batch.reports import build_report

    path = write_run(rover_run, tmp_path / "rover.tlog", "tlog", preset="ardupilot-rover",
                     rover=RoverOutputs(battery_v=24.0, extra_params=tuple(to_params(G).items()),
                                        wheel_pid=wheel_pid_of(rover_run, G)))
    html = build_report(path, tmp_path / "r.html", preset="ardupilot-rover",
                        controllers=("ardupilot-wrc",), identify=False)
    text = html if isinstance(html, str) else (tmp_path / "r.html").read_text(encoding="utf-8")
    assert "self-check against the log" in text
    m = re.search(r"the largest difference is ([0-9.e+-]+) %", text)
    assert m is not None and float(m.group(1)) < 1e-3
