"""The logged controller's detection and the dead-time calibration (`trackan.identify.deadtime`,
`trackan.predict.logged`), and the
pipeline's coupled default built on them."""

from __future__ import annotations

import numpy as np
import pytest

from trackan.analysis.analyse import analyse
from trackan.analysis.simulate import SensorModel, simulate_field_run, wave_reference
from trackan.identify import identify_coupled
from trackan.identify.deadtime import calibrate_lag, prior
from trackan.identify.replay_plant import replay_plant
from trackan.predict.logged import detect_logged

GAINS = {"aitsm": {"k1": 0.5, "k2": 2.0, "lambda0": 5.0, "eta2": 10.0},
         "smc": {}, "pid": {"kp": 2.0, "ki": 20.0, "kd": 0.01}}


@pytest.fixture(scope="module")
def runs() -> dict[str, object]:
    ref = wave_reference(14.0)
    return {c: simulate_field_run("L", "sandy-loam", c, gains=g or None, seed=2, reference=ref,
                                  motor_lag=0.004, noise=SensorModel.none())
            for c, g in GAINS.items()}


@pytest.fixture(scope="module")
def plants(runs: dict[str, object]) -> dict[str, object]:
    return {c: replay_plant(identify_coupled(r))[0].with_(substeps=4)  # type: ignore[arg-type]
            for c, r in runs.items()}


def test_the_logged_controller_is_found_and_only_with_its_own_gains(runs, plants) -> None:
    for c, run in runs.items():
        who, miss = detect_logged(run, tuple(GAINS), GAINS, plants[c])
        assert who == c, (c, miss)
        assert miss[c] < 1e-9, miss
        assert all(v > 1e-3 for k, v in miss.items() if k != c), miss
    other = {**GAINS, "pid": {"kp": 4.0, "ki": 5.0, "kd": 0.01}}
    who, miss = detect_logged(runs["pid"], ("pid",), other, plants["pid"])
    assert who is None and miss["pid"] > 1e-3


def test_the_dead_time_of_a_chattering_log_is_found(runs, plants) -> None:
    """The simulator's 4 ms first-order motor lag acts, over a 10 ms period, as about
    τ·(1 − e^(−dt/τ)) ≈ 3.7 ms of dead time on the share of the command it delays; the SMC
    log pins it within its interval, and the interval is narrower than the prior's (the whole
    period)."""
    lf = calibrate_lag(runs["smc"], plants["smc"], controller="smc")
    assert lf.status == "ok", lf
    lo, hi = lf.interval
    assert lo <= lf.lag <= hi
    assert 0.002 <= lf.lag <= 0.0055, lf
    _, (plo, phi) = prior(runs["smc"].dt)  # type: ignore[attr-defined]
    assert hi - lo < 0.7 * (phi - plo)


def test_noisy_body_sensors_do_not_swamp_the_dead_time_of_a_smooth_log() -> None:
    """A PID log with the simulator's default sensors (σ_v 2 cm/s, gyro 0.002 rad/s): inverted
    as logged, the body's noise (times the slip stiffness) swamped the moments and put the dead
    time at 6 ms over most of the period, against the 2 ms motor lag; on the body-denoised
    states (`lag_states`) it is within 1 ms of the lag, and the interval is what the log gives
    — narrower than on the logged states."""
    from trackan.identify._states import lag_states
    from trackan.identify.replay_plant import identify_with_dead_time

    ref = wave_reference(30.0)
    run = simulate_field_run("L", "dry-sand", "pid", gains=GAINS["pid"], seed=3, reference=ref,
                             motor_lag=0.002)
    xs = lag_states(run)
    assert not np.array_equal(xs[:, 2:], np.c_[run.data["v"], run.data["yaw_rate"]])
    assert np.array_equal(xs[:, :2], np.c_[run.side("left", "omega"),
                                           run.side("right", "omega")])  # wheels untouched
    _, plant, lf, _ = identify_with_dead_time(run)
    raw = calibrate_lag(run, plant)
    assert lf.status == "ok" and 0.001 <= lf.lag <= 0.003, lf
    assert np.ptp(lf.interval) < np.ptp(raw.interval), (lf, raw)


