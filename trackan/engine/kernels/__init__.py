"""The replay kernels' interface: the typed inputs, the accumulator layout, ``kernel_of``.

This module imports nothing of its package: the driver loops (`_drive`), the shared pieces
(`_common`) and the controllers' laws (``aitsm.py``, ``smc.py``, ``pid.py``, …) import it.
Every law module exports four compiled entry points with the same signature (``run``,
``run_coupled``, ``prun``, ``prun_coupled``: `_drive`; `choose_kernel` picks one and
`run_blocks` runs it)::

    run(G, drive: DriveInputs, plant: PlantInputs, cfg: AccConfig, record, tr, out)

* ``G`` (S, len(KERNEL_FIELDS)): one gain set per row, columns as the gains class's
  ``KERNEL_FIELDS``; S is a multiple of `BLOCK` and every block shares the spec's
  ``block_key`` and its residual row (the caller arranges and pads, see
  `trackan.engine.core`).
* `DriveInputs`, `PlantInputs`, `AccConfig`: the run's per-side signals, the plant (one
  parameter row per gain row, residual loads; one-track or coupled), the metric window and
  limits.
* ``record``: write the traces of row 0 into ``tr`` (ns, len(spec.trace), N).
* ``out`` (S, ns, N_ACC): the accumulators of `_common` per row and side.

The time loops, one per plant, are written once in `_drive`; a law module holds only its
controller's law. Semantics of step k, for each side: the controller sees
``ωm = Q(ω[k] + noise[k])``; computes ``u_raw[k]``, clipped to ``u[k]``; its states advance by
forward Euler; the plant advances (`_common.drive_next`, or on the coupled plant both sides
and the body together, `_common.coupled_step`); the lane has diverged at ``t[k]`` when
``u_raw[k]`` is not finite, at ``t[k+1]`` when ``ω[k+1]`` or a controller state is not finite
or ``|ω[k+1]| > omega_bound`` (coupled: the pair diverges together, see `_common`).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

__all__ = [
    "ACC_DIV",
    "ACC_HF",
    "ACC_MAXE",
    "ACC_N",
    "ACC_PROJ",
    "ACC_REV",
    "ACC_S1",
    "ACC_S2",
    "ACC_SAE",
    "ACC_SAT",
    "ACC_SE2",
    "ACC_SU2",
    "ACC_TV",
    "BLOCK",
    "N_ACC",
    "PARALLEL_STEPS",
    "PLANT_FIELDS",
    "AccConfig",
    "DriveInputs",
    "PlantInputs",
    "choose_kernel",
    "kernel_of",
    "run_blocks",
]


#: gain sets per block (one ``prange`` task); the caller pads S to a multiple of it
BLOCK = 32

(ACC_N, ACC_SE2, ACC_MAXE, ACC_SAE, ACC_SU2, ACC_TV, ACC_REV, ACC_HF, ACC_S1, ACC_S2, ACC_SAT,
 ACC_PROJ, ACC_DIV) = range(13)
#: accumulators per set and side (``out``'s last axis; meanings in `_common`)
N_ACC = 13

#: Per-row plant parameters (columns of ``PlantInputs.P``).
PLANT_FIELDS: tuple[str, ...] = ("a_left", "b_left", "bd_left", "a_right", "b_right",
                                 "bd_right")


class DriveInputs(NamedTuple):
    """The run's per-side signals on the replay clock (ns sides, N samples)."""

    ref: np.ndarray  #: (ns, N) reference ω_ref [rad/s]
    dref: np.ndarray  #: (ns, N) its derivative [rad/s²]
    noise: np.ndarray  #: (ns, N) measurement noise added to ω [rad/s]
    quant: np.ndarray  #: (ns,) quantisation step of the measured ω [rad/s]; 0 = none
    omega0: np.ndarray  #: (ns,) ω at the first sample [rad/s]


