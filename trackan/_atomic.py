"""Writing an output file: the one rule.

Every output (Parquet, HTML, TOML, tables) goes to a unique temporary file in the target's own
folder and is renamed over the target only when complete, so a reader never sees half a file,
two writers never share a temporary name, and a failure (missing or read-only folder, full
disk, a directory or device at the path) leaves the old file as it was and raises one
`OutputError` naming the path.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path

from trackan.errors import OutputError

__all__ = ["atomic_write", "atomic_write_bytes", "atomic_write_text"]

_MODE = 0o644


def atomic_write(path: str | Path, write: Callable[[Path], object]) -> Path:
    """Call ``write(tmp)`` on a fresh temporary path beside ``path``, then rename it over
    ``path``. Returns ``path``."""
    p = Path(path)
    if p.exists() and not p.is_file():
        raise OutputError(f"{p}: exists and is not a regular file; not overwritten")
    folder = p.parent if str(p.parent) else Path()
    if not folder.is_dir():
        raise OutputError(f"{p}: the folder {folder} does not exist")
    try:
        fd, name = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=folder)
    except OSError as err:
        raise OutputError(f"{p}: cannot write in {folder} ({err.strerror or err})") from err
    os.close(fd)
    tmp = Path(name)
    try:
        write(tmp)
        tmp.chmod(_MODE)
        tmp.replace(p)
    except OSError as err:
        raise OutputError(f"{p}: cannot write ({err.strerror or err}); the old file, if any, "
                          "is unchanged") from err
    finally:
        if tmp.exists():
            tmp.unlink()
    return p


def atomic_write_text(path: str | Path, text: str) -> Path:
    """`atomic_write` of a UTF-8 text."""
    return atomic_write(path, lambda t: t.write_text(text, encoding="utf-8"))


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """`atomic_write` of bytes."""
    return atomic_write(path, lambda t: t.write_bytes(data))
