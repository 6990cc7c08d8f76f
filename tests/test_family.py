"""A small seeded subset of the robot families of ``benchmarks/bench_family.py``: robots from two
physics trackan's replay was not written for — the plain-Python independent robot with
left/right asymmetry, gearbox Coulomb friction, a command delay and differenced encoder counts,
and the MuJoCo rigid-body robot with contacts — driven by AITSM, SMC and PID, each log then
analysed as ``trackan replay LOG --gains G.toml`` does. The benchmark measures the families;
this guards what one seeded member of each gives:

* the logged controller replays its own log exactly, on either physics;
* on the independent robot, reading ω as the period means the encoder gives
  (``sensor="auto"`` chooses it there) predicts the other controllers' RMSE better than
  reading it as samples, and within a few per cent (median);
* on the MuJoCo robot, the cross-controller RMSE errors stay where the benchmark measured them.
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from trackan.analysis.analyse import analyse

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


def _bench() -> ModuleType:
    if str(BENCH) not in sys.path:
        sys.path.insert(0, str(BENCH))
    return importlib.import_module("bench_family")


def _errors(bf: ModuleType, ph: Any, member: int, sensor: str) -> tuple[list[float], list[float]]:
    """(cross-controller, self) relative RMSE errors of one member, on the ``sensor`` given."""
    rng = np.random.default_rng([1, member])
    rb = ph.draw(rng)
    ref = ph.references(20.0, rb)
    runs = {c: ph.drive(c, bf.GAINS[c], ref, rb, 1000 + member * 10 + i)
            for i, c in enumerate(bf.CTRLS)}
    ans = {c: analyse(run, controllers=bf.CTRLS, gains=bf.GAINS, interval_draws=0,
                      replay_options={"sensor": sensor}) for c, run in runs.items()}
    truth = {c: an.result.metrics.loc["logged"] for c, an in ans.items()}
    cross, own = [], []
    for logc, an in ans.items():
        for c in bf.CTRLS:
            for s in ("left", "right"):
                t = float(truth[c].loc[s, "rmse"])
                err = abs(float(an.result.metrics.loc[(c, s), "rmse"]) - t) / t
                (own if c == logc else cross).append(err)
    return cross, own


def test_independent_robot_mean_sensor_predicts_better_than_samples() -> None:
    bf = _bench()
    ph = bf.physics_indep()
    mean_cross, mean_own = _errors(bf, ph, 0, "auto")
    sample_cross, sample_own = _errors(bf, ph, 0, "sample")
    assert max(mean_own) < 1e-9 and max(sample_own) < 1e-9
    # measured (benchmarks/README.md): median 3.4 % on the mean, 7.7 % on samples
    assert float(np.median(mean_cross)) < 0.06
    assert float(np.median(mean_cross)) < 0.75 * float(np.median(sample_cross))


def test_mujoco_robot_cross_predictions_stay_where_measured() -> None:
    bf = _bench()
    ph = bf.physics_mujoco()
    assert not isinstance(ph, str), ph
    cross, own = _errors(bf, ph, 2, "auto")
    assert max(own) < 1e-9
    # measured (benchmarks/README.md): median 13 %, worst 19 % on this member
    assert float(np.median(cross)) < 0.2
    assert max(cross) < 0.35


def test_a_coupled_fit_without_positive_inertia_falls_back_to_one_track() -> None:
    # a MuJoCo member (seed 2, member 2) whose AITSM log leaves the coupled fit's effective
    # inertia of one track below 0: the analysis replays on one track and says why, instead
    # of stopping on the drive's own check (found by bench_family)
    bf = _bench()
    ph = bf.physics_mujoco()
    assert not isinstance(ph, str), ph
    rb = ph.draw(np.random.default_rng([2, 2]))
    run = ph.drive("aitsm", bf.GAINS["aitsm"], ph.references(20.0, rb), rb, 2020)
    an = analyse(run, controllers=bf.CTRLS, gains=bf.GAINS, interval_draws=0)
    assert an.plant_model == "one-track" and an.result is not None
    assert any("no positive effective inertia" in n for n in an.notes), an.notes
