"""identify_coupled against the simulator's truth (`simulate_field_run`).

Truth in the plant's volts: drives = the ``plant`` argument; M = load_gain·mass, I =
load_gain·yaw_inertia; T_max = load_gain·max_thrust(W/2, b, L, soil), κ = L/K (the plant's
rational shape approximates Janosi's within 2.5 %); m_eff = m + M·r_s/2.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from trackan.analysis.simulate import SensorModel, SoilPatches, simulate_field_run, wave_reference
from trackan.errors import IdentificationError
from trackan.identify import CoupledFit, identify_coupled, identify_drive
from trackan.model.drive import DriveParams
from trackan.model.terrain import max_thrust, soil, tractive_effort
from trackan.model.vehicle import VehicleParams

VP = VehicleParams()
G = VP.load_gain
M_TRUE = G * VP.mass
I_TRUE = G * VP.yaw_inertia
RS = VP.sprocket_radius
PLANT = {"left": DriveParams(0.050, 0.95), "right": DriveParams(0.047, 1.00)}
PID = {"kp": 2.0, "ki": 20.0, "kd": 0.01}
REF = wave_reference(20.0)


def _run(controller: str, *, plant: object = None, seed: int = 1, ref: object = None,
         **kw: object) -> object:
    gains = PID if controller == "pid" else None
    return simulate_field_run(controller=controller, gains=gains, seed=seed,
                              plant=PLANT if plant is None else plant,
                              reference=REF if ref is None else ref, **kw)


def _m_eff(side: str, plant: dict[str, DriveParams] = PLANT) -> float:
    return plant[side].m + M_TRUE * RS / 2


@pytest.fixture(scope="module")
def fits() -> dict[str, CoupledFit]:
    return {c: identify_coupled(_run(c)) for c in ("aitsm", "smc", "pid")}


def _check_truth(fit: CoupledFit, plant: dict[str, DriveParams] = PLANT) -> None:
    """m, n within 5 % of the truth or not determined — never ok and wrong; m_eff likewise."""
    for side in ("left", "right"):
        for nm, true in ((f"{side}.m", plant[side].m), (f"{side}.n", plant[side].n),
                         (f"{side}.m_eff", _m_eff(side, plant))):
            if fit.status[nm] == "ok":
                assert fit.estimate[nm] == pytest.approx(true, rel=0.05), nm


@pytest.mark.parametrize("controller", ["aitsm", "smc", "pid"])
def test_drive_within_5_percent_or_not_determined(fits: dict[str, CoupledFit],
                                                  controller: str) -> None:
    fit = fits[controller]
    _check_truth(fit)
    # n and m_eff are what every one of these logs determines
    for side in ("left", "right"):
        assert fit.status[f"{side}.n"] == "ok"
        assert fit.status[f"{side}.m_eff"] == "ok"
    if fit.status["left.m"] != "ok":
        assert fit.verdict == "not-excited"
        assert any("m_eff = m + M·r_s/2" in n for n in fit.notes)


def test_logs_of_three_controllers_agree(fits: dict[str, CoupledFit]) -> None:
    """The same robot gives overlapping intervals whichever controller made the log."""
    for nm in ("left.n", "right.n", "left.m_eff", "right.m_eff", "left.m", "right.m"):
        lo = max(f.ci[nm][0] for f in fits.values())
        hi = min(f.ci[nm][1] for f in fits.values())
        assert lo <= hi, (nm, {c: f.ci[nm] for c, f in fits.items()})


def test_identical_drives_give_the_same_values() -> None:
    same = {"left": DriveParams(0.043, 1.025), "right": DriveParams(0.043, 1.025)}
    fit = identify_coupled(_run("smc", plant=same))
    _check_truth(fit, same)
    for nm in ("n", "m_eff"):
        lo = max(fit.ci[f"left.{nm}"][0], fit.ci[f"right.{nm}"][0])
        hi = min(fit.ci[f"left.{nm}"][1], fit.ci[f"right.{nm}"][1])
        assert lo <= hi, nm


@pytest.mark.parametrize("path", ["L", "U"])
def test_paths_with_motor_lag_and_soil_patches(path: str) -> None:
    from trackan.analysis.simulate import sample_follower

    run = simulate_field_run(path, controller="aitsm", plant=PLANT, seed=4,
                             follower=sample_follower(path), motor_lag=0.002,
                             patches=SoilPatches(), max_duration=25.0)
    fit = identify_coupled(run)
    _check_truth(fit)
    assert fit.status["left.n"] == "ok" or fit.status["right.n"] == "ok"


def test_thrust_curve_matches_the_simulator_on_a_noise_free_log() -> None:
    """The fitted T(s) against the simulator's own G·tractive_effort on the slips seen."""
    fit = identify_coupled(_run("aitsm", noise=SensorModel.none()))
    sp = soil("sandy-loam")
    w_side = VP.weight / 2
    s = np.linspace(-0.02, 0.02, 41)
    true = G * tractive_effort(s, w_side, VP.track_width, VP.track_length, sp)
    x = np.abs(s) * fit.plant.slip_scale
    got = fit.plant.thrust_max * np.sign(s) * x * (x + 3) / (x * x + 4 * x + 6)
    assert np.max(np.abs(got - true)) < 0.1 * np.max(np.abs(true))
    k_true = G * max_thrust(w_side, VP.track_width, VP.track_length, sp) * (
        VP.track_length / sp.K) / 2
    assert fit.status["slip_stiffness"] == "ok"
    assert fit.estimate["slip_stiffness"] == pytest.approx(k_true, rel=0.1)


