"""The dispatcher of the bulk ROS readers: `read_ros` picks the reader of a format (MCAP,
ROS 1 bag, ROS 2 bag folder) and feeds a log's channels to a sink."""

from __future__ import annotations

from typing import Any

__all__ = ["read_ros"]


def read_ros(fmt: str, path: Any, sink: Any, budget: Any) -> None:
    """Feed the mapped channels of a ROS log (``fmt`` ``mcap``, ``bag`` or ``ros2``) to
    ``sink`` through its format's bulk reader, within ``budget``."""
    if fmt == "mcap":
        from trackan.io._mcap import read_mcap  # lazy: start-up (a reader compiles kernels)

        read_mcap(path, sink, budget)
    elif fmt == "bag":
        from trackan.io._bag import read_bag  # lazy: start-up (a reader compiles kernels)

        read_bag(path, sink, budget)
    else:
        from trackan.io._ros2 import read_ros2  # lazy: start-up (a reader compiles kernels)

        read_ros2(path, sink, budget)
