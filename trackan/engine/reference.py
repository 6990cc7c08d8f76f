"""Plain-Python replay loops: the oracle the compiled kernels are tested against.

One gain set, one side: the controller's own step object (``spec.step``, plain Python) and the
drive step of the kernels (`trackan.engine.kernels._common.drive_next`, through its
``py_func``) in a Python loop, for any registered controller. The semantics (CONTROLLERS.md
§1–5) of step k:

1. the controller sees ``ωm = ω[k] + noise[k]`` (on the quantisation grid ``quant`` when > 0);
2. it computes ``u_raw[k]`` from its state, clipped to ``u[k] ∈ [−u_max, u_max]``;
3. its states advance by forward Euler with ``dt``;
4. the plant advances exactly: ``ω[k+1] = a·ω[k] + b·(u[k] − d[k])`` (with ``bd`` of the
   previous command for a motor lag);
5. the run has diverged at ``t[k]`` when ``u_raw[k]`` is not finite (the trace ends before
   sample k), or at ``t[k+1]`` when ``ω[k+1]`` or a controller state is not finite or
   ``|ω[k+1]| > omega_bound`` (the trace ends with sample k).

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

__all__ = ["replay_ref"]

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
