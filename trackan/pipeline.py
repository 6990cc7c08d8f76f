"""One orchestration: open → identify → replay → sweep, for the CLI, the reports and batches.

`analyse` runs the steps asked for on one log (or FieldRun) and returns an `Analysis` holding
what each produced; the report renders an Analysis, a batch writes one per file, the CLI
prints one. Nothing here knows about screens, result folders or schedulers.

The plant rule, in one place (`choose_plant`): a plant given by the caller is used as it is;
else the identified one when identification ran and determined m and n on both sides; else the
nominal TR400 drive. `Analysis.plant_source` says which.

The plant model, in one place (`analyse`'s ``plant_model``): ``"auto"`` (the default) and
``"coupled"`` replay — and sweep — on the coupled plant
(`trackan.model.plant`: both drives, their thrust on slip and the body)
when the log has both sides' ω and u and the body's ``v`` and ``yaw_rate`` and the coupled
identification (`trackan.identify.identify_coupled`) succeeds; then the controller that made
the log is found among the replayed ones (`trackan.calibrate.detect_logged`), the loop's dead
time is estimated from the log (`trackan.calibrate.calibrate_lag`), and each prediction has a
90 % interval over the plant's uncertainty and the model's error (`trackan.predict`, with the
term of `_model_error_term`); the metrics are the measured ones, with
``<metric>_noise_free`` beside them (`_noise_free`). Otherwise ``"auto"`` falls back to one
track (`_fast_plant`, `_one_track`): each drive with ``n`` of `choose_plant` and the inertia and
dead time its controller meets, estimated from the log (`trackan.calibrate.calibrate_one_track`,
``Analysis.fast_fit``), on the exact residual of that model, with the same intervals,
model-error term and measured metrics — when the log has both sides' ω and u without gaps and
the options keep the log's clock and both sides. Else, or with ``"one-track"``, the one-track
plant of `choose_plant` (each drive alone under the logged load as a time series).
`Analysis.plant_model` says which, and its notes why. A sweep runs on the
same plant as the replays (`coupled_plant` gives it without replaying, for `trackan sweep`).

The gains rule, in one place (`choose_gains`): ``"auto"`` (the default) designs gains for each
controller from the plant the replays use and the log's rate (`trackan.control.design_gains`:
a stated design rule per controller, checked stable); ``"paper"`` takes the paper's Table 1;
a mapping gives some controllers' gains, and the others get ``"auto"``.
`Analysis.gains_source` says, per controller, which and by what rule.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

from trackan.errors import IdentificationError
from trackan.model.drive import DriveParams
from trackan.run import SIDES, FieldRun

__all__ = ["GAINS_CHOICES", "PLANT_MODELS", "Analysis", "SweepRequest", "analyse", "choose_gains",
           "choose_plant", "coupled_plant"]

#: The named gain choices (besides a mapping of gains).
GAINS_CHOICES = ("auto", "paper")
#: The plant models `analyse` can replay on.
PLANT_MODELS = ("auto", "coupled", "one-track")
#: Integration substeps of the coupled replay plant per control period. The slip is stiff, but
#: the dead time calibrated on the same discrete model takes up what a coarse step misses: on
#: the independent robot (benchmarks/bench_indep.py, encoder counts) 2 substeps gave RMSE errors
#: 2.6 % / 10.8 % (median / worst) and 4 gave 2.8 % / 10.5 %, at 1.4× the sweep speed
#: (benchmarks/bench_replay.py: AITSM 5.5e7 against 3.9e7 controller-steps/s)
COUPLED_SUBSTEPS = 2


@dataclass(frozen=True)
class SweepRequest:
    """A sweep to run after the replays (`trackan.tune.sweep` options)."""

    controller: str
    space: Mapping[str, Any]
    method: str = "lhs"
    n: int | None = 256
    seed: int = 0


@dataclass
class Analysis:
    """What `analyse` produced for one run.

    Attributes:
        run: the FieldRun.
        fit: the drive identification (`trackan.identify.DriveFit`), when it ran.
        plant: side → the drive plant the replays used.
        plant_source: ``"given"``, ``"identified"`` or ``"nominal"``.
        result: the replays (`trackan.engine.ReplayResult`), when they ran.
        sweep: the sweep (`trackan.tune.SweepResult`), when it ran.
        gains_source: controller → where its replay gains came from (``"given"``,
            ``"paper (Table 1)"``, ``"auto: <the design rule>"``).
        identify_error: why the identification asked for could not be done, else None.
        notes: what could not be done and why (one line each).
        plant_model: ``"coupled"`` or ``"one-track"``: the plant the replays ran on.
        coupled_fit: the coupled identification (`trackan.identify.CoupledFit`), when it ran.
        coupled_plant: the coupled plant the replays used (with the calibrated dead time).
        logged_controller: the replayed controller found to have made the log, else None.
        lag_fit: the dead time's calibration (`trackan.calibrate.LagFit`), when it ran.
        slope_fit: the residual load's slope left on the coupled plant
            (`trackan.calibrate.SlopeFit`), when the intervals were drawn.
        prediction: the intervals (`trackan.predict.Prediction`), when they were computed.
        sensor: channel → `trackan.identify.sensor.SensorEstimate` (the log's measurement
            noise and quantisation), when the coupled replay estimated them.
        fast_fit: the one-track fallback's fast dynamics (`trackan.calibrate.FastFit`), when
            the replays ran on it.
    """

    run: FieldRun
    fit: Any = None
    plant: dict[str, DriveParams] = field(default_factory=dict)
    plant_source: str = "nominal"
    result: Any = None
    sweep: Any = None
    gains_source: dict[str, str] = field(default_factory=dict)
    identify_error: str | None = None
    notes: list[str] = field(default_factory=list)
    plant_model: str = "one-track"
    coupled_fit: Any = None
    coupled_plant: Any = None
    logged_controller: str | None = None
    sensor: Any = None
    lag_fit: Any = None
    slope_fit: Any = None
    prediction: Any = None
    fast_fit: Any = None


def choose_plant(given: DriveParams | Mapping[str, DriveParams] | None, fit: Any
                 ) -> tuple[dict[str, DriveParams], str]:
    """The plant rule of the module docstring: (side → plant, source)."""
    if given is not None:
        if isinstance(given, DriveParams):
            return {s: given for s in SIDES}, "given"
        return dict(given), "given"
    if fit is not None:
        ident = fit.params()
        if set(ident) == set(SIDES):
            return ident, "identified"
    return {s: DriveParams.nominal() for s in SIDES}, "nominal"


def choose_gains(controllers: Sequence[str], gains: str | Mapping[str, Any] | None,
                 plant: Mapping[str, DriveParams], dt: float
                 ) -> tuple[dict[str, Any], dict[str, str]]:
    """The gains rule of the module docstring: (controller → gains, controller → source).
    ``auto`` designs for the mean of the sides' (m, n)."""
    from trackan.control import coerce_gains, design_gains
    from trackan.errors import ConfigError

    if gains is None:
        gains = "auto"
    if isinstance(gains, str) and gains not in GAINS_CHOICES:
        raise ConfigError(f"gains must be one of {', '.join(GAINS_CHOICES)} or a mapping of "
                          f"controller → gains, got {gains!r}")
    given = {} if isinstance(gains, str) else dict(gains)
    ps = list(plant.values()) or [DriveParams.nominal()]
    m = sum(p.m for p in ps) / len(ps)
    n = sum(p.n for p in ps) / len(ps)
    out: dict[str, Any] = {}
    source: dict[str, str] = {}
    for c in controllers:
        if c in given:
            out[c], source[c] = coerce_gains(c, given[c]), "given"
        elif gains == "paper":
            out[c], source[c] = coerce_gains(c, None), "paper (Table 1)"
        else:
            out[c], rule = design_gains(c, m, n, dt)
            source[c] = f"auto: {rule}"
    return out, source