def test_interval_coverage_over_seeds() -> None:
    """20 seeds of 10 s logs: each 90 % interval (n, m_eff per side) holds the truth in at
    least 16 of 20. With a true coverage of 90 % the chance of 15 or fewer is 4.3 %
    (binomial(20, 0.9)); a coverage of 70 % passes with probability 24 %."""
    ref = wave_reference(10.0)
    hits = {f"{s}.{x}": 0 for s in ("left", "right") for x in ("n", "m_eff")}
    for seed in range(20):
        fit = identify_coupled(_run("aitsm", seed=100 + seed, ref=ref))
        for nm in hits:
            side, what = nm.split(".")
            true = _m_eff(side) if what == "m_eff" else PLANT[side].n
            lo, hi = fit.ci[nm]
            hits[nm] += lo <= true <= hi
    assert all(h >= 16 for h in hits.values()), hits


def test_draws_sample_the_uncertainty(fits: dict[str, CoupledFit]) -> None:
    fit = fits["pid"]
    plants = fit.draws(200, seed=3)
    assert len(plants) == 200
    m = np.array([p.left.m for p in plants])
    assert (m > 0).all()
    assert np.std(m) > 0
    lo, hi = fit.ci["left.m"]
    assert 0.6 < np.mean((m >= lo) & (m <= hi)) <= 1.0  # about 90 % inside the printed one
    assert fit.draws(5, seed=3)[0] == fit.draws(5, seed=3)[0]
    doc = fit.to_dict()
    assert doc["model"] == "coupled" and doc["params"]["left.n"]["status"] == "ok"
    assert set(doc["m_eff"]) == {"left", "right"}


def test_one_track_fit_absorbs_the_body_into_m() -> None:
    """The one-track m is m_eff (the coupled fit's determined combination), not m."""
    run = _run("aitsm")
    one = identify_drive(run, hint=False)
    co = identify_coupled(run)
    for side in ("left", "right"):
        assert one[side].estimate["m"] == pytest.approx(co.estimate[f"{side}.m_eff"], rel=0.1)


def test_missing_body_signals_is_one_line() -> None:
    run = _run("aitsm")
    bare = run.with_data(run.data.drop(columns=["v", "yaw_rate"])) if hasattr(
        run, "with_data") else None
    if bare is None:
        from trackan.run import FieldRun

        bare = FieldRun.from_frame(run.data.drop(columns=["v", "yaw_rate"]), dt=run.dt,
                                   source="t", meta=run.meta)
    with pytest.raises(IdentificationError, match=r"needs v, yaw_rate.*one-track"):
        identify_coupled(bare)
    with pytest.raises(IdentificationError, match="usable contiguous samples"):
        identify_coupled(run, window=(0.0, 2.0))


def test_cli_model_choice(tmp_path: object) -> None:
    import json
    from pathlib import Path

    from typer.testing import CliRunner

    from trackan.cli import app

    p = Path(str(tmp_path)) / "smc.parquet"
    _run("smc", ref=wave_reference(8.0)).to_parquet(p)
    res = CliRunner().invoke(app, ["identify", str(p)])  # auto: the log has v and yaw_rate
    assert res.exit_code == 0, res.output
    assert "coupled plant" in res.output and "left.m_eff" in res.output
    js = json.loads(CliRunner().invoke(app, ["identify", str(p), "--json"]).stdout)
    assert js["model"] == "coupled" and js["params"]["left.n"]["status"] == "ok"
    assert all(v is None or math.isfinite(v) for q in js["params"].values()
               for v in (q["estimate"], *q["ci90"]))
    one = CliRunner().invoke(app, ["identify", str(p), "--model", "one-track"])
    assert one.exit_code == 0 and "m_eff = m + M·r_s/2" in one.output
    js1 = json.loads(CliRunner().invoke(app, ["identify", str(p), "--model", "one-track",
                                              "--json"]).output)
    assert js1["model"] == "one-track" and "m_eff" in js1["absorbs"] and "left" in js1
    bad = CliRunner().invoke(app, ["identify", str(p), "--model", "magic"])
    assert bad.exit_code == 2 and "--model must be one of" in bad.output
