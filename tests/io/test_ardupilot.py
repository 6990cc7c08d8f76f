"""The ardupilot-rover preset: servo channels and PWM ranges from the log's own parameters,
PWM → throttle → volts, wheel distances → ω, skid-steer references, GPS → local x, y."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import trackan as ta
from trackan.analysis.simulate import simulate_field_run
from trackan.io import log_info, open_run
from trackan.io.mapping import parse_source
from trackan.io.write import RoverOutputs, write_run

LOGS = Path(__file__).resolve().parents[3] / "shared" / "logs" / "ardupilot"
SIDES = ("left", "right")


@pytest.fixture(scope="module")
def field_run() -> ta.FieldRun:
    return simulate_field_run("U", "dry-sand", duration=6.0, seed=4)


def _smooth121(a: np.ndarray) -> np.ndarray:
    """What the central difference of a trapezoid-integrated signal gives back."""
    out = a.copy()
    out[1:-1] = (a[:-2] + 2 * a[1:-1] + a[2:]) / 4
    return out


def _throttle(pwm: np.ndarray, lo: float, mid: float, hi: float) -> np.ndarray:
    """ArduPilot's normalisation about trim, written independently of trackan's."""
    return np.array([(p - mid) / (hi - mid) if p >= mid else (p - mid) / (mid - lo)
                     for p in pwm])


@pytest.mark.parametrize("fmt", ["tlog", "bin"])
@pytest.mark.parametrize("outputs", [RoverOutputs(),
                                     RoverOutputs(left=4, right=2, pwm=(1100, 1520, 1900),
                                                  reversed_right=True, battery_v=14.8)],
                         ids=["ch1-3", "ch4-2-reversed"])
def test_rover_round_trip(field_run: ta.FieldRun, tmp_path: Path, fmt: str,
                          outputs: RoverOutputs) -> None:
    p = write_run(field_run, tmp_path / f"rover.{fmt}", fmt, preset="ardupilot-rover",
                  rover=outputs)
    back = open_run(p, preset="ardupilot-rover")
    a, b = field_run.data, back.data
    n = len(b)
    assert len(a) - n < 10  # the clock ends at the last GPS fix (10 Hz)
    rep = back.meta.import_report
    lo, mid, hi = outputs.pwm
    vbat = outputs.battery_v or max(12.0, np.ceil(max(np.abs(a["left.u"]).max(),
                                                      np.abs(a["right.u"]).max())))
    u_tol = vbat * max(1 / (hi - mid), 1 / (mid - lo)) / 2 + 1e-9  # half a PWM step
    w_tol = 1e-9 if fmt == "tlog" else 2e-3  # DataFlash distances are float32
    for s in SIDES:
        np.testing.assert_allclose(b[f"{s}.omega"].to_numpy()[1:-1],
                                   _smooth121(a[f"{s}.omega"].to_numpy())[1:n - 1],
                                   atol=w_tol, err_msg=f"{fmt} {s}.omega")
        np.testing.assert_allclose(b[f"{s}.omega_ref"], a[f"{s}.omega_ref"][:n], atol=1e-5)
        np.testing.assert_allclose(b[f"{s}.u"], a[f"{s}.u"][:n], atol=u_tol,
                                   err_msg=f"{fmt} {s}.u")
    assert any(f"servo output {outputs.left} (SERVO{outputs.left}_FUNCTION = 73" in d
               for d in rep.derived)
    assert any(f"servo output {outputs.right} (SERVO{outputs.right}_FUNCTION = 74" in d
               for d in rep.derived)
    # GPS and the slow body signals are logged at 10 Hz: compare at those instants; GPS x, y
    # are east/north of the first fix
    for c, tol in (("x", 0.02), ("y", 0.02), ("v", 1e-5), ("yaw_rate", 1e-5)):
        orig = a[c].to_numpy()[:n:10]
        if c in ("x", "y"):
            orig = orig - orig[0]
        np.testing.assert_allclose(b[c].to_numpy()[::10], orig, atol=tol, err_msg=f"{fmt} {c}")
    if fmt == "bin":
        for s in SIDES:
            np.testing.assert_allclose(b[f"{s}.current"], a[f"{s}.current"][:n], atol=1e-4)
    assert not rep.gaps


def test_rover_bin_read_by_pymavlink(field_run: ta.FieldRun, tmp_path: Path) -> None:
    """An independent reader (pymavlink's DFReader) sees the parameters and PWM we wrote, and
    the throttle formula applied to its values gives trackan's voltages."""
    from pymavlink import DFReader

    out = RoverOutputs(left=2, right=5, pwm=(1000, 1480, 2000), battery_v=24.0)
    p = write_run(field_run, tmp_path / "r.bin", "bin", preset="ardupilot-rover", rover=out)
    df = DFReader.DFReader_binary(str(p))
    params: dict[str, float] = {}
    pwm_l: list[float] = []
    while (m := df.recv_match(type=["PARM", "RCOU"])) is not None:
        if m.get_type() == "PARM":
            params[m.Name] = m.Value
        else:
            pwm_l.append(m.C2)
    assert params["SERVO2_FUNCTION"] == 73 and params["SERVO5_FUNCTION"] == 74
    run = open_run(p, preset="ardupilot-rover")
    expect = _throttle(np.array(pwm_l), 1000, 1480, 2000) * 24.0
    np.testing.assert_allclose(run.data["left.u"], expect[:len(run.data)], atol=1e-9)


def test_ackermann_rover_logs_say_what_is_missing() -> None:
    """The real SITL rover is Ackermann (GroundSteering + Throttle, no wheel encoders): the
    preset finds the references and GPS, and says why the drive signals are absent."""
    if not LOGS.is_dir():
        pytest.skip(f"{LOGS} not present (the shared third-party logs)")
    binf = LOGS / "solar_vehicle_sitl_rover_00000001.BIN"
    run = open_run(binf, preset="ardupilot-rover")
    rep = run.meta.import_report
    assert {"left.omega", "right.omega", "left.u", "right.u"} <= set(rep.missing)
    assert {"left.omega_ref", "right.omega_ref", "x", "y", "v"} <= set(run.data.columns)
    text = " ".join(rep.warnings)
    assert "SERVOn_FUNCTION = 73 (ThrottleLeft)" in text
    assert "SERVO1_FUNCTION = 26 (GroundSteering)" in text
    # GPS-derived x, y against an independent reading: pymavlink's GPS records and the
    # haversine distance from the first 3D fix (trackan uses an equirectangular projection)
    from pymavlink import DFReader

    df = DFReader.DFReader_binary(str(binf))
    lat, lon = [], []
    while (m := df.recv_match(type="GPS")) is not None:
        if m.Status >= 3:
            lat.append(m.Lat)
            lon.append(m.Lng)
    la, lo = np.radians(lat), np.radians(lon)
    hav = (np.sin((la - la[0]) / 2) ** 2
           + np.cos(la[0]) * np.cos(la) * np.sin((lo - lo[0]) / 2) ** 2)
    far = float((2 * 6378137.0 * np.arcsin(np.sqrt(hav))).max())
    assert far > 10.0  # the SITL rover does drive away from home
    assert float(np.hypot(run.data["x"], run.data["y"]).max()) == pytest.approx(far, abs=0.05)
    info = log_info(LOGS / "solar_vehicle_sitl_rover_mav.tlog")["presets"]["ardupilot-rover"]
    assert "left.omega" in info["missing"] and info["warnings"]


def test_row_filters_in_the_grammar() -> None:
    sp = parse_source("PID_TUNING:desired[axis=7]")
    assert sp.where == ("axis", "==", 7.0) and sp.index is None and sp.name is None
    assert parse_source("GPS:Lat[Status>=3]").where == ("Status", ">=", 3.0)
    assert str(parse_source("ESC:Curr[Instance!=1]")) == "ESC:Curr[Instance!=1]"
    with pytest.raises(ta.ConfigError, match="row filter"):
        parse_source("GPS:Lat[Status>=three]")


def test_row_filter_on_a_ros_source_is_refused(field_run: ta.FieldRun, tmp_path: Path) -> None:
    m = tmp_path / "m.toml"
    m.write_text('[signals]\n"left.omega" = { source = "/joint_states:velocity[axis=1]" }\n')
    p = write_run(field_run, tmp_path / "r.mcap", "mcap")
    with pytest.raises(ta.ConfigError, match="row filters"):
        open_run(p, signal_map=m)