def _open(source: FieldRun | str | Path, preset: str | None, signal_map: Any, vehicle: Any
          ) -> FieldRun:
    if isinstance(source, FieldRun):
        return source
    from trackan.io import open_run

    return open_run(Path(source), preset=preset, signal_map=signal_map, vehicle=vehicle)


def analyse(
    source: FieldRun | str | Path,
    *,
    preset: str | None = None,
    signal_map: Any = None,
    vehicle: Any = None,
    identify: bool = True,
    load_model: str = "auto",
    controllers: Sequence[str] = ("aitsm", "smc", "pid"),
    gains: str | Mapping[str, Any] | None = "auto",
    plant: DriveParams | Mapping[str, DriveParams] | None = None,
    sweep: SweepRequest | None = None,
    replay_options: Mapping[str, Any] | None = None,
    plant_model: str = "auto",
    interval_draws: int = 24,
    logged: tuple[str, Any] | None = None,
) -> Analysis:
    """Open ``source`` and run the steps asked for (module docstring).

    Args:
        source: a FieldRun or the path of any supported log.
        preset, signal_map, vehicle: how to read a raw log (`trackan.io.open_run`).
        identify: identify the drive (needs ω and u on both sides; a run that cannot be
            identified gets a note, not an error).
        load_model: the identification's load model (default ``"auto"``: coulomb unless
            another model explains the log much better, `trackan.identify.identify_drive`).
        controllers: the controllers to replay (none: no replay).
        gains: ``"auto"``, ``"paper"`` or controller → gains for the replays (`choose_gains`;
            None is ``"auto"``).
        plant: a plant for the replays instead of the rule of `choose_plant`.
        sweep: a sweep to run on the same plant.
        replay_options: further keyword arguments of `trackan.engine.replay`.
        plant_model: ``"auto"`` (default), ``"coupled"`` or ``"one-track"`` (module
            docstring; ``"auto"`` notes why it fell back to one track, ``"coupled"`` says it
            could not).
        interval_draws: plant draws for the intervals of the coupled replay and of the
            one-track fallback (0: none).
        logged: (controller, gains) that made the log, when the caller knows it (checked
            against the log, not trusted): the coupled replay calibrates the loop's dead time
            on it even when it is not among ``controllers``.
    """
    from trackan.errors import ConfigError

    if plant_model not in PLANT_MODELS:
        raise ConfigError(f"plant_model must be one of {', '.join(PLANT_MODELS)}, got "
                          f"{plant_model!r}")
    run = _open(source, preset, signal_map, vehicle)
    out = Analysis(run)
    cols = run.data.columns
    if identify:
        from trackan.identify import identify_drive

        try:
            out.fit = identify_drive(run, load_model=load_model)
        except IdentificationError as err:
            out.identify_error = str(err)
            out.notes.append(f"identification not possible: {err}")
    out.plant, out.plant_source = choose_plant(plant, out.fit)
    refs = all(f"{s}.omega_ref" in cols for s in SIDES)
    if controllers and refs:
        from trackan.engine import replay

        opts = dict(replay_options or {})
        if opts.get("disturbance", "reconstructed") in ("reconstructed", "exact") and not all(
                f"{s}.{g}" in cols for s in SIDES for g in ("omega", "u")):
            opts["disturbance"] = "none"
            out.notes.append("no logged load: the log lacks ω or u of a side, so the replays "
                             "run against the plant without a load")
        rate = opts.get("rate_hz")
        dt = 1.0 / rate if rate else run.dt
        used, out.gains_source = choose_gains(controllers, gains, out.plant, dt)
        coupled = None
        if plant is None and identify and plant_model != "one-track":
            coupled = _coupled(out, run, plant_model, opts)
        if coupled is not None and logged is None:
            from trackan.compare import logged_controller

            said = logged_controller(run)
            logged = (said[0], said[1]) if said is not None else None
        if coupled is not None:
            from trackan.errors import ReplayError

            try:
                _coupled_replay(out, run, tuple(controllers), used, coupled, opts,
                                interval_draws, logged)
            except ReplayError as err:
                out.notes.append(f"coupled plant not possible ({err}): replayed on one track")
                coupled = None
                out.plant_model, out.coupled_plant, out.lag_fit = "one-track", None, None
                out.logged_controller, out.prediction = None, None
        fast = None
        if coupled is None and plant is None and identify and plant_model == "auto":
            fast = _fast_plant(out, run, opts)
            if fast is not None:  # the gains designed for the plant the replays run on
                used, out.gains_source = choose_gains(controllers, gains, out.plant, dt)
                _one_track(out, run, tuple(controllers), used, opts, interval_draws)
        if coupled is None and fast is None:
            out.result = replay(run, controllers=tuple(controllers), gains=used,
                                plant=out.plant, **opts)
    elif controllers:
        out.notes.append("no replay: the run has no per-side reference ω_ref")
    if sweep is not None:
        from trackan.tune import Space
        from trackan.tune import sweep as run_sweep

        space = Space.from_mapping(sweep.controller, sweep.space)
        splant: Any = out.coupled_plant
        if splant is None and not controllers and plant is None and identify \
                and plant_model != "one-track":
            splant = _sweep_plant(out, run, plant_model)
        out.sweep = run_sweep(run, sweep.controller, space, method=sweep.method, n=sweep.n,
                              seed=sweep.seed, plant=splant if splant is not None else out.plant,
                              progress=False, disturbance="exact" if splant is None
                              and out.fast_fit is not None else None)
    return out


