"""ROS 1 and ROS 2 bags: ``sensor_msgs/LaserScan`` messages in, :class:`gradedge.Scan` out.

Reading goes through the pure-Python ``rosbags`` package (the ``ros`` extra:
``pip install 'gradedge[ros]'``), imported only when a bag is opened.  A ``.bag`` file
is a ROS 1 bag; a directory (with ``metadata.yaml``) is a ROS 2 bag.

Topic: ``topic=`` picks one; without it the bag must have exactly one LaserScan topic,
else :class:`~gradedge.io.LogError` lists them (:func:`laser_topics` lists them too).

Message → Scan: ``angle_min``, ``angle_increment``, ``range_min``, ``range_max``,
``time_increment``, ``scan_time`` and ``intensities`` (when one per range) are copied;
a clockwise scan (``angle_increment < 0``) is reversed into a counter-clockwise one
(``meta["reversed"]``).  Readings at or above ``range_max`` (drivers that report "no
return" as ``range_max`` or a larger code, and REP 117 ``+inf`` itself) become ``+inf``
and are counted (``meta["no_return"]``, ``stats.no_return``); ``-inf``/``NaN`` and
readings below ``range_min`` stay as they are (invalid for the detector).  Variances
come from a :class:`~gradedge.io.VarianceModel` (LaserScan has none).

Poses: a LaserScan carries none, and joining ``/tf`` or odometry topics is out of
scope here, so ``Scan.pose`` and ``Scan.origin`` are ``None`` (points are in the
sensor frame).  ``meta`` keeps ``topic``, ``frame_id``, ``stamp`` (header time, s)
and ``bag_time_ns`` for a caller that wants to attach poses.

Bad messages (that do not deserialise, or with impossible values: zero or non-finite
increment, ``range_min >= range_max``, intensities of another length) raise
:class:`~gradedge.io.LogError` naming the bag, the message number on the topic
(1-based, in ``line``) and the field; ``lenient=True`` skips and counts them.
A bag with no messages on the topic is an error.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, Iterable, Iterator

import numpy as np

from gradedge.io.base import LogError, ReadStats, ScanLog, mark_no_return
from gradedge.io.variance import DEFAULT_VARIANCE, VarianceModel
from gradedge.scan import Scan

__all__ = ["RosbagReader", "read_rosbag", "write_rosbag", "laser_topics", "is_rosbag", "LASERSCAN"]

#: The message type name rosbags gives LaserScan in ROS 1 and ROS 2 bags alike.
LASERSCAN = "sensor_msgs/msg/LaserScan"


def _rosbags():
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


def _bag_path(path) -> Path:
    p = Path(os.fspath(path))
    if p.suffix in (".db3", ".mcap") and (p.parent / "metadata.yaml").exists():
        return p.parent
    return p


def _open(path: Path):
    AnyReader, AnyReaderError, Stores, get_typestore = _rosbags()
    if not path.exists():
        raise LogError(path, None, "cannot open: no such file or directory")
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.LATEST))
        reader.open()
    except (AnyReaderError, OSError, ValueError) as exc:
        raise LogError(path, None, f"not a readable ROS bag: {exc}") from None
    return reader, AnyReaderError


def _laser_topics(reader) -> dict[str, int]:
    return {name: info.msgcount for name, info in sorted(reader.topics.items()) if info.msgtype == LASERSCAN}


def laser_topics(path) -> dict[str, int]:
    """The bag's ``sensor_msgs/LaserScan`` topics and their message counts."""
    reader, _ = _open(_bag_path(path))
    try:
        return _laser_topics(reader)
    finally:
        reader.close()


