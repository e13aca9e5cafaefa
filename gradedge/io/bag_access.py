"""Access to ROS bags through rosbags: opening, message iteration that locates a break,
failures as one line.  The message type names the readers look for are here too.

rosbags raises what its decoders meet in a damaged bag (its own errors, but also
AssertionError, KeyError, UnicodeDecodeError, struct.error, sqlite3 errors), so every
exception it raises on a bag's bytes is taken as the file's fault: :func:`failure`.
"""

from __future__ import annotations

import os
from pathlib import Path

from gradedge.io.base import LogError, ReadStats, shorten

__all__ = ["LASERSCAN", "ODOMETRY", "TFMESSAGE", "NO_POSES", "rosbags_api", "is_rosbag", "bag_path", "open_bag",
           "failure", "bag_messages"]

#: The message type name rosbags gives LaserScan in ROS 1 and ROS 2 bags alike.
LASERSCAN = "sensor_msgs/msg/LaserScan"
#: Pose message types: odometry, and transforms (``/tf``, ``/tf_static``).
ODOMETRY = "nav_msgs/msg/Odometry"
TFMESSAGE = "tf2_msgs/msg/TFMessage"
#: ``pose_topic`` value that reads no poses.
NO_POSES = "none"


def rosbags_api():
    """Import rosbags lazily, with an error that says how to get it."""
    try:
        from rosbags.highlevel import AnyReader, AnyReaderError
        from rosbags.typesys import Stores, get_typestore
    except ImportError as exc:  # pragma: no cover - rosbags is installed in dev
        raise ImportError(
            "reading ROS bags needs the optional 'rosbags' package: pip install 'gradedge[ros]'"
        ) from exc
    return AnyReader, AnyReaderError, Stores, get_typestore


def is_rosbag(path) -> bool:
    """True for a ROS 1 bag (``*.bag``) or a ROS 2 bag directory (or its ``.db3``/``.mcap``)."""
    p = Path(os.fspath(path))
    return p.suffix in (".bag", ".db3", ".mcap") or (p.is_dir() and (p / "metadata.yaml").exists())


def bag_path(path) -> Path:
    p = Path(os.fspath(path))
    if p.suffix in (".db3", ".mcap") and (p.parent / "metadata.yaml").exists():
        return p.parent
    return p


def open_bag(path: Path):
    AnyReader, AnyReaderError, Stores, get_typestore = rosbags_api()
    if not path.exists():
        raise LogError(path, None, "cannot open: no such file or directory")
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.LATEST))
        reader.open()
    except Exception as exc:  # noqa: BLE001 - see failure
        where = path / "metadata.yaml" if path.is_dir() and "yaml" in str(exc).lower() else path
        raise LogError(where, None, f"not a readable ROS bag: {failure(exc)}") from None
    return reader, AnyReaderError


# rosbags raises what its decoders meet in a damaged file — its own errors, but also
# AssertionError, KeyError, UnicodeDecodeError, struct.error, sqlite3 errors (all seen
# on bags with a few bytes changed) — so every Exception raised while rosbags opens,
# reads or decodes the bag's bytes is taken as the file's fault, never ours.
def failure(exc: Exception) -> str:
    """One line of at most about 200 characters: a parser's message (YAML's, for a broken
    ``metadata.yaml``) spans lines, and the error is printed as one."""
    return f"{type(exc).__name__}: {shorten(' '.join(str(exc).split()), 200)}"


def bag_messages(path: Path, reader, connections, stats: ReadStats, lenient: bool, record: str, count):
    """``reader.messages(connections)``, ended by a break in the bag: a LogError at the
    message ``count() + 1`` on ``record`` (strict), or, lenient, ``stats.truncated``
    and the error among the skipped lines (the messages before it are kept)."""
    it = iter(reader.messages(connections=connections))
    while True:
        try:
            item = next(it)
        except StopIteration:
            return
        except Exception as exc:  # noqa: BLE001 - see failure
            error = LogError(path, count() + 1, f"the bag breaks off (damaged or truncated): {failure(exc)}; "
                                                f"{count()} messages read on {record} before"
                                                + (" (kept: lenient)" if lenient else ""), record=record)
            if not lenient:
                raise error from None
            stats.truncated = True
            stats.skip(error)
            return
        yield item