def _one_track(out: Analysis, run: FieldRun, controllers: tuple[str, ...],
               used: Mapping[str, Any], opts: Mapping[str, Any], draws: int) -> None:
    """The one-track fallback's replays (module docstring), on ``out.plant`` as `_fast_plant`
    left it: each drive with the inertia and dead time its controller meets, on the exact
    residual of that model, with intervals (plant draws over `trackan.calibrate.FastFit`'s
    ranges and the model-error term) and the measured metrics, as on the coupled plant
    (`_predict_or_replay`)."""
    kw = {k: v for k, v in opts.items() if k not in ("disturbance", "rate_hz", "sides")}
    plants = out.fast_fit.draws(draws) if draws >= 2 else None
    _predict_or_replay(out, run, controllers, used, dict(out.plant), kw, plants)


def _fast_plant(out: Analysis, run: FieldRun, opts: Mapping[str, Any] | None = None) -> Any:
    """The one-track fallback's plant (`trackan.calibrate.calibrate_one_track` on
    ``out.plant``, kept in ``out.fast_fit`` and ``out.plant``, its notes added), or None — with
    a note saying why — when the options ask for another load, clock or one side, or the log
    lacks a side's ω or u or has gaps or non-finite values in them (then the replays run on the
    plain one-track plant under the smoothed load)."""
    import numpy as np

    from trackan.calibrate import calibrate_one_track

    opts = opts or {}
    why = None
    need = [f"{s}.{g}" for s in SIDES for g in ("omega", "u")]
    if opts.get("disturbance", "exact") not in ("exact", "reconstructed"):
        return None  # a load the caller chose: not the log's; nothing to fall back from
    if opts.get("rate_hz") or opts.get("sides", "both") != "both":
        why = "the options ask for another clock or one side"
    elif any(c not in run.data.columns for c in need):
        why = "the log lacks a side's ω or u"
    elif not np.isfinite(run.data[need].to_numpy(dtype=np.float64)).all():
        why = "the log has gaps or non-finite values in ω or u"
    if why is not None:
        out.notes.append(f"no one-track fallback with the log's fast dynamics ({why}): the "
                         "one-track plant under the logged load as a time series")
        return None
    fast = calibrate_one_track(run, out.plant, sources={s: out.plant_source for s in SIDES})
    out.fast_fit = fast
    out.plant = dict(fast.plant)
    out.notes.extend(fast.notes)
    return fast


