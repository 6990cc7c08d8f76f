"""Signal maps: the source grammar, TOML maps and their errors, missing topics."""

from __future__ import annotations

from pathlib import Path

import pytest

import trackan as ta
from trackan.io import open_run
from trackan.io.mapping import load_map, parse_source
from trackan.io.write import write_run


def test_signal_map_grammar_and_errors(tmp_path: Path) -> None:
    sp = parse_source("/joint_states:velocity[left_sprocket_joint]")
    assert (sp.source, sp.fields) == ("/joint_states", ("velocity",))
    assert sp.name == "left_sprocket_joint"
    assert parse_source("/odom:twist.twist.linear.x").fields == ("twist", "twist", "linear", "x")
    assert parse_source("SERVO_OUTPUT_RAW:servo1_raw").index is None
    assert parse_source("/wheel_cmd:data[1]").index == 1
    for bad in ("no-colon", "/t:", "/t:a..b", "/t:x[1][2]"):
        with pytest.raises(ta.ConfigError, match="is not TOPIC"):
            parse_source(bad)
    m = tmp_path / "m.toml"
    m.write_text('[vehicle]\nsprocket_radius = 0.1\n[signals]\n'
                 '"left.omega" = { source = "WENC:Dist0", derive = "rate", '
                 'per = "sprocket_radius" }\n')
    sm = load_map(m)
    assert sm.vehicle.sprocket_radius == 0.1 and sm.signals["left.omega"].derive == "rate"
    for text, match in [('[signals]\n"left.speed" = "/a:b"\n', "not a canonical signal"),
                        ('[signals]\n"left.u" = { source = "/a:b", scale = "2" }\n', "number"),
                        ('[signals]\n"left.u" = { source = "/a:b", per = "wheel" }\n', "per must"),
                        ('[signals]\n"left.u" = { source = "/a:b", eval = "x" }\n', "unknown key"),
                        ('[extra]\n', "unknown table"), ("[signals]\n", "missing or empty")]:
        m.write_text(text)
        with pytest.raises(ta.ConfigError, match=match):
            load_map(m)


def test_missing_topics_are_reported(field_run: ta.FieldRun, tmp_path: Path) -> None:
    p = write_run(field_run, tmp_path / "r.mcap", "mcap")
    m = tmp_path / "map.toml"
    m.write_text('[signals]\n'
                 '"left.omega" = { source = "/joint_states:velocity[left_sprocket_joint]" }\n'
                 '"left.u" = { source = "/no_such_topic:data[0]" }\n')
    run = open_run(p, signal_map=m)
    assert "left.u" in run.meta.import_report.missing
    assert list(run.data.columns) == ["left.omega"]
    m.write_text('[signals]\n"left.u" = { source = "/nothing:data[0]" }\n')
    with pytest.raises(ta.LogReadError, match="no data for any mapped signal"):
        open_run(p, signal_map=m)
