"""One analysis of one log, for the CLI, the reports, the comparisons and the batches.

`analyse` reads as the flow it runs:

1. **open** the log (or take a FieldRun);
2. **identify** each drive (`trackan.identify.identify_drive`; a run that cannot be identified
   gets a note, not an error);
3. **choose the plant** once (`trackan.analysis.plant_choice.choose_plant`: a plant given, the
   coupled plant with the loop's dead time, the one-track fallback with the fast dynamics the
   log shows, or the one-track drives; `PlantChoice` says which and why);
4. **design the gains** once, for the plant chosen (`choose_gains`: ``"auto"`` designs each
   controller by its stated rule, `trackan.control.design_gains`; ``"paper"`` takes Table 1;
   a mapping gives some controllers' gains, the others get ``"auto"``);
5. **replay** every controller on that plant, on the log's references; on the coupled plant
   and the one-track fallback on the exact residual, after finding which controller made the
   log (`trackan.predict.logged.find_logged`), and
6. **predict**: intervals over the plant's draws and the model's error, the measured and
   noise-free metrics (`trackan.predict.forecast`);
7. **sweep** a gain space on the same plant, when asked (`trackan.analysis.sweep.sweep`).

The `Analysis` it returns holds what each step produced; the report renders one, a batch writes
one per file, the CLI prints one. Nothing here knows about screens, result folders or
schedulers. The options are one `trackan.analysis.options.ReplayOptions`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from trackan._progress import stage
from trackan.analysis.options import (
    DEFAULT_CONTROLLERS,
    GAINS_CHOICES,
    PLANT_MODELS,
    ReplayOptions,
)
from trackan.analysis.plant_choice import PlantChoice, choose_drives, choose_plant
from trackan.analysis.sweep import Space, SweepResult
from trackan.analysis.sweep import sweep as run_sweep
from trackan.control import coerce_gains, design_gains, spec
from trackan.engine import ReplayResult, replay
from trackan.engine.core import LOGGED, check_window
from trackan.errors import ConfigError, IdentificationError, ReplayError
from trackan.identify import identify_drive
from trackan.io import open_run
from trackan.model.drive import DriveParams
from trackan.predict.draws import coupled_draws
from trackan.predict.forecast import forecast
from trackan.predict.logged import find_logged
from trackan.predict.sensors import sensors_of
from trackan.run import SIDES, FieldRun

#: trackan's nominal drive (the paper's TR400: m0, n0), named in the marks' lines.
NOMINAL = DriveParams.nominal()

__all__ = ["GAINS_CHOICES", "NOMINAL_MARK", "PLANT_MODELS", "UNDETERMINED_MARK", "Analysis",
           "ReplayOptions", "SweepRequest", "analyse", "choose_drives", "choose_gains",
           "coupled_plant", "mark_verdicts", "not_from_log_of"]

#: The verdict of a replayed row on trackan's nominal TR400 drive: the log could not be
#: identified at all (no voltage, say), so the row's metrics rest on an assumption.
NOMINAL_MARK = "nominal plant"
#: The verdict of a replayed row on a plant the identification ran on but did not determine
#: (a side's m or n with too wide an interval): the nominal drive stands in for it.
UNDETERMINED_MARK = "plant not determined"


@dataclass(frozen=True)
class SweepRequest:
    """A sweep to run after the replays (`trackan.analysis.sweep.sweep` options)."""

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
        choice: the plant chosen (`trackan.analysis.plant_choice.PlantChoice`), when a replay
            or a sweep needed one.
        plant: side → the drive plant the replays used (one track; on the coupled plant the
            drive fit's).
        plant_source: ``"given"``, ``"identified"`` or ``"nominal"``.
        result: the replays (`trackan.engine.ReplayResult`), when they ran.
        sweep: the sweep (`trackan.analysis.sweep.SweepResult`), when it ran.
        gains_source: controller → where its replay gains came from (``"given"``,
            ``"paper (Table 1)"``, ``"auto: <the design rule>"``).
        identify_error: why the identification asked for could not be done, else None.
        notes: what could not be done and why (one line each), in the order of the flow.
        plant_model: ``"coupled"`` or ``"one-track"``: the plant the replays ran on.
        coupled_fit, coupled_plant, lag_fit, fast_fit: of the plant chosen (`PlantChoice`).
        logged_controller: the replayed controller found to have made the log, else None.
        slope_fit: the residual load's slope the coupled intervals were drawn over.
        prediction: the intervals (`trackan.predict.intervals.Prediction`), when formed.
        sensor: channel → `trackan.identify.sensor.SensorEstimate` (the log's measurement
            noise and quantisation), when the replays on the exact residual estimated it.
        not_from_log: what the replayed results rest on that the log did not determine (one
            line each; `not_from_log_of`); empty when every replayed row rests on the log or on
            a plant the caller gave. The replayed rows' verdicts then carry `mark` instead of
            ``ok`` (`mark_verdicts`).
        mark: the mark of those rows (`NOMINAL_MARK` or `UNDETERMINED_MARK`), else None.
        ref_derivative: how the replays took dω_ref/dt (`trackan.engine.core.REF_DERIVATIVES`):
            the rule under which the logged controller replays its log, when it was found;
            else the options' (``"central"`` by default).
    """

    run: FieldRun
    fit: Any = None
    choice: PlantChoice | None = None
    plant: dict[str, DriveParams] = field(default_factory=dict)
    plant_source: str = "nominal"
    result: ReplayResult | None = None
    sweep: SweepResult | None = None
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
    not_from_log: list[str] = field(default_factory=list)
    mark: str | None = None
    ref_derivative: str = "central"

    @property
    def determined(self) -> bool:
        """Whether the replayed results rest on what the log determines (or on a plant the
        caller gave): nothing in `not_from_log`."""
        return not self.not_from_log

    @property
    def proposed(self) -> str | None:
        """The replayed controller the paper proposes (`trackan.control.ControllerSpec.proposed`):
        the one Table 2's improvements are over."""
        if self.result is None:
            return None
        return next((c for c in self.result.gains if spec(c).proposed), None)

    def chose(self, choice: PlantChoice) -> None:
        """Record the plant chosen (its notes after the ones before)."""
        self.choice = choice
        self.plant, self.plant_source = dict(choice.drives), choice.source
        self.plant_model = choice.model
        self.coupled_fit, self.lag_fit, self.fast_fit = (choice.coupled_fit, choice.lag_fit,
                                                         choice.fast)
        self.coupled_plant = choice.coupled
        self.notes.extend(choice.notes)