def _sweep_plant(out: Analysis, run: FieldRun, plant_model: str) -> Any:
    """The coupled plant with the log's dead time for a sweep without replays, or None (then,
    with ``plant_model="auto"``, ``out.plant`` is the one-track fallback's: `_fast_plant`)."""
    cp = _coupled(out, run, plant_model, {})
    if cp is None or out.lag_fit is None:
        if plant_model == "auto":
            _fast_plant(out, run, {})
        return None
    lo, hi = out.lag_fit.interval
    out.notes.append(f"loop dead time {out.lag_fit.lag * 1e3:.2f} ms [{lo * 1e3:.2f}, "
                     f"{hi * 1e3:.2f}] ({out.lag_fit.status}; from the log's residual and "
                     f"commands)")
    out.coupled_plant = cp
    out.plant_model, out.plant_source = "coupled", "identified"
    return out.coupled_plant


def coupled_plant(source: FieldRun | str | Path, plant_model: str = "auto", *,
                  preset: str | None = None, signal_map: Any = None, vehicle: Any = None
                  ) -> Analysis:
    """The plant a sweep of ``source`` runs on, without replaying anything: the coupled plant
    identified from the log with its dead time (``Analysis.coupled_plant``,
    ``plant_model == "coupled"``) when ``plant_model`` allows it and the log has what it needs,
    else the one-track plant (``Analysis.plant``: with ``"auto"``, the fallback's, its fast
    dynamics calibrated from the log, ``Analysis.fast_fit``, when the log allows it; else that
    of `choose_plant`), with the notes saying why."""
    from trackan.errors import ConfigError

    if plant_model not in PLANT_MODELS:
        raise ConfigError(f"plant_model must be one of {', '.join(PLANT_MODELS)}, got "
                          f"{plant_model!r}")
    out = analyse(source, controllers=(), plant_model="one-track", preset=preset,
                  signal_map=signal_map, vehicle=vehicle)
    if plant_model != "one-track":
        _sweep_plant(out, out.run, plant_model)
    return out


def _coupled(out: Analysis, run: FieldRun, plant_model: str, opts: Mapping[str, Any]) -> Any:
    """The coupled replay plant identified from ``run`` with the loop's dead time (both
    estimated from the log, each with the other: `trackan.calibrate.identify_with_dead_time`;
    ``out.lag_fit`` says how sure the dead time is), or None (with a note) when the log or the
    options do not allow it (module docstring)."""
    from trackan.calibrate import identify_with_dead_time

    cols = run.data.columns
    need = [f"{s}.{g}" for s in SIDES for g in ("omega", "u")] + ["v", "yaw_rate"]
    missing = [c for c in need if c not in cols]
    why = None
    if missing:
        why = f"the log has no {', '.join(missing)}"
    elif opts.get("disturbance", "exact") not in ("exact", "reconstructed") or opts.get(
            "rate_hz") or opts.get("sides", "both") != "both":
        why = "the options ask for a one-track replay (a given load, another rate or one side)"
    elif not run.data[need].notna().all().all():
        why = "the log has gaps in the signals the coupled plant needs"
    plant = lag_fit = None
    notes: tuple[str, ...] = ()
    if why is None:
        try:
            out.coupled_fit, plant, lag_fit, notes = identify_with_dead_time(
                run, substeps=COUPLED_SUBSTEPS)
        except IdentificationError as err:
            why = f"the coupled identification failed: {err}"
    if why is not None:
        if plant_model == "coupled":
            out.notes.append(f"coupled plant not possible ({why}): replayed on one track")
        else:
            out.notes.append(f"one-track plant: {why}")
        return None
    bad = _implausible(plant)
    if bad:
        out.notes.append(f"one-track plant: the coupled identification is not usable ({bad})")
        return None
    out.notes.extend(notes)
    out.lag_fit = lag_fit
    return plant


def _implausible(plant: Any) -> str | None:
    """Why a coupled fit cannot be replayed on, or None: a thrust curve that collapsed (a slip
    stiffness below the drive's own damping: the track would barely push). A drive inertia
    that is a small part of m_eff is not refused here: `trackan.calibrate.replay_plant` splits
    such a fit by its prior (`split_determined`)."""
    n = min(plant.left.n, plant.right.n)
    if not plant.slip_stiffness * plant.sprocket_radius >= 0.5 * n * 0.1:
        return (f"the thrust curve collapsed (slip stiffness {plant.slip_stiffness:.3g} V, "
                f"T_max {plant.thrust_max:.3g} V)")
    return None