def _choose_topic(path: Path, reader, topic: str | None) -> str:
    topics = _laser_topics(reader)
    listing = ", ".join(f"{name} ({count} messages)" for name, count in topics.items()) or "none"
    if topic is not None:
        if topic not in topics:
            other = reader.topics.get(topic)
            why = "not in the bag" if other is None else f"has type {other.msgtype}, not {LASERSCAN}"
            raise LogError(path, None, f"topic {topic!r} {why}; LaserScan topics: {listing}", record=topic)
        return topic
    if not topics:
        found = ", ".join(f"{n} ({i.msgtype})" for n, i in sorted(reader.topics.items())) or "none"
        raise LogError(path, None, f"no {LASERSCAN} topic in the bag; topics: {found}")
    if len(topics) > 1:
        raise LogError(path, None, f"several LaserScan topics, choose one with topic=: {listing}")
    return next(iter(topics))


class RosbagReader:
    """Stream the LaserScan messages of one topic of a ROS 1 or ROS 2 bag as Scans.

    Parameters
    ----------
    path : path
        ``*.bag`` (ROS 1) or a ROS 2 bag directory.
    topic : str, optional
        LaserScan topic; required when the bag has several.
    variance : VarianceModel, optional
        Default :data:`~gradedge.io.DEFAULT_VARIANCE`.
    lenient : bool
        Skip bad messages (counted in :attr:`stats`) instead of raising.

    Attributes
    ----------
    stats : ReadStats
        ``format`` is ``rosbag1``/``rosbag2``, ``laser`` the topic, ``lines`` the
        messages read; complete when the iteration ends.
    """

    def __init__(self, path, *, topic: str | None = None, variance: VarianceModel | None = None,
                 lenient: bool = False):
        if variance is None:
            variance = DEFAULT_VARIANCE
        if not isinstance(variance, VarianceModel):
            raise TypeError(f"variance must be a VarianceModel, got {type(variance).__name__}")
        self.path = _bag_path(path)
        self.topic = topic
        self.variance = variance
        self.lenient = bool(lenient)
        self.stats = self._fresh_stats()

    def _fresh_stats(self) -> ReadStats:
        fmt = "rosbag1" if self.path.suffix == ".bag" else "rosbag2"
        return ReadStats(source=str(self.path), format=fmt, laser=self.topic,
                         variance_model=self.variance.to_dict())

    def __iter__(self) -> Iterator[Scan]:
        self.stats = stats = self._fresh_stats()
        reader, AnyReaderError = _open(self.path)
        try:
            topic = _choose_topic(self.path, reader, self.topic)
            stats.laser = topic
            connections = [c for c in reader.connections if c.topic == topic]
            for number, (connection, timestamp, raw) in enumerate(reader.messages(connections=connections), 1):
                stats.lines += 1
                try:
                    try:
                        msg = reader.deserialize(raw, connection.msgtype)
                    except AnyReaderError as exc:
                        raise LogError(self.path, number, f"cannot deserialise: {exc}", record=topic) from None
                    scan = self._scan(msg, topic, number, timestamp)
                except LogError as error:
                    if not self.lenient:
                        raise
                    stats.skip(error)
                    continue
                stats.count_scan(scan, "none")
                yield scan
        finally:
            reader.close()
        if stats.scans == 0:
            raise LogError(self.path, None, f"no scans on topic {topic!r} ({stats.skipped} bad messages skipped)",
                           record=topic)

    def _scan(self, msg, topic: str, number: int, timestamp: int) -> Scan:
        def bad(field: str, reason: str) -> LogError:
            return LogError(self.path, number, reason, record=topic, field=field)

        values = {}
        for name in ("angle_min", "angle_increment", "range_min", "range_max", "time_increment", "scan_time"):
            value = float(getattr(msg, name))
            if math.isnan(value) or (math.isinf(value) and name != "range_max"):
                raise bad(name, f"must be finite, got {value}")
            values[name] = value
        ranges = np.array(msg.ranges, dtype=np.float64)
        n = ranges.shape[0]
        if n == 0:
            raise bad("ranges", "no readings")
        increment = values["angle_increment"]
        if increment == 0.0:
            raise bad("angle_increment", "must not be 0")
        if not (0.0 <= values["range_min"] < values["range_max"]):
            raise bad("range_min", f"need 0 <= range_min < range_max, got {values['range_min']}, {values['range_max']}")
        intensities = np.array(msg.intensities, dtype=np.float64)
        if intensities.shape[0] == 0:
            intensities = None
        elif intensities.shape[0] != n:
            raise bad("intensities", f"{intensities.shape[0]} values for {n} ranges")
        angle_min = values["angle_min"]
        meta: dict[str, Any] = {}
        if increment < 0.0:
            angle_min += increment * (n - 1)
            increment = -increment
            ranges = ranges[::-1].copy()
            intensities = None if intensities is None else intensities[::-1].copy()
            meta["reversed"] = True
        no_return = mark_no_return(ranges, values["range_max"])
        header = msg.header
        meta.update({
            "source": str(self.path), "format": self.stats.format, "topic": topic, "index": number - 1,
            "frame_id": header.frame_id, "stamp": header.stamp.sec + 1e-9 * header.stamp.nanosec,
            "bag_time_ns": int(timestamp), "pose_source": "none", "no_return": no_return, "erroneous": 0,
            "variance_model": self.variance.to_dict(),
        })
        return Scan(
            ranges=ranges, variances=self.variance.variances(ranges), angle_min=angle_min,
            angle_increment=increment, range_min=values["range_min"], range_max=values["range_max"],
            intensities=intensities, time_increment=abs(values["time_increment"]),
            scan_time=values["scan_time"], meta=meta,
        )


