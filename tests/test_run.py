"""FieldRun: construction, validation messages, Parquet round trip and bad files."""

from __future__ import annotations

import json
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import trackan as ta
from trackan.run import TIME_RTOL


def _frame(n: int = 50, dt: float = 0.01) -> pd.DataFrame:
    t = np.arange(n) * dt
    return pd.DataFrame(
        {
            "left.omega": np.sin(t),
            "left.omega_ref": np.ones(n),
            "left.u": np.cos(t),
            "right.omega": np.sin(2 * t),
            "right.omega_ref": np.ones(n),
            "right.u": np.cos(2 * t),
        },
        index=pd.Index(t, name="t"),
    )


def test_from_frame_infers_dt_and_copies() -> None:
    df = _frame(dt=0.02)
    run = ta.FieldRun.from_frame(df)
    assert run.dt == pytest.approx(0.02)
    assert run.meta.source == "memory"
    df.iloc[0, 0] = 99.0
    assert run.data.iloc[0, 0] != 99.0
    assert run.validate(drive=True) is run


def test_from_frame_accepts_t_column_and_rejects_no_time() -> None:
    df = _frame().reset_index()
    assert ta.FieldRun.from_frame(df).data.index.name == "t"
    with pytest.raises(ta.FieldRunError, match="time index named 't'"):
        ta.FieldRun.from_frame(df.drop(columns="t"))
    with pytest.raises(ta.FieldRunError, match="at least 2 samples"):
        ta.FieldRun.from_frame(_frame(1))


def test_validate_names_column_and_time_of_nan() -> None:
    df = _frame()
    df.iloc[17, df.columns.get_loc("right.u")] = np.nan
    run = ta.FieldRun.from_frame(df, source="x.parquet")
    msg = r"x\.parquet: column 'right\.u' is not finite .* t = 0\.17 s"
    with pytest.raises(ta.FieldRunError, match=msg):
        run.validate(drive=True)
    run.validate(["left.omega"])  # the other columns are fine


def test_validate_non_monotonic_and_non_uniform_time() -> None:
    df = _frame()
    t = df.index.to_numpy().copy()
    t[10], t[11] = t[11], t[10]
    run = ta.FieldRun.from_frame(df.set_axis(pd.Index(t, name="t")), dt=0.01)
    with pytest.raises(ta.FieldRunError, match=r"not strictly increasing at t = 0\.1 s"):
        run.validate()
    t = df.index.to_numpy().copy()
    t[30:] += 0.5  # a gap
    run = ta.FieldRun.from_frame(df.set_axis(pd.Index(t, name="t")), dt=0.01)
    with pytest.raises(ta.FieldRunError, match=r"not uniform at t = 0\.8 s"):
        run.validate()
    # jitter within the stated tolerance passes
    t = df.index.to_numpy() + 0.5 * TIME_RTOL * 0.01 * np.sin(np.arange(50))
    ta.FieldRun.from_frame(df.set_axis(pd.Index(t, name="t")), dt=0.01).validate()


def test_validate_missing_columns_listed() -> None:
    run = ta.FieldRun.from_frame(_frame().drop(columns=["left.u", "right.omega"]))
    with pytest.raises(ta.FieldRunError, match=r"missing column\(s\) left\.u, right\.omega"):
        run.validate(drive=True)


def test_parquet_round_trip_keeps_data_and_meta(tmp_path: Path) -> None:
    rep = ta.ImportReport(
        sources=(ta.SourceReport("/odom", "nav_msgs/Odometry", 10, 9, 1, 0.0, 1.0, 10.0),),
        gaps=(("left.omega", 0.2, 0.3),), derived=("v from odom",), missing=("sinkage",),
        warnings=("one bad frame",),
    )
    meta = ta.RunMeta(source="field.mcap", format="mcap",
                      start_time=datetime(2026, 5, 1, 12, 0, tzinfo=UTC), dt=0.01,
                      vehicle=ta.VehicleGeometry(sprocket_radius=0.1),
                      signal_map=(("left.omega", "/js:velocity[l]"),), import_report=rep)
    run = ta.FieldRun.from_frame(_frame(), meta=meta)
    p = run.to_parquet(tmp_path / "run.parquet")
    back = ta.FieldRun.read_parquet(p)
    pd.testing.assert_frame_equal(back.data, run.data)
    assert back.meta.import_report == rep
    assert back.meta.vehicle == meta.vehicle
    assert back.meta.start_time == meta.start_time
    assert back.meta.signal_map == meta.signal_map
    assert back.meta.source == str(p) and back.meta.format == "parquet"