def _coupled_replay(out: Analysis, run: FieldRun, controllers: tuple[str, ...],
                    used: Mapping[str, Any], plant: Any, opts: Mapping[str, Any],
                    draws: int, logged: tuple[str, Any] | None = None) -> None:
    """Detect the logged controller, replay on the coupled plant (its dead time estimated
    with it, `_coupled`) and put intervals on the predictions."""
    from trackan.calibrate import detect_logged
    from trackan.engine import replay
    from trackan.errors import ReplayError

    kw = {k: v for k, v in opts.items() if k not in ("disturbance", "rate_hz", "sides")}
    u_max = float(kw.get("u_max", 24.0))
    dt = run.dt
    try:
        who: str | None = None
        miss: dict[str, float] = {}
        if logged is not None:
            from trackan.control import coerce_gains

            lg = coerce_gains(logged[0], logged[1])
            who, miss = detect_logged(run, (logged[0],), {logged[0]: lg}, plant,
                                      u_max=u_max)
        if who is None:
            who, more = detect_logged(run, controllers, used, plant,
                                      u_max=u_max)
            miss.update(more)
    except ReplayError as err:
        out.notes.append(f"coupled plant not possible ({err}): replayed on one track")
        out.result = replay(run, controllers=controllers, gains=dict(used), plant=out.plant,
                            **opts)
        return
    out.logged_controller = who
    if out.lag_fit is None:
        raise ReplayError("the coupled plant came without its dead time")
    lag = out.lag_fit.lag
    lo, hi = out.lag_fit.interval
    if who is not None:
        out.notes.append(f"the log was made by {who} with the gains checked (its replay "
                         f"matches the logged command to {100 * miss[who]:.2g} % RMS)")
    else:
        best = min(miss.values()) if miss else float("nan")
        out.notes.append(f"none of the replayed controllers made this log (closest command "
                         f"mismatch {100 * best:.1f} %)")
    out.notes.append(f"loop dead time {lag * 1e3:.2f} ms [{lo * 1e3:.2f}, {hi * 1e3:.2f}] "
                     f"({out.lag_fit.status}; from the log's residual and commands)")
    point = plant.with_(lag=lag)
    out.coupled_plant = point
    out.plant_model = "coupled"
    out.plant_source = "identified"
    if draws >= 2:
        # rejection: a draw whose model cannot reproduce the logged states (a thrust limit
        # below the load the log carried, say) is one the log rules out; draw twice as many and
        # keep the first ``draws`` the log allows
        knots = (_lag_of_share(run, out.coupled_fit, point, out.lag_fit)
                 if _split_prior(out.coupled_fit) else None)
        from trackan.calibrate import calibrate_slope

        out.slope_fit = sf = calibrate_slope(run, point, states=out.lag_fit.states)
        slo, shi = min(sf.interval[0], 0.0), max(sf.interval[1], 0.0)
        out.notes.append(f"residual load slope ∂d/∂ω {sf.slope:+.3g} V·s/rad "
                         f"[{sf.interval[0]:+.3g}, {sf.interval[1]:+.3g}] ({sf.status}; what "
                         "the plant leaves of the "
                         f"load's dependence on ω): the intervals draw it over [{slo:+.3g}, "
                         f"{shi:+.3g}]")
        cand = _draws(out.coupled_fit, point, 2 * draws, (lo, hi), knots, dt, (slo, shi))
        plants, dropped = _reproducible(run, cand)
        plants = plants[:draws]
        if dropped:
            out.notes.append(f"intervals: {dropped} of {len(cand)} plant draws are ruled out "
                             f"by the log (their model cannot reproduce the logged states); "
                             f"{len(plants)} kept")
        _predict_or_replay(out, run, controllers, used, point, kw, plants)
        return
    _predict_or_replay(out, run, controllers, used, point, kw, None)


def _predict_or_replay(out: Analysis, run: FieldRun, controllers: tuple[str, ...],
                       used: Mapping[str, Any], point: Any, kw: Mapping[str, Any],
                       plants: list[Any] | None) -> None:
    """The replays on the exact residual of ``point`` (coupled or side → drive) with the
    measured and noise-free metrics (`_noise_free`): with intervals over ``plants`` and the
    model-error term (`_model_error_term`, `trackan.predict.predict`) when draws are given,
    else — or when the intervals cannot be formed, said so — the point replay alone."""
    from trackan.engine import replay
    from trackan.errors import ReplayError

    exact = {**kw, "disturbance": "exact"}
    if plants is not None:
        from dataclasses import replace

        from trackan.predict import predict

        term = _model_error_term(out, run, controllers, used, point, kw)
        try:
            out.prediction = predict(run, controllers, dict(used), plants, point_plant=point,
                                     model_term=term, **exact)
            out.result = replace(out.prediction.result, metrics=out.prediction.metrics)
            _noise_free(out, run, controllers, used, point, exact)
            return
        except ReplayError as err:
            out.notes.append(f"no intervals: {err}")
    out.result = replay(run, controllers=controllers, gains=dict(used), plant=point, **exact)
    _noise_free(out, run, controllers, used, point, exact)


