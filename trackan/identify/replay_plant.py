"""The coupled plant to replay on: the identification and the loop's dead time, each with the
other (`identify_with_dead_time`), and the split of the effective inertia between drive and body
where the log does not determine it (`replay_plant`, `split_plant`)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from typing import Any

import numpy as np

from trackan.errors import IdentificationError
from trackan.identify._states import lag_states, logged_states
from trackan.identify.coupled import identify_coupled
from trackan.identify.deadtime import LagFit, calibrate_lag, prior
from trackan.model.drive import DriveParams
from trackan.model.plant import DEFECT_TOL, CoupledPlant, invert
from trackan.run import SIDES, FieldRun

__all__ = ["identify_with_dead_time", "replay_plant", "split_determined", "split_plant"]

#: share of the effective inertia given to the body when the log does not split m and M
BODY_SHARE_PRIOR = 0.3


#: a drive inertia under this share of the effective inertia m_eff is not a split the log
#: determines: on a noisy SMC log the fit gave the drive 13 % of m_eff and the body the rest
MIN_DRIVE_SHARE = 0.3


def split_determined(fit: Any) -> bool:
    """Whether the coupled fit's split of m_eff between drive and body is one to replay on: M,
    I and both drives' m positive, and each m at least `MIN_DRIVE_SHARE` of its m_eff."""
    est = fit.estimate
    return bool(est.get("body_mass", 0.0) > 0 and est.get("body_inertia", 0.0) > 0 and all(
        est.get(f"{s}.m", 0.0) >= MIN_DRIVE_SHARE * float(fit.m_eff[s][0]) > 0
        for s in SIDES))


def replay_plant(fit: Any) -> tuple[CoupledPlant, tuple[str, ...]]:
    """The coupled plant to replay on from an identification (`trackan.identify.CoupledFit`):
    its point plant, except where the log did not determine the split of the effective inertia
    m_eff = m + M·r_s/2 between drive and body and the estimate is not one to replay on
    (`split_determined`: M or I not positive, or a drive's m a small part of its m_eff): then
    m_eff is kept and split by a stated prior (`BODY_SHARE_PRIOR` to the body),
    the yaw inertia from the body mass and the gauge (a uniform box), and the notes say so."""
    p: CoupledPlant = fit.plant
    notes: list[str] = []
    if split_determined(fit):
        return p, ()
    me = {s: float(fit.m_eff[s][0]) for s in SIDES}
    bad = [f"{s} m_eff {me[s]:.3g} V·s²/rad" for s in SIDES if not me[s] > 0]
    bad += [f"{s} n {p.drive(s).n:.3g} V·s/rad" for s in SIDES if not p.drive(s).n > 0]
    if bad:  # no drive to split: the caller replays on one track, and says why
        raise IdentificationError(
            f"the coupled fit leaves no positive effective inertia or damping to replay on "
            f"({', '.join(bad)}): the log does not determine them")
    small = [s for s in SIDES if 0 < fit.estimate.get(f"{s}.m", 0.0) < MIN_DRIVE_SHARE * me[s]]
    why = (f" ({', '.join(small)} drive m under {100 * MIN_DRIVE_SHARE:.0f} % of m_eff: the "
           "fit handed the drive's inertia to the body)" if small else "")
    notes.append(f"the log does not split the effective inertia between drive and body{why}: "
                 f"m_eff kept, {100 * BODY_SHARE_PRIOR:.0f} % of it given to the body (a "
                 f"prior), the yaw inertia from the body mass and the gauge")
    return split_plant(p, me, {s: p.drive(s).n for s in SIDES}, BODY_SHARE_PRIOR), tuple(notes)


def split_plant(p: CoupledPlant, m_eff: Mapping[str, float], n: Mapping[str, float],
                share: float) -> CoupledPlant:
    """``p`` with each side's effective inertia ``m_eff`` split: ``share`` of it to the body
    (M = share·2·mean(m_eff)/r_s, so that m + M·r_s/2 = m_eff on average), the rest the drive's
    m; the yaw inertia that of a uniform box of the body mass over the gauge (×1.3)."""

    rs, half = p.sprocket_radius, p.track_gauge / 2
    mass = share * 2 * (m_eff["left"] + m_eff["right"]) / 2 / rs
    return p.with_(left=DriveParams((1 - share) * m_eff["left"], n["left"]),
                   right=DriveParams((1 - share) * m_eff["right"], n["right"]),
                   body_mass=mass, body_inertia=mass * half * half * 1.3)


#: the substeps per period tried for the coupled plant, fewest first
SUBSTEP_CHOICES = (2, 4, 8, 16)