def choose_gains(controllers: Sequence[str], gains: str | Mapping[str, Any] | None,
                 plant: Mapping[str, DriveParams], dt: float
                 ) -> tuple[dict[str, Any], dict[str, str]]:
    """The gains rule (step 4 of the module docstring): (controller → gains, controller →
    source). ``auto`` designs for the mean of the sides' (m, n)."""
    gains = "auto" if gains is None else gains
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


def analyse(
    source: FieldRun | str | Path,
    *,
    preset: str | None = None,
    signal_map: Any = None,
    vehicle: Any = None,
    identify: bool = True,
    load_model: str = "auto",
    controllers: Sequence[str] = DEFAULT_CONTROLLERS,
    gains: str | Mapping[str, Any] | None = "auto",
    plant: DriveParams | Mapping[str, DriveParams] | None = None,
    sweep: SweepRequest | None = None,
    replay_options: ReplayOptions | Mapping[str, Any] | None = None,
    plant_model: str = "auto",
    interval_draws: int = 24,
    logged: tuple[str, Any] | None = None,
) -> Analysis:
    """Open ``source`` and run the steps asked for (module docstring).

    Args:
        source: a FieldRun or the path of any supported log.
        preset, signal_map, vehicle: how to read a raw log (`trackan.io.open_run`).
        identify: identify the drive (needs ω and u on both sides).
        load_model: the identification's load model (`trackan.identify.identify_drive`).
        controllers: the controllers to replay (none: no replay).
        gains: ``"auto"``, ``"paper"`` or controller → gains (`choose_gains`; None is auto).
        plant: a plant for the replays instead of the rule of `choose_plant`.
        sweep: a sweep to run on the same plant.
        replay_options: how the replays run (`ReplayOptions`, or a mapping of its fields).
        plant_model: ``"auto"`` (default), ``"coupled"`` or ``"one-track"``.
        interval_draws: plant draws for the intervals (0: none).
        logged: (controller, gains) that made the log, when the caller knows it (checked
            against the log, not trusted; default: what the log's metadata says).
    """
    if plant_model not in PLANT_MODELS:
        raise ConfigError(f"plant_model must be one of {', '.join(PLANT_MODELS)}, got "
                          f"{plant_model!r}")
    opts = ReplayOptions.of(replay_options)
    if not isinstance(source, FieldRun):
        stage(f"reading {Path(source).name}")
    # a run from memory is put on its tick as a read one is (`FieldRun.on_tick`: jitter
    # aligned and said, gaps refused)
    run = source.on_tick() if isinstance(source, FieldRun) else open_run(
        Path(source), preset=preset, signal_map=signal_map, vehicle=vehicle)
    if opts.window is not None:  # a window the run cannot fill fails before any work
        check_window(run.t, opts.window)
    out = Analysis(run, ref_derivative=opts.ref_derivative)
    if identify:
        stage("identifying the drives (m, n, load)")
        try:
            out.fit = identify_drive(run, load_model=load_model)
        except IdentificationError as err:
            out.identify_error = str(err)
            out.notes.append(f"identification not possible: {err}")
    replays = bool(controllers) and all(f"{s}.omega_ref" in run.data.columns for s in SIDES)
    if controllers and not replays:
        out.notes.append("no replay: the run has no per-side reference ω_ref")
    if replays and opts.load_from_log and not all(
            f"{s}.{g}" in run.data.columns for s in SIDES for g in ("omega", "u")):
        opts = opts.with_(load="none")
        out.notes.append("no logged load: the log lacks ω or u of a side, so the replays "
                         "run against the plant without a load")
    out.plant, out.plant_source = choose_drives(plant, out.fit)
    if not (replays or sweep is not None):
        return out
    stage("choosing the plant (the coupled plant and the loop's dead time, when the log has "
          "the body's signals)")
    choice = choose_plant(run, out.fit, opts, given=plant, plant_model=plant_model,
                          identify=identify)
    out.chose(choice)
    if replays:
        dt = 1.0 / opts.rate_hz if opts.rate_hz else run.dt
        used, out.gains_source = choose_gains(controllers, gains, choice.design, dt)
        try:
            _replay(out, choice, tuple(controllers), used, opts, interval_draws, logged)
        except ReplayError as err:  # the coupled plant could not be replayed on
            out.logged_controller = out.prediction = out.slope_fit = None
            choice = choose_plant(run, out.fit, opts, given=plant, plant_model=plant_model,
                                  identify=identify, coupled_failed=str(err))
            out.chose(choice)
            used, out.gains_source = choose_gains(controllers, gains, choice.design, dt)
            _replay(out, choice, tuple(controllers), used, opts, interval_draws, None)
    if out.result is not None:
        out.not_from_log, out.mark = not_from_log_of(out)
        if out.mark is not None:
            out.result = mark_verdicts(out.result, out.mark)
    if sweep is not None:
        out.sweep = run_sweep(run, sweep.controller,
                              Space.from_mapping(sweep.controller, sweep.space),
                              method=sweep.method, n=sweep.n, seed=sweep.seed,
                              plant=choice.replay_plant, progress=False,
                              disturbance="exact" if choice.fast is not None else None,
                              ref_derivative=out.ref_derivative)
    return out


