"""Reading option files (TOML): one place, one error style."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from trackan.errors import ConfigError

__all__ = ["read_toml"]


def read_toml(path: Path, what: str) -> dict[str, Any]:
    """Parse a TOML file; a missing, unreadable or malformed file is a `ConfigError` naming
    it. TOML is data only: nothing in it is evaluated."""
    if not path.is_file():
        raise ConfigError(f"{path}: {what} file not found")
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{path}: not valid TOML ({err})") from err
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f"{path}: cannot read {what} file ({err})") from err