def test_a_calibrated_dead_time_predicts_better_than_the_prior(runs, plants) -> None:
    """Replays from the SMC log of the two other controllers against their own driven logs:
    the calibrated dead time's errors are smaller than the half-period prior's."""
    from trackan.engine import replay

    lf = calibrate_lag(runs["smc"], plants["smc"], controller="smc")
    truth = {c: replay(runs[c], [c], gains={c: GAINS[c]}).metrics.loc["logged"]
             for c in ("aitsm", "pid")}

    def err(lag: float) -> float:
        res = replay(runs["smc"], ("aitsm", "pid"), gains=GAINS,
                     plant=plants["smc"].with_(lag=lag))  # type: ignore[attr-defined]
        return float(np.median([abs(res.metrics.loc[(c, s), "rmse"]
                                    / truth[c].loc[s, "rmse"] - 1)
                                for c in truth for s in ("left", "right")]))

    assert err(lf.lag) < err(prior(0.01)[0])


def test_analyse_replays_on_the_coupled_plant_with_intervals(runs) -> None:
    an = analyse(runs["smc"], controllers=tuple(GAINS), gains=GAINS, interval_draws=8,
                 plant_model="auto")
    assert an.plant_model == "coupled" and an.logged_controller == "smc"
    assert an.result.plant_model == "coupled"
    m = an.result.metrics
    for c in GAINS:
        for s in ("left", "right"):
            row = m.loc[(c, s)]
            assert row["rmse_lo"] <= row["rmse"] <= row["rmse_hi"], (c, s)
            assert row["tv_rate_lo"] <= row["tv_rate"] <= row["tv_rate_hi"], (c, s)
    # the logged controller replays its log exactly
    for s in ("left", "right"):
        assert m.loc[("smc", s), "rmse"] == pytest.approx(m.loc[("logged", s), "rmse"],
                                                          rel=1e-9)
    one = analyse(runs["smc"], controllers=tuple(GAINS), gains=GAINS, plant_model="one-track")
    assert one.plant_model == "one-track" and one.result.plant_model == "one-track"


def test_a_log_without_body_signals_falls_back_to_one_track(runs) -> None:
    from trackan.run import FieldRun

    run = runs["pid"]
    df = run.data.drop(columns=["v", "yaw_rate"])  # type: ignore[attr-defined]
    bare = FieldRun.from_frame(df, dt=run.dt, source="no-body", meta=run.meta)  # type: ignore
    an = analyse(bare, controllers=("pid",), gains=GAINS, plant_model="auto")
    assert an.plant_model == "one-track"
    assert any("no v, yaw_rate" in n for n in an.notes), an.notes


def test_measured_and_noise_free_metrics_match_the_driven_runs(runs) -> None:
    """From a noisy PID log, the replayed PID's metrics are the measured ones (what its next
    noisy log shows: a PID reacts to the encoder noise, so its tv_rate is well above the
    noise-free one), and ``*_noise_free`` close to what it drives without the sensor noise —
    both against the simulator's own runs, with the noise and without."""
    ref = wave_reference(14.0)
    noisy = simulate_field_run("L", "sandy-loam", "pid", gains=GAINS["pid"], seed=2,
                               reference=ref, motor_lag=0.004, noise=SensorModel())
    an = analyse(noisy, controllers=("pid",), gains=GAINS, interval_draws=0)
    assert an.plant_model == "coupled" and an.sensor is not None
    assert all(e.sigma_total > 0 for e in an.sensor.values())
    assert any("noise_free" in n for n in an.notes)
    m = an.result.metrics
    clean = runs["pid"].data  # type: ignore[attr-defined]
    for s in ("left", "right"):
        u = clean[f"{s}.u"].to_numpy()
        tv_clean = np.sum(np.abs(np.diff(u))) / (u.size * noisy.dt)
        e = clean[f"{s}.omega_ref"].to_numpy() - clean[f"{s}.omega"].to_numpy()
        rmse_clean = float(np.sqrt(np.mean(e ** 2)))
        row = m.loc[("pid", s)]
        assert np.isnan(m.loc[("logged", s), "rmse_noise_free"])
        # measured: the noisy log's own (the replay of the logged controller reproduces it)
        assert row["tv_rate"] == pytest.approx(m.loc[("logged", s), "tv_rate"], rel=1e-6)
        assert row["tv_rate"] > 1.3 * tv_clean, (row["tv_rate"], tv_clean)
        # noise-free: the run driven without the sensor noise — most of the noise's share of
        # the tv_rate is taken out (the rest is the plant's: the noisy PID log leaves its dead
        # time undetermined, and the noise's effect on a PID depends on it)
        nf = row["tv_rate_noise_free"]
        assert abs(nf - tv_clean) < 0.5 * abs(row["tv_rate"] - tv_clean), (s, nf, tv_clean)
        assert row["rmse_noise_free"] == pytest.approx(rmse_clean, rel=0.1), s


