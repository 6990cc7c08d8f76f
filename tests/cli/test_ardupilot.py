"""An ArduPilot rover from the command line: ``replay`` with the log's own wheel-rate gains and
the self-check, ``sweep --controller ardupilot-wrc`` with ArduPilot's names, and
``--emit-params ardupilot|ros2`` round trips (the ``.param`` written into a rover log's
parameters replays to the same metrics; the YAML parses with PyYAML to the same values)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from trackan.analysis.files import read_gains
from trackan.analysis.simulate import simulate_field_run
from trackan.cli import app
from trackan.control.ardupilot_log import wheel_pid_of
from trackan.control.ardupilot_wrc import ArduPilotWRCGains, gains_from_params, to_params
from trackan.control.emit import read_param_file
from trackan.io.write import RoverOutputs, write_run
from trackan.run import FieldRun

runner = CliRunner()
#: Exit code of the commands on `flown`: 6 s driven at the battery's limit, the drive fit is
#: 'saturated' on both sides, so the replays and sweeps stand on the nominal drive — marked,
#: exit 3 (`trackan.cli._common.EXIT_NOT_FROM_LOG`); the self-check is the log's own
FLOWN_EXIT = 3
FLOWN = ArduPilotWRCGains(WRC_RATE_FF=4.0, WRC_RATE_P=2.0, WRC_RATE_I=20.0, WRC_RATE_IMAX=50.0,
                          WRC_RATE_D=0.0, WRC_RATE_MAX=12.0, battery_v=14.75)


def _ok(args: list[str], code: int = 0) -> str:
    r = runner.invoke(app, args)
    assert r.exit_code == code, r.output
    if code == 3:  # done, on a plant the log does not determine: said on stderr
        assert "rest on what the log does not determine" in r.stderr
    return r.stdout


@pytest.fixture(scope="module")
def flown() -> FieldRun:
    return simulate_field_run("L", "sandy-loam", "ardupilot-wrc", gains=FLOWN, seed=10,
                              u_max=14.75, duration=6.0)


def _rover_log(run: FieldRun, path: Path, params: dict[str, float]) -> Path:
    g, _ = gains_from_params(params, 0, 14.75)
    return write_run(run, path, path.suffix[1:], preset="ardupilot-rover",
                     rover=RoverOutputs(battery_v=14.75, extra_params=tuple(params.items()),
                                        wheel_pid=wheel_pid_of(run, g)))


@pytest.mark.parametrize("fmt", ["bin", "tlog"])
def test_replay_uses_the_logged_gains_and_checks_itself(fmt: str, flown: FieldRun,
                                                        tmp_path: Path) -> None:
    log = _rover_log(flown, tmp_path / f"rover.{fmt}", to_params(FLOWN))
    out = _ok(["replay", str(log), "--preset", "ardupilot-rover", "--controllers",
               "ardupilot-wrc", "--u-max", "14.75"], code=FLOWN_EXIT)
    assert "the log's own gains (instance 0, WRC_*): WRC_RATE_FF = 4, WRC_RATE_P = 2" in out
    assert "100 % throttle = 14.75 V, the log's median battery voltage" in out
    checks = [ln for ln in out.splitlines() if ln.startswith("self-check")]
    assert len(checks) == (1 if fmt == "bin" else 2)
    doc = json.loads(_ok(["replay", str(log), "--preset", "ardupilot-rover", "--controllers",
                          "ardupilot-wrc", "--u-max", "14.75", "--json"], code=FLOWN_EXIT))
    assert any(n.startswith("self-check left") for n in doc["notes"])


def test_sweep_emits_a_param_file_that_replays_to_the_same_metrics(flown: FieldRun,
                                                                   tmp_path: Path) -> None:
    log = _rover_log(flown, tmp_path / "rover.bin", to_params(FLOWN))
    best_param, best_toml = tmp_path / "best.param", tmp_path / "best.toml"
    out = _ok(["sweep", str(log), "--preset", "ardupilot-rover", "--controller",
               "ardupilot-wrc", "--grid", "WRC_RATE_P=0.5:8:4", "--grid",
               "WRC_RATE_I=0:40:3", "--grid", "battery_v=14.75", "--u-max", "14.75",
               "--emit-params", "ardupilot", str(best_param), "--emit-gains", str(best_toml)],
              code=FLOWN_EXIT)
    assert f"wrote {best_param} (ardupilot)" in out
    text = best_param.read_text(encoding="utf-8")
    assert "100 % throttle = battery 14.75 V" in text and "WRC_RATE_MAX 12 rad/s" in text
    params = read_param_file(best_param)
    best = read_gains(best_toml)["ardupilot-wrc"]
    assert params["WRC_RATE_P"] == params["WRC2_RATE_P"] == best.WRC_RATE_P
    assert gains_from_params(params, 1, 14.75)[0] == best
    # the .param written into the rover's parameters: replayed with the log's gains, the same
    # metrics as the chosen set given as a gains file
    log2 = _rover_log(flown, tmp_path / "tuned.bin", params)
    args = ["--preset", "ardupilot-rover", "--controllers", "ardupilot-wrc", "--u-max", "14.75",
            "--json"]
    a = json.loads(_ok(["replay", str(log2), *args], code=FLOWN_EXIT))["metrics"]
    b = json.loads(_ok(["replay", str(log), *args, "--gains", str(best_toml)],
                       code=FLOWN_EXIT))["metrics"]
    ma = {(r["controller"], r["side"]): r["rmse"] for r in a}
    mb = {(r["controller"], r["side"]): r["rmse"] for r in b}
    for side in ("left", "right"):
        assert ma[("ardupilot-wrc", side)] == pytest.approx(mb[("ardupilot-wrc", side)],
                                                            rel=1e-12)


def test_ros2_yaml_from_sweep_and_replay(flown: FieldRun, tmp_path: Path) -> None:
    run = tmp_path / "run.parquet"
    flown.to_parquet(run)
    y1, t1 = tmp_path / "pid.yaml", tmp_path / "pid.toml"
    _ok(["sweep", str(run), "--controller", "pid", "--grid", "kp=1:4:3", "--emit-params", "ros2",
         str(y1), "--node-name", "wheel_controller", "--emit-gains", str(t1)], code=FLOWN_EXIT)
    doc = yaml.safe_load(y1.read_text(encoding="utf-8"))
    assert doc["wheel_controller"]["ros__parameters"]["pid"] == read_gains(t1)["pid"].to_dict()
    g = tmp_path / "g.toml"
    g.write_text("[ardupilot-wrc]\nWRC_RATE_P = 1e-05\nWRC_RATE_I = 3.5\n[smc]\n"
                 'variant = "model"\n', encoding="utf-8")
    y2 = tmp_path / "both.yaml"
    _ok(["replay", str(run), "--controllers", "smc,ardupilot-wrc", "--gains", str(g),
         "--emit-params", "ros2", str(y2)], code=FLOWN_EXIT)
    params = yaml.safe_load(y2.read_text(encoding="utf-8"))["trackan_controller"][
        "ros__parameters"]
    want = read_gains(g)
    assert params["ardupilot_wrc"] == want["ardupilot-wrc"].to_dict()
    assert params["ardupilot_wrc"]["WRC_RATE_P"] == 1e-05  # a float, not the string '1e-05'
    assert params["smc"] == want["smc"].to_dict()


def test_emit_params_errors(flown: FieldRun, tmp_path: Path) -> None:
    run = tmp_path / "run.parquet"
    flown.to_parquet(run)
    r = runner.invoke(app, ["replay", str(run), "--controllers", "pid", "--emit-params",
                            "ardupilot", str(tmp_path / "x.param")])
    assert r.exit_code == 2 and "needs the ardupilot-wrc controller" in r.stderr
    r = runner.invoke(app, ["replay", str(run), "--controllers", "pid", "--emit-params",
                            "px4", str(tmp_path / "x.param")])
    assert r.exit_code == 2 and "choose from ardupilot, ros2" in r.stderr
    r = runner.invoke(app, ["replay", str(run), "--controllers", "pid", "--emit-params",
                            "ros2", str(tmp_path / "x.yaml"), "--node-name", "9bad"])
    assert r.exit_code == 2 and "--node-name" in r.stderr
