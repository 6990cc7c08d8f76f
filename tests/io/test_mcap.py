"""MCAP files: mixed logs with service-event channels."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.io.conftest import LOGS, needs_logs
from trackan.io import open_run
from trackan.io.mapping import parse_source


@needs_logs
def test_service_event_channels_are_skipped_with_a_warning() -> None:
    from trackan.io.ros import RosStats, iter_mcap

    stats = RosStats()
    path = LOGS / "mcap" / "rosbag2_cpp_topics_and_services.mcap"
    msgs = list(iter_mcap(path, {"/add_two_ints/_service_event", "/parameter_events"}, stats))
    assert len(msgs) == 7 and stats.failed == {"/add_two_ints/_service_event": 6}
    assert any("cannot be parsed" in w and "skipped" in w for w in stats.warnings)


def _mixed_mcap(path: Path, compression: str) -> Path:
    """An MCAP with a ros1-encoded channel, a CDR channel and a JSON channel."""
    import json as _json

    from mcap.writer import CompressionType, Writer
    from rosbags.typesys import Stores, get_typestore

    ts1, ts2 = get_typestore(Stores.ROS1_NOETIC), get_typestore(Stores.ROS2_HUMBLE)
    typ = "geometry_msgs/msg/TwistStamped"
    with path.open("wb") as fh:
        w = Writer(fh, compression=getattr(CompressionType, compression), chunk_size=4096)
        w.start(profile="", library="trackan-test")
        t1, _ = ts1.generate_msgdef(typ, ros_version=1)
        t2, _ = ts2.generate_msgdef(typ, ros_version=2)
        s1 = w.register_schema(name=typ, encoding="ros1msg", data=t1.encode())
        s2 = w.register_schema(name=typ, encoding="ros2msg", data=t2.encode())
        sj = w.register_schema(name="speed", encoding="jsonschema", data=b"{}")
        c1 = w.register_channel("/cmd_vel", message_encoding="ros1", schema_id=s1)
        c2 = w.register_channel("/cmd_vel2", message_encoding="cdr", schema_id=s2)
        cj = w.register_channel("/speed", message_encoding="json", schema_id=sj)
        for k in range(300):
            ns = 10**18 + k * 10**7
            for ts, c, ros1 in ((ts1, c1, True), (ts2, c2, False)):
                T = ts.types
                hdr = T["std_msgs/msg/Header"](
                    **({"seq": k} if ros1 else {}),
                    stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
                    frame_id="b" * (k % 5))
                msg = T[typ](header=hdr, twist=T["geometry_msgs/msg/Twist"](
                    linear=T["geometry_msgs/msg/Vector3"](x=0.01 * k, y=0.0, z=-1.0),
                    angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=np.sin(k))))
                raw = ts.serialize_ros1(msg, typ) if ros1 else ts.serialize_cdr(msg, typ)
                w.add_message(c, log_time=ns, publish_time=ns, data=bytes(raw))
            w.add_message(cj, log_time=ns, publish_time=ns,
                          data=_json.dumps({"v": 0.5 * k}).encode())
        w.finish()  # type: ignore[no-untyped-call]
    return path


@pytest.mark.parametrize("compression", ["ZSTD", "LZ4", "NONE"])
def test_ros1_cdr_and_json_channels_equal_the_libraries(tmp_path: Path, compression: str
                                                        ) -> None:
    from tests.io.test_ros_bulk import _bulk, _reference

    p = _mixed_mcap(tmp_path / "mixed.mcap", compression)
    leaves = {f"{tp}:{f}": parse_source(f"{tp}:{f}") for tp in ("/cmd_vel", "/cmd_vel2")
              for f in ("twist.linear.x", "twist.angular.z", "header.stamp.nanosec",
                        "header.seq")}
    leaves["/speed:v"] = parse_source("/speed:v")
    ref, _, _ = _reference(p, "mcap", leaves)
    ours, per_topic, base, sink = _bulk(p, "mcap", leaves)
    assert sink.compiled == {"/cmd_vel", "/cmd_vel2"}
    for k in leaves:
        want = sorted(((ns - base) * 1e-9, v) for ns, v in ref[k])
        assert sorted(ours[k]) == want, k
    assert {"/cmd_vel", "/cmd_vel2", "/speed"} <= set(per_topic)
    assert len(ours["/cmd_vel:twist.linear.x"]) == 300 and not ours["/cmd_vel2:header.seq"]
    assert any("header.seq" in f for f in sink.missing.values())


def test_a_chunk_that_fails_its_crc_is_skipped_with_a_warning(tmp_path: Path) -> None:
    p = _mixed_mcap(tmp_path / "plain.mcap", "NONE")
    raw = bytearray(p.read_bytes())
    at = raw.find(b'{"v": 100.0}')
    raw[at + 7] ^= 0x01  # inside a chunk's records: the chunk's CRC no longer matches
    p.write_bytes(bytes(raw))
    m = tmp_path / "m.toml"
    m.write_text('[signals]\n"v" = { source = "/speed:v" }\n')
    run = open_run(p, signal_map=m)
    assert any("fails its CRC check" in w for w in run.meta.import_report.warnings)
    src = {s.name: s for s in run.meta.import_report.sources}
    assert 0 < src["/speed"].decoded < 300
