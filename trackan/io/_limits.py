"""Limits for reading untrusted logs: a memory budget, bounded decompression, regular files
only, and log text made safe to print.

* `Budget`: ``max_memory`` bytes of decoded data in flight (default `MAX_MEMORY`, 1 GB). A
  chunk, a message or a decompressed storage file that declares more, or that inflates more
  than `MAX_RATIO` times its compressed size beyond `SMALL` bytes, is a decompression bomb:
  reading stops with one line naming the file, the chunk and the ratio.
* `inflate`: streaming decompression (zstd, lz4 frame, bz2) that never produces more than the
  declared size (plus one byte, to see an overflow), so a lying header cannot allocate more.
* `check_regular_file`: FIFOs, devices and sockets are refused before anything opens them
  (opening a FIFO blocks; ``/dev/zero`` never ends).
* `clean_text`: control characters escaped and long strings cut, with their length.
"""

from __future__ import annotations

import bz2
import io
import os
import re
import stat
from dataclasses import dataclass
from pathlib import Path

from trackan.errors import ConfigError, LogReadError

__all__ = ["MAX_MEMORY", "MAX_RATIO", "SMALL", "Budget", "check_regular_file", "clean_text",
           "inflate"]

#: Default reading budget: decoded bytes in flight [B].
MAX_MEMORY = 1 << 30
#: Inflated/compressed ratio beyond which a large block is a bomb, not data.
MAX_RATIO = 1000
#: Blocks that inflate to at most this many bytes are never refused for their ratio [B].
SMALL = 64 << 20
#: Longest piece of log text put into a name, warning or error.
TEXT_LIMIT = 200

_CTRL = re.compile(r"[\x00-\x1f\x7f-\x9f\u2028\u2029\u202a-\u202e\u2066-\u2069]")


def clean_text(text: object, limit: int = TEXT_LIMIT) -> str:
    """``text`` made safe for one terminal line: control characters (ANSI escapes included)
    shown as ``\\xNN``, and cut to ``limit`` characters with the full length said."""
    s = text if isinstance(text, str) else str(text)
    if len(s) > limit:
        s = f"{s[:limit]}… ({len(s)} characters)"
    return _CTRL.sub(lambda m: f"\\x{ord(m.group()):02x}" if ord(m.group()) < 256
                     else f"\\u{ord(m.group()):04x}", s)


def cut_error(err: BaseException, limit: int = TEXT_LIMIT) -> tuple[str, str]:
    """(one safe line, full text) of a library error."""
    full = f"{type(err).__name__}: {err}"
    lines = full.splitlines() or [full]
    line = clean_text(lines[0], limit)
    if len(lines) > 1 and not line.endswith("characters)"):
        line += f" … ({len(full)} characters)"
    return line, full


