"""MCAP files: mixed logs with service-event channels."""

from __future__ import annotations

from tests.io.conftest import LOGS, needs_logs


@needs_logs
def test_service_event_channels_are_skipped_with_a_warning() -> None:
    from trackan.io.ros import RosStats, iter_mcap

    stats = RosStats()
    path = LOGS / "mcap" / "rosbag2_cpp_topics_and_services.mcap"
    msgs = list(iter_mcap(path, {"/add_two_ints/_service_event", "/parameter_events"}, stats))
    assert len(msgs) == 7 and stats.failed == {"/add_two_ints/_service_event": 6}
    assert any("cannot be parsed" in w and "skipped" in w for w in stats.warnings)
