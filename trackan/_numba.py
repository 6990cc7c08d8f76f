"""numba, configured once: compiled code is cached in a user cache directory, never in the
installed package tree.

Import ``njit`` and ``prange`` from here (not from numba) so that the cache location is set
before the first compiled function is defined. The directory is under ``$NUMBA_CACHE_DIR`` when the
user set one, else ``$XDG_CACHE_HOME/trackan/numba`` (``~/.cache/trackan/numba``), else a
folder in the system's temporary directory when the home cache is not writable; inside it, one
folder per version of the compiled sources. numba checks a cached function against its own
source file only, not against the helpers it inlines or the constants it reads (the kernels'
gain columns, the coupled plant of model/plant.py), so the folder is named after a hash of
every file the kernels are built from: an edit or an upgrade compiles afresh instead of
loading stale code.
"""

from __future__ import annotations

import hashlib
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

__all__ = ["CACHE_DIR", "announce_compile", "njit", "prange"]


_PKG = Path(__file__).resolve().parent


def _sources_tag() -> str:
    """A short hash of the files compiled code is built from (control/, engine/kernels/, io/,
    model/: the kernels inline the coupled plant's step)."""
    h = hashlib.sha256()
    for folder in (_PKG / "control", _PKG / "engine" / "kernels", _PKG / "io", _PKG / "model"):
        for f in sorted(folder.glob("*.py")):
            h.update(f.name.encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:12]


def _cache_dir() -> str:
    tag = _sources_tag()
    given = os.environ.get("NUMBA_CACHE_DIR")
    if given:
        return str(Path(given) / f"trackan-{tag}")
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    for cand in (Path(base) / "trackan" / "numba" / tag,
                 Path(tempfile.gettempdir()) / f"trackan-numba-{os.getuid()}" / tag):
        try:
            cand.mkdir(parents=True, exist_ok=True)
            if os.access(cand, os.W_OK):
                return str(cand)
        except OSError:
            continue
    return str(Path(tempfile.mkdtemp(prefix="trackan-numba-")))


CACHE_DIR = _cache_dir()
os.environ["NUMBA_CACHE_DIR"] = CACHE_DIR

import numba  # noqa: E402  (after the cache location is set)
from numba import njit, prange  # noqa: E402

if getattr(numba.config, "CACHE_DIR", None) != CACHE_DIR:  # numba was imported before trackan
    setattr(numba.config, "CACHE_DIR", CACHE_DIR)  # noqa: B010 - numba's config is a module

_announced = False


def announce_compile(kernel: Any, what: str = "replay kernels") -> None:
    """Say once per process, on a terminal, that compiled code is being built (the first run
    after an install compiles for a while; later runs load the cache)."""
    global _announced  # noqa: PLW0603 - once per process
    if _announced or kernel.signatures:
        return
    try:
        cached = Path(kernel._cache._cache_file._index_path).exists()
    except AttributeError:  # a numba without the file cache layout: say nothing
        return
    if not cached and sys.stderr.isatty():
        sys.stderr.write(f"trackan: compiling {what} (once)…\n")
        sys.stderr.flush()
        _announced = True