def _substeps(run: FieldRun, plant: CoupledPlant, least: int) -> int | None:
    """The fewest substeps (of `SUBSTEP_CHOICES`, at least ``least``) at which the discrete
    model reproduces the logged states under ``plant`` (a stiff slip needs finer steps), or
    None."""
    X, U = logged_states(run)
    for n in (k for k in SUBSTEP_CHOICES if k >= least):
        _, defect = invert(X, U, plant.with_(substeps=n), run.dt)
        if defect < DEFECT_TOL:
            return n
    return None


def _precise_lag(run: FieldRun, plant: CoupledPlant, denoised: np.ndarray) -> LagFit:
    """`calibrate_lag` on the logged states and on the body-denoised ones (`lag_states`):
    both are consistent (the instruments reach neither the body's sensor noise nor the
    denoiser's smoothing), so the one the log determines more precisely — the narrower 90 %
    interval of the two that are determined, before the instruments' scale factor
    (`LagFit.precision`) — is kept, and said so. The denoiser wins where the
    body's noise swamps a smooth log's moments (a noisy PID log on the simulator: 2.4 ms
    [1.5, 3.3] against 6.0 ms [1.8, 9.5]); where the body's signals are clean enough, smoothing
    them only takes real motion out of the residual, and the logged states win (5.7 ms
    [5.4, 6.0] against 6.3 ms [5.9, 6.8] on a log of the independent robot). A denoised
    estimate at no dead time does not compete: its interval is cut at 0."""
    raw = calibrate_lag(run, plant)
    if np.array_equal(denoised, logged_states(run)[0]):  # nothing was denoised
        return raw
    den = calibrate_lag(run, plant, states=denoised)
    # an estimate at no dead time has an interval cut at 0, narrower than what the log says
    # (an SMC log: 0.00 [0.00, 0.10] on the denoised states against 0.88 [0.78, 0.98]): it
    # does not win on width
    if den.status != "ok" or den.lag <= 0.0 or (
            raw.status == "ok" and raw.precision <= den.precision):
        return raw
    return replace(den, notes=(*den.notes, "on the body's denoised states (the stretches "
                                           f"agree closer: {den.precision * 1e3:.3g} ms "
                                           f"wide against {raw.precision * 1e3:.3g} ms "
                                           "on the logged ones)"))


def identify_with_dead_time(run: FieldRun, *, window: tuple[float, float] | None = None,
                            substeps: int = 2) -> tuple[Any, CoupledPlant, LagFit,
                                                        tuple[str, ...]]:
    """The coupled identification and the loop's dead time, each with the other.

    The fit (`trackan.identify.identify_coupled`) assumes a command acts at once; the dead time
    (`calibrate_lag`) needs a plant. So: fit as if without dead time, calibrate the dead time on
    that plant, fit again with the period's mean command under that dead time, and calibrate
    once more on the new plant. On logs whose speed is differenced from encoder counts (half a
    period of delay) the second fit moves the effective inertia m_eff by 5–12 % — to within
    2 % of an independent robot model's, on both sides alike, where the first fit split them
    by 12 % (benchmarks/bench_indep.py). The plant integrates with ``substeps`` per period, or
    the fewest more (`SUBSTEP_CHOICES`) at which it reproduces the log (a stiff slip needs
    finer steps; said so). Returns the fit, the replay plant (`replay_plant`, with the final
    dead time), the dead-time fit and the notes. Raises `IdentificationError` when no substep
    count reproduces the log."""

    def steps(p: CoupledPlant) -> int:
        n = _substeps(run, p, substeps)
        if n is None:
            raise IdentificationError(
                f"{run.meta.source}: the identified coupled plant cannot reproduce the logged "
                f"states at up to {SUBSTEP_CHOICES[-1]} substeps per period")
        return n

    fit = identify_coupled(run, window=window)
    plant, _ = replay_plant(fit)
    plant = plant.with_(lag=prior(run.dt)[0])
    xs = lag_states(run)
    first = _precise_lag(run, plant.with_(substeps=steps(plant)), xs)
    if first.status == "ok" and first.lag > 0:
        fit = identify_coupled(run, window=window, dead_time=first.lag)
    plant, notes = replay_plant(fit)
    plant = plant.with_(lag=first.lag)
    n = steps(plant)
    lag = _precise_lag(run, plant.with_(substeps=n), xs)
    plant = plant.with_(substeps=n, lag=lag.lag)
    n2 = steps(plant)
    if n2 != n:
        plant = plant.with_(substeps=n2)
    if plant.substeps != substeps:
        notes = (*notes, f"the coupled plant integrates with {plant.substeps} substeps per "
                         f"period (the slip is too stiff for {substeps})")
    return fit, plant, lag, notes
