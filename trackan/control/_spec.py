"""What a controller is to trackan: its `ControllerSpec`, and the records every spec shares.

A controller module (``aitsm.py``, ``smc.py``, ``pid.py``, …) holds its gains, its plain-Python
step (the oracle the compiled kernels are tested against), its stability prediction, its trace
columns and how its gain sets group into kernel blocks, and ends with one ``SPEC``. The registry
`trackan.control.CONTROLLERS` maps names to specs; nothing else in trackan branches on a
controller's type or name.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from trackan.errors import ConfigError

__all__ = ["BASE_TRACE", "ControllerSpec", "StabilityReport", "Step", "module_spec"]

#: Trace columns every controller records (per sample k): the plant's ω, the applied u and
#: the error e = ω − ω_ref. A spec's ``trace`` starts with these.
BASE_TRACE: tuple[str, ...] = ("omega", "u", "e")


@dataclass(frozen=True, slots=True)
class StabilityReport:
    """A controller's predicted stability for one gain set (docs/controllers.md §7).

    Attributes:
        controller: the registry name.
        stable: predicted stable (None when no prediction is made, e.g. AITSM ``"paper"``).
        spectral_radius: largest pole modulus of the linear part.
        poles: the poles.
        band: chattering band [rad/s] (AITSM terminal band, SMC b·η), else NaN.
        escape: AITSM error beyond which the terminal dynamics diverge [rad/s], else NaN.
        reason: one line saying why.
    """

    controller: str
    stable: bool | None
    spectral_radius: float
    poles: tuple[complex, ...]
    band: float = math.nan
    escape: float = math.nan
    reason: str = ""


class Step(Protocol):
    """A controller stepped one period at a time (plain Python).

    ``step`` takes the measured speed ``wm`` [rad/s], the reference ``ref`` [rad/s] and its
    derivative ``dref`` [rad/s²] of this period and returns ``(u_raw, u)``: the law's command
    and the command clipped to ±u_max [V]; the states then advance by forward Euler with dt.
    ``used`` holds the spec's extra trace values (beyond `BASE_TRACE`) used in the last step;
    ``state_ok`` says whether every state is still finite.
    """

    used: tuple[float, ...]

    def reset(self, e0: float) -> None: ...

    def step(self, wm: float, ref: float, dref: float) -> tuple[float, float]: ...

    def state_ok(self) -> bool: ...


@dataclass(frozen=True, slots=True)
class ControllerSpec:
    """Everything trackan needs to know about one controller.

    Attributes:
        name: registry name (``"aitsm"``).
        title: one-line human description.
        gains: the frozen gains dataclass (defaults: the paper's Table 1 or the robot's own).
        step: the plain-Python step class, ``step(gains, dt, u_max)`` (the oracle).
        trace: trace columns, `BASE_TRACE` first.
        stability: ``(gains, a, b, dt) → StabilityReport`` for the ZOH plant coefficients.
        block_key: gain set → the values a kernel block must share (exponent modes, variant).
        kernel: the module of its compiled kernel, imported when a replay first needs it.
        notes: gain set → assumptions worth stating when it is used.
        sample: ``rng → gains``: a random gain set over the space the controller is meant
            for, every variant and exponent form included (the registry-wide property tests
            draw from it, so a new controller is checked against its oracle with no new test).
        projection: what the kernel's projection counter counts (AITSM: "λ̂/D̂"); empty when
            the controller projects nothing.
        design: ``(m, n, dt) → (gains, rule)``: gains that suit a drive plant (m, n) at period
            ``dt`` by a stated design rule, checked stable by ``stability`` (the CLI's
            ``--gains auto``); None: the defaults are used.
        proposed: the controller the paper proposes (AITSM): Table 2's improvements are over
            it.
        bench_gains: the gains the simulator drives with when none are given, where the
            defaults do not suit its 100 Hz bench (AITSM's Table 1 diverges there); None: the
            defaults.
        firmware: the robot firmware whose own controller this is (``"ardupilot"``), whose
            logs carry its parameters and whose parameter files trackan writes; empty for
            the paper's controllers.
    """

    name: str
    title: str
    gains: type[Any]
    step: Callable[[Any, float, float], Step]
    trace: tuple[str, ...]
    stability: Callable[[Any, float, float, float], StabilityReport]
    block_key: Callable[[Any], tuple[Any, ...]]
    kernel: str
    sample: Callable[[np.random.Generator], Any]
    notes: Callable[[Any], tuple[str, ...]] = lambda g: ()
    projection: str = ""
    design: Callable[[float, float, float], tuple[Any, str]] | None = None
    proposed: bool = False
    bench_gains: Any = None
    firmware: str = ""

    def __post_init__(self) -> None:
        if self.trace[: len(BASE_TRACE)] != BASE_TRACE:
            raise ConfigError(f"{self.name}: trace must start with {BASE_TRACE}")


def module_spec(namespace: Mapping[str, Any], **fields: Any) -> ControllerSpec:
    """The spec of the controller module whose ``globals()`` is ``namespace``, from the names
    every controller module defines — ``stability``, ``sample`` and ``_block_key``, and where
    it has them ``design`` and ``_notes`` — and its law, the kernel module of the same name in
    `trackan.engine.kernels`; ``fields``: the rest (name, title, gains, step, trace, …)."""
    module = str(namespace["__name__"]).rsplit(".", 1)[-1]
    found: dict[str, Any] = {"stability": namespace["stability"], "sample": namespace["sample"],
                             "block_key": namespace["_block_key"],
                             "kernel": f"trackan.engine.kernels.{module}"}
    found |= {k: namespace[n] for k, n in (("design", "design"), ("notes", "_notes"))
              if n in namespace}
    return ControllerSpec(**(found | fields))