#: realisations of the sensor noise the coupled model-error term averages over
MODEL_TERM_DRAWS = 4


def _sensors(out: Analysis, run: FieldRun) -> tuple[Any, dict[str, float]]:
    """The log's sensor estimates (`trackan.identify.sensor.estimate_sensors`, once per
    analysis: kept in ``out.sensor``) and each track's ω noise σ_tot (0 where not finite).
    Raises `IdentificationError` as the estimate does."""
    from trackan.identify.sensor import estimate_sensors

    if out.sensor is None:
        out.sensor = estimate_sensors(run)
    est = out.sensor
    return est, {s: est[s].sigma_total if s in est and math.isfinite(est[s].sigma_total)
                 else 0.0 for s in SIDES}


def _model_error_term(out: Analysis, run: FieldRun, controllers: Sequence[str],
                      used: Mapping[str, Any], point: Any, kw: Mapping[str, Any]
                      ) -> dict[tuple[str, str], dict[str, float]] | None:
    """The model-error term of the intervals on the coupled plant and on the one-track
    fallback's (``point`` a side → drive mapping) (term 3 of `trackan.predict`),
    (controller, side) → metric → δ_m = |log(exact / split)|.

    The replay re-applies the residual the model leaves, and part of it is fast. The model's
    reading of that fast part is the sensors' noise: for a linear loop, noise inverted into
    the residual reaches any controller as the noise itself would (`_noise_free`). Read that way,
    the residual's slow part (Savitzky–Golay over `trackan.model.drive.SG_WINDOW_S`, as the
    one-track load) plus a fresh realisation of the noise the log's sensors show
    (`trackan.identify.sensor`: σ_tot per track) on what the controller sees must give each
    controller the metrics the exact residual gives, up to the noise's chance. Where the two
    readings disagree, the fast part holds something else — what the model gets wrong at the
    frequencies the logged controller drove at (a dead time that is not one, a thrust the slip
    does not follow), or a load faster than the window — and the log cannot say which reading
    is right: the disagreement is the term, per controller (a PID's tv_rate answers to that fast
    part, an SMC's hardly). For the logged controller it is its own replay against its log.
    Mean over `MODEL_TERM_DRAWS` noise realisations, whose spread — how much the metric of
    the next log moves with its own noise, which one replay cannot show — adds in quadrature
    (the split replays score ω as measured: plus the noise they add). A smooth log says
    little of a chattering controller's fast dynamics: that part is the dead time's interval
    (`calibrate_lag`, widened where the instruments disagree)."""
    import numpy as np
    from scipy.signal import savgol_filter

    from trackan.calibrate import logged_states
    from trackan.engine import replay
    from trackan.errors import ReplayError
    from trackan.model.drive import SG_ORDER, SG_WINDOW_S, invert_load, sg_window_samples
    from trackan.model.plant import invert
    from trackan.predict import INTERVAL_METRICS, _measured

    if kw.get("noise") is not None or kw.get("rate_hz") is not None:
        out.notes.append("no model-error term: the replays add a noise or a clock of their own "
                         "(--noise, --rate)")
        return None
    controllers = tuple(controllers)
    opts = {k: v for k, v in kw.items() if k not in ("noise", "seed", "disturbance")}
    window = opts.get("window")
    try:
        _, sig = _sensors(out, run)
        size = len(run.data)
        n = sg_window_samples(run.dt, SG_WINDOW_S, SG_ORDER)
        if size < n:
            out.notes.append(f"no model-error term: the log has {size} samples, fewer "
                             f"than the load's {n}-sample window")
            return None
        if isinstance(point, Mapping):  # one track: each drive's residual alone
            D = np.stack([invert_load(run.side(s, "omega"), run.side(s, "u"), run.dt,
                                      point[s]) for s in SIDES], axis=1)
        else:
            X, U = logged_states(run)
            D, _ = invert(X, U, point, run.dt)
        slow = savgol_filter(D, n, SG_ORDER, axis=0, mode="interp")
        dist = {"left": slow[:, 0], "right": slow[:, 1]}
        if D.shape[1] == 4:
            dist |= {"R": slow[:, 2], "Mz": slow[:, 3]}
        exact = replay(run, controllers=controllers, gains=dict(used), plant=point,
                       logged=False, disturbance="exact", **opts)
        ex = exact.metrics
        got: dict[tuple[str, str, str], list[float]] = {}
        split_verdicts: dict[tuple[str, str], set[str]] = {}
        for r in range(MODEL_TERM_DRAWS):
            noise = {s: sig[s] * np.random.default_rng([4099, r, i]).standard_normal(size)
                     for i, s in enumerate(SIDES)}
            res = replay(run, controllers=controllers, gains=dict(used), plant=point,
                         disturbance=dist, noise=noise, logged=False, **opts)
            for c in controllers:
                for s in SIDES:
                    split_verdicts.setdefault((c, s), set()).add(
                        str(res.metrics.loc[(c, s), "verdict"]))
                    # the exact replay's plant ω carries the log's noise (inverted into the
                    # residual); here the noise is the controller's only: score ω as measured
                    tr = res.trace(c, s)
                    w = tr["omega"].to_numpy(np.float64) + noise[s][:len(tr)]
                    mm = _measured(tr.index.to_numpy(np.float64),
                                   tr["omega_ref"].to_numpy(np.float64), w,
                                   tr["u"].to_numpy(np.float64), res.dt, window)
                    for k in INTERVAL_METRICS:
                        got.setdefault((c, s, k), []).append(float(mm[k]))
    except (ReplayError, IdentificationError, ValueError, KeyError) as err:
        out.notes.append(f"no model-error term: {err}")
        return None
    term: dict[tuple[str, str], dict[str, float]] = {}
    unmeasured: list[str] = []
    for c in controllers:
        for s in SIDES:
            row = term.setdefault((c, s), {})
            verdict = str(ex.loc[(c, s), "verdict"])
            if split_verdicts[(c, s)] != {verdict}:
                unmeasured.append(f"{c} {s} ({verdict} on the exact residual, "
                                  f"{'/'.join(sorted(split_verdicts[(c, s)]))} on the split)")
            for k in INTERVAL_METRICS:
                xs = np.asarray(got[(c, s, k)])
                split = float(np.mean(xs))
                full = float(cast(float, ex.loc[(c, s), k]))
                ok = (split > 0 and full > 0 and math.isfinite(split) and math.isfinite(full)
                      and bool(np.all(xs > 0)))
                # and the next log's own noise: the metric's spread over the realisations
                # (in log units), which the exact replay, one realisation, does not show
                spread = float(np.std(np.log(xs), ddof=1)) if ok and xs.size > 1 else 0.0
                row[k] = math.hypot(math.log(full / split), spread) if ok else 0.0
    worst = max((v, c, s, k) for (c, s), d in term.items() for k, v in d.items())
    out.notes.append("model-error term: each controller on the residual's slow part with a "
                     "fresh sensor noise, against the exact residual; largest |log ratio| "
                     f"{worst[0]:.3f} ({worst[1]} {worst[2]} {worst[3]})")
    if unmeasured:
        out.notes.append("model-error term: the two readings of the residual end differently "
                         f"for {'; '.join(unmeasured)}: the term there compares two regimes")
    return term


