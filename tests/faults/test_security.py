"""A log file is data, never code: no eval/exec/pickle on log or map content, no path-string
dispatch into pymavlink, output paths that cannot leave OUT/, and declared sizes beyond the
file that are errors, not allocations."""

from __future__ import annotations

import ast
import resource
import struct
from pathlib import Path

import pytest

import trackan as ta
from trackan.analysis.files import BatchLayout
from trackan.analysis.simulate import simulate_field_run
from trackan.io import open_run
from trackan.io.mapping import parse_source
from trackan.io.write import write_run

PKG = Path(ta.__file__).resolve().parent
FORBIDDEN_CALLS = {"eval", "exec", "compile", "__import__"}
FORBIDDEN_MODULES = {"pickle", "cPickle", "dill", "marshal", "shelve", "subprocess"}


def _sources() -> list[Path]:
    return sorted(PKG.rglob("*.py"))


def test_no_eval_exec_pickle_or_subprocess_in_trackan() -> None:
    found = []
    for f in _sources():
        tree = ast.parse(f.read_text(encoding="utf-8"), str(f))
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and \
                    node.func.id in FORBIDDEN_CALLS:
                found.append(f"{f.name}:{node.lineno} {node.func.id}()")
            if isinstance(node, ast.Import | ast.ImportFrom):
                names = [a.name for a in node.names] if isinstance(node, ast.Import) else [
                    node.module or ""]
                found += [f"{f.name}:{node.lineno} import {n}" for n in names
                          if n.split(".")[0] in FORBIDDEN_MODULES]
            if isinstance(node, ast.Attribute) and node.attr in ("mavlink_connection",
                                                                 "system", "popen"):
                found.append(f"{f.name}:{node.lineno} .{node.attr}")
    assert found == []


def test_map_text_is_parsed_never_run(tmp_path: Path) -> None:
    marker = tmp_path / "pwned"
    # code-like text is a topic name or an element name: a string, compared, never run
    sp = parse_source(f"__import__('os').system('touch {marker}'):x")
    assert sp.source.startswith("__import__(") and sp.fields == ("x",)
    sp = parse_source(f"/t:x[{{__import__('os').system('touch {marker}')}}]")
    assert sp.name is not None and sp.name.startswith("{__import__")
    with pytest.raises(ta.ConfigError):
        parse_source("/t:__import__('os')")  # a field path is identifiers only
    m = tmp_path / "m.toml"
    m.write_text(f'[signals]\n"left.omega" = {{ source = "/a:b", scale = "__import__(\'os\')'
                 f'.system(\'touch {marker}\')" }}\n')
    with pytest.raises(ta.ConfigError, match="number"):
        from trackan.io.mapping import load_map

        load_map(m)
    assert not marker.exists()


@pytest.mark.parametrize("name", ["../../../etc/passwd", "..", "a/../../b.bag",
                                  "<script>.mcap", "x" * 300 + ".tlog", "日本語 ログ.bin",
                                  ".hidden", "C:\\evil.bin"])
def test_batch_output_folders_stay_inside_out(tmp_path: Path, name: str) -> None:
    out = tmp_path / "out"
    slot = BatchLayout(out).slot(Path(name)).folder
    assert slot.parent == (out / "files").resolve()  # a direct child, whatever the name
    assert slot.name not in (".", "..") and not slot.name.startswith(".")
    assert len(slot.name) < 100


def _maxrss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _refused_or_read(p: Path, n: int) -> None:
    """A LogReadError naming the file, or (when the file's index lets the reader go round the
    damaged record) an import that reports it or has the data."""
    try:
        out = open_run(p)
    except ta.LogReadError as err:
        assert p.name in str(err)
        return
    rep = out.meta.import_report
    assert rep is not None and (rep.warnings or len(out.data) >= n - 10)


def test_declared_sizes_beyond_the_file_are_errors(tmp_path: Path) -> None:
    """A DataFlash FMT that declares 255-byte records in a short file, an MCAP record whose
    length field claims 2^60 bytes, a ROS1 bag header length of 2^31, a CDR array length of
    2^31: each is refused or counted, fast, without allocating what it claims."""
    run = simulate_field_run("L", duration=1.0, seed=1)
    before = _maxrss_mb()
    # DataFlash: a type whose FMT says 255 bytes, then a record cut short
    p = write_run(run, tmp_path / "r.bin", "bin")
    raw = bytearray(p.read_bytes())
    fmt = b"\xa3\x95\x80" + struct.pack("<BB4s16s64s", 201, 255, b"BIG\x00", b"Q" + b"f" * 16,
                                        b"TimeUS," + b",".join(b"F%d" % i for i in range(16)))
    (tmp_path / "big.bin").write_bytes(bytes(raw) + fmt + b"\xa3\x95\xc9" + b"\x00" * 40)
    out = open_run(tmp_path / "big.bin")
    assert len(out.data) > 0
    # MCAP: the first record after the magic claims an absurd length
    m = write_run(run, tmp_path / "r.mcap", "mcap")
    mb = bytearray(m.read_bytes())
    mb[9:17] = struct.pack("<Q", 1 << 60)
    (tmp_path / "huge.mcap").write_bytes(bytes(mb))
    _refused_or_read(tmp_path / "huge.mcap", len(run.data))
    # ROS1 bag: the first record's header length says 2 GiB
    b = write_run(run, tmp_path / "r.bag", "bag")
    bb = bytearray(b.read_bytes())
    bb[13:17] = struct.pack("<I", 0x7FFFFFFF)
    (tmp_path / "huge.bag").write_bytes(bytes(bb))
    _refused_or_read(tmp_path / "huge.bag", len(run.data))
    # a JointState whose name array says 2^31 entries (the count before the first name)
    bb = bytearray(b.read_bytes())
    at = bb.find(b"left_sprocket_joint") - 8
    assert struct.unpack_from("<I", bb, at)[0] == 2
    bb[at:at + 4] = struct.pack("<I", 0x7FFFFFFF)
    (tmp_path / "array.bag").write_bytes(bytes(bb))
    out = open_run(tmp_path / "array.bag")
    js = next(x for x in out.meta.import_report.sources if x.name == "/joint_states")
    assert js.failed == 1 and js.decoded == js.seen - 1  # that one message, counted
    assert _maxrss_mb() - before < 500  # nothing close to what the files claimed


def test_a_log_in_a_bin_folder_or_named_elf_is_read_not_run(tmp_path: Path) -> None:
    run = simulate_field_run("L", duration=1.0, seed=1)
    d = tmp_path / "usr" / "bin"
    d.mkdir(parents=True)
    for name in ("flight.tlog", "rover.elf", "x.BIN"):
        p = write_run(run, d / name, "tlog" if name != "x.BIN" else "bin")
        p.chmod(0o755)
        assert len(open_run(p).data) == len(run.data)
