"""The plant an analysis replays on, chosen once (`choose_plant`), with its reasons.

The rule, in order:

1. **A plant the caller gave** (``plant=``): each side's drive as given, one track.
2. **The coupled plant** (``plant_model`` ``"auto"`` or ``"coupled"``; `trackan.model.plant`:
   both drives, their thrust on slip and the body) when the log has both sides' ω and u and the
   body's ``v`` and ``yaw_rate`` without gaps, the options keep the log's load, clock and both
   sides, and the coupled identification and the loop's dead time
   (`trackan.identify.replay_plant.identify_with_dead_time`) give a plant whose thrust did not
   collapse.
3. **The one-track fallback** (``"auto"`` only): each drive with ``n`` of the drive fit and the
   inertia and dead time its controller meets, estimated from the log
   (`trackan.identify.one_track.calibrate_one_track`), when the log has both sides' ω and u
   without gaps and the options keep the log's load, clock and both sides.
4. **The one-track plant** of the drive fit (`choose_drives`: the identified drives when the fit
   determined both sides, else the nominal TR400 drive), under the logged load as a time series.

`PlantChoice` holds what was chosen, the drives the gains are designed for (the drive fit's, or
the fallback's on its plant) and the notes saying why each step above was or was not taken.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

from trackan.analysis.options import ReplayOptions
from trackan.errors import IdentificationError
from trackan.identify.coupled import CoupledFit
from trackan.identify.deadtime import LagFit
from trackan.identify.drive import DriveFit
from trackan.identify.one_track import FastFit, calibrate_one_track
from trackan.identify.replay_plant import identify_with_dead_time
from trackan.model.drive import DriveParams
from trackan.model.plant import CoupledPlant
from trackan.run import SIDES, FieldRun

__all__ = ["COUPLED_SUBSTEPS", "PlantChoice", "choose_drives", "choose_plant"]

#: Integration substeps of the coupled replay plant per control period. The slip is stiff, but
#: the dead time calibrated on the same discrete model takes up what a coarse step misses: on
#: the independent robot (benchmarks/bench_indep.py, encoder counts) 2 substeps gave RMSE errors
#: 2.6 % / 10.8 % (median / worst) and 4 gave 2.8 % / 10.5 %, at 1.4× the sweep speed
#: (benchmarks/bench_replay.py: AITSM 5.5e7 against 3.9e7 controller-steps/s)
COUPLED_SUBSTEPS = 2


@dataclass(frozen=True)
class PlantChoice:
    """The plant an analysis replays on.

    Attributes:
        model: ``"coupled"`` or ``"one-track"``.
        drives: side → the one-track drive (on the coupled plant: the drive fit's, for the
            design and the stability table).
        source: where ``drives`` came from: ``"given"``, ``"identified"`` or ``"nominal"``;
            ``"identified"`` on the coupled plant.
        coupled: the coupled plant with the loop's dead time, when ``model == "coupled"``.
        fast: the one-track fallback's fast dynamics, when the replays run on it.
        coupled_fit: the coupled identification, when it ran.
        lag_fit: the loop's dead time on the coupled plant, when it was calibrated.
        design: side → the drive the gains are designed for.
        notes: why the plant is this one (one line each).
    """

    model: str
    drives: Mapping[str, DriveParams]
    source: str
    design: Mapping[str, DriveParams]
    coupled: CoupledPlant | None = None
    fast: FastFit | None = None
    coupled_fit: CoupledFit | None = None
    lag_fit: LagFit | None = None
    notes: tuple[str, ...] = ()

    @property
    def exact(self) -> bool:
        """Whether the replays run on the exact residual of the plant's own model (the coupled
        plant and the one-track fallback), with intervals and the measured metrics."""
        return self.coupled is not None or self.fast is not None

    @property
    def replay_plant(self) -> CoupledPlant | Mapping[str, DriveParams]:
        """What `trackan.engine.replay` takes as ``plant``."""
        return self.coupled if self.coupled is not None else self.drives


def choose_drives(given: DriveParams | Mapping[str, DriveParams] | None, fit: DriveFit | None
                  ) -> tuple[dict[str, DriveParams], str]:
    """The one-track drives (step 1 and 4 of the module docstring): (side → drive, source)."""
    if given is not None:
        if isinstance(given, DriveParams):
            return {s: given for s in SIDES}, "given"
        return dict(given), "given"
    if fit is not None:
        ident = fit.params()
        if set(ident) == set(SIDES):
            return ident, "identified"
    return {s: DriveParams.nominal() for s in SIDES}, "nominal"


def choose_plant(run: FieldRun, fit: DriveFit | None, options: ReplayOptions, *,
                 given: DriveParams | Mapping[str, DriveParams] | None = None,
                 plant_model: str = "auto", identify: bool = True,
                 coupled_failed: str | None = None) -> PlantChoice:
    """The plant rule of the module docstring, applied once; ``coupled_failed``: why the
    coupled plant, chosen before, could not be replayed on (then steps 3 and 4)."""
    drives, source = choose_drives(given, fit)
    notes: list[str] = []
    if given is not None or not identify:
        return PlantChoice("one-track", drives, source, drives)
    cfit = None
    if coupled_failed is not None:
        notes.append(f"coupled plant not possible ({coupled_failed}): replayed on one track")
    elif plant_model != "one-track":
        cfit, plant, lag_fit = _coupled(run, options, plant_model, notes)
        if plant is not None and lag_fit is not None:
            lo, hi = lag_fit.interval
            notes.append(f"loop dead time {lag_fit.lag * 1e3:.2f} ms [{lo * 1e3:.2f}, "
                         f"{hi * 1e3:.2f}] ({lag_fit.status}; from the log's residual and "
                         f"commands)")
            plant, lag_fit = with_sensor(plant, lag_fit, run.dt, options.sensor, notes)
            return PlantChoice("coupled", drives, "identified", drives, plant, None, cfit,
                               lag_fit, tuple(notes))
    if options.sensor != "auto":
        notes.append(f"sensor {options.sensor!r} not used: it is a property of the coupled "
                     f"plant, and this replay runs on one track (ω as logged)")
    if plant_model == "auto":
        fast = _fast(run, options, drives, source, notes)
        if fast is not None:
            return PlantChoice("one-track", dict(fast.plant), source, dict(fast.plant), None,
                               fast, cfit, None, tuple(notes))
    return PlantChoice("one-track", drives, source, drives, coupled_fit=cfit, notes=tuple(notes))


def _coupled(run: FieldRun, options: ReplayOptions, plant_model: str, notes: list[str]
             ) -> tuple[CoupledFit | None, CoupledPlant | None, LagFit | None]:
    """Step 2: the coupled fit, the plant with its dead time and the dead time's fit; the plant
    None (with a note saying why) when it is not one to replay on."""
    cols = run.data.columns
    need = [f"{s}.{g}" for s in SIDES for g in ("omega", "u")] + ["v", "yaw_rate"]
    missing = [c for c in need if c not in cols]
    why = None
    if missing:
        why = f"the log has no {', '.join(missing)}"
    elif not options.load_from_log or not options.log_clock_both_sides:
        why = "the options ask for a one-track replay (a given load, another rate or one side)"
    elif not run.data[need].notna().all().all():
        why = "the log has gaps in the signals the coupled plant needs"
    if why is None:
        try:
            cfit, plant, lag_fit, more = identify_with_dead_time(run, substeps=COUPLED_SUBSTEPS)
        except IdentificationError as err:
            why = f"the coupled identification failed: {err}"
        else:
            bad = _implausible(plant)
            if bad is None:
                notes.extend(more)
                return cfit, plant, lag_fit
            notes.append(f"one-track plant: the coupled identification is not usable ({bad})")
            return cfit, None, None
    notes.append(f"coupled plant not possible ({why}): replayed on one track"
                 if plant_model == "coupled" else f"one-track plant: {why}")
    return None, None, None


def with_sensor(plant: CoupledPlant, lag_fit: LagFit, dt: float, sensor: str,
                notes: list[str]) -> tuple[CoupledPlant, LagFit]:
    """The coupled plant on the sensor the log's ω came from (`ReplayOptions.sensor`). The
    dead time calibrated on the log is the whole loop's; a period-mean sensor (encoder counts
    differenced per period) is half a period of it, which the plant then leaves to the sensor:
    its dead time and interval move down by dt/2 (not below 0)."""
    half = dt / 2.0
    mean = (lag_fit.status == "ok" and lag_fit.lag >= half) if sensor == "auto" else (
        sensor == "mean")
    if not mean:
        return plant, lag_fit
    lo, hi = lag_fit.interval
    moved = replace(lag_fit, lag=max(lag_fit.lag - half, 0.0),
                    interval=(max(lo - half, 0.0), max(hi - half, 0.0)))
    why = "; the log's dead time is at least half a period" if sensor == "auto" else ""
    notes.append(f"ω read as the mean over each period (encoder counts differenced{why}): the "
                 f"replays' controllers see that mean, and the plant keeps "
                 f"{moved.lag * 1e3:.2f} ms of the dead time")
    return plant.with_(sensor="mean", lag=moved.lag), moved


def _implausible(plant: CoupledPlant) -> str | None:
    """Why a coupled fit cannot be replayed on, or None: a thrust curve that collapsed (a slip
    stiffness below the drive's own damping: the track would barely push). A drive inertia
    that is a small part of m_eff is not refused here:
    `trackan.identify.replay_plant.replay_plant` splits such a fit by its prior."""
    n = min(plant.left.n, plant.right.n)
    if not plant.slip_stiffness * plant.sprocket_radius >= 0.5 * n * 0.1:
        return (f"the thrust curve collapsed (slip stiffness {plant.slip_stiffness:.3g} V, "
                f"T_max {plant.thrust_max:.3g} V)")
    return None


def _fast(run: FieldRun, options: ReplayOptions, drives: Mapping[str, DriveParams],
          source: str, notes: list[str]) -> FastFit | None:
    """Step 3: the one-track fallback's fast dynamics, or None — with a note saying why, unless
    the caller gave a load of their own (nothing to fall back from)."""
    if not options.load_from_log:
        return None
    need = [f"{s}.{g}" for s in SIDES for g in ("omega", "u")]
    why = None
    if not options.log_clock_both_sides:
        why = "the options ask for another clock or one side"
    elif any(c not in run.data.columns for c in need):
        why = "the log lacks a side's ω or u"
    elif not np.isfinite(run.data[need].to_numpy(dtype=np.float64)).all():
        why = "the log has gaps or non-finite values in ω or u"
    if why is not None:
        notes.append(f"no one-track fallback with the log's fast dynamics ({why}): the "
                     "one-track plant under the logged load as a time series")
        return None
    fast = calibrate_one_track(run, drives, sources={s: source for s in SIDES})
    notes.extend(fast.notes)
    return fast
