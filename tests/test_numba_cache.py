"""Compiled code goes to a user cache directory keyed by its sources, and a first compile says
so on a terminal (and only then)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import trackan._numba as tn

PKG = Path(__file__).resolve().parents[1] / "trackan"
_CHILD = """
import numpy as np, pandas as pd, trackan as ta
t = np.arange(200) * 0.01
df = pd.DataFrame({"left.omega_ref": np.sin(t)}, index=pd.Index(t, name="t"))
run = ta.FieldRun.from_frame(df)
ta.replay(run, controllers=["pid"], disturbance="none", sides="left")
"""


def _run_child(cache: Path, tty: bool, env: dict[str, str] | None = None) -> str:
    env = {**(env or os.environ), "NUMBA_CACHE_DIR": str(cache)}
    if not tty:
        r = subprocess.run([sys.executable, "-c", _CHILD], env=env, capture_output=True,
                           text=True, timeout=300, check=True)
        return r.stderr
    master, slave = os.openpty()
    try:
        proc = subprocess.Popen([sys.executable, "-c", _CHILD], env=env, stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=slave, cwd=cache.parent)
        os.close(slave)
        chunks = []
        while True:
            try:
                data = os.read(master, 4096)
            except OSError:  # the child closed its end
                break
            if not data:
                break
            chunks.append(data)
        assert proc.wait(timeout=300) == 0
    finally:
        os.close(master)
    return b"".join(chunks).decode("utf-8", "replace")


def test_cache_lives_outside_the_package_and_is_keyed_by_the_sources() -> None:
    cache = Path(tn.CACHE_DIR).resolve()
    assert PKG.resolve() not in cache.parents
    assert tn._sources_tag() in cache.name
    assert not list(PKG.rglob("*.nbi")) and not list(PKG.rglob("*.nbc"))


def test_first_compile_is_announced_on_a_terminal_once(tmp_path: Path) -> None:
    first = _run_child(tmp_path, tty=True)
    assert "compiling the pid replay kernel (one-track plant) (once per install)" in first
    assert "compiling" not in _run_child(tmp_path, tty=True)  # loaded from the cache
    assert "compiling" not in _run_child(tmp_path / "other", tty=False)  # not a terminal


def test_a_copy_of_the_package_elsewhere_loads_the_cache(tmp_path: Path) -> None:
    """The cache is keyed by the package's folders, not their absolute paths: the same
    sources installed at another path (another environment, a reinstall) load what was
    compiled, with nothing said, instead of compiling again."""
    import shutil

    cache = tmp_path / "cache"
    for where in ("a", "b"):
        shutil.copytree(PKG, tmp_path / where / "trackan",
                        ignore=shutil.ignore_patterns("__pycache__"))
    env = {**os.environ, "PYTHONPATH": str(tmp_path / "a")}
    first = _run_child(cache, tty=True, env=env)
    assert "compiling the pid replay kernel" in first
    env["PYTHONPATH"] = str(tmp_path / "b")
    assert "compiling" not in _run_child(cache, tty=True, env=env)


def test_a_cache_that_cannot_be_written_does_not_fail_the_work(tmp_path: Path) -> None:
    """Over a file-size limit (a full disk acts alike) numba's cache write fails: the replay
    still runs, and one warning per kernel says the code is not cached."""
    code = ("import resource, warnings; "
            "resource.setrlimit(resource.RLIMIT_FSIZE, (2000, 2000)); "
            "warnings.simplefilter('always'); " + _CHILD.replace("\n", "; ").strip("; ")
            + "; print('replayed')")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       timeout=300, check=False)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "replayed" in r.stdout
    assert "UncachedWarning" in r.stderr and "it compiles again next time" in r.stderr


def test_a_child_process_uses_the_same_cache_folder(tmp_path: Path) -> None:
    """The folder chosen is passed on in NUMBA_CACHE_DIR; a child (a batch worker, a test's
    subprocess) takes it as it is instead of nesting a second ``trackan-<tag>`` in it."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    code = ("import trackan._numba as n, os; print(n.CACHE_DIR); "
            "print(os.environ['NUMBA_CACHE_DIR'])")
    first = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                           text=True, timeout=120, check=True).stdout.split()
    assert Path(first[0]).parent == tmp_path and first[0] == first[1]
    env["NUMBA_CACHE_DIR"] = first[1]
    child = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                           text=True, timeout=120, check=True).stdout.split()
    assert child[0] == first[0]