def test_the_residual_slope_recovers_a_damping_the_plant_misses(runs, plants) -> None:
    """A plant whose drives lack 0.15 V·s/rad of damping leaves +0.15·ω in the residual load:
    `calibrate_slope` finds that much more slope there than on the identified plant (both at
    the dead time calibrated on the log), inside its interval."""
    from trackan.identify.slope import calibrate_slope
    from trackan.model.drive import DriveParams

    run = runs["smc"]
    lf = calibrate_lag(run, plants["smc"])  # type: ignore[arg-type]
    p = plants["smc"].with_(lag=lf.lag)  # type: ignore[attr-defined]
    base = calibrate_slope(run, p)  # type: ignore[arg-type]
    short = p.with_(left=DriveParams(p.left.m, p.left.n - 0.15),
                    right=DriveParams(p.right.m, p.right.n - 0.15))
    off = calibrate_slope(run, short)  # type: ignore[arg-type]
    assert base.status == off.status == "ok", (base, off)
    assert abs((off.slope - base.slope) - 0.15) < 0.03, (base, off)
    for f in (base, off):
        assert f.interval[0] <= f.slope <= f.interval[1], f


def test_a_dead_time_at_zero_does_not_win_on_a_cut_interval() -> None:
    """On an SMC log with the default sensors the body-denoised states of the first pass put
    the dead time at 0 with an interval cut there ([0, 0.1] ms), narrower than the logged
    states' interior 0.9 ms [0.8, 1.0]; taken on width, the result was 0.00 ms (and the AITSM
    prediction from the log +22 % instead of +5 %). The interior estimate is kept."""
    from trackan.identify.replay_plant import identify_with_dead_time

    run = simulate_field_run("L", "sandy-loam", "smc", seed=3, reference=wave_reference(20.0),
                             motor_lag=0.002)
    _, _, lf, _ = identify_with_dead_time(run)
    assert lf.status == "ok" and 0.0005 <= lf.lag <= 0.0015, lf


def _moments_at(grid: np.ndarray, centres: np.ndarray, jitter: float, seed: int) -> np.ndarray:
    """Synthetic moment grids (points, 8 stretches, 2·len(IV_LAGS)): instrument i's moment is
    (lag − centre_i) plus a per-stretch offset of σ ``jitter`` [s], so its own minimum is at
    centre_i (± jitter over a stretch)."""
    rng = np.random.default_rng(seed)
    off = rng.normal(0.0, jitter, (8, centres.size))
    return grid[:, None, None] - centres[None, None, :] + off[None, :, :]


