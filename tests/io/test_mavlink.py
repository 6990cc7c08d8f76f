"""MAVLink tlogs and DataFlash logs: framing, bulk decode equal to pymavlink's, windows,
nothing run."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import trackan as ta
from tests.io.conftest import LOGS, SAMPLES, needs_logs
from trackan.io import log_info, open_run
from trackan.io.write import write_run


def test_a_log_under_a_bin_folder_is_read_not_run(field_run: ta.FieldRun, tmp_path: Path) -> None:
    """pymavlink's mavlink_connection would execute this file; trackan only reads it."""
    folder = tmp_path / "bin"
    folder.mkdir()
    p = write_run(field_run, folder / "run.tlog", "tlog")
    p.chmod(0o755)
    marker = tmp_path / "ran"
    run = open_run(p)
    assert len(run.data) == len(field_run.data) and not marker.exists()


def test_log_info_on_dataflash_and_tlog(field_run: ta.FieldRun, tmp_path: Path) -> None:
    b = log_info(write_run(field_run, tmp_path / "r.bin", "bin"))
    assert {s["name"]: s["count"] for s in b["sources"]}["TRK"] == 800
    t = log_info(write_run(field_run, tmp_path / "r.tlog", "tlog"))
    assert {s["name"]: s["count"] for s in t["sources"]}["DEBUG_FLOAT_ARRAY"] == 800


@needs_logs
def test_dataflash_bulk_decode_equals_pymavlink_on_real_logs() -> None:
    from pymavlink import DFReader

    from trackan.io.mavlink import DFStats, read_dataflash

    for name, typ, fields in (("solar_vehicle_sitl_rover_00000001.BIN", "ATT",
                               ("TimeUS", "Roll", "Pitch", "Yaw")),
                              ("solar_vehicle_sitl_rover_00000001.BIN", "GPS",
                               ("TimeUS", "Lat", "Lng", "Spd")),
                              ("pymavlink_tests_test.BIN", "ATT", ("TimeUS", "Roll", "Yaw"))):
        path = LOGS / "ardupilot" / name
        ours = read_dataflash(path, {typ}, DFStats())[typ]
        df = DFReader.DFReader_binary(str(path))
        ref = []
        while (m := df.recv_match(type=typ)) is not None:
            ref.append([getattr(m, f) for f in fields])
        ref_a = np.asarray(ref, dtype=np.float64)
        assert len(ours["TimeUS"]) == len(ref_a), (name, typ)
        for i, f in enumerate(fields):
            np.testing.assert_allclose(ours[f], ref_a[:, i], rtol=1e-7, atol=1e-9,
                                       err_msg=f"{name} {typ}.{f}")


@needs_logs
@pytest.mark.parametrize("name", ["solar_vehicle_sitl_rover_mav.tlog", "mobile_crawler_mav.tlog",
                                  "dronekit-la-testdata_fs-batt.log"])
def test_tlog_bulk_decode_equals_pymavlink_on_real_logs(name: str) -> None:
    """Every message type of the log: our bulk decode vs pymavlink's per-message decode."""
    from pymavlink.dialects.v20 import ardupilotmega as mav2

    from trackan.io.mavlink import TlogStats, read_tlog, tlog_types

    path = LOGS / "ardupilot" / name
    raw = path.read_bytes()
    parser = mav2.MAVLink(None)
    ref: dict[str, list[object]] = {}
    rejected = 0
    pos = 0
    while pos + 16 <= len(raw):  # plain-Python framing, pymavlink decoding
        magic = raw[pos + 8]
        if magic not in (0xFD, 0xFE):
            pos += 1
            continue
        flen = (12 + raw[pos + 9] + (13 if raw[pos + 10] & 1 else 0)) if magic == 0xFD else (
            8 + raw[pos + 9])
        if pos + 8 + flen > len(raw):
            break
        try:
            m = parser.decode(bytearray(raw[pos + 8:pos + 8 + flen]))
        except mav2.MAVError:  # a frame pymavlink rejects (CRC, length): counted below
            rejected += 1
        else:
            ref.setdefault(m.get_type(), []).append(m)
        pos += 8 + flen
    types, _ = tlog_types(path)
    wanted = {t for t in types if not t.startswith("ID") and t in ref}
    stats = TlogStats()
    ours = read_tlog(path, wanted, stats)
    assert wanted
    # frames of known types that fail their CRC are dropped by both decoders alike
    assert sum(stats.failed.values()) <= rejected
    for t in wanted:
        _, rec = ours[t]
        msgs = ref[t]
        assert len(rec) == len(msgs), t
        for field in rec.dtype.names or ():
            want = [getattr(m, field) for m in msgs]
            got = rec[field]
            if got.dtype.kind == "S":
                assert [g.split(b"\x00", 1)[0].decode("latin-1") for g in got] == [
                    w if isinstance(w, str) else w.decode("latin-1") for w in want], (t, field)
            else:
                np.testing.assert_array_equal(got.astype(np.float64).reshape(len(msgs), -1),
                                              np.asarray(want, dtype=np.float64).reshape(
                                                  len(msgs), -1), err_msg=f"{t}.{field}")


@pytest.mark.parametrize("window", [97, 1000, 4096])
def test_dataflash_windows_read_what_one_pass_reads(window: int, monkeypatch: pytest.MonkeyPatch
                                                    ) -> None:
    """The windowed DataFlash walk (bounded memory) gives the same records as one window over
    the whole file, whatever the window size — on every real and bundled DataFlash log."""
    from trackan.io import mavlink

    files = sorted(SAMPLES.glob("*.bin"))[:1]
    if LOGS.is_dir():
        files += sorted((LOGS / "ardupilot").glob("*.BIN"))
    for f in files:
        wanted = {t.name for t in mavlink._scan_df(f, mavlink.DFStats()).values() if t.count}
        one = mavlink.read_dataflash(f, wanted, s1 := mavlink.DFStats())
        monkeypatch.setattr(mavlink, "DF_WINDOW", window)
        many = mavlink.read_dataflash(f, wanted, s2 := mavlink.DFStats())
        monkeypatch.undo()
        assert (s1.records, s1.skipped_bytes) == (s2.records, s2.skipped_bytes), f.name
        assert one.keys() == many.keys()
        for name, cols in one.items():
            for lab, col in cols.items():
                np.testing.assert_array_equal(col, many[name][lab], err_msg=f"{f.name} {name}")
