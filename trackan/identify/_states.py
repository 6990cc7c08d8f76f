"""The logged states of the coupled plant, as the estimators invert them."""

from __future__ import annotations

import numpy as np

from trackan.errors import IdentificationError
from trackan.identify.sensor import estimate_sensors, state_filter
from trackan.run import FieldRun

__all__ = ["lag_states", "logged_states"]

def logged_states(run: FieldRun) -> tuple[np.ndarray, np.ndarray]:
    """The logged states (N, 4: ω_L, ω_R, v, yaw rate) and commands (N, 2) of the coupled
    plant."""
    X = np.stack([run.side("left", "omega"), run.side("right", "omega"),
                  run.data["v"].to_numpy(dtype=np.float64),
                  run.data["yaw_rate"].to_numpy(dtype=np.float64)], axis=1)
    U = np.stack([run.side("left", "u"), run.side("right", "u")], axis=1)
    return X, U


def lag_states(run: FieldRun) -> np.ndarray:
    """The states (N, 4) `calibrate_lag` inverts: the logged ones, with the body's (v, yaw
    rate) through their sensors' denoiser (`trackan.identify.state_filter`, from the noise
    `trackan.identify.estimate_sensor` measures on each).

    An odometry or GNSS speed carries noise of cm/s, and the thrust's slip stiffness turns it
    into volts of drive residual (σ_v 2 cm/s: ~0.5 V on the simulator), far above what a dead
    time leaves of a smooth command's changes: on a PID log the estimate wandered over most of
    the period (6.0 ms [1.8, 9.5] against a 2 ms motor lag; 2.4 ms [1.5, 3.3] with the
    denoiser). The noise is not in the instruments either way (the commands react to the
    wheels' sensors), so the denoiser only removes variance; a noise-free channel passes as it
    is (a low-pass there only removes real motion, which biased a clean PID log's estimate to
    6 ms). The wheels' speeds are not filtered: a zero-phase filter would spread their noise
    into the samples the instruments are taken from. The replay itself inverts the logged
    states as they are."""

    X, _ = logged_states(run)
    try:
        body = state_filter(estimate_sensors(run, ["v", "yaw_rate"]))
    except IdentificationError:
        return X
    out = X.copy()
    out[:, 2:] = np.asarray(body(X))[:, 2:]
    return out
