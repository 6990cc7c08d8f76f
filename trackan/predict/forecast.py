"""What each controller would show on the robot, with how sure that is: the replays on the
exact residual of a plant, with intervals over the plant's draws and the model-error term
(`trackan.predict.intervals.predict`, `trackan.predict.model_error`) and the measured and
noise-free metrics (`trackan.predict.noise_free`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

from trackan.engine import ReplayResult, replay
from trackan.errors import ReplayError
from trackan.predict.intervals import Prediction, predict
from trackan.predict.model_error import model_error_term
from trackan.predict.noise_free import noise_free
from trackan.predict.sensors import Sensors
from trackan.run import FieldRun

__all__ = ["Forecast", "forecast"]


@dataclass(frozen=True)
class Forecast:
    """The replays (with the intervals' columns when they were formed), the intervals and the
    notes saying how they came out."""

    result: ReplayResult
    prediction: Prediction | None
    notes: tuple[str, ...]


def forecast(run: FieldRun, controllers: Sequence[str], gains: Mapping[str, Any], point: Any,
             kw: Mapping[str, Any], plants: Sequence[Any] | None, sensors: Sensors
             ) -> Forecast:
    """The replays of ``controllers`` on the exact residual of ``point`` (a coupled plant, or
    side → drive) with the measured and noise-free metrics: with intervals over ``plants`` and
    the model-error term when draws are given, else — or when the intervals cannot be formed,
    said so — the point replay alone. ``kw``: the replays' options (no load, clock or sides:
    the exact residual is on the log's clock)."""
    controllers = tuple(controllers)
    exact = {**kw, "disturbance": "exact"}
    notes: list[str] = []
    if plants is not None:
        term, more = model_error_term(run, controllers, gains, point, kw, sensors)
        notes += more
        try:
            pred = predict(run, controllers, dict(gains), plants, point_plant=point,
                           model_term=term, **exact)
        except ReplayError as err:
            notes.append(f"no intervals: {err}")
        else:
            res, more = noise_free(replace(pred.result, metrics=pred.metrics), run, controllers,
                                   gains, point, exact, sensors)
            return Forecast(res, pred, (*notes, *more))
    res, more = noise_free(replay(run, controllers=controllers, gains=dict(gains), plant=point,
                                  **exact), run, controllers, gains, point, exact, sensors)
    return Forecast(res, None, (*notes, *more))
