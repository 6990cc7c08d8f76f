"""The replay kernels' interface: the typed inputs, the accumulator layout, ``kernel_of``.

This module imports nothing of its package: the driver loops (`_drive`), the shared pieces
(`_common`) and the controllers' laws (``aitsm.py``, ``smc.py``, ``pid.py``, …) import it.
Every law module exports a compiled ``run`` with the same signature::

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
    "ACC_DIV", "ACC_HF", "ACC_MAXE", "ACC_N", "ACC_PROJ", "ACC_REV", "ACC_S1", "ACC_S2",
    "ACC_SAE", "ACC_SAT", "ACC_SE2", "ACC_SU2", "ACC_TV", "BLOCK", "N_ACC", "PLANT_FIELDS",
    "AccConfig", "DriveInputs", "PlantInputs", "kernel_of",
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


def kernel_of(module: str) -> Any:
    """The compiled ``run`` of a kernel module (a spec's ``kernel``), imported on first use."""
    return importlib.import_module(module).run