def read_rosbag(path, **options) -> ScanLog:
    """Read one LaserScan topic of a bag into memory; ``options`` as :class:`RosbagReader`."""
    reader = RosbagReader(path, **options)
    scans = list(reader)
    return ScanLog(scans=scans, stats=reader.stats)


def write_rosbag(path, scans: Iterable[Scan], *, topic: str = "/scan", version: int = 1,
                 frame_id: str = "laser", period: float = 0.1) -> int:
    """Write scans as ``sensor_msgs/LaserScan`` messages; return how many.

    ``version=1`` writes a ROS 1 bag (``path`` should end in ``.bag``), ``version=2`` a
    ROS 2 bag directory (sqlite3 storage).  The path must not exist.  Stamps come from
    ``meta["stamp"]`` (s) when present, else ``k · period``.  Poses and variances are
    not written (LaserScan has no field for them).
    """
    _, _, Stores, get_typestore = _rosbags()
    if version == 1:
        from rosbags.rosbag1 import Writer

        typestore = get_typestore(Stores.ROS1_NOETIC)
        writer = Writer(Path(path))
        serialize = typestore.serialize_ros1
    elif version == 2:
        from rosbags.rosbag2 import Writer

        typestore = get_typestore(Stores.ROS2_HUMBLE)
        writer = Writer(Path(path), version=9)
        serialize = typestore.serialize_cdr
    else:
        raise ValueError(f"version must be 1 or 2, got {version!r}")
    LaserScan = typestore.types[LASERSCAN]
    Header = typestore.types["std_msgs/msg/Header"]
    Time = typestore.types["builtin_interfaces/msg/Time"]
    has_seq = "seq" in Header.__dataclass_fields__
    count = 0
    with writer:
        connection = writer.add_connection(topic, LASERSCAN, typestore=typestore)
        for k, scan in enumerate(scans):
            stamp = float((scan.meta or {}).get("stamp", k * period))
            sec = int(math.floor(stamp))
            nanosec = min(int(round((stamp - sec) * 1e9)), 999_999_999)
            header = Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=frame_id, **({"seq": k} if has_seq else {}))
            n = len(scan)
            msg = LaserScan(
                header=header, angle_min=scan.angle_min, angle_max=scan.angle_min + (n - 1) * scan.angle_increment,
                angle_increment=scan.angle_increment, time_increment=scan.time_increment,
                scan_time=scan.scan_time, range_min=scan.range_min, range_max=scan.range_max,
                ranges=np.asarray(scan.ranges, dtype=np.float32),
                intensities=np.asarray(scan.intensities if scan.intensities is not None else [], dtype=np.float32),
            )
            writer.write(connection, sec * 1_000_000_000 + nanosec, serialize(msg, LASERSCAN))
            count += 1
    return count