def _replay(out: Analysis, choice: PlantChoice, controllers: tuple[str, ...],
            used: Mapping[str, Any], opts: ReplayOptions, draws: int,
            logged: tuple[str, Any] | None) -> None:
    """Steps 5 and 6 on the plant chosen: the point replay on a one-track plant; on the coupled
    plant or the one-track fallback, the logged controller found (coupled), the plant's draws
    and the forecast on the exact residual."""
    run = out.run
    if not choice.exact:
        stage(f"replaying {', '.join(controllers)} on the log")
        out.result = replay(run, controllers=controllers, gains=dict(used), plant=choice.drives,
                            **opts.replay_kwargs())
        return
    plants: list[Any] | None = None
    if choice.coupled is not None and choice.lag_fit is not None:
        if logged is None and run.meta.logged_controller is not None:
            logged = (run.meta.logged_controller.name, dict(run.meta.logged_controller.gains))
        stage("finding which controller made the log")
        out.logged_controller, notes, rule = find_logged(
            run, controllers, used, choice.coupled, u_max=opts.u_max, logged=logged)
        out.notes.extend(notes)
        # the robot's rule for dω_ref/dt, under which its controller replays its log
        out.ref_derivative = rule
        opts = opts.with_(ref_derivative=rule)
        if draws >= 2:
            stage(f"drawing {draws} plants for the intervals")
            plants, out.slope_fit, notes = coupled_draws(run, choice.coupled_fit,
                                                         choice.coupled, choice.lag_fit, draws)
            out.notes.extend(notes)
    elif choice.fast is not None and draws >= 2:
        plants = choice.fast.draws(draws)
    stage("estimating the sensors' noise")
    sensors = sensors_of(run)
    out.sensor = sensors.estimate
    stage(f"replaying {', '.join(controllers)} on the log"
          + (f" and {len(plants)} plant draws" if plants else ""))
    fc = forecast(run, controllers, used, choice.replay_plant,
                  opts.replay_kwargs(plant_fixed=True), plants, sensors)
    out.result, out.prediction = fc.result, fc.prediction
    out.notes.extend(fc.notes)


