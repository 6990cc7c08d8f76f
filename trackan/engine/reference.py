"""Plain-Python replay loops: the oracle the compiled kernels are tested against.

One gain set, one side: the controller's own step object (``spec.step``, plain Python) and the
drive step of the kernels (`trackan.engine.kernels._common.drive_next`, through its
``py_func``) in a Python loop, for any registered controller. The semantics (docs/controllers.md
§1–5) of step k:

1. the controller sees ``ωm = ω[k] + noise[k]`` (on the quantisation grid ``quant`` when > 0);
2. it computes ``u_raw[k]`` from its state, clipped to ``u[k] ∈ [−u_max, u_max]``;
3. its states advance by forward Euler with ``dt``;
4. the plant advances exactly: ``ω[k+1] = a·ω[k] + b·(u[k] − d[k])`` (with ``bd`` of the
   previous command for a motor lag);
5. the run has diverged at ``t[k]`` when ``u_raw[k]`` is not finite (the trace ends before
   sample k), or at ``t[k+1]`` when ``ω[k+1]`` or a controller state is not finite or
   ``|ω[k+1]| > omega_bound`` (the trace ends with sample k).

On the coupled plant (`replay_ref_coupled`): both sides' controllers step, then one period of
`trackan.model.plant.coupled_period` (its ``py_func``, plain Python) advances both drives and
the body; a side whose ``u_raw[k]`` is not finite diverges at k and its partner at k + 1; a
non-finite or out-of-bound state of either side, a non-finite body state or a controller state
that is not finite ends both at k + 1.

Traces hold, per sample k, the spec's ``trace`` columns: ``omega`` (plant, noise-free), ``u``
(clipped), ``e = ω − ω_ref``, then the step's ``used`` values (AITSM: ``s, lambda_hat, d0_hat,
d1_hat``, the values used at step k).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from trackan.control import make_step, spec_of
from trackan.engine.kernels._common import drive_next, measure
from trackan.model.plant import CoupledPlant, coupled_period

__all__ = ["replay_ref", "replay_ref_coupled"]

Trace = dict[str, list[float]]


def replay_ref(
    g: Any,
    ref: Sequence[float],
    dref: Sequence[float],
    dist: Sequence[float],
    noise: Sequence[float],
    a: float,
    b: float,
    dt: float,
    u_max: float,
    omega0: float,
    omega_bound: float,
    *,
    bd: float = 0.0,
    quant: float = 0.0,
) -> tuple[Trace, int]:
    """Replay one gain set. Returns (trace, diverged_k) with −1 for no divergence."""
    sp = spec_of(g)
    ctl = make_step(g, dt, u_max)
    tr: Trace = {k: [] for k in sp.trace}
    extra = sp.trace[3:]
    iq = 1.0 / quant if quant > 0.0 else 0.0
    see = measure.py_func  # the kernels' own sensor and drive step, as plain Python
    step_plant = drive_next.py_func
    w = omega0
    u_prev = 0.0
    ctl.reset(see(w, noise[0], quant, iq) - ref[0])
    for k in range(len(ref)):
        u_raw, u = ctl.step(see(w, noise[k], quant, iq), ref[k], dref[k])
        if not math.isfinite(u_raw):
            return tr, k
        tr["omega"].append(w)
        tr["u"].append(u)
        tr["e"].append(w - ref[k])
        for name, v in zip(extra, ctl.used, strict=True):
            tr[name].append(v)
        w = step_plant(a, b, bd, w, u, u if k == 0 else u_prev, dist[k])
        u_prev = u
        if not math.isfinite(w) or abs(w) > omega_bound or not ctl.state_ok():
            return tr, k + 1
    return tr, -1


def replay_ref_coupled(
    g: Any,
    ref: Sequence[Sequence[float]],
    dref: Sequence[Sequence[float]],
    res: Sequence[Sequence[float]],
    noise: Sequence[Sequence[float]],
    plant: CoupledPlant,
    dt: float,
    u_max: float,
    x0: Sequence[float],
    omega_bound: float,
    *,
    quant: Sequence[float] = (0.0, 0.0),
    rounding: Sequence[Sequence[float]] | None = None,
    sensed: Sequence[Sequence[float]] | None = None,
) -> tuple[list[Trace], list[int]]:
    """Replay one gain set on both sides of the coupled plant (module docstring). ``ref``,
    ``dref``, ``noise``: per side (left, right) per sample; ``res``: per sample (d_L, d_R, R,
    Mz); ``x0``: (ω_L, ω_R, v, r) at the first sample; ``rounding``: per sample, what
    `trackan.model.plant.invert_exact` left per state, added after each period (default none).
    On a plant whose ``sensor`` is ``"mean"`` the controllers see, from the second sample on,
    the mean of the plant's ω at this sample and the previous one plus ``sensed`` (per sample,
    per side; default none), and the traces hold that. Returns per side (trace, diverged_k)."""
    sp = spec_of(g)
    P = plant.row(dt)
    period = coupled_period.py_func
    see = measure.py_func
    ctl = [make_step(g, dt, u_max) for _ in range(2)]
    tr: list[Trace] = [{k: [] for k in sp.trace} for _ in range(2)]
    extra = sp.trace[3:]
    iq = [1.0 / q if q > 0.0 else 0.0 for q in quant]
    w = [float(x0[0]), float(x0[1])]
    v, r = float(x0[2]), float(x0[3])
    u_prev = [0.0, 0.0]
    for i in range(2):
        ctl[i].reset(see(w[i], noise[i][0], quant[i], iq[i]) - ref[i][0])
    mean = plant.sensor == "mean"
    w_before = list(w)
    for k in range(len(ref[0])):
        ws = ([0.5 * (w_before[i] + w[i]) + (sensed[k][i] if sensed is not None else 0.0)
               for i in range(2)] if mean and k > 0 else list(w))
        w_before = list(w)
        out = [ctl[i].step(see(ws[i], noise[i][k], quant[i], iq[i]), ref[i][k], dref[i][k])
               for i in range(2)]
        bad = [not math.isfinite(out[i][0]) for i in range(2)]
        for i in range(2):
            if bad[i]:
                continue
            tr[i]["omega"].append(ws[i])
            tr[i]["u"].append(out[i][1])
            tr[i]["e"].append(ws[i] - ref[i][k])
            for name, val in zip(extra, ctl[i].used, strict=True):
                tr[i][name].append(val)
        if bad[0] or bad[1]:
            return tr, [k if bad[i] else k + 1 for i in range(2)]
        ul, ur = out[0][1], out[1][1]
        upl, upr = (ul, ur) if k == 0 else (u_prev[0], u_prev[1])
        wl, wr, v, r = period(w[0], w[1], v, r, ul, ur, upl, upr, res[k][0], res[k][1],
                              res[k][2], res[k][3], P)
        if rounding is not None:
            wl, wr = wl + rounding[k][0], wr + rounding[k][1]
            v, r = v + rounding[k][2], r + rounding[k][3]
        w = [wl, wr]
        u_prev = [ul, ur]
        ok = (all(math.isfinite(x) and abs(x) <= omega_bound for x in w)
              and math.isfinite(v) and math.isfinite(r)
              and ctl[0].state_ok() and ctl[1].state_ok())
        if not ok:
            return tr, [k + 1, k + 1]
    return tr, [-1, -1]
