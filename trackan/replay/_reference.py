"""Plain-Python replay loops: the oracle the numba kernels are tested against.

One gain set, one side, the controllers of `trackan.control.discrete` stepped in a Python loop.
The semantics (CONTROLLERS.md §1–5) of step k:

1. the controller sees ``ωm = ω[k] + noise[k]``;
2. it computes ``u_raw[k]`` from its state, clipped to ``u[k] ∈ [−u_max, u_max]``;
3. its states advance by forward Euler with ``dt``;
4. the plant advances exactly: ``ω[k+1] = a·ω[k] + b·(u[k] − d[k])``;
5. the run has diverged at ``t[k]`` when ``u_raw[k]`` is not finite (the trace ends before
   sample k), or at ``t[k+1]`` when ``ω[k+1]`` or a controller state is not finite or
   ``|ω[k+1]| > omega_bound`` (the trace ends with sample k).

Traces hold, per sample k: ``omega`` (plant, noise-free), ``u`` (clipped), ``e = ω − ω_ref``,
and for AITSM ``s, lambda_hat, d0_hat, d1_hat`` (the values used at step k).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from trackan.control.aitsm import AITSMGains
from trackan.control.discrete import AITSMController, make_controller
from trackan.control.pid import PIDGains
from trackan.control.smc import SMCGains

__all__ = ["replay_ref"]

Trace = dict[str, list[float]]


def replay_ref(
    g: AITSMGains | SMCGains | PIDGains,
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
) -> tuple[Trace, int]:
    """Replay one gain set. Returns (trace, diverged_k) with −1 for no divergence."""
    ctl = make_controller(g, dt, u_max)
    aitsm = isinstance(ctl, AITSMController)
    cols = ("omega", "u", "e", "s", "lambda_hat", "d0_hat", "d1_hat") if aitsm else (
        "omega", "u", "e")
    tr: Trace = {k: [] for k in cols}
    w = omega0
    ctl.reset(w + noise[0] - ref[0])
    for k in range(len(ref)):
        if aitsm:
            lam, d0, d1 = ctl.lam, ctl.d0, ctl.d1  # type: ignore[union-attr]
        u_raw, u = ctl.step(w + noise[k], ref[k], dref[k])
        if not math.isfinite(u_raw):
            return tr, k
        tr["omega"].append(w)
        tr["u"].append(u)
        tr["e"].append(w - ref[k])
        if aitsm:
            tr["s"].append(ctl.s)  # type: ignore[union-attr]
            tr["lambda_hat"].append(lam)
            tr["d0_hat"].append(d0)
            tr["d1_hat"].append(d1)
        w = a * w + b * (u - dist[k])
        if not math.isfinite(w) or abs(w) > omega_bound or (
            aitsm and not math.isfinite(ctl.ei)  # type: ignore[union-attr]
        ):
            return tr, k + 1
    return tr, -1

