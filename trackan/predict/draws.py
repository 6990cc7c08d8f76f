"""The coupled plants the intervals are drawn over: spread as the log leaves the plant
(`coupled_draws`), the ones the log rules out rejected."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from trackan.identify._states import logged_states
from trackan.identify.deadtime import LagFit, calibrate_lag
from trackan.identify.replay_plant import split_determined, split_plant
from trackan.identify.slope import SlopeFit, calibrate_slope
from trackan.model.drive import DriveParams
from trackan.model.plant import DEFECT_TOL, CoupledPlant, invert_many
from trackan.run import SIDES, FieldRun

__all__ = ["SHARE_KNOTS", "coupled_draws"]


def coupled_draws(run: FieldRun, fit: Any, point: CoupledPlant, lag_fit: LagFit, n: int
                  ) -> tuple[list[CoupledPlant], SlopeFit, list[str]]:
    """``n`` coupled plants for the intervals (`_draws`), the residual load's slope they are
    drawn over (`trackan.identify.slope.calibrate_slope`) and the notes. A draw whose model
    cannot reproduce the logged states (a thrust limit below the load the log carried, say) is
    one the log rules out: twice as many are drawn and the first ``n`` the log allows kept."""
    notes: list[str] = []
    lo, hi = lag_fit.interval
    knots = _lag_of_share(run, fit, point, lag_fit) if _split_prior(fit) else None
    if knots is not None and point.sensor == "mean":  # the sensor holds half a period of it
        knots = [max(x - run.dt / 2.0, 0.0) for x in knots]
    sf = calibrate_slope(run, point, states=lag_fit.states)
    slo, shi = min(sf.interval[0], 0.0), max(sf.interval[1], 0.0)
    notes.append(f"residual load slope ∂d/∂ω {sf.slope:+.3g} V·s/rad "
                 f"[{sf.interval[0]:+.3g}, {sf.interval[1]:+.3g}] ({sf.status}; what the plant "
                 f"leaves of the load's dependence on ω): the intervals draw it over "
                 f"[{slo:+.3g}, {shi:+.3g}]")
    cand = _draws(fit, point, 2 * n, (lo, hi), knots, run.dt, (slo, shi))
    if len(cand) < 2 * n:
        notes.append(f"intervals: {2 * n - len(cand)} of {2 * n} plant draws have an inertia or "
                     "a damping <= 0 (what the log leaves of m_eff and n reaches 0): rejected")
    plants, dropped = _reproducible(run, cand)
    plants = plants[:n]
    if dropped:
        notes.append(f"intervals: {dropped} of {len(cand)} plant draws are ruled out by the log "
                     f"(their model cannot reproduce the logged states); {len(plants)} kept")
    return plants, sf, notes


#: body shares at which the dead time is calibrated again for the interval draws (the two
#: trade off: a lighter drive chatters as a longer dead time would)
SHARE_KNOTS = (0.1, 0.3, 0.5)


def _split_prior(fit: Any) -> bool:
    """Whether the log left the split of m_eff between drive and body to the prior."""
    return not split_determined(fit)


def _lag_of_share(run: FieldRun, fit: Any, point: Any, lag_fit: Any = None) -> list[float]:
    """The dead time calibrated on the point plant re-split at each of `SHARE_KNOTS` (on the
    states ``lag_fit`` inverted, when given)."""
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
    [0.1, 0.5] (around the prior of `trackan.identify.replay_plant.replay_plant`); the dead
    time uniform over its interval — about the dead time the log gives at the draw's split
    (``lag_knots`` at `SHARE_KNOTS`, interpolated) when those are given, else about the point's; the
    residual load's slope uniform over ``slope_range`` (`trackan.identify.slope.calibrate_slope`:
    the draw's drives damp by n + κ, so its residual is d − κ·ω). A draw of m_eff or n <= 0
    is no drive: it is rejected (fewer than ``n`` come back), never clipped to a tiny value."""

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
            p = d.with_(lag=lag0 + off, substeps=point.substeps, slip_eps=point.slip_eps,
                        sensor=point.sensor)
        else:
            if not bool(np.all(eff[i] > 0)):
                continue  # an inertia or a damping <= 0 is no drive: rejected, not clipped
            me = {"left": float(eff[i, 0]), "right": float(eff[i, 1])}
            nn = {"left": float(eff[i, 2]), "right": float(eff[i, 3])}
            centre = (float(np.interp(share, SHARE_KNOTS, lag_knots)) if lag_knots is not None
                      else lag0)
            lag = min(max(centre + off, 0.0), top)
            p = split_plant(point, me, nn, share).with_(
                thrust_max=d.thrust_max, slip_scale=d.slip_scale, lag=lag, sensor=point.sensor)
        kap = float(rng.uniform(*slope_range)) if slope_range[1] > slope_range[0] else 0.0
        if kap:
            p = p.with_(left=DriveParams(p.left.m, max(p.left.n + kap, 1e-3 * p.left.n)),
                        right=DriveParams(p.right.m, max(p.right.n + kap, 1e-3 * p.right.n)))
        out.append(p)
    return out


def _reproducible(run: FieldRun, plants: list[Any]) -> tuple[list[Any], int]:
    """The plants whose discrete model can reproduce the logged states (the inversion the
    coupled replay needs), and how many could not."""
    X, U = logged_states(run)
    keep = [p for p, inv in zip(plants, invert_many(X, U, plants, run.dt), strict=True)
            if inv is not None and inv[1] < DEFECT_TOL]
    return keep, len(plants) - len(keep)
