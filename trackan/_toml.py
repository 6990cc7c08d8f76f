"""Reading option files (TOML): one place, one error style, bounded size and depth.

An option file (gains, params, space, signal map, vehicle) is a few hundred bytes of tables;
one that is not is refused before it is parsed: it must be a regular file (a FIFO or a device
would block or never end) of at most `MAX_BYTES`, and its tables and arrays may nest at most
`MAX_DEPTH` levels (`tomllib` parses nesting by recursion: a file nested hundreds of levels
deep would otherwise end in a RecursionError).
"""

from __future__ import annotations

import os
import stat
import tomllib
from pathlib import Path
from typing import Any

from trackan.errors import ConfigError

__all__ = ["MAX_BYTES", "MAX_DEPTH", "file_kind", "read_toml"]

#: Largest option file read [bytes].
MAX_BYTES = 1 << 20
#: Deepest nesting of tables and arrays accepted (trackan's own files use 2).
MAX_DEPTH = 32

_KINDS = ((stat.S_ISFIFO, "a named pipe (FIFO)"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"),
          (stat.S_ISDIR, "a folder"))


def file_kind(mode: int) -> str:
    """What a non-regular ``st_mode`` is, in words (``"a named pipe (FIFO)"``, …)."""
    for test, name in _KINDS:
        if test(mode):
            return name
    return "not a regular file"


def _depth_ok(doc: Any, limit: int) -> bool:
    stack: list[tuple[Any, int]] = [(doc, 1)]
    while stack:
        node, d = stack.pop()
        if d > limit:
            return False
        if isinstance(node, dict):
            stack.extend((v, d + 1) for v in node.values())
        elif isinstance(node, list):
            stack.extend((v, d + 1) for v in node)
    return True


def read_toml(path: Path, what: str) -> dict[str, Any]:
    """Parse a TOML file; a missing, unreadable, oversized, too deeply nested or malformed
    file is a `ConfigError` naming it. TOML is data only: nothing in it is evaluated."""
    try:
        st = path.stat()
    except FileNotFoundError:
        raise ConfigError(f"{path}: {what} file not found") from None
    except OSError as err:
        raise ConfigError(f"{path}: cannot read {what} file ({err.strerror or err})") from err
    if not stat.S_ISREG(st.st_mode):
        raise ConfigError(f"{path}: the {what} file is {file_kind(st.st_mode)}, not a regular "
                          "file")
    if st.st_size > MAX_BYTES:
        raise ConfigError(f"{path}: the {what} file is {st.st_size:,} bytes; an option file "
                          f"may hold at most {MAX_BYTES:,}")
    try:
        # O_NONBLOCK: should the file have been swapped for a FIFO since the stat, the open
        # does not wait for a writer; the read below is bounded either way
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
        with os.fdopen(fd, "rb") as fh:
            if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):
                raise ConfigError(f"{path}: the {what} file is not a regular file")
            data = fh.read(MAX_BYTES + 1)
    except OSError as err:
        raise ConfigError(f"{path}: cannot read {what} file ({err.strerror or err})") from err
    if len(data) > MAX_BYTES:
        raise ConfigError(f"{path}: the {what} file is over {MAX_BYTES:,} bytes; an option "
                          "file may hold at most that")
    try:
        doc = tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError as err:
        raise ConfigError(f"{path}: cannot read {what} file (not UTF-8: {err})") from err
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{path}: not valid TOML ({err})") from err
    except RecursionError:
        raise ConfigError(f"{path}: the {what} file nests tables or arrays too deeply to be "
                          f"parsed (at most {MAX_DEPTH} levels are accepted)") from None
    if not _depth_ok(doc, MAX_DEPTH):
        raise ConfigError(f"{path}: the {what} file nests tables or arrays more than "
                          f"{MAX_DEPTH} levels deep")
    return doc