def test_plain_parquet_without_meta_is_read(tmp_path: Path) -> None:
    p = tmp_path / "plain.parquet"
    _frame().to_parquet(p)
    run = ta.FieldRun.read_parquet(p)
    assert run.dt == pytest.approx(0.01)
    run.validate(drive=True)


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (b"", "empty file"),
        (b"not parquet at all", "not a readable Parquet file"),
    ],
)
def test_bad_parquet_names_the_file(tmp_path: Path, content: bytes, match: str) -> None:
    p = tmp_path / "bad.parquet"
    p.write_bytes(content)
    with pytest.raises(ta.LogReadError, match=match) as ei:
        ta.FieldRun.read_parquet(p)
    assert str(p) in str(ei.value)


def test_truncated_parquet_is_a_log_read_error(tmp_path: Path) -> None:
    p = ta.FieldRun.from_frame(_frame()).to_parquet(tmp_path / "run.parquet")
    raw = p.read_bytes()
    cut = tmp_path / "cut.parquet"
    cut.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(ta.LogReadError, match=r"cut\.parquet"):
        ta.FieldRun.read_parquet(cut)
    with pytest.raises(ta.LogReadError, match="no such file"):
        ta.FieldRun.read_parquet(tmp_path / "missing.parquet")


def test_parquet_without_time_column(tmp_path: Path) -> None:
    p = tmp_path / "not_a_run.parquet"
    pd.DataFrame({"a": [1.0, 2.0]}).to_parquet(p, index=False)
    with pytest.raises(ta.LogReadError, match="no time column"):
        ta.FieldRun.read_parquet(p)


def test_window_and_side_access() -> None:
    run = ta.FieldRun.from_frame(_frame())
    w = run.window(0.1, 0.2)
    assert w.t[0] == pytest.approx(0.1) and w.t[-1] == pytest.approx(0.2)
    with pytest.raises(ta.FieldRunError, match=r"'left\.current' is missing"):
        run.side("left", "current")


def test_vehicle_geometry_rejects_nonsense() -> None:
    with pytest.raises(ValueError, match="track_gauge"):
        ta.VehicleGeometry(track_gauge=-1.0)


def test_a_log_read_error_survives_pickling() -> None:
    """A worker process hands a LogReadError back to its parent whole."""
    import pickle

    from trackan.errors import LogReadError

    err = pickle.loads(pickle.dumps(LogReadError("/x.bag", "cut short", detail="the long text")))  # noqa: S301 - our own bytes
    assert (err.path, err.reason, err.detail, str(err)) == (
        "/x.bag", "cut short", "the long text", "/x.bag: cut short")


def test_the_logged_controller_is_structured_metadata(tmp_path) -> None:
    """The controller that made a run travels as `LoggedController` (name, gains, source)
    through a Parquet file; a file written before it was carried gets it from the simulator's
    import-report line, read by pattern (a line that does not match gives none)."""
    from trackan.run import ImportReport, LoggedController, RunMeta, legacy_logged_controller

    lc = LoggedController.of("pid", {"kp": 2.0, "ki": 20.0, "anti_windup": True}, "simulate")
    meta = RunMeta(logged_controller=lc)
    back = RunMeta.from_json(meta.to_json())
    assert back.logged_controller == lc and back.logged_controller.gains_dict()["ki"] == 20.0
    old = RunMeta(import_report=ImportReport(derived=(
        "simulated field run: controller smc with gains {'k': 3.2, 'variant': 'paper'}",)))
    d = json.loads(old.to_json())
    d.pop("logged_controller")
    got = RunMeta.from_json(json.dumps(d)).logged_controller
    assert got is not None and got.name == "smc" and got.gains_dict() == {"k": 3.2,
                                                                          "variant": "paper"}
    assert legacy_logged_controller(["controller smc with gains {'k': __import__('os')}"]) is None
    bad = json.loads(meta.to_json())
    bad["logged_controller"]["gains"] = {"k": [1, 2]}
    with pytest.raises(ValueError, match=r"logged_controller\.gains\.k"):
        RunMeta.from_json(json.dumps(bad))
