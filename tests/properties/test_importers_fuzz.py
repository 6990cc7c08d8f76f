"""Random truncation and byte corruption of files in every format: an import either succeeds
(with its report) or raises LogReadError naming the file; nothing else escapes, nothing hangs."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import trackan as ta
from tests._deadline import deadline
from trackan.analysis.simulate import simulate_field_run
from trackan.io import open_run
from trackan.io.write import write_run

FORMATS = {"mcap": "r.mcap", "bag": "r.bag", "tlog": "r.tlog", "bin": "r.bin",
           "parquet": "r.parquet", "ros2": "r_ros2"}


@pytest.fixture(scope="module")
def originals(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("fuzz")
    run = simulate_field_run("L", duration=2.0, seed=3)
    return {f: write_run(run, d / n, f, compress=f in ("bag", "ros2")) for f, n in FORMATS.items()}


def _target(p: Path) -> Path:
    """The byte file to damage: the file itself, or a bag folder's storage file."""
    if p.is_dir():
        return next(f for f in sorted(p.iterdir()) if f.name != "metadata.yaml")
    return p


def _copy(src: Path, d: Path) -> tuple[Path, Path]:
    """A copy of a log (file or bag folder) in d, and the byte file inside it to damage."""
    dst = d / src.name
    if src.is_dir():
        shutil.copytree(src, dst)
    else:
        shutil.copy(src, dst)
    return dst, _target(dst)


def _import(p: Path) -> None:
    with deadline(30):
        try:
            run = open_run(p)
        except ta.LogReadError as err:
            assert str(p) in str(err) or p.name in str(err)
            return
    assert len(run.data) >= 2


@settings(max_examples=80, deadline=None)
@given(fmt=st.sampled_from(sorted(FORMATS)), frac=st.floats(0.0, 1.0))
def test_truncation(originals: dict[str, Path], tmp_path_factory: pytest.TempPathFactory,
                    fmt: str, frac: float) -> None:
    dst, f = _copy(originals[fmt], tmp_path_factory.mktemp("cut"))
    raw = f.read_bytes()
    f.write_bytes(raw[: int(len(raw) * frac)])
    _import(dst)


@settings(max_examples=150, deadline=None)
@given(fmt=st.sampled_from(sorted(FORMATS)),
       flips=st.lists(st.tuples(st.floats(0.0, 1.0, exclude_max=True), st.integers(1, 255)),
                      min_size=1, max_size=20))
def test_byte_corruption(originals: dict[str, Path], tmp_path_factory: pytest.TempPathFactory,
                         fmt: str, flips: list[tuple[float, int]]) -> None:
    dst, f = _copy(originals[fmt], tmp_path_factory.mktemp("flip"))
    raw = bytearray(f.read_bytes())
    for pos, x in flips:
        raw[int(pos * len(raw))] ^= x
    f.write_bytes(bytes(raw))
    _import(dst)
