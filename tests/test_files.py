"""trackan's own files: gains and params round trips, the batch layout, and safe writes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import trackan as ta
from trackan._atomic import atomic_write_text
from trackan.analysis.files import BatchLayout, gains_toml, params_toml, read_gains, read_params


@pytest.mark.parametrize("name", list(ta.CONTROLLERS))
def test_gains_file_round_trip_for_every_controller(name: str, tmp_path: Path) -> None:
    g = ta.CONTROLLERS[name].sample(np.random.default_rng(7))
    p = tmp_path / "g.toml"
    p.write_text(gains_toml(name, g, "a header"), encoding="utf-8")
    assert read_gains(p) == {name: g}


def test_params_file_round_trip(tmp_path: Path) -> None:
    from trackan.analysis.simulate import drive_bench_run

    # the bench's wandering load is not coulomb: auto picks the model that determines m
    fit = ta.identify_drive(drive_bench_run(20.0, seed=1), load_model="auto")
    p = tmp_path / "params.toml"
    p.write_text(params_toml(fit), encoding="utf-8")
    plants, warnings = read_params(p)
    assert warnings == []
    for s in ("left", "right"):
        assert plants[s] == ta.DriveParams(fit[s].m, fit[s].n)


def test_params_warn_about_a_verdict_other_than_ok(tmp_path: Path) -> None:
    p = tmp_path / "p.toml"
    p.write_text('[left]\nm = 0.05\nn = 1.0\nverdict = "not-excited"\n'
                 '[right]\nm = 0.05\nn = 1.0\n', encoding="utf-8")
    _, warnings = read_params(p)
    assert len(warnings) == 1 and "[left]" in warnings[0] and "not-excited" in warnings[0]
    p.write_text("[left]\nm = 0.05\n", encoding="utf-8")
    with pytest.raises(ta.ConfigError, match="lacks key 'n'"):
        read_params(p)


def test_batch_layout_keeps_every_slot_inside_out(tmp_path: Path) -> None:
    lay = BatchLayout(tmp_path / "out")
    for name in ("../../etc/passwd", "a b?c.bag", "", ".."):
        slot = lay.slot(Path(name))
        assert lay.files.resolve() in slot.folder.parents
    assert lay.slot(Path("x.bag")) == lay.slot(Path("x.bag"))
    assert lay.slot(Path("d1/x.bag")) != lay.slot(Path("d2/x.bag"))
    assert not lay.is_batch() and lay.slots() == []


def test_a_failed_write_keeps_the_old_file_and_says_one_line(tmp_path: Path) -> None:
    target = tmp_path / "report.html"
    target.write_text("old", encoding="utf-8")

    def boom(t: Path) -> None:
        t.write_text("half", encoding="utf-8")
        raise OSError(28, "No space left on device")

    from trackan._atomic import atomic_write

    with pytest.raises(ta.OutputError, match="No space left") as info:
        atomic_write(target, boom)
    assert len(str(info.value).splitlines()) == 1
    assert target.read_text(encoding="utf-8") == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["report.html"]  # no temporary left
    with pytest.raises(ta.OutputError, match="does not exist"):
        atomic_write_text(tmp_path / "missing" / "x.html", "x")
    with pytest.raises(ta.OutputError, match="not a regular file"):
        atomic_write_text(tmp_path, "x")
