"""The replay engine: controllers × gain sets run offline on a plant, on a run's references.

`replay` (one gain set per controller, with traces), `replay_batch` (many gain sets of one
controller, metrics only). The compiled kernels live in `trackan.engine.kernels`, their
plain-Python oracle in `trackan.engine.reference`.
"""

from trackan.engine.core import DEFAULT_OMEGA_BOUND, ReplayResult, replay, replay_batch
from trackan.model.drive import reconstruct_load

__all__ = ["DEFAULT_OMEGA_BOUND", "ReplayResult", "reconstruct_load", "replay", "replay_batch"]
