"""The bulk ROS path against the libraries' own decode, value for value.

* On every real ROS log in ../shared/logs and every bundled sample: for each topic, every
  numeric field reachable through messages, the first, second and last element of every
  numeric array, and JointState-style name lookups are read by the bulk readers
  (`trackan.io._mcap`/`_bag`/`_ros2` + the compiled walk) and by the libraries (mcap's reader
  or rosbags' AnyReader, then rosbags' deserialize, `trackan.io.ros`); both must agree exactly,
  message counts included.
* Random messages of the supported types, written by rosbags' serialisers (CDR little and big
  endian, ROS 1), decoded by the compiled walk and by rosbags: equal, empty sequences and odd
  string lengths included; cut or grown messages fail in both.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from trackan.io._extract import FieldMissingError, make_getter
from trackan.io._limits import Budget
from trackan.io._rosbulk import RosSink
from trackan.io.mapping import SourcePath, parse_source

REPO = Path(__file__).resolve().parents[2]
LOGS = REPO.parent / "shared" / "logs"
SAMPLES = REPO / "data_samples"


def _ros_logs() -> list[tuple[Path, str]]:
    out: list[tuple[Path, str]] = []
    if LOGS.is_dir():
        out += [(p, "mcap") for p in sorted((LOGS / "mcap").glob("*.mcap"))]
        out += [(p, "bag") for p in sorted((LOGS / "ros1").glob("*.bag")) if p.stat().st_size]
        out += [(p, "ros2") for p in sorted((LOGS / "ros2").iterdir()) if p.is_dir()]
    out += [(p, "mcap") for p in sorted(SAMPLES.glob("*.mcap"))]
    out += [(p, "bag") for p in sorted(SAMPLES.glob("*.bag"))]
    out += [(p, "ros2") for p in sorted(SAMPLES.glob("*_ros2"))]
    return out


def _leaf_paths(msg: Any, prefix: tuple[str, ...] = ()) -> list[tuple[tuple[str, ...], str]]:
    """(field path, kind) of a decoded rosbags message: kind 'scalar' or 'array'."""
    out: list[tuple[tuple[str, ...], str]] = []
    if not dataclasses.is_dataclass(msg):
        return out
    for f in dataclasses.fields(msg):
        if f.name.isupper():  # a constant of the type (rosbags keeps them as fields)
            continue
        v = getattr(msg, f.name)
        path = (*prefix, f.name)
        if isinstance(v, bool | int | float | np.number):
            out.append((path, "scalar"))
        elif isinstance(v, np.ndarray) and v.dtype.kind in "biuf":
            out.append((path, "array"))
        elif dataclasses.is_dataclass(v):
            out += _leaf_paths(v, path)
    return out


def _leaves_for(topic: str, msg: Any) -> dict[str, SourcePath]:
    leaves: dict[str, SourcePath] = {}
    names = getattr(msg, "name", None)
    for path, kind in _leaf_paths(msg)[:80]:
        src = f"{topic}:{'.'.join(path)}"
        if kind == "scalar":
            leaves[src] = parse_source(src)
            continue
        for idx in ("0", "1", "-1"):
            leaves[f"{src}[{idx}]"] = parse_source(f"{src}[{idx}]")
        if isinstance(names, list) and path == (path[0],):
            for nm in [*names[:3], "no_such_joint"]:
                if nm and "]" not in nm and "[" not in nm:
                    leaves[f"{src}[{nm}]"] = parse_source(f"{src}[{nm}]")
    leaves[f"{topic}:no_such_field"] = parse_source(f"{topic}:no_such_field")
    return leaves


def _reference(path: Path, fmt: str, leaves: dict[str, SourcePath]
               ) -> tuple[dict[str, list[tuple[int, float]]], dict[str, int], dict[str, int]]:
    """Per leaf (ns, value) as the libraries decode it; seen and failed per topic."""
    from trackan.io.ros import RESET, RosStats, iter_ros

    topics = {sp.source for sp in leaves.values()}
    getters = {k: make_getter(sp) for k, sp in leaves.items()}
    out: dict[str, list[tuple[int, float]]] = {k: [] for k in leaves}
    stats = RosStats()
    for rm in iter_ros(path, fmt, topics, stats):
        if rm is RESET:
            for lst in out.values():
                lst.clear()
            continue
        ns = rm.log_ns
        hdr = getattr(rm.msg, "header", None)
        stp = getattr(hdr, "stamp", None) if hdr is not None else None
        if stp is not None:
            stamp = int(stp.sec) * 10**9 + int(stp.nanosec)
            ns = stamp if stamp > 0 else ns
        for k, sp in leaves.items():
            if sp.source != rm.topic:
                continue
            try:
                v = getters[k](rm.msg)
            except (FieldMissingError, TypeError, ValueError):
                continue
            if v is not None:
                out[k].append((ns, v))
    return out, stats.seen, stats.failed


def _bulk(path: Path, fmt: str, leaves: dict[str, SourcePath]
          ) -> tuple[dict[str, list[tuple[float, float]]], dict[str, Any], int, RosSink]:
    from trackan.io._bag import read_bag
    from trackan.io._mcap import read_mcap
    from trackan.io._ros2 import read_ros2

    sink = RosSink(leaves, use_header=True)
    {"mcap": read_mcap, "bag": read_bag, "ros2": read_ros2}[fmt](path, sink, Budget())
    series, per_topic, base = sink.finish()
    out = {k: list(zip(t.tolist(), v.tolist(), strict=True)) for k, (t, v) in series.items()}
    return out, per_topic, base, sink


def _first_messages(path: Path, fmt: str) -> dict[str, Any]:
    from trackan.io.ros import RESET, RosStats, iter_ros, ros_topics

    try:
        topics = {t.name for t in ros_topics(path, fmt)}
    except Exception:
        return {}
    first: dict[str, Any] = {}
    for rm in iter_ros(path, fmt, topics, RosStats()):
        if rm is RESET:
            first.clear()
            continue
        first.setdefault(rm.topic, rm.msg)
    return first


@pytest.mark.parametrize(("path", "fmt"), _ros_logs(), ids=lambda x: getattr(x, "name", x))
def test_bulk_values_equal_the_libraries_decode(path: Path, fmt: str) -> None:
    first = _first_messages(path, fmt)
    if not first:
        pytest.skip(f"{path.name}: no message the libraries decode")
    leaves: dict[str, SourcePath] = {}
    for topic, msg in first.items():
        if not isinstance(msg, dict):
            leaves.update(_leaves_for(topic, msg))
    ref, seen, failed = _reference(path, fmt, leaves)
    ours, per_topic, base, sink = _bulk(path, fmt, leaves)
    assert sink.compiled, f"{path.name}: no topic went through the compiled walk"
    # times on both sides relative to the bulk path's base (the earliest decoded message)
    for k in leaves:
        want = sorted(((ns - base) * 1e-9, v) for ns, v in ref[k])
        got = sorted(ours[k])
        assert len(got) == len(want), (path.name, k, len(got), len(want))
        np.testing.assert_array_equal(np.array(got).reshape(-1, 2), np.array(want).reshape(-1, 2),
                                      err_msg=f"{path.name} {k}")
    for topic in first:
        s, f, _, _ = per_topic.get(topic, (0, 0, None, None))
        assert s == seen.get(topic, 0), (path.name, topic)
        assert f == failed.get(topic, 0), (path.name, topic)


# -- random messages written by rosbags ---------------------------------------------------------

_TYPES = ["sensor_msgs/msg/JointState", "std_msgs/msg/Float64MultiArray", "nav_msgs/msg/Odometry",
          "geometry_msgs/msg/Twist", "geometry_msgs/msg/TwistStamped", "geometry_msgs/msg/Vector3",
          "std_msgs/msg/Float64", "sensor_msgs/msg/Imu", "sensor_msgs/msg/BatteryState",
          "sensor_msgs/msg/NavSatFix", "std_msgs/msg/Int8MultiArray",
          "std_msgs/msg/UInt16MultiArray", "geometry_msgs/msg/PolygonStamped"]
_NAMES = ["", "a", "ab", "left_sprocket_joint", "right", "日本"]
_INTS = {"int8": (-128, 127), "uint8": (0, 255), "byte": (-128, 127), "char": (0, 255),
         "int16": (-(2**15), 2**15 - 1), "uint16": (0, 2**16 - 1), "int32": (-(2**31), 2**31 - 1),
         "uint32": (0, 2**32 - 1), "int64": (-(2**63), 2**63 - 1), "uint64": (0, 2**64 - 1)}
_NP = {"int8": np.int8, "uint8": np.uint8, "byte": np.int8, "char": np.uint8, "int16": np.int16,
       "uint16": np.uint16, "int32": np.int32, "uint32": np.uint32, "int64": np.int64,
       "uint64": np.uint64, "float32": np.float32, "float64": np.float64, "bool": np.bool_}


def _base(name: str) -> st.SearchStrategy[Any]:
    if name == "string":
        return st.sampled_from(_NAMES) | st.text(
            st.characters(blacklist_categories=("Cs",)), max_size=9)
    if name == "bool":
        return st.booleans()
    if name in _INTS:
        lo, hi = _INTS[name]
        return st.integers(lo, hi)
    if name == "float32":
        return st.floats(width=32, allow_nan=False)
    return st.floats(allow_nan=False)


def _strategy(ts: Any, desc: Any, depth: int = 0) -> st.SearchStrategy[Any]:
    node, arg = desc
    if node == 1:
        return _base(arg[0])
    if node == 2:
        cls = ts.types[arg]
        fields = ts.fielddefs[arg][1]
        return st.builds(cls, **{f: _strategy(ts, d, depth + 1) for f, d in fields})
    sub, n = arg
    size = st.just(n) if node == 3 else st.integers(0, 4)
    if sub[0] == 1 and sub[1][0] != "string":
        dt = _NP[sub[1][0]]
        return size.flatmap(lambda k: st.lists(_base(sub[1][0]), min_size=k, max_size=k)).map(
            lambda v: np.array(v, dtype=dt))
    return size.flatmap(lambda k: st.lists(_strategy(ts, sub, depth + 1), min_size=k,
                                           max_size=k))


def _all_leaves(ts: Any, typ: str, prefix: tuple[str, ...] = ()) -> list[str]:
    out: list[str] = []
    for f, (node, arg) in ts.fielddefs[typ][1]:
        path = ".".join((*prefix, f))
        if node == 1 and arg[0] != "string":
            out.append(path)
        elif node == 2:
            out += _all_leaves(ts, arg, (*prefix, f))
        elif node in (3, 4) and arg[0][0] == 1 and arg[0][1][0] != "string":
            out += [f"{path}[0]", f"{path}[2]", f"{path}[-1]"]
            if not prefix and "name" in dict(ts.fielddefs[typ][1]):
                out += [f"{path}[left_sprocket_joint]", f"{path}[ab]", f"{path}[a]"]
    return out


@pytest.fixture(scope="module")
def stores() -> dict[str, Any]:
    from rosbags.typesys import Stores, get_typestore

    return {"cdr": get_typestore(Stores.ROS2_HUMBLE), "ros1": get_typestore(Stores.ROS1_NOETIC)}


@settings(max_examples=150, deadline=None)
@given(data=st.data(), typ=st.sampled_from(_TYPES), enc=st.sampled_from(["le", "be", "ros1"]),
       cut=st.sampled_from([0, 0, 0, -1, -3, 1, 5]))
def test_compiled_walk_equals_rosbags_on_random_messages(stores: dict[str, Any], data: Any,
                                                         typ: str, enc: str, cut: int) -> None:
    from rosbags.serde import SerdeError

    from trackan.io._cdr import compile_program, walk

    ros1 = enc == "ros1"
    ts = stores["ros1" if ros1 else "cdr"]
    msg = data.draw(_strategy(ts, (2, typ)))
    raw = bytes(ts.serialize_ros1(msg, typ) if ros1 else
                ts.serialize_cdr(msg, typ, little_endian=enc == "le"))
    if cut < 0:
        raw = raw[:cut]
    elif cut > 0:
        raw = raw + b"\x00" * cut
    leaves = {s: parse_source(f"/t:{s}") for s in _all_leaves(ts, typ)}
    prog = compile_program(typ, lambda n: ts.fielddefs[n][1] if n in ts.fielddefs else None,
                           ros1, leaves, header=True)
    buf = np.frombuffer(b"\x07" + raw, dtype=np.uint8)  # at an odd offset in its buffer
    ok, vals, status = walk(buf, np.array([1]), np.array([len(raw)]), prog.prog, prog.caps,
                            prog.matches, prog.names, prog.nslots, prog.nregs, ros1)
    try:
        back = ts.deserialize_ros1(raw, typ) if ros1 else ts.deserialize_cdr(raw, typ)
    except SerdeError:
        assert not ok[0], (typ, enc, cut)
        return
    assert ok[0], (typ, enc, cut)
    for key, sp in leaves.items():
        try:
            want = make_getter(sp)(back)
        except FieldMissingError:
            assert status[0, prog.slots[key]] == 2, key
            continue
        slot = prog.slots[key]
        if want is None:
            assert status[0, slot] == 0, key
        else:
            assert status[0, slot] == 1, key
            assert vals[0, slot] == want or (np.isnan(want) and np.isnan(vals[0, slot])), key
    if prog.header is not None:
        stamp = back.header.stamp
        assert int(vals[0, prog.header[0]]) == stamp.sec
        assert int(vals[0, prog.header[1]]) == stamp.nanosec
