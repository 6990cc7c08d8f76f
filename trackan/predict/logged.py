"""Which controller made the log (`detect_logged`): on the coupled plant with the exact residual
the controller that made the log replays its command sample for sample; any other does not."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from trackan.control import coerce_gains
from trackan.engine import replay
from trackan.engine.core import REF_DERIVATIVES
from trackan.model.plant import CoupledPlant
from trackan.run import SIDES, FieldRun

__all__ = ["detect_logged", "find_logged"]

#: relative RMS difference of the replayed and logged command changes (Δu) below which a
#: controller is the one that made the log: the exact replay matches to ~1e-12 when the replay
#: feeds it the reference derivative the robot used; a robot that differenced its reference
#: otherwise (a path follower's backward difference) misses by far more, and is then not
#: recognised (the dead time stays at its prior, said so); the best must also be clearly ahead
#: of the next (`SEPARATION`)
MATCH_TOL = 0.05
SEPARATION = 3.0


def detect_logged(run: FieldRun, controllers: Sequence[str], gains: Mapping[str, Any],
                  plant: CoupledPlant, *, u_max: float = 24.0, tol: float = MATCH_TOL,
                  ref_derivative: str = "central") -> tuple[str | None, dict[str, float]]:
    """The controller among ``controllers`` (with ``gains``) that made the log, or None; and
    each candidate's mismatch: the RMS difference of the replayed and logged command changes
    Δu, relative to the RMS of the logged Δu. The replays take dω_ref/dt by
    ``ref_derivative`` (`trackan.engine.replay`)."""
    res = replay(run, controllers=tuple(controllers), gains=dict(gains), plant=plant,
                 u_max=u_max, logged=False, ref_derivative=ref_derivative)
    miss: dict[str, float] = {}
    for c in controllers:
        num = den = 0.0
        for s in SIDES:
            u_rep = res.trace(c, s)["u"].to_numpy(dtype=np.float64)
            u_log = run.side(s, "u")[: u_rep.size]
            # the command's changes: what a controller does beyond holding the load (a gain set
            # that differs shows there first; the mean load is the same for every controller)
            d_rep, d_log = np.diff(u_rep), np.diff(u_log)
            ok = np.isfinite(d_rep) & np.isfinite(d_log)
            num += float(np.sum((d_rep[ok] - d_log[ok]) ** 2))
            den += float(np.sum(d_log[ok] ** 2))
        miss[c] = math.sqrt(num / den) if den > 0 else math.inf
    ranked = sorted(miss, key=lambda c: miss[c])
    if not ranked or not miss[ranked[0]] < tol:
        return None, miss
    if len(ranked) > 1 and not miss[ranked[1]] > SEPARATION * miss[ranked[0]]:
        return None, miss
    return ranked[0], miss


def find_logged(run: FieldRun, controllers: Sequence[str], gains: Mapping[str, Any],
                plant: CoupledPlant, *, u_max: float = 24.0,
                logged: tuple[str, Any] | None = None) -> tuple[str | None, list[str], str]:
    """The controller that made the log, a note saying how sure, and the rule by which it
    took the reference's derivative (`trackan.engine.core.REF_DERIVATIVES`): ``logged``
    (controller, gains) when the caller or the log's metadata names it — checked against the
    log, not trusted — else the replayed ``controllers`` with ``gains`` (`detect_logged`).

    A controller fed one reference at a time (by a path follower, say) can only difference it
    backward; one given the whole reference ahead, centrally. Each rule is tried in turn
    (central first): the one under which the logged controller replays its log is the robot's,
    and the caller replays every controller with it. Raises `trackan.errors.ReplayError` when
    the plant cannot be replayed on."""
    miss: dict[str, float] = {}
    for rule in REF_DERIVATIVES:
        who: str | None = None
        tried: dict[str, float] = {}
        if logged is not None:
            lg = coerce_gains(logged[0], logged[1])
            who, tried = detect_logged(run, (logged[0],), {logged[0]: lg}, plant, u_max=u_max,
                                       ref_derivative=rule)
        if who is None:
            who, more = detect_logged(run, controllers, gains, plant, u_max=u_max,
                                      ref_derivative=rule)
            tried.update(more)
        if who is not None:
            how = ("" if rule == "central" else
                   f"; it took dω_ref/dt as the change over the last period (a backward "
                   f"difference: {100 * miss.get(who, math.nan):.3g} % with a central one), "
                   f"so every replay takes it so")
            return who, [f"the log was made by {who} with the gains checked (its replay "
                         f"matches the logged command to {100 * tried[who]:.2g} % RMS{how})"], rule
        miss = {k: min(v, miss.get(k, math.inf)) for k, v in tried.items()}
    best = min(miss.values()) if miss else float("nan")
    return None, [f"none of the replayed controllers made this log (closest command mismatch "
                  f"{100 * best:.1f} %, with a central or a backward derivative of the "
                  f"reference)"], "central"
