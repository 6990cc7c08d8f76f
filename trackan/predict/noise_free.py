"""The metrics without the log's measurement noise (``<metric>_noise_free``), beside the
measured ones a replay on the exact residual gives."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from typing import Any

import numpy as np

from trackan.engine import ReplayResult, replay
from trackan.errors import ReplayError
from trackan.predict.sensors import Sensors
from trackan.run import SIDES, FieldRun

__all__ = ["NOISE_FREE_DRAWS", "NOISE_FREE_METRICS", "noise_free"]

#: the metrics also given without the measurement's noise (``<metric>_noise_free``)
NOISE_FREE_METRICS = ("rmse", "maxe", "tv_rate")
#: realisations of the extra measurement noise the noise-free metrics are estimated with
NOISE_FREE_DRAWS = 4


def noise_free(result: ReplayResult, run: FieldRun, controllers: tuple[str, ...],
               used: Mapping[str, Any], point: Any, kw: Mapping[str, Any], sensors: Sensors
               ) -> tuple[ReplayResult, list[str]]:
    """Add ``<metric>_noise_free`` columns to the replays' metrics: what each controller would
    show without the log's measurement noise.

    The default metrics are the measured ones: the log's sensor noise, inverted into the
    residual, reaches every replayed controller as it reached the logged one (for a linear
    loop a disturbance and a measurement error that are the same at the output give the same
    measured error S·e and the same command), as it will reach them on the next log. The noise
    of each track's ω (σ_tot, quantisation included: `trackan.identify.sensor`) is estimated
    from the log; the replays are run again with a second, independent realisation of it added
    to the ω the controllers see (`NOISE_FREE_DRAWS` times), and since independent
    contributions add in mean square, the noise-free value is ``sqrt(max(2·x² − mean(x₂²),
    0))`` (x the measured metric, x₂ with the extra noise). Checked against the simulator's
    runs driven with and without the sensor noise (tests/test_calibrate.py). The logged row has
    none. Returns the result with those columns and the notes."""
    notes: list[str] = []
    if kw.get("noise") is not None:
        notes.append("no noise-free metrics: the replays already add a measurement noise "
                         "of their own (--noise)")
        return result, notes
    kw = {k: v for k, v in kw.items() if k not in ("noise", "seed")}
    if sensors.error is not None:
        notes.append(f"no noise-free metrics: {sensors.error}")
        return result, notes
    est, sig = sensors.estimate or {}, sensors.sigmas()
    m = result.metrics.copy()
    n = len(run.data)
    sq: dict[str, Any] = {k: 0.0 for k in NOISE_FREE_METRICS}
    try:
        for r in range(NOISE_FREE_DRAWS):
            noise = {s: sig[s] * np.random.default_rng([7919, r, i]).standard_normal(n)
                     for i, s in enumerate(SIDES)}
            two = replay(run, controllers=controllers, gains=dict(used), plant=point,
                         noise=noise, logged=False, **kw).metrics
            for k in NOISE_FREE_METRICS:
                sq[k] = sq[k] + two[k].reindex(m.index).astype(np.float64) ** 2
    except ReplayError as err:
        notes.append(f"no noise-free metrics: {err}")
        return result, notes
    logged = m.index.get_level_values(0) == "logged"
    for k in NOISE_FREE_METRICS:
        x = m[k].astype(np.float64)
        v = np.sqrt(np.maximum(2.0 * x ** 2 - sq[k] / NOISE_FREE_DRAWS, 0.0))
        v[logged] = np.nan
        m[f"{k}_noise_free"] = v
    parts = [f"{c} σ {e.sigma_total:.3g} {e.unit}" + (f" (step {e.q:.3g})" if e.q > 0 else "")
             for c, e in est.items() if c in SIDES]
    notes.append("metrics as the next log would measure them (the log's sensor noise "
                     "included); *_noise_free without it, from replays with that noise "
                     "added once more. Measured ω noise: " + "; ".join(parts))
    return replace(result, metrics=m), notes
