"""Fault injection for every format: cut files, flipped bytes, duplicated and reordered blocks,
timestamps that jump back or repeat, NaN and 1e300 values, one track missing. Each import
succeeds with a report that shows the damage, or raises LogReadError naming the file; replay
and identify on a run with gaps skip or split and say so; every case runs under a deadline."""

from __future__ import annotations

import shutil
from collections.abc import Callable
from contextlib import AbstractContextManager
from pathlib import Path

import numpy as np
import pytest

import trackan as ta
from tests._deadline import deadline as _deadline
from trackan.analysis.simulate import simulate_field_run
from trackan.io import open_run
from trackan.io.write import write_run

FORMATS = {"mcap": "r.mcap", "bag": "r.bag", "ros2": "r_ros2", "ros2-mcap": "r_ros2m",
           "tlog": "r.tlog", "bin": "r.bin", "parquet": "r.parquet"}
DEADLINE_S = 60


def deadline(seconds: int = DEADLINE_S) -> AbstractContextManager[None]:
    return _deadline(seconds)


@pytest.fixture(scope="module")
def base_run() -> ta.FieldRun:
    return simulate_field_run("U", "dry-sand", duration=4.0, seed=8)


@pytest.fixture(scope="module")
def originals(base_run: ta.FieldRun, tmp_path_factory: pytest.TempPathFactory
              ) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("orig")
    return {f: write_run(base_run, d / n, f) for f, n in FORMATS.items()}


def _storage(p: Path) -> Path:
    """The byte file to damage: the log itself, or a bag folder's storage file."""
    if p.is_dir():
        return next(f for f in sorted(p.iterdir()) if f.name != "metadata.yaml")
    return p


def _damaged(src: Path, d: Path, fn: Callable[[bytes], bytes]) -> Path:
    dst = d / src.name
    if src.is_dir():
        shutil.copytree(src, dst)
    else:
        shutil.copy(src, dst)
    target = _storage(dst)
    target.write_bytes(fn(target.read_bytes()))
    return dst


def _import(p: Path) -> ta.FieldRun | ta.LogReadError:
    with deadline():
        try:
            return open_run(p)
        except ta.LogReadError as err:
            assert str(p) in str(err) or p.name in str(err), err
            return err


def _shows_damage(run: ta.FieldRun, n_orig: int) -> bool:
    rep = run.meta.import_report
    if rep is None:
        return False
    failed = any(s.failed or (s.seen > s.decoded) for s in rep.sources)
    return bool(rep.warnings or rep.gaps or rep.missing or failed) or len(run.data) < n_orig


def _cut(frac: float) -> Callable[[bytes], bytes]:
    return lambda b: b[: int(len(b) * frac)]


