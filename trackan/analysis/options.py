"""The choices an analysis takes, typed, with their defaults in one place.

`ReplayOptions` holds how the replays run (the command limit, the metric window, the
measurement noise, the clock, the sides, the load); `GAINS_CHOICES` and `PLANT_MODELS` name the
gains and plant rules of `trackan.analysis.analyse`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from trackan.engine.core import REF_DERIVATIVES
from trackan.errors import ConfigError
from trackan.metrics import DEFAULT_THRESHOLDS, VerdictThresholds

__all__ = ["DEFAULT_CONTROLLERS", "GAINS_CHOICES", "LOADS", "LOADS_FROM_LOG", "PLANT_MODELS",
           "ReplayOptions"]

#: The controllers an analysis replays unless told otherwise (the paper's three).
DEFAULT_CONTROLLERS: tuple[str, ...] = ("aitsm", "smc", "pid")
#: The named gain choices (besides a mapping of gains).
GAINS_CHOICES = ("auto", "paper")
#: The plant models `trackan.analysis.analyse.analyse` can replay on.
PLANT_MODELS = ("auto", "coupled", "one-track")
#: The named loads of a replay; the first two come from the log.
LOADS = ("reconstructed", "exact", "none")
LOADS_FROM_LOG = ("reconstructed", "exact")
#: what the log's track speeds are (`ReplayOptions.sensor`)
SENSOR_CHOICES: tuple[str, ...] = ("auto", "mean", "sample")
#: |ω| [rad/s] beyond which a replay has diverged (`trackan.engine.DEFAULT_OMEGA_BOUND`).
_OMEGA_BOUND = 1e3


@dataclass(frozen=True)
class ReplayOptions:
    """How the replays of an analysis run (the keyword options of `trackan.engine.replay`).

    Attributes:
        u_max: command limit [V].
        window: (t0, t1) [s] of the metrics, or None for the whole run.
        noise: measurement-noise standard deviation [rad/s] added to the ω the controllers see
            (or side → array), or None.
        seed: seed of that noise.
        rate_hz: the replay's clock [Hz], None for the log's.
        sides: ``"both"``, ``"left"`` or ``"right"``.
        load: ``"reconstructed"`` (the default) or ``"exact"``: the load from the log (the
            coupled plant and the one-track fallback always take the exact residual);
            ``"none"``; or side → load array [V] (a load of the caller's).
        omega_bound: |ω| beyond which a replay has diverged [rad/s].
        cutoff_hz: high-pass cutoff of ``hf_share`` [Hz].
        thresholds: the verdicts' thresholds.
        sensor: what the log's track speeds are, for the coupled plant
            (`trackan.model.plant.CoupledPlant.sensor`): ``"mean"`` (the mean over the period
            just ended: encoder counts differenced per period), ``"sample"`` (the speed at the
            sample), or ``"auto"`` (the default): the mean when the loop's dead time the log
            determines is at least half a period — what a period mean is to the loop — else
            the sample.
        ref_derivative: how the controllers take dω_ref/dt (`trackan.engine.replay`):
            ``"central"`` (the default) or ``"backward"``; an analysis takes the rule with
            which the logged controller replays its log (`trackan.predict.logged`).
    """

    u_max: float = 24.0
    window: tuple[float, float] | None = None
    noise: float | Mapping[str, Any] | None = None
    seed: int = 0
    rate_hz: float | None = None
    sides: str = "both"
    load: str | Mapping[str, Any] = "reconstructed"
    omega_bound: float = _OMEGA_BOUND
    cutoff_hz: float = 10.0
    thresholds: VerdictThresholds = DEFAULT_THRESHOLDS
    sensor: str = "auto"
    ref_derivative: str = "central"

    @classmethod
    def of(cls, value: ReplayOptions | Mapping[str, Any] | None) -> ReplayOptions:
        """``value`` as options: None → the defaults; a mapping of field names (``disturbance``
        is the engine's name of ``load``; None values take the default) → checked options."""
        if value is None:
            return cls()
        if isinstance(value, ReplayOptions):
            return value
        if not isinstance(value, Mapping):
            raise ConfigError(f"replay_options must be a ReplayOptions or a mapping, got "
                              f"{type(value).__name__}")
        names = {f.name for f in dataclasses.fields(cls)}
        given = {("load" if k == "disturbance" else str(k)): v for k, v in value.items()}
        unknown = sorted(k for k in given if k not in names)
        if unknown:
            raise ConfigError(f"replay_options: unknown option(s) {', '.join(unknown)}; "
                              f"known: {', '.join(sorted(names))}")
        opts = cls(**{k: v for k, v in given.items()
                      if v is not None or k in ("window", "noise", "rate_hz")})
        if opts.sensor not in SENSOR_CHOICES:
            raise ConfigError(f"the sensor must be one of {', '.join(SENSOR_CHOICES)}, got "
                              f"{opts.sensor!r}")
        if opts.ref_derivative not in REF_DERIVATIVES:
            raise ConfigError(f"ref_derivative must be one of {', '.join(REF_DERIVATIVES)}, "
                              f"got {opts.ref_derivative!r}")
        if isinstance(opts.load, str) and opts.load not in LOADS:
            raise ConfigError(f"the load must be one of {', '.join(LOADS)} or a mapping side → "
                              f"array, got {opts.load!r}")
        return opts

    @property
    def load_from_log(self) -> bool:
        """Whether the load comes from the log (a named load other than ``"none"``)."""
        return isinstance(self.load, str) and self.load in LOADS_FROM_LOG

    @property
    def log_clock_both_sides(self) -> bool:
        """Whether the replays keep the log's clock and run both sides."""
        return not self.rate_hz and self.sides == "both"

    def with_(self, **changes: Any) -> ReplayOptions:
        return dataclasses.replace(self, **changes)

    def replay_kwargs(self, *, plant_fixed: bool = False) -> dict[str, Any]:
        """The keyword arguments of `trackan.engine.replay`; with ``plant_fixed`` those of a
        replay on the coupled plant or the one-track fallback, which take the log's clock, both
        sides and the exact residual (the load, the clock and the sides left out)."""
        kw: dict[str, Any] = {"u_max": self.u_max, "window": self.window, "noise": self.noise,
                              "seed": self.seed, "omega_bound": self.omega_bound,
                              "cutoff_hz": self.cutoff_hz, "thresholds": self.thresholds,
                              "ref_derivative": self.ref_derivative}
        if not plant_fixed:
            kw |= {"rate_hz": self.rate_hz, "sides": self.sides, "disturbance": self.load}
        return kw
