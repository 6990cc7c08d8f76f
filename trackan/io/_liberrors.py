"""The error types the reading libraries raise on bad input (`library_errors`): what the
importers turn into a `LogReadError` at their boundary."""

from __future__ import annotations

__all__ = ["library_errors"]


def library_errors() -> tuple[type[BaseException], ...]:
    """The error types the reading libraries raise on bad input (mcap, rosbags, struct,
    zstd, lz4, bz2, sqlite3, YAML, pyarrow, OS errors), for the importer boundary: anything
    else escaping an importer is a bug and stays a traceback."""
    # lazy: start-up (the reading libraries load only when a log is read)
    import sqlite3
    import struct  # lazy: start-up (the reading libraries)

    import zstandard  # lazy: start-up (zstandard)
    from mcap.exceptions import McapError  # lazy: start-up (mcap)
    from rosbags.highlevel import AnyReaderError  # lazy: start-up (rosbags)
    from rosbags.rosbag1 import ReaderError as Bag1Error  # lazy: start-up (rosbags)
    from rosbags.rosbag2 import ReaderError as Bag2Error  # lazy: start-up (rosbags)
    from rosbags.serde import SerdeError  # lazy: start-up (rosbags)
    from rosbags.typesys.base import TypesysError  # lazy: start-up (rosbags)

    out: list[type[BaseException]] = [OSError, EOFError, struct.error, zstandard.ZstdError,
                                      sqlite3.DatabaseError, McapError, AnyReaderError,
                                      Bag1Error, Bag2Error, SerdeError, TypesysError]
    try:
        import yaml  # type: ignore[import-untyped]  # lazy: optional dependency

        out.append(yaml.YAMLError)
    except ImportError:  # pragma: no cover - PyYAML comes with rosbags' dependencies
        pass
    import pyarrow as pa  # lazy: start-up

    out.append(pa.ArrowException)
    return tuple(out)
