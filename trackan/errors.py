"""Exception hierarchy: every error trackan raises on purpose derives from `TrackanError`.

Each carries a message that names what was wrong and where (file, column, time, key), so that
the CLI can print it as one line and exit with code 2.
"""

from __future__ import annotations

__all__ = [
    "ConfigError",
    "FieldRunError",
    "LogReadError",
    "ReplayError",
    "TrackanError",
]


class TrackanError(Exception):
    """Root of all trackan errors."""


class FieldRunError(TrackanError, ValueError):
    """A FieldRun is malformed: missing column, non-monotonic time, non-finite value."""


class LogReadError(TrackanError):
    """A log or run file could not be read. The message names the file and the reason."""

    def __init__(self, path: object, reason: str) -> None:
        self.path = str(path)
        self.reason = reason
        super().__init__(f"{self.path}: {reason}")


class ConfigError(TrackanError, ValueError):
    """A gains, params or mapping file (or the equivalent options) is malformed."""


class ReplayError(TrackanError, ValueError):
    """A replay request cannot be carried out (bad plant, bad gains, bad window)."""