#: the metrics also given without the measurement's noise (``<metric>_noise_free``)
NOISE_FREE_METRICS = ("rmse", "maxe", "tv_rate")
#: realisations of the extra measurement noise the noise-free metrics are estimated with
NOISE_FREE_DRAWS = 4


def _noise_free(out: Analysis, run: FieldRun, controllers: tuple[str, ...],
                used: Mapping[str, Any], point: Any, kw: Mapping[str, Any]) -> None:
    """Add ``<metric>_noise_free`` columns to the replays' metrics: what each controller would
    show without the log's measurement noise.

    The default metrics are the measured ones: the log's sensor noise, inverted into the
    residual, reaches every replayed controller as it reached the logged one (for a linear
    loop a disturbance and a measurement error that are the same at the output give the same
    measured error S·e and the same command), as it will reach them on the next log. The noise
    of each track's ω (σ_tot, quantisation included: `trackan.identify.sensor`) is estimated
    from the log; the replays are run again with a second, independent realisation of it added
    to the ω the controllers see (`NOISE_FREE_DRAWS` times), and since independent
    contributions add in mean square, the noise-free value is ``sqrt(max(2·x² − mean(x₂²),
    0))`` (x the measured metric, x₂ with the extra noise). Checked against the simulator's
    runs driven with and without the sensor noise (tests/test_calibrate.py). The logged row has
    none."""
    from dataclasses import replace

    import numpy as np

    from trackan.engine import replay
    from trackan.errors import ReplayError

    if kw.get("noise") is not None:
        out.notes.append("no noise-free metrics: the replays already add a measurement noise "
                         "of their own (--noise)")
        return
    kw = {k: v for k, v in kw.items() if k not in ("noise", "seed")}
    try:
        est, sig = _sensors(out, run)
    except IdentificationError as err:
        out.notes.append(f"no noise-free metrics: {err}")
        return
    m = out.result.metrics.copy()
    n = len(run.data)
    sq: dict[str, Any] = {k: 0.0 for k in NOISE_FREE_METRICS}
    try:
        for r in range(NOISE_FREE_DRAWS):
            noise = {s: sig[s] * np.random.default_rng([7919, r, i]).standard_normal(n)
                     for i, s in enumerate(SIDES)}
            two = replay(run, controllers=controllers, gains=dict(used), plant=point,
                         noise=noise, logged=False, **kw).metrics
            for k in NOISE_FREE_METRICS:
                sq[k] = sq[k] + two[k].reindex(m.index).astype(np.float64) ** 2
    except ReplayError as err:
        out.notes.append(f"no noise-free metrics: {err}")
        return
    logged = m.index.get_level_values(0) == "logged"
    for k in NOISE_FREE_METRICS:
        x = m[k].astype(np.float64)
        v = np.sqrt(np.maximum(2.0 * x ** 2 - sq[k] / NOISE_FREE_DRAWS, 0.0))
        v[logged] = np.nan
        m[f"{k}_noise_free"] = v
    out.result = replace(out.result, metrics=m)
    parts = [f"{c} σ {e.sigma_total:.3g} {e.unit}" + (f" (step {e.q:.3g})" if e.q > 0 else "")
             for c, e in est.items() if c in SIDES]
    out.notes.append("metrics as the next log would measure them (the log's sensor noise "
                     "included); *_noise_free without it, from replays with that noise "
                     "added once more. Measured ω noise: " + "; ".join(parts))


