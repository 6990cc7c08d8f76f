"""The coupled replay's 90 % intervals cover what a controller does when it really drives
(issue 13, item 4), over many seeds.

Each seed is a scenario of its own: path L or U, a soil (sandy loam, dry sand, snow), soil
patches on every other seed, a first-order motor lag between 1 and 4 ms (the replay models a
dead time, not a lag), the simulator's default sensors (encoder noise and quantisation,
odometry and gyro noise), and the logged controller cycling over AITSM, SMC and PID. The log
goes through `trackan.analysis.analyse.analyse` as ``trackan replay`` does (coupled plant
identified,
dead time calibrated, intervals); the two other controllers then really drive the same
references on the same terrain with another noise seed, and their measured metrics are the
truth. This is trackan's own simulator, not an independent robot: the plant differs from the
replay's in the motor lag, Janosi's exact shape, the patches and the sensors.
"""

from __future__ import annotations

import numpy as np

from trackan.analysis.analyse import analyse
from trackan.analysis.simulate import SoilPatches, simulate_field_run, wave_reference
from trackan.engine import replay

GAINS = {"aitsm": {"k1": 0.5, "k2": 2.0, "lambda0": 5.0, "eta2": 10.0}, "smc": {},
         "pid": {"kp": 2.0, "ki": 20.0, "kd": 0.01}}
CTRLS = tuple(GAINS)
SOILS = ("sandy-loam", "dry-sand", "snow")
SEEDS = 12
DURATION = 12.0


def test_coupled_intervals_cover_the_driven_runs_over_seeds() -> None:
    """12 seeds × 2 other controllers × 2 sides = 48 intervals per metric. Were they honest
    (coverage 0.9) and the trials independent, fewer than 39 hits (80 %) would have a
    probability of about 2 % (binomial(48, 0.9): mean 43.2, sd 2.1); the sides and controllers
    of a seed share a log, so the trials are fewer in effect. Measured when written: RMSE 42,
    tv_rate 43, MAXE 43 of 48; on the next 24 seeds (12–35) 80, 77 and 86 of 96 (RMSE and
    tv_rate cover 83 % and 80 % there: below their claim). The median width must stay within
    60 % of the value (issue 13's bar), so width cannot buy coverage; the RMSE intervals are
    13 % wide, tv_rate 24 %. MAXE, the largest error of one sample,
    is held to 75 % (36)."""
    ref = wave_reference(DURATION)
    hits: dict[str, list[bool]] = {"rmse": [], "tv_rate": [], "maxe": []}
    width: dict[str, list[float]] = {k: [] for k in hits}
    for seed in range(SEEDS):
        rng = np.random.default_rng(seed)
        lag = float(rng.uniform(0.001, 0.004))
        soil = SOILS[seed % 3]
        path = "LU"[seed // 3 % 2]
        patches = SoilPatches() if seed % 2 else None
        logc = CTRLS[seed % 3]

        def drive(c: str, noise_seed: int, soil: str = soil, path: str = path,
                  lag: float = lag, patches: SoilPatches | None = patches):
            return simulate_field_run(path, soil, c, gains=GAINS[c] or None, seed=noise_seed,
                                      reference=ref, motor_lag=lag, patches=patches)

        an = analyse(drive(logc, seed), controllers=CTRLS, gains=GAINS, interval_draws=16)
        assert an.plant_model == "coupled" and an.logged_controller == logc, an.notes
        m = an.result.metrics
        for c in CTRLS:
            if c == logc:
                continue
            truth = replay(drive(c, 5000 + seed), [c], gains={c: GAINS[c]}).metrics
            for s in ("left", "right"):
                row = m.loc[(c, s)]
                for k, got in hits.items():
                    got.append(bool(row[f"{k}_lo"] <= truth.loc[("logged", s), k]
                                    <= row[f"{k}_hi"]))
                    width[k].append(float((row[f"{k}_hi"] - row[f"{k}_lo"]) / row[k]))
    for k in ("rmse", "tv_rate"):
        n_hit = sum(hits[k])
        assert n_hit >= 39, f"{k}: {n_hit} of {len(hits[k])} intervals cover the driven run"
        assert float(np.median(width[k])) <= 0.6, f"{k}: median width {np.median(width[k]):.0%}"
    assert sum(hits["maxe"]) >= 36, hits["maxe"]
