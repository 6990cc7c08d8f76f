"""Long work says its stages on stderr (`trackan._progress`): a line per stage off a terminal,
one live line on a terminal, nothing with --quiet or without a listener; stdout stays clean."""

from __future__ import annotations

import io
import json
import re
from pathlib import Path

from typer.testing import CliRunner

from trackan import _progress as pg
from trackan.cli import app

LINE = re.compile(r"^trackan: \[ *[0-9]+\.[0-9] s\] (.+)…$")


class _Pipe(io.StringIO):
    def isatty(self) -> bool:
        return False


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_off_a_terminal_each_stage_is_one_line_in_order() -> None:
    buf = _Pipe()
    with pg.reporting(stream=buf, after=0):
        assert pg.listening()
        pg.stage("reading run.parquet")
        pg.stage("identifying the drives", of=3)
        with pg.reporting(stream=_Pipe(), after=0):  # a nested block keeps the outer listener
            pg.stage("replaying \x1b[2J pid")
    assert not pg.listening()
    got = [LINE.match(ln) for ln in buf.getvalue().splitlines()]
    assert all(got), buf.getvalue()
    assert [m.group(1) for m in got if m] == [
        "reading run.parquet", "identifying the drives", "replaying \\x1b[2J pid"]


def test_quick_work_quiet_and_no_listener_print_nothing() -> None:
    pg.stage("nobody listens")  # the library alone: silent
    for kw in ({"quiet": True, "after": 0.0}, {"after": 3600.0}):
        buf = _Pipe()
        with pg.reporting(stream=buf, **kw):  # type: ignore[arg-type]
            pg.stage("identifying the drives")
        assert buf.getvalue() == ""


def test_on_a_terminal_one_live_line_that_is_gone_at_the_end() -> None:
    buf = _Tty()
    with pg.reporting(stream=buf):
        pg.stage("identifying the drives [m, n]", of=2)
        pg.stage("replaying pid", of=2)
    assert not pg.listening()
    assert "LINE" not in buf.getvalue()  # rich wrote its status, no plain lines
    assert not any(LINE.match(ln) for ln in buf.getvalue().splitlines())


def test_replay_json_keeps_stdout_clean_and_quiet_silences_stderr(sample_path: Path) -> None:
    r = CliRunner().invoke(app, ["replay", str(sample_path), "--json", "-q",
                                 "--controllers", "pid"])
    assert r.exit_code == 0, r.output
    assert r.stderr == ""
    assert json.loads(r.stdout)["metrics"]
    r = CliRunner().invoke(app, ["replay", str(sample_path), "--json", "--controllers", "pid"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["metrics"]
    assert all(LINE.match(ln) for ln in r.stderr.splitlines()), r.stderr


def test_batch_says_how_many_files_are_done_and_which_failed(tmp_path: Path,
                                                             sample_path: Path) -> None:
    """A batch's stages: how many files it analyses, then after each file how many of them
    are done, and a failure by name as it happens."""
    import trackan as ta
    from trackan.batch.campaign import run_batch

    short = ta.FieldRun.read_parquet(sample_path).window(0.0, 3.0).to_parquet(
        tmp_path / "short.parquet")
    broken = tmp_path / "broken.parquet"
    broken.write_bytes(b"PAR1" + b"\x00" * 64)
    buf = _Pipe()
    with pg.reporting(stream=buf, after=0):
        res = run_batch([short, broken], tmp_path / "out", steps=("import", "identify"),
                        workers=1)
    assert len(res.processed) == 1 and len(res.failures) == 1
    said = [m.group(1) for m in map(LINE.match, buf.getvalue().splitlines()) if m]
    assert said[0] == "analysing 2 files on 1 worker"
    assert said[-1].startswith("2 of 2 files done, 1 failed")
    assert any("broken.parquet failed:" in s for s in said), said
