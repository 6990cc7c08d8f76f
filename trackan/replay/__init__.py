"""Offline replay of the drive controllers: `replay`, `replay_batch`."""

from trackan.replay.disturbance import reconstruct_load
from trackan.replay.engine import (
    CONTROLLERS,
    DEFAULT_OMEGA_BOUND,
    TRACE_COLUMNS,
    ReplayResult,
    replay,
    replay_batch,
)

__all__ = [
    "CONTROLLERS",
    "DEFAULT_OMEGA_BOUND",
    "TRACE_COLUMNS",
    "ReplayResult",
    "reconstruct_load",
    "replay",
    "replay_batch",
]
