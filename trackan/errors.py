"""Exception hierarchy: every error trackan raises on purpose derives from `TrackanError`.

Each carries a message that names what was wrong and where (file, column, time, key), so that
the CLI can print it as one line and exit with code 2. Errors about a bad value also derive
from `ValueError`, so code written against the standard library keeps working::

    TrackanError
    ├── LogReadError                 a log or run file cannot be read (names the file)
    ├── FieldRunError (ValueError)   a FieldRun is malformed (column, time, value)
    ├── ConfigError (ValueError)     a gains/params/map/space file or option is malformed
    ├── ModelError (ValueError)      physical parameters out of range (plant, soil, geometry)
    ├── ReplayError (ValueError)     a replay request cannot be carried out
    ├── IdentificationError (ValueError)   a run cannot be identified at all
    │   └── SoilFitError             soil tables cannot be fitted
    ├── SimulationError (ValueError) a simulation request cannot be carried out
    └── OutputError (OSError)        an output cannot be written (names the path)

Anything else that escapes trackan is a bug and should surface as a traceback.
"""

from __future__ import annotations

__all__ = [
    "ConfigError",
    "FieldRunError",
    "IdentificationError",
    "LogReadError",
    "ModelError",
    "OutputError",
    "ReplayError",
    "SimulationError",
    "SoilFitError",
    "TrackanError",
]


class TrackanError(Exception):
    """Root of all trackan errors."""


class FieldRunError(TrackanError, ValueError):
    """A FieldRun is malformed: missing column, non-monotonic time, non-finite value."""


class LogReadError(TrackanError):
    """A log or run file could not be read. The message names the file and the reason.

    ``detail`` keeps the full text of a long library message whose one-line form was cut
    (the CLI prints it under ``--verbose``).
    """

    def __init__(self, path: object, reason: str, detail: str | None = None) -> None:
        self.path = str(path)
        self.reason = reason
        self.detail = detail
        super().__init__(f"{self.path}: {reason}")

    def __reduce__(self) -> tuple[type[LogReadError], tuple[str, str, str | None]]:
        """Pickled with its own arguments (a worker process hands it back whole)."""
        return (type(self), (self.path, self.reason, self.detail))


class ConfigError(TrackanError, ValueError):
    """A gains, params or mapping file (or the equivalent options) is malformed."""


class ModelError(TrackanError, ValueError):
    """Physical parameters out of their range (drive plant, soil, vehicle geometry, period)."""


class ReplayError(TrackanError, ValueError):
    """A replay request cannot be carried out (bad plant, bad gains, bad window)."""


class IdentificationError(TrackanError, ValueError):
    """The run cannot be identified at all (no usable samples, bad options)."""


class SoilFitError(IdentificationError):
    """Soil tables cannot be fitted (too few points, non-positive values)."""


class SimulationError(TrackanError, ValueError):
    """A simulation cannot be carried out (bad options, or the simulated controller diverged)."""


class OutputError(TrackanError, OSError):
    """An output file cannot be written (missing or read-only folder, full disk, not a regular
    file). The old file at that path, if any, is left as it was."""