#: body shares at which the dead time is calibrated again for the interval draws (the two
#: trade off: a lighter drive chatters as a longer dead time would)
SHARE_KNOTS = (0.1, 0.3, 0.5)


def _split_prior(fit: Any) -> bool:
    """Whether the log left the split of m_eff between drive and body to the prior."""
    from trackan.calibrate import split_determined

    return not split_determined(fit)


def _lag_of_share(run: FieldRun, fit: Any, point: Any, lag_fit: Any = None) -> list[float]:
    """The dead time calibrated on the point plant re-split at each of `SHARE_KNOTS` (on the
    states ``lag_fit`` inverted, when given)."""
    from trackan.calibrate import calibrate_lag, split_plant

    me = {s: float(fit.m_eff[s][0]) for s in SIDES}
    nn = {s: point.drive(s).n for s in SIDES}
    xs = lag_fit.states if lag_fit is not None else None
    return [calibrate_lag(run, split_plant(point, me, nn, sh), states=xs).lag
            for sh in SHARE_KNOTS]


def _draws(fit: Any, point: Any, n: int, lag_range: tuple[float, float],
           lag_knots: Sequence[float] | None = None, dt: float | None = None,
           slope_range: tuple[float, float] = (0.0, 0.0)) -> list[Any]:
    """Coupled plants spread as the log leaves them: the fit's own draws of the drives and the
    thrust; when the log does not split the effective inertia between drive and body, m_eff and
    n drawn as the log determines them (`CoupledFit.effective_draws`) and split over
    [0.1, 0.5] (around the prior of `trackan.calibrate.replay_plant`); the dead time uniform
    over its interval — about the dead time the log gives at the draw's split (``lag_knots``
    at `SHARE_KNOTS`, interpolated) when those are given, else about the point's; the
    residual load's slope uniform over ``slope_range`` (`trackan.calibrate.calibrate_slope`:
    the draw's drives damp by n + κ, so its residual is d − κ·ω)."""
    import numpy as np

    from trackan.calibrate import split_plant

    rng = np.random.default_rng(12345)
    prior_split = _split_prior(fit)
    out = []
    lag0 = point.lag
    top = 0.95 * dt if dt is not None else lag_range[1]
    # the split undetermined: m_eff and n as the log determines them (not the truncated m, M)
    eff = fit.effective_draws(n, seed=11) if prior_split else None
    for i, d in enumerate(fit.draws(n, seed=7)):
        off = float(rng.uniform(lag_range[0] - lag0, lag_range[1] - lag0))
        share = float(rng.uniform(0.1, 0.5)) if prior_split else None
        if share is None or eff is None:
            p = d.with_(lag=lag0 + off, substeps=point.substeps, slip_eps=point.slip_eps)
        else:
            me = {"left": max(float(eff[i, 0]), 1e-9), "right": max(float(eff[i, 1]), 1e-9)}
            nn = {"left": max(float(eff[i, 2]), 1e-9), "right": max(float(eff[i, 3]), 1e-9)}
            centre = (float(np.interp(share, SHARE_KNOTS, lag_knots)) if lag_knots is not None
                      else lag0)
            lag = min(max(centre + off, 0.0), top)
            p = split_plant(point, me, nn, share).with_(
                thrust_max=d.thrust_max, slip_scale=d.slip_scale, lag=lag)
        kap = float(rng.uniform(*slope_range)) if slope_range[1] > slope_range[0] else 0.0
        if kap:
            p = p.with_(left=DriveParams(p.left.m, max(p.left.n + kap, 1e-3 * p.left.n)),
                        right=DriveParams(p.right.m, max(p.right.n + kap, 1e-3 * p.right.n)))
        out.append(p)
    return out


def _reproducible(run: FieldRun, plants: list[Any]) -> tuple[list[Any], int]:
    """The plants whose discrete model can reproduce the logged states (the inversion the
    coupled replay needs), and how many could not."""
    from trackan.calibrate import logged_states
    from trackan.model.plant import DEFECT_TOL, invert

    X, U = logged_states(run)
    keep = []
    for p in plants:
        _, defect = invert(X, U, p, run.dt)
        if defect < DEFECT_TOL:
            keep.append(p)
    return keep, len(plants) - len(keep)
