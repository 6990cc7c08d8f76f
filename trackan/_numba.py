"""numba, configured once: compiled code is cached in a user cache directory, never in the
installed package tree.

Import ``njit`` and ``prange`` from here (not from numba) so that the cache location is set
before the first compiled function is defined. The directory is under ``$NUMBA_CACHE_DIR`` when the
user set one, else ``$XDG_CACHE_HOME/trackan/numba`` (``~/.cache/trackan/numba``), else a
folder in the system's temporary directory when the home cache is not writable; inside it, one
folder per version of the compiled sources, and in that one a folder per package folder
(`_package_locator`: not per absolute path, so the cache survives a reinstall elsewhere).
numba checks a cached function against its own source file only, not against the helpers it
inlines or the constants it reads (the kernels' gain columns, the coupled plant of
model/plant.py), so the folder is named after a hash of every file the kernels are built
from: an edit or an upgrade compiles afresh instead of loading stale code.
"""

from __future__ import annotations

import hashlib
import os
import sys
import tempfile
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TypeVar

__all__ = ["CACHE_DIR", "UncachedWarning", "announce_compile", "is_compiled", "njit", "prange",
           "side_by_side", "threads"]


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
    if given:  # a child process inherits the folder chosen here: not one level deeper
        return given if Path(given).name == f"trackan-{tag}" else str(
            Path(given) / f"trackan-{tag}")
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

from trackan._progress import listening, stage  # noqa: E402

if getattr(numba.config, "CACHE_DIR", None) != CACHE_DIR:  # numba was imported before trackan
    setattr(numba.config, "CACHE_DIR", CACHE_DIR)  # noqa: B010 - numba's config is a module


class UncachedWarning(UserWarning):
    """Compiled code could not be written to the kernel cache (the work itself went on)."""


def _package_locator() -> type | None:
    """numba's cache locator for trackan's own modules: the cache subfolder is named after the
    module's folder inside the package (``engine/kernels``), not after its absolute path as
    numba's own locator does, so a reinstall elsewhere (another virtual environment, an
    editable install, a wheel) finds the code compiled before; the folder above is keyed by the
    sources' hash (`_sources_tag`), and numba checks each file's own hash. None when numba's
    cache machinery is not the one this was written against (its locator is then used)."""
    try:
        from numba.core import caching  # lazy: numba's internals, checked here
    except ImportError:  # pragma: no cover - numba without its caching module
        return None
    # the names of numba 0.61 and later, else those of 0.60
    base = getattr(caching, "UserProvidedCacheLocator",
                   getattr(caching, "_UserProvidedCacheLocator", None))
    impl: Any = getattr(caching, "CacheImpl", getattr(caching, "_CacheImpl", None))
    if base is None or not isinstance(getattr(impl, "_locator_classes", None), list):
        return None  # pragma: no cover - a numba with another cache layout

    class PackageLocator(base):  # type: ignore[misc, valid-type]
        def __init__(self, py_func: Any, py_file: str) -> None:
            super().__init__(py_func, py_file)
            rel = Path(py_file).resolve().parent.relative_to(_PKG)
            self._cache_path = str(Path(CACHE_DIR, "trackan", *rel.parts))

        @classmethod
        def from_function(cls, py_func: Any, py_file: str) -> Any:
            try:
                Path(py_file).resolve().relative_to(_PKG)
            except (ValueError, OSError):
                return None
            return super().from_function(py_func, py_file)

    impl._locator_classes.insert(0, PackageLocator)
    cache = getattr(caching, "Cache", None)
    save = getattr(cache, "save_overload", None)
    if cache is not None and callable(save) and not getattr(save, "_trackan", False):

        def save_overload(self: Any, sig: Any, data: Any) -> None:
            """numba's cache write, for trackan's kernels one that cannot fail the work: a
            cache folder that is full, read-only or over a file-size limit leaves the compiled
            code uncached (said once per kernel, `UncachedWarning`); it compiles again next
            time. Other functions' caches are numba's own."""
            if not isinstance(getattr(getattr(self, "_impl", None), "locator", None),
                              PackageLocator):
                save(self, sig, data)
                return
            try:
                save(self, sig, data)
            except OSError as err:
                warnings.warn(UncachedWarning(
                    f"compiled code of {getattr(self, '_name', 'a kernel')} not cached in "
                    f"{getattr(self, '_cache_path', CACHE_DIR)} ({err.strerror or err}): it "
                    "compiles again next time"), stacklevel=2)

        save_overload._trackan = True  # type: ignore[attr-defined]
        cache.save_overload = save_overload
    return PackageLocator


_LOCATOR = _package_locator()



def is_compiled(kernel: Any) -> bool | None:
    """Whether a compiled function is compiled in this process or in numba's file cache; None
    when this numba's cache layout is not the one this reads."""
    if kernel.signatures:
        return True
    try:
        return bool(Path(kernel._cache._cache_file._index_path).exists())
    except AttributeError:  # a numba without the file cache layout
        return None


def announce_compile(kernel: Any, what: str = "replay kernels") -> None:
    """Say that compiled code is being built when ``kernel`` is neither compiled in this
    process nor in the cache (the first run after an install compiles it, for seconds; later
    runs load it): as a stage to the CLI's listener (`trackan._progress`), else, on a
    terminal, as a line on stderr."""
    if is_compiled(kernel) is not False:  # compiled, cached, or not known: say nothing
        return
    if listening():
        stage(f"compiling {what} (once per install)")
    elif sys.stderr.isatty():  # a script or a notebook's console: one line of its own
        sys.stderr.write(f"trackan: compiling {what} (once per install)…\n")
        sys.stderr.flush()


def threads() -> int:
    """How many threads trackan runs compiled work on side by side: numba's thread count (the
    cores, or ``NUMBA_NUM_THREADS``)."""
    return max(1, int(numba.get_num_threads()))


T = TypeVar("T")


def side_by_side(fn: Callable[..., T], items: Sequence[tuple[Any, ...]]) -> list[T]:
    """``[fn(*item) for item in items]``, in that order, on up to `threads` threads: for work
    whose time is in compiled functions that release the GIL (``nogil=True``: the coupled
    plant's inversion, the serial replay kernels), so that it runs on every core. The first
    error, in the items' order, is raised."""
    nth = min(threads(), len(items))
    if nth <= 1:
        return [fn(*it) for it in items]
    from concurrent.futures import ThreadPoolExecutor  # lazy: only for several items

    with ThreadPoolExecutor(max_workers=nth) as pool:
        futures = [pool.submit(fn, *it) for it in items]
        return [f.result() for f in futures]