def test_instruments_that_disagree_widen_the_dead_time_by_their_scale_factor() -> None:
    """`calibrate._consistency`, the over-identification check: instruments that agree (each
    estimate within its own scatter) give a scale factor near 1; the odd lags' 5.5 ms against
    the even lags' 7.0 ms (what a speed differenced per period does to a chattering log, whose
    alternation the odd and even lags see with opposite signs), each ±0.05 ms over the
    stretches, give S ≫ 1 — the interval must cover the spread of the two, not the 0.1 ms the
    stretches' scatter of their mean claims."""
    from trackan.identify.deadtime import IV_LAGS, _consistency

    grid = np.linspace(0.0, 0.0095, 20)
    nl = len(IV_LAGS)
    same = np.full(2 * nl, 0.006)
    s1 = [_consistency(grid, _moments_at(grid, same, 2e-4, k))[0] for k in range(20)]
    # S² is χ² over its degrees of freedom: it scatters about 1 when the groups agree
    assert 0.3 < float(np.median(s1)) < 2.0, s1
    split = np.array([0.0055 if lag % 2 else 0.0070 for lag in IV_LAGS] * 2)
    s2, text = _consistency(grid, _moments_at(grid, split, 5e-5, 0))
    assert s2 > 5.0, (s2, text)
    import re

    found = {(side, par): float(x) for side, par, x in re.findall(r"([LR]) (odd|even) ([\d.]+)±",
                                                                    text)}
    assert len(found) == 4, text
    for (_, par), x in found.items():
        assert abs(x - (5.5 if par == "odd" else 7.0)) < 0.1, text
    # with one group undetermined the split must stay visible: leaving out the lone even group
    # would leave two odd ones that agree
    three = _moments_at(grid, split, 5e-5, 0)
    three[:, :, [nl + q for q, lag in enumerate(IV_LAGS) if lag % 2 == 0]] = np.nan
    s3, text3 = _consistency(grid, three)
    assert text3.count("±") == 3 and s3 > 5.0, (s3, text3)
    # one stray group among four that agree does not widen (a weak group's flat moments)
    stray = same.copy()
    stray[[nl + q for q, lag in enumerate(IV_LAGS) if lag % 2 == 0]] = 0.009
    s4, text4 = _consistency(grid, _moments_at(grid, stray, 2e-4, 1))
    assert s4 < 2.0, (s4, text4)


def test_the_model_error_term_measures_a_wrong_dead_time(runs, plants) -> None:
    """The coupled intervals' model-error term (`trackan.predict.model_error`: each controller
    on the residual's slow part with a fresh sensor noise, against the exact residual) is small
    on the plant with the dead time the log gives, and grows when the plant's dead time is
    wrong: the check can fail. For the logged controller the exact residual is its log."""
    from trackan.identify.deadtime import calibrate_lag
    from trackan.predict.model_error import model_error_term
    from trackan.predict.sensors import sensors_of

    run, p = runs["smc"], plants["smc"]
    good = p.with_(lag=calibrate_lag(run, p).lag)  # type: ignore[attr-defined]
    terms = {}
    for name, plant in (("good", good), ("wrong", good.with_(lag=0.0))):
        terms[name], notes = model_error_term(run, tuple(GAINS), GAINS, plant, {},
                                              sensors_of(run))
        assert terms[name] is not None, notes
        assert any("model-error term" in n for n in notes), notes
        assert set(terms[name]) == {(c, s) for c in GAINS for s in ("left", "right")}
    for s in ("left", "right"):
        assert terms["good"][("smc", s)]["rmse"] < 0.1, terms
        assert terms["wrong"][("smc", s)]["rmse"] > 2 * terms["good"][("smc", s)]["rmse"], terms
    # with the simulator's sensors the split reading adds a noise of the log's σ, scored on
    # the ω the controller measured (as the exact replay's ω carries the log's own): the
    # logged controller's RMSE and MAXE terms stay small
    noisy = simulate_field_run("L", "sandy-loam", "smc", seed=2, reference=wave_reference(14.0),
                               motor_lag=0.004)
    pn = replay_plant(identify_coupled(noisy))[0].with_(substeps=4)
    pn = pn.with_(lag=calibrate_lag(noisy, pn).lag)
    term, notes = model_error_term(noisy, ("smc",), {"smc": {}}, pn, {}, sensors_of(noisy))
    assert term is not None, notes
    for s in ("left", "right"):
        assert term[("smc", s)]["rmse"] < 0.1 and term[("smc", s)]["maxe"] < 0.3, term