def _flip(b: bytes) -> bytes:
    a = bytearray(b)
    rng = np.random.default_rng(len(b))
    for i in rng.integers(len(a) // 10, len(a), size=24):
        a[int(i)] ^= 0xFF
    return bytes(a)


def _dup(b: bytes) -> bytes:
    n = len(b)
    lo, hi = n // 3, n // 3 + n // 10
    return b[:hi] + b[lo:hi] + b[hi:]


def _swap(b: bytes) -> bytes:
    n = len(b)
    k = n // 8
    a1, a2 = n // 4, n // 2
    return b[:a1] + b[a2:a2 + k] + b[a1 + k:a2] + b[a1:a1 + k] + b[a2 + k:]


BYTE_FAULTS = {"cut10": _cut(0.1), "cut50": _cut(0.5), "cut90": _cut(0.9), "flip": _flip,
               "duplicate": _dup, "reorder": _swap}


@pytest.mark.parametrize("fault", list(BYTE_FAULTS))
@pytest.mark.parametrize("fmt", list(FORMATS))
def test_byte_faults(originals: dict[str, Path], base_run: ta.FieldRun, tmp_path: Path,
                     fmt: str, fault: str) -> None:
    p = _damaged(originals[fmt], tmp_path, BYTE_FAULTS[fault])
    out = _import(p)
    if isinstance(out, ta.FieldRun):
        # losing, repeating or moving a block must show: a warning, a failed count, fewer
        # samples, a gap — or the file's own index still resolves it (then the data equal)
        if fault != "flip" and not _shows_damage(out, len(base_run.data)):
            n = min(len(out.data), len(base_run.data))
            np.testing.assert_allclose(out.data["left.omega"].to_numpy()[:n],
                                       base_run.data["left.omega"].to_numpy()[:n],
                                       rtol=1e-6, atol=1e-6)
        assert len(out.data) > 0


def _retimed(run: ta.FieldRun, kind: str) -> ta.FieldRun:
    df = run.data.copy()
    t = df.index.to_numpy().copy()
    if kind == "backwards":
        t[200:] -= 0.5  # the clock jumps half a second back
    else:
        t[150:160] = t[150]  # ten stamps repeat
    df.index = t
    df.index.name = "t"
    return ta.FieldRun(df, run.meta)


@pytest.mark.parametrize("kind", ["backwards", "repeat"])
@pytest.mark.parametrize("fmt", [f for f in FORMATS if f != "parquet"])
def test_time_faults(base_run: ta.FieldRun, tmp_path: Path, fmt: str, kind: str) -> None:
    p = write_run(_retimed(base_run, kind), tmp_path / FORMATS[fmt], fmt)
    out = _import(p)
    assert isinstance(out, ta.FieldRun), out
    text = " ".join(out.meta.import_report.warnings)
    assert "backwards" in text or "repeat" in text or "dropped" in text, text


@pytest.mark.parametrize("fmt", list(FORMATS))
def test_nan_and_absurd_values_are_counted(base_run: ta.FieldRun, tmp_path: Path,
                                           fmt: str) -> None:
    df = base_run.data.copy()
    df.iloc[50:60, df.columns.get_loc("left.omega")] = np.nan
    df.iloc[70, df.columns.get_loc("left.u")] = 1e300
    bad = ta.FieldRun(df, base_run.meta)
    if fmt == "parquet":  # a FieldRun keeps its gaps; what uses it says what it skipped
        p = bad.to_parquet(tmp_path / "r.parquet")
        with deadline():
            run = open_run(p)
        assert int(run.data["left.omega"].isna().sum()) == 10
        with pytest.raises(ta.TrackanError, match=r"absurd value \(1e\+300"):
            ta.replay(run, controllers=("smc",))
        return
    p = write_run(bad, tmp_path / FORMATS[fmt], fmt)
    out = _import(p)
    assert isinstance(out, ta.FieldRun), out
    text = " ".join(out.meta.import_report.warnings)
    assert "left.omega: dropped 10 non-finite" in text, text
    assert "left.u: dropped 1" in text, text  # absurd (or inf after float32) is counted


@pytest.mark.parametrize("fmt", list(FORMATS))
def test_one_track_missing(base_run: ta.FieldRun, tmp_path: Path, fmt: str) -> None:
    df = base_run.data.copy()
    df["right.omega"] = np.nan
    p = write_run(ta.FieldRun(df, base_run.meta), tmp_path / FORMATS[fmt], fmt)
    if fmt == "parquet":
        with deadline():
            run = ta.FieldRun.read_parquet(p)
        assert run.data["right.omega"].isna().all()
        return
    out = _import(p)
    assert isinstance(out, ta.FieldRun), out
    assert "right.omega" in out.meta.import_report.missing or (
        "right.omega" in out.data.columns and out.data["right.omega"].isna().all())
    # identify and replay on the one side that is there; the other side says why not
    fit = ta.identify_drive(out, side="left", load_model="constant")
    assert fit["left"].verdict in ("ok", "not-excited")
    with pytest.raises(ta.TrackanError, match="right"):
        ta.identify_drive(out, side="right")
    res = ta.replay(out, controllers=("smc",), sides="left")
    assert ("smc", "left") in res.metrics.index


def test_gaps_are_split_or_skipped_and_said(base_run: ta.FieldRun) -> None:
    df = base_run.data.copy()
    df.iloc[100:130, df.columns.get_loc("left.omega")] = np.nan
    gappy = ta.FieldRun(df, base_run.meta)
    with deadline():
        res = ta.replay(gappy, controllers=("smc",))
        fit = ta.identify_drive(gappy, side="left", load_model="constant")
    assert any("longest gap-free stretch" in n for n in res.notes)
    assert any("without ω or u" in n and "segment(s)" in n for n in fit["left"].notes)
