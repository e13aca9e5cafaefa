"""Readers for real scans: CARMEN laser logs and ROS bags, producing :class:`gradedge.Scan`.

The only part of :mod:`gradedge` that reads files.  Entry points:

* :func:`open_scans` ``(path, **options) -> CarmenReader | RosbagReader`` — an iterable
  that streams the scans of a log (one at a time) and fills ``reader.stats``
  (:class:`ReadStats`) as it goes; :func:`read_scans` reads them all into a
  :class:`ScanLog` ``(scans, stats)``.
* :class:`CarmenReader` / :func:`read_carmen` / :func:`write_carmen` (``carmen.py``).
* :class:`RosbagReader` / :func:`read_rosbag` / :func:`write_rosbag` /
  :func:`laser_topics` / :func:`pose_topics` (``rosbag.py``; needs the optional
  ``rosbags`` package); poses from odometry or ``/tf`` through :class:`PoseTrack`
  (``poses.py``).
* :class:`VarianceModel` (σ = a + b·r; default :data:`DEFAULT_VARIANCE`, σ = 1 cm),
  stated in every scan's ``meta["variance_model"]`` and in ``stats.variance_model``.
* :class:`LogError` (a ValueError): file, line, record and field of what is wrong.

Every scan's ``meta`` holds at least ``source``, ``format``, ``index`` (position of
the record in the log, or of the message on the topic), ``pose_source``,
``no_return`` (readings turned into +inf), ``erroneous`` and ``variance_model``.
"""

from __future__ import annotations

import os

from gradedge.io.base import MAX_ANGLE_INCREMENT, MAX_SKIPPED_CHARS, MAX_SKIPPED_KEPT, LogError, ReadStats, ScanLog
from gradedge.io.carmen import IGNORED_RECORDS, LASER_RECORDS, POSE_MODES, CarmenReader, read_carmen, write_carmen
from gradedge.io.poses import PoseTrack
from gradedge.io.rosbag import (LASERSCAN, NO_POSES, ODOMETRY, TFMESSAGE, RosbagReader, is_rosbag, laser_topics,
                                pose_topics, read_rosbag, write_rosbag)
from gradedge.io.variance import DEFAULT_VARIANCE, VarianceModel

__all__ = [
    "open_scans", "read_scans",
    "CarmenReader", "read_carmen", "write_carmen", "LASER_RECORDS", "IGNORED_RECORDS", "POSE_MODES",
    "RosbagReader", "read_rosbag", "write_rosbag", "laser_topics", "pose_topics", "is_rosbag", "LASERSCAN",
    "ODOMETRY", "TFMESSAGE", "NO_POSES", "PoseTrack",
    "VarianceModel", "DEFAULT_VARIANCE",
    "LogError", "ReadStats", "ScanLog", "MAX_SKIPPED_KEPT", "MAX_SKIPPED_CHARS", "MAX_ANGLE_INCREMENT",
]

_BAG_ONLY = ("topic", "pose_topic")
_CARMEN_ONLY = ("poses", "laser", "range_max")


def open_scans(path, *, variance: VarianceModel | None = None, lenient: bool = False, **options):
    """A streaming reader for ``path``, chosen by what it is.

    A ``*.bag`` file or a ROS 2 bag directory gives a :class:`RosbagReader` (options
    ``topic``, ``pose_topic``); anything else is read as a CARMEN log by a :class:`CarmenReader`
    (options ``poses``, ``laser``, ``range_max``).  An option of the other kind is an
    error, except ``topic=None``, ``pose_topic=None`` and the CARMEN options set to ``None``, so a CLI can
    pass all of them.  Iterate the reader for the scans; ``reader.stats`` is the
    :class:`ReadStats` once the iteration ends.
    """
    if not isinstance(path, (str, os.PathLike)) or isinstance(os.fspath(path), bytes):
        raise TypeError(f"path must be a file path (str or os.PathLike of str), got {type(path).__name__}")
    if is_rosbag(path):
        wrong = [key for key in _CARMEN_ONLY if options.get(key) is not None]
        unknown = [key for key in options if key not in _BAG_ONLY + _CARMEN_ONLY]
        if wrong or unknown:
            raise ValueError(f"options not for ROS bags: {', '.join(wrong + unknown)}")
        return RosbagReader(path, topic=options.get("topic"), pose_topic=options.get("pose_topic"),
                            variance=variance, lenient=lenient)
    for key in _BAG_ONLY:
        if options.get(key) is not None:
            raise ValueError(f"{key}= is for ROS bags; {os.fspath(path)!r} is read as a CARMEN log")
    unknown = [key for key in options if key not in _BAG_ONLY + _CARMEN_ONLY]
    if unknown:
        raise ValueError(f"unknown options: {', '.join(unknown)}")
    carmen = {key: options[key] for key in _CARMEN_ONLY if options.get(key) is not None}
    return CarmenReader(path, variance=variance, lenient=lenient, **carmen)


def read_scans(path, **options) -> ScanLog:
    """All scans of a log or bag in memory, with the reader's statistics (see :func:`open_scans`)."""
    reader = open_scans(path, **options)
    scans = list(reader)
    return ScanLog(scans=scans, stats=reader.stats)
