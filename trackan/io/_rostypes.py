"""What the bulk ROS readers and the decoding side share: `Channel`, one channel of a log as
its container describes it.

The format readers (`trackan.io._mcap`, `_bag`, `_ros2`) import it from here and hand
channels and batches of raw messages to a sink (`trackan.io._rosbulk.RosSink`); the reader for
a format is picked by `trackan.io._rosread.read_ros`, above them.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Channel"]


@dataclass
class Channel:
    """One channel (MCAP), connection (ROS 1 bag) or topic (ROS 2 storage)."""

    topic: str
    msgtype: str
    encoding: str  # "cdr", "ros1", "json", or whatever the file says
    definition: str | None = None  # the message definition carried in the log, if any
    qos: str = ""  # offered QoS profiles (ROS 2), as the storage says
