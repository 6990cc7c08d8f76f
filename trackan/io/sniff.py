"""Log formats by content, never by suffix: `sniff_format`, the formats (`FORMATS`) and the
family of signal maps each belongs to (`FAMILY`).

Parquet (``PAR1``), MCAP (``\\x89MCAP0``), ROS1 bag (``#ROSBAG V2.0``), ROS2 bag folder
(``metadata.yaml``), DataFlash (``A3 95`` and an FMT record), MAVLink tlog (8-byte timestamp
then a MAVLink 1/2 frame, twice in a row).
"""

from __future__ import annotations

import stat
from collections.abc import Mapping
from pathlib import Path

from trackan.errors import LogReadError
from trackan.io._limits import check_regular_file

__all__ = ["FAMILY", "FORMATS", "sniff_format"]

#: format → family of signal maps.
FAMILY: Mapping[str, str] = {"mcap": "ros", "bag": "ros", "ros2": "ros", "tlog": "mavlink",
                             "bin": "dataflash"}
FORMATS = ("parquet", *FAMILY)

_MCAP_MAGIC = b"\x89MCAP0\r\n"
_BAG_MAGIC = b"#ROSBAG V2.0\n"
_SQLITE = b"SQLite format 3\x00"


def _looks_tlog(head: bytes) -> bool:
    def frame_len(off: int) -> int | None:
        if len(head) < off + 11:
            return None
        m = head[off + 8]
        if m == 0xFD:
            return 8 + 12 + head[off + 9] + (13 if head[off + 10] & 1 else 0)
        if m == 0xFE:
            return 8 + 8 + head[off + 9]
        return None

    first = frame_len(0)
    if first is None:
        return False
    if len(head) <= first or frame_len(first) is not None:
        return True
    # the next record does not frame (a damaged tail): trust the first frame only if its CRC
    # checks under the MAVLink 2 dialect
    from pymavlink.dialects.v20 import ardupilotmega as mav2  # lazy: start-up (pymavlink)

    try:
        mav2.MAVLink(None).decode(bytearray(head[8:first]))
    except Exception:  # any pymavlink decode error: not a tlog
        return False
    return True


def sniff_format(path: str | Path) -> str:
    """The format of ``path`` by its content; raises `LogReadError` saying why not."""
    p = Path(path)
    st = check_regular_file(p)
    if stat.S_ISDIR(st.st_mode):
        meta = p / "metadata.yaml"
        if meta.exists():
            check_regular_file(meta, allow_dir=False)
            return "ros2"
        raise LogReadError(p, "a folder without metadata.yaml is not a ROS2 bag")
    size = st.st_size
    if size == 0:
        raise LogReadError(p, "empty file (0 bytes)")
    with p.open("rb") as fh:
        head = fh.read(4096)
    if head.startswith(b"PAR1"):
        return "parquet"
    if head.startswith(_MCAP_MAGIC):
        return "mcap"
    if head.startswith(_BAG_MAGIC):
        return "bag"
    if head.startswith(_SQLITE):
        raise LogReadError(p, "an SQLite file: a ROS2 .db3 storage file is read through its "
                              "bag folder (the folder holding metadata.yaml)")
    if head.startswith(b"\xa3\x95\x80"):
        return "bin"
    if _looks_tlog(head):
        return "tlog"
    if head[:1].isascii() and b"FMT," in head[:400]:
        raise LogReadError(p, "a text DataFlash log; trackan reads binary DataFlash (.bin)")
    raise LogReadError(p, "unrecognised content (not Parquet, MCAP, a ROS bag, a MAVLink tlog "
                          "or a DataFlash log)")