_KINDS = ((stat.S_ISFIFO, "a named pipe (FIFO)"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def check_regular_file(path: str | Path, *, allow_dir: bool = True) -> os.stat_result:
    """The `os.stat` of ``path`` if it is a regular file (or a folder, with ``allow_dir``);
    raises `LogReadError` saying what it is otherwise (nothing is opened, so a FIFO cannot
    block and a device cannot stream forever). Symbolic links are followed."""
    p = Path(path)
    try:
        st = p.stat()
    except FileNotFoundError as err:
        raise LogReadError(p, "no such file or folder") from err
    except OSError as err:
        raise LogReadError(p, f"cannot be inspected ({clean_text(err)})") from err
    mode = st.st_mode
    if stat.S_ISREG(mode) or (allow_dir and stat.S_ISDIR(mode)):
        return st
    for test, what in _KINDS:
        if test(mode):
            raise LogReadError(p, f"{what}, not a regular file: trackan reads log files and "
                                  "bag folders only")
    raise LogReadError(p, "not a regular file")


@dataclass
class Budget:
    """The reading budget of one import: ``max_memory`` bytes of decoded data in flight."""

    max_memory: int = MAX_MEMORY
    inflated: int = 0  # bytes inflated so far (for the report)

    def __post_init__(self) -> None:
        if not isinstance(self.max_memory, int) or isinstance(self.max_memory, bool) or \
                self.max_memory < 1 << 20:
            raise ConfigError(f"max_memory must be a whole number of bytes ≥ 1 MiB, got "
                              f"{self.max_memory!r}")

    def check(self, path: Path, what: str, declared: int, compressed: int) -> None:
        """Refuse a block that declares more than the budget, or a bomb-like ratio."""
        ratio = declared / max(compressed, 1)
        if declared > self.max_memory:
            raise LogReadError(path, f"{what} declares {declared} bytes inflated from "
                                     f"{compressed} (ratio {ratio:.0f}:1), beyond the reading "
                                     f"budget of {self.max_memory} bytes (max_memory); not "
                                     "inflated")
        if declared > SMALL and ratio > MAX_RATIO:
            raise LogReadError(path, f"{what} would inflate {compressed} bytes to {declared} "
                                     f"(ratio {ratio:.0f}:1, more than {MAX_RATIO}:1): a "
                                     "decompression bomb, not a log; not inflated")


def inflate(path: Path, what: str, data: bytes | memoryview, compression: str, declared: int,
            budget: Budget, *, exact: bool = True) -> bytes:
    """Decompress ``data`` (``"zstd"``, ``"lz4"``, ``"bz2"``, ``""``/``"none"``) expecting
    exactly ``declared`` bytes (at most, when not ``exact``); never produces more than
    ``declared + 1``. Raises `LogReadError` for a bomb, a size mismatch or corrupt data."""
    if exact:
        budget.check(path, what, declared, len(data))
    if compression in ("", "none"):
        out = bytes(data)
    else:
        try:
            if compression == "zstd":
                out = _zstd_capped(data, declared)
            elif compression == "lz4":
                # lazy: start-up (lz4, for lz4-compressed data only)
                import lz4.frame  # type: ignore[import-untyped]

                out = lz4.frame.LZ4FrameDecompressor().decompress(bytes(data),
                                                                  max_length=declared + 1)
            elif compression == "bz2":
                out = bz2.BZ2Decompressor().decompress(bytes(data), max_length=declared + 1)
            else:
                raise LogReadError(path, f"{what}: compression {clean_text(compression)!r} is "
                                         "not supported (zstd, lz4, bz2)")
        except LogReadError:
            raise
        except Exception as err:  # zstd.ZstdError, lz4's RuntimeError, bz2's OSError/EOFError
            line, full = cut_error(err)
            raise LogReadError(path, f"{what} does not decompress ({line})", detail=full
                               ) from err
    if len(out) > declared:
        raise LogReadError(path, f"{what} inflates beyond its declared {declared} bytes "
                                 f"(from {len(data)} compressed); not read further")
    if len(out) < declared and exact:
        raise LogReadError(path, f"{what} inflates to {len(out)} bytes, not the {declared} it "
                                 "declares (damaged)")
    budget.inflated += len(out)
    return out


def _zstd_capped(data: bytes | memoryview, declared: int) -> bytes:
    import zstandard  # lazy: start-up (zstandard)

    with zstandard.ZstdDecompressor().stream_reader(io.BytesIO(bytes(data))) as r:
        return r.read(declared + 1)


def inflate_file(path: Path, src: Path, dst: Path, budget: Budget, limit: int) -> int:
    """Stream-decompress the zstd file ``src`` into ``dst`` (a ROS 2 bag's ``.db3.zstd``),
    refusing more than ``limit`` bytes or a bomb ratio. Returns the bytes written."""
    import zstandard  # lazy: start-up (zstandard)

    csize = src.stat().st_size
    total = 0
    with src.open("rb") as fi, dst.open("wb") as fo, \
            zstandard.ZstdDecompressor().stream_reader(fi) as r:
        while True:
            block = r.read(1 << 20)
            if not block:
                break
            total += len(block)
            if total > limit:
                raise LogReadError(path, f"{src.name} inflates beyond {limit} bytes (from "
                                         f"{csize}, ratio > {limit / max(csize, 1):.0f}:1): "
                                         "beyond the space allowed for it; not inflated")
            if total > SMALL and total / max(csize, 1) > MAX_RATIO:
                raise LogReadError(path, f"{src.name} inflates {csize} bytes to more than "
                                         f"{total} (ratio > {MAX_RATIO}:1): a decompression "
                                         "bomb, not a log; not inflated")
            fo.write(block)
    budget.inflated += total
    return total
