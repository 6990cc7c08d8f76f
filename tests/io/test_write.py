"""Writers: a FieldRun into every format and back, and independent readers of what is written."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import trackan as ta
from tests.io.conftest import DRIVE, FORMATS, ODOM
from trackan.cli import app
from trackan.io import open_run
from trackan.io.write import write_run


@pytest.mark.parametrize("fmt", list(FORMATS))
@pytest.mark.parametrize("compress", [False, True])
def test_round_trip_every_format(field_run: ta.FieldRun, tmp_path: Path, fmt: str,
                                 compress: bool) -> None:
    name, tol = FORMATS[fmt]
    p = write_run(field_run, tmp_path / name, fmt, compress=compress)
    back = open_run(p)
    assert back.meta.format == ("ros2" if fmt.startswith("ros2") else
                                "parquet" if fmt == "parquet" else fmt)
    a, b = field_run.data, back.data
    n = len(b)
    # ROS odometry is logged at 10 Hz: the clock ends at its last sample (9 periods early)
    assert len(a) - n in ((0,) if fmt in ("tlog", "bin", "parquet") else (9,))
    np.testing.assert_allclose(b.index.to_numpy(), a.index.to_numpy()[:n], atol=1e-9)
    for c in DRIVE:
        np.testing.assert_allclose(b[c].to_numpy(), a[c].to_numpy()[:n], rtol=tol, atol=tol,
                                   err_msg=f"{fmt} {c}")
    every = 1 if fmt in ("tlog", "bin", "parquet") else 10
    for c in ODOM:
        np.testing.assert_allclose(b[c].to_numpy()[::every], a[c].to_numpy()[:n:every],
                                   rtol=max(tol, 1e-6), atol=max(tol, 1e-6), err_msg=c)
    rep = back.meta.import_report
    if fmt != "parquet":
        assert not rep.missing and not rep.gaps
        assert all(s.failed == 0 and s.decoded > 0 for s in rep.sources)
        assert dict(back.meta.signal_map)["left.omega"].startswith("trackan:")


def test_pymavlink_reads_what_we_write(field_run: ta.FieldRun, tmp_path: Path) -> None:
    """An independent reader: pymavlink's own DataFlash and tlog parsers."""
    from pymavlink import DFReader
    from pymavlink.dialects.v20 import ardupilotmega as mav2

    b = write_run(field_run, tmp_path / "r.bin", "bin")
    df = DFReader.DFReader_binary(str(b))
    rows = []
    while (m := df.recv_match(type="TRK")) is not None:
        rows.append((m.TimeUS, m.WL, m.UR))
    assert len(rows) == len(field_run.data)
    np.testing.assert_allclose([r[1] for r in rows], field_run.side("left", "omega"), rtol=1e-6,
                               atol=1e-6)
    t = write_run(field_run, tmp_path / "r.tlog", "tlog")
    raw = t.read_bytes()
    parser = mav2.MAVLink(None)
    msgs = parser.parse_buffer(raw[8:8 + 12 + raw[9]])  # the first frame, timestamp skipped
    assert msgs and msgs[0].get_type() == "DEBUG_FLOAT_ARRAY"


def test_simulate_cli_writes_each_format(tmp_path: Path) -> None:
    runner = CliRunner()
    for fmt, name in (("mcap", "s.mcap"), ("bin", "s.bin"), ("ros2", "s_ros2")):
        out = tmp_path / name
        r = runner.invoke(app, ["simulate", "--path", "U", "--soil", "snow", "--duration", "3",
                                "--format", fmt, "-o", str(out)])
        assert r.exit_code == 0, r.output
        assert len(open_run(out).data) > 250
    r = runner.invoke(app, ["simulate", "--format", "xls", "-o", str(tmp_path / "x")])
    assert r.exit_code == 2 and "--format must be one of" in r.stderr
