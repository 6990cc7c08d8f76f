"""The log's measurement noise, estimated once per analysis for the terms that need it (the
model-error term, the noise-free metrics)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from trackan.errors import IdentificationError
from trackan.identify.sensor import estimate_sensors
from trackan.run import SIDES, FieldRun

__all__ = ["Sensors", "sensors_of"]


@dataclass(frozen=True)
class Sensors:
    """The sensor estimates of a log (`trackan.identify.sensor.estimate_sensors`: channel →
    `trackan.identify.sensor.SensorEstimate`), or why there are none."""

    estimate: Mapping[str, Any] | None
    error: str | None = None

    def sigmas(self) -> dict[str, float]:
        """Each track's ω noise σ_tot [rad/s] (0 where not finite). Raises
        `IdentificationError` when the log's noise could not be estimated."""
        if self.estimate is None:
            raise IdentificationError(self.error or "no sensor estimate")
        est = self.estimate
        return {s: est[s].sigma_total if s in est and math.isfinite(est[s].sigma_total)
                else 0.0 for s in SIDES}


def sensors_of(run: FieldRun) -> Sensors:
    """The log's sensor estimates, or the reason they cannot be made."""
    try:
        return Sensors(estimate_sensors(run))
    except IdentificationError as err:
        return Sensors(None, str(err))
