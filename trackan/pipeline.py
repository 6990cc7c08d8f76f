"""One orchestration: open → identify → replay → sweep, for the CLI, the reports and batches.

`analyse` runs the steps asked for on one log (or FieldRun) and returns an `Analysis` holding
what each produced; the report renders an Analysis, a batch writes one per file, the CLI
prints one. Nothing here knows about screens, result folders or schedulers.

The plant rule, in one place (`choose_plant`): a plant given by the caller is used as it is;
else the identified one when identification ran and determined m and n on both sides; else the
nominal TR400 drive. `Analysis.plant_source` says which.

The plant model, in one place (`analyse`'s ``plant_model``): ``"one-track"`` (the default,
for now: the sweep does not run the coupled plant yet, and the replay and the sweep keep one
plant rule) or ``"auto"``/``"coupled"``, which replay on the coupled plant
(`trackan.model.plant`: both drives, their thrust on slip and the body)
when the log has both sides' ω and u and the body's ``v`` and ``yaw_rate`` and the coupled
identification (`trackan.identify.identify_coupled`) succeeds; then the controller that made
the log is found among the replayed ones (`trackan.calibrate.detect_logged`), the loop's dead
time is estimated from the log (`trackan.calibrate.calibrate_lag`), and each prediction has a 90 %
interval over the plant's uncertainty (`trackan.predict`). Otherwise the one-track plant of
`choose_plant`. `Analysis.plant_model` says which, and
its notes why.

The gains rule, in one place (`choose_gains`): ``"auto"`` (the default) designs gains for each
controller from the plant the replays use and the log's rate (`trackan.control.design_gains`:
a stated design rule per controller, checked stable); ``"paper"`` takes the paper's Table 1;
a mapping gives some controllers' gains, and the others get ``"auto"``.
`Analysis.gains_source` says, per controller, which and by what rule.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from trackan.errors import IdentificationError
from trackan.model.drive import DriveParams
from trackan.run import SIDES, FieldRun

__all__ = ["GAINS_CHOICES", "PLANT_MODELS", "Analysis", "SweepRequest", "analyse", "choose_gains",
           "choose_plant"]

#: The named gain choices (besides a mapping of gains).
GAINS_CHOICES = ("auto", "paper")
#: The plant models `analyse` can replay on.
PLANT_MODELS = ("auto", "coupled", "one-track")
#: Integration substeps of the coupled replay plant per control period (the slip is stiff:
#: 2 substeps moved the cross-controller RMSE errors on the simulator to 7 % / 42 %, 10 to
#: 3 % / 20 %; benchmarks/probe_coupled.py)
COUPLED_SUBSTEPS = 4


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
        prediction: the intervals (`trackan.predict.Prediction`), when they were computed.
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
    lag_fit: Any = None
    prediction: Any = None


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
    plant_model: str = "one-track",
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
        plant_model: ``"one-track"`` (default), ``"auto"`` or ``"coupled"`` (module docstring;
            ``"auto"`` falls back to one track quietly, ``"coupled"`` says why).
        interval_draws: plant draws for the coupled replay's intervals (0: none).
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
        if coupled is None:
            out.result = replay(run, controllers=tuple(controllers), gains=used,
                                plant=out.plant, **opts)
    elif controllers:
        out.notes.append("no replay: the run has no per-side reference ω_ref")
    if sweep is not None:
        from trackan.tune import Space
        from trackan.tune import sweep as run_sweep

        space = Space.from_mapping(sweep.controller, sweep.space)
        out.sweep = run_sweep(run, sweep.controller, space, method=sweep.method, n=sweep.n,
                              seed=sweep.seed, plant=out.plant, progress=False)
    return out


def _coupled(out: Analysis, run: FieldRun, plant_model: str, opts: Mapping[str, Any]) -> Any:
    """The coupled replay plant identified from ``run``, or None (with a note) when the log or
    the options do not allow it (module docstring)."""
    from trackan.calibrate import replay_plant
    from trackan.identify import identify_coupled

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
    if why is None:
        try:
            out.coupled_fit = identify_coupled(run)
        except IdentificationError as err:
            why = f"the coupled identification failed: {err}"
    if why is not None:
        if plant_model == "coupled":
            out.notes.append(f"coupled plant not possible ({why}): replayed on one track")
        else:
            out.notes.append(f"one-track plant: {why}")
        return None
    plant, notes = replay_plant(out.coupled_fit)
    bad = _implausible(plant, out.coupled_fit)
    if bad:
        out.notes.append(f"one-track plant: the coupled identification is not usable ({bad})")
        return None
    out.notes.extend(notes)
    return plant.with_(substeps=COUPLED_SUBSTEPS)


def _implausible(plant: Any, fit: Any) -> str | None:
    """Why a coupled fit cannot be replayed on, or None: a drive inertia that is a small part
    of the effective inertia m_eff the log determines, or a thrust curve that collapsed (a slip
    stiffness below the drive's own damping: the track would barely push)."""
    for s in SIDES:
        me = float(fit.m_eff[s][0])
        if not plant.drive(s).m >= 0.3 * me:
            return (f"{s} drive m = {plant.drive(s).m:.3g} is under 30 % of its effective "
                    f"inertia {me:.3g}")
    n = min(plant.left.n, plant.right.n)
    if not plant.slip_stiffness * plant.sprocket_radius >= 0.5 * n * 0.1:
        return (f"the thrust curve collapsed (slip stiffness {plant.slip_stiffness:.3g} V, "
                f"T_max {plant.thrust_max:.3g} V)")
    return None


def _coupled_replay(out: Analysis, run: FieldRun, controllers: tuple[str, ...],
                    used: Mapping[str, Any], plant: Any, opts: Mapping[str, Any],
                    draws: int, logged: tuple[str, Any] | None = None) -> None:
    """Detect the logged controller, estimate the dead time, replay on the coupled plant
    and put intervals on the predictions."""
    from trackan.calibrate import calibrate_lag, detect_logged, prior
    from trackan.engine import replay
    from trackan.errors import ReplayError

    kw = {k: v for k, v in opts.items() if k not in ("disturbance", "rate_hz", "sides")}
    u_max = float(kw.get("u_max", 24.0))
    dt = run.dt
    lag0, _ = prior(dt)
    try:
        who: str | None = None
        miss: dict[str, float] = {}
        if logged is not None:
            from trackan.control import coerce_gains

            lg = coerce_gains(logged[0], logged[1])
            who, miss = detect_logged(run, (logged[0],), {logged[0]: lg}, plant.with_(lag=lag0),
                                      u_max=u_max)
        if who is None:
            who, more = detect_logged(run, controllers, used, plant.with_(lag=lag0),
                                      u_max=u_max)
            miss.update(more)
    except ReplayError as err:
        out.notes.append(f"coupled plant not possible ({err}): replayed on one track")
        out.result = replay(run, controllers=controllers, gains=dict(used), plant=out.plant,
                            **opts)
        return
    out.logged_controller = who
    out.lag_fit = calibrate_lag(run, plant, controller=who)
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
        from trackan.predict import predict

        # rejection: a draw whose model cannot reproduce the logged states (a thrust limit
        # below the load the log carried, say) is one the log rules out; draw twice as many and
        # keep the first ``draws`` the log allows
        cand = _draws(out.coupled_fit, point, 2 * draws, (lo, hi))
        plants, dropped = _reproducible(run, cand)
        plants = plants[:draws]
        if dropped:
            out.notes.append(f"intervals: {dropped} of {len(cand)} plant draws are ruled out "
                             f"by the log (their model cannot reproduce the logged states); "
                             f"{len(plants)} kept")
        try:
            out.prediction = predict(run, controllers, dict(used), plants, point_plant=point,
                                     disturbance="exact", **kw)
            from dataclasses import replace

            out.result = replace(out.prediction.result, metrics=out.prediction.metrics)
            return
        except ReplayError as err:
            out.notes.append(f"no intervals: {err}")
    out.result = replay(run, controllers=controllers, gains=dict(used), plant=point, **kw)


def _draws(fit: Any, point: Any, n: int, lag_range: tuple[float, float]) -> list[Any]:
    """Coupled plants spread as the log leaves them: the fit's own draws of the drives and the
    thrust, the split of the effective inertia between drive and body over [0.1, 0.5] when the
    log does not determine it (the prior of `trackan.calibrate.replay_plant`), and the dead
    time uniform over its interval."""
    import numpy as np

    from trackan.calibrate import BODY_SHARE_PRIOR
    from trackan.model.drive import DriveParams

    rng = np.random.default_rng(12345)
    prior_split = not (fit.estimate.get("body_mass", 0.0) > 0
                       and fit.estimate.get("body_inertia", 0.0) > 0)
    out = []
    rs, half = point.sprocket_radius, point.track_gauge / 2
    for d in fit.draws(n, seed=7):
        lag = float(rng.uniform(*lag_range))
        share = float(rng.uniform(0.1, 0.5)) if prior_split else None
        if share is None:
            p = d.with_(lag=lag, substeps=point.substeps, slip_eps=point.slip_eps)
        else:
            # the fit's m is then m_eff: the point's m_eff, moved as the draw moves it
            me = {s: point.drive(s).m / (1 - BODY_SHARE_PRIOR) * d.drive(s).m
                  / max(fit.plant.drive(s).m, 1e-12) for s in SIDES}
            mass = share * 2 * (me["left"] + me["right"]) / 2 / rs
            p = point.with_(
                left=DriveParams((1 - share) * me["left"], d.left.n),
                right=DriveParams((1 - share) * me["right"], d.right.n),
                thrust_max=d.thrust_max, slip_scale=d.slip_scale, body_mass=mass,
                body_inertia=mass * half * half * 1.3, lag=lag)
        out.append(p)
    return out


def _reproducible(run: FieldRun, plants: list[Any]) -> tuple[list[Any], int]:
    """The plants whose discrete model can reproduce the logged states (the inversion the
    coupled replay needs), and how many could not."""
    from trackan.calibrate import logged_states
    from trackan.model.plant import invert

    X, U = logged_states(run)
    keep = []
    for p in plants:
        _, defect = invert(X, U, p, run.dt)
        if defect < 1e-6:
            keep.append(p)
    return keep, len(plants) - len(keep)