def not_from_log_of(an: Analysis) -> tuple[list[str], str | None]:
    """What the replayed rows of ``an`` rest on that its log did not determine, one line each,
    and the mark their verdicts carry (None when nothing).

    The rule: the replays ran on the nominal TR400 drive (`choose_drives`' ``"nominal"``) —
    because the log could not be identified (`NOMINAL_MARK`) or because the identification
    did not determine both sides (`UNDETERMINED_MARK`); and the load, when the replays ran
    without the log's (the log lacks ω or u). A plant the caller gave is theirs, not an
    assumption of trackan's. The log's own row (`trackan.engine.core.LOGGED`) is measured and
    never marked."""
    if an.plant_source != "nominal":
        return [], None
    lines: list[str] = []
    if an.fit is None:
        why = an.identify_error or "identification was not run"
        lines.append(f"plant: trackan's nominal TR400 drive (m = {NOMINAL.m:g} V·s²/rad, "
                     f"n = {NOMINAL.n:g} V·s/rad), not this robot's: {why}")
        mark = NOMINAL_MARK
    else:
        bad = [f"{s} ({f.verdict})" for s, f in sorted(an.fit.sides.items())
               if f.verdict != "ok"] or ["a side"]
        lines.append(f"plant: the log did not determine the drive of {', '.join(bad)}; the "
                     f"replays ran on trackan's nominal TR400 drive (m = {NOMINAL.m:g} "
                     f"V·s²/rad, n = {NOMINAL.n:g} V·s/rad) instead")
        mark = UNDETERMINED_MARK
    res = an.result
    if res is not None and res.disturbance == "none":
        lines.append("load: none — the log lacks ω or u of a side, so its load is not known "
                     "and the replays ran without one")
    return lines, mark


def mark_verdicts(result: ReplayResult, mark: str) -> ReplayResult:
    """``result`` with every replayed row's verdict carrying ``mark``: ``ok`` becomes the mark,
    any other verdict ``<verdict>, <mark>``; the log's own rows are left as measured."""
    met = result.metrics.copy()
    ctl = met.index.get_level_values(0)
    rows = ctl != LOGGED
    met.loc[rows, "verdict"] = [mark if v == "ok" else f"{v}, {mark}"
                                for v in met.loc[rows, "verdict"]]
    return dataclasses.replace(result, metrics=met)


def coupled_plant(source: FieldRun | str | Path, plant_model: str = "auto", *,
                  preset: str | None = None, signal_map: Any = None, vehicle: Any = None
                  ) -> Analysis:
    """The plant a sweep of ``source`` runs on, without replaying anything
    (``Analysis.choice``; ``Analysis.coupled_plant`` when it is the coupled plant, else
    ``Analysis.plant``, the fallback's with ``Analysis.fast_fit`` when the log allows it), with
    the notes saying why; on the coupled plant also the logged controller and the rule for the
    reference's derivative it ran (``Analysis.ref_derivative``: what the sweep replays with)."""
    if plant_model not in PLANT_MODELS:
        raise ConfigError(f"plant_model must be one of {', '.join(PLANT_MODELS)}, got "
                          f"{plant_model!r}")
    out = analyse(source, controllers=(), preset=preset, signal_map=signal_map,
                  vehicle=vehicle)
    choice = choose_plant(out.run, out.fit, ReplayOptions(), plant_model=plant_model)
    out.chose(choice)
    out.not_from_log, out.mark = not_from_log_of(out)
    if choice.coupled is not None and choice.lag_fit is not None:
        # the robot's rule for dω_ref/dt, found as `analyse` finds it (the default
        # controllers with their designed gains, and the one the log names), so a sweep
        # replays as the replay does
        run = out.run
        used, _ = choose_gains(DEFAULT_CONTROLLERS, "auto", choice.design, run.dt)
        logged = (None if run.meta.logged_controller is None else
                  (run.meta.logged_controller.name, dict(run.meta.logged_controller.gains)))
        stage("finding which controller made the log")
        out.logged_controller, notes, out.ref_derivative = find_logged(
            run, DEFAULT_CONTROLLERS, used, choice.coupled, logged=logged)
        out.notes.extend(notes)
    return out