class PlantInputs(NamedTuple):
    """The plant: one parameter row per gain row, and the residual loads they index.

    ``coupled`` chooses the plant (outside the kernels' inner loops): False, each side's drive
    alone with ``P`` and the residual load ``res`` (`_common.drive_next`); True, both sides
    (ns = 2, left then right) on the coupled plant of `trackan.model.plant` with the rows
    ``C``, the residuals in ``body`` (d_L, d_R, R, Mz and the inversion's rounding per state;
    ``res`` holds d_L, d_R too, for the traces), from the body state ``x0``
    (`_common.coupled_step`). The unused mode's arrays may be placeholders of any row count.
    """

    P: np.ndarray  #: (S, len(PLANT_FIELDS)) per-row one-track plant parameters
    res: np.ndarray  #: (R, ns, N) residual load of each side [V]
    ridx: np.ndarray  #: (S,) int64: the residual row of each gain row
    C: np.ndarray  #: (S, N_PLANT) per-row coupled plant (`CoupledPlant.row`); S rows if coupled
    #: (R, 10, N) coupled residuals: d_L, d_R, R, Mz; rounding of ω_L, ω_R, v, r; the log's
    #: means beyond a period-mean sensor (`trackan.model.plant.CoupledPlant.sensor`)
    body: np.ndarray
    x0: np.ndarray  #: (2,) body state at the first sample: v [m/s], yaw rate [rad/s]
    coupled: bool  #: run the coupled plant


class AccConfig(NamedTuple):
    """Period, limits and the metric window."""

    dt: float  #: replay period [s]
    u_max: float  #: command limit [V]
    omega_bound: float  #: |ω| beyond which a lane has diverged [rad/s]
    k0: int  #: first sample of the metric window
    k1: int  #: one past its last sample
    hb: np.ndarray  #: high-pass numerator (hf_share)
    ha: np.ndarray  #: high-pass denominator
    hzi: np.ndarray  #: its steady-state initial conditions per unit input
    measured: bool  #: accumulate the error of the measured ω (else the plant's ω)


Kernel = Callable[..., None]

#: controller-steps (sets × sides × samples) from which a replay compiles the parallel entry
#: point although it is not cached yet: about a minute of compiling, once per install, repaid
#: within the call (the serial one on threads runs at about half its speed)
PARALLEL_STEPS = 1e9


def kernel_of(module: str, coupled: bool = False, parallel: bool = False) -> Any:
    """The compiled entry point of a kernel module (a spec's ``kernel``), imported on first
    use: ``run``/``run_coupled`` (serial, releases the GIL) or ``prun``/``prun_coupled``
    (``parallel=True``), for the one-track or the coupled plant (`_drive`)."""
    name = ("prun" if parallel else "run") + ("_coupled" if coupled else "")
    return getattr(importlib.import_module(module), name)


def _cached(kernel: Any) -> bool:
    """Whether a compiled entry point is compiled in this process or in numba's file cache
    (`trackan._numba.is_compiled`; not known counts as not)."""
    from trackan._numba import is_compiled  # lazy: this module imports nothing compiled

    return is_compiled(kernel) is True


def choose_kernel(module: str, coupled: bool, steps: float) -> tuple[Any, bool]:
    """The entry point a replay of ``steps`` controller-steps runs, and whether it is the
    parallel one: that one when it is already compiled or cached, or the job is large
    (`PARALLEL_STEPS`); else the serial one, which compiles in seconds."""
    par = kernel_of(module, coupled, parallel=True)
    if _cached(par) or steps >= PARALLEL_STEPS:
        return par, True
    return kernel_of(module, coupled), False


def run_blocks(kernel: Any, parallel: bool, G: np.ndarray, drive: DriveInputs,
               plant: PlantInputs, cfg: AccConfig, record: bool, tr: np.ndarray,
               out: np.ndarray) -> None:
    """Run ``kernel`` over the gain sets of G: the parallel entry point in one call; a serial
    one over contiguous runs of blocks on `threads` threads (the rows of G, of the plant's
    per-row arrays and of ``out`` sliced alike; only the first run records)."""
    from trackan._numba import threads  # lazy: this module imports nothing compiled

    nblk = G.shape[0] // BLOCK
    nth = min(threads(), nblk)
    if parallel or nth <= 1:
        kernel(G, drive, plant, cfg, record, tr, out)
        return
    from concurrent.futures import ThreadPoolExecutor  # lazy: only for threaded replays

    S = G.shape[0]
    cuts = [BLOCK * (nblk * i // nth) for i in range(nth + 1)]

    def rows(a: np.ndarray, lo: int, hi: int) -> np.ndarray:
        return a[lo:hi] if a.shape[0] == S else a

    def part(i: int) -> None:
        lo, hi = cuts[i], cuts[i + 1]
        pl = plant._replace(P=rows(plant.P, lo, hi), ridx=rows(plant.ridx, lo, hi),
                            C=rows(plant.C, lo, hi))
        kernel(G[lo:hi], drive, pl, cfg, record and i == 0, tr, out[lo:hi])

    with ThreadPoolExecutor(max_workers=nth) as pool:
        for f in [pool.submit(part, i) for i in range(nth)]:
            f.result()
