"""What every reader shares: the error type, the read statistics, REP 117 conversion."""

from __future__ import annotations

import math
import os
import stat
from dataclasses import dataclass, field
from typing import Any, Iterator

import numpy as np

from gradedge.errors import GradedgeError
from gradedge.scan import Scan

__all__ = ["LogError", "ReadStats", "ScanLog", "MAX_SKIPPED_KEPT", "MAX_SKIPPED_CHARS", "MAX_ANGLE_INCREMENT",
           "shorten", "regular_file", "read_small_file", "MAX_LINE_CHARS", "MAX_TEXT_FILE_BYTES"]

#: How many skipped-line messages :class:`ReadStats` keeps (the count is always exact).
MAX_SKIPPED_KEPT = 100
#: Longest skipped-line message kept (characters): a line of junk must not make its
#: message, or ``metrics.json``, as long as itself.
MAX_SKIPPED_CHARS = 300
#: Readers reject scans whose angle increment is not below this (rad, in magnitude):
#: every detector needs γ in (0, π/6) (Eq. 1's geometry), so such a scan is that
#: record's fault, which lenient mode skips, not a failure of the whole run.
MAX_ANGLE_INCREMENT = math.pi / 6


#: Longest line a CARMEN log may hold (characters).  A scan line of 10,000 readings is
#: about 100 KB; a file with no newline (``/dev/zero``, a binary file) would otherwise
#: be read into memory whole before anything could say it is not a log.
MAX_LINE_CHARS = 4_000_000
#: Largest config or scene file read (bytes): these are hand-written TOML.
MAX_TEXT_FILE_BYTES = 16 * 1024 * 1024


def regular_file(path) -> str | None:
    """Why ``path`` is not a file to read (``None`` when it is a regular file, or does not
    exist: opening it then says so).  A device (``/dev/zero``), a FIFO or a socket never
    ends or blocks, so a reader refuses it before reading a byte."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return None
    if stat.S_ISDIR(mode):
        return "is a folder, not a file"
    if not stat.S_ISREG(mode):
        kind = ("a character device" if stat.S_ISCHR(mode) else "a block device" if stat.S_ISBLK(mode) else
                "a FIFO (named pipe)" if stat.S_ISFIFO(mode) else "a socket" if stat.S_ISSOCK(mode) else
                "not a regular file")
        return f"is {kind}, not a regular file"
    return None


def read_small_file(path, limit: int = MAX_TEXT_FILE_BYTES) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes.

    Raises ``OSError`` (with ``strerror`` saying why) for a file that cannot be opened,
    is not a regular file, or is larger than ``limit``; nothing more than ``limit + 1``
    bytes is ever read, whatever the file claims."""
    why = regular_file(path)
    if why is not None:
        raise OSError(0, why, os.fspath(path))
    with open(path, "rb") as fh:
        data = fh.read(limit + 1)
    if len(data) > limit:
        raise OSError(0, f"larger than {limit:,} bytes: not a hand-written TOML file", os.fspath(path))
    return data


def shorten(text, limit: int = 60) -> str:
    """``text`` as a str of at most about ``limit`` characters (the middle cut out and counted)."""
    text = str(text)
    if len(text) <= limit:
        return text
    keep = max(limit // 2 - 10, 4)
    return f"{text[:keep]}…[{len(text) - 2 * keep} chars]…{text[-keep:]}"


class LogError(GradedgeError):
    """A log or bag that cannot be read as asked.

    Attributes
    ----------
    path : str
        The file (or bag) read.
    line : int or None
        1-based line number (CARMEN) or 1-based message number on the topic (bags);
        ``None`` for problems of the whole file (empty, no scans, missing topic).
    record : str or None
        Record type (``ROBOTLASER1``, ``VERTEX2``, a topic name, ...).
    field : str or None
        The offending field (``num_readings``, ``range[17]``, ``laser_x``, ...).
    reason : str
        What is wrong with it.

    ``str(err)`` reads ``PATH:LINE: RECORD field 'FIELD': REASON``.
    """

    def __init__(self, path, line: int | None, reason: str, *, record: str | None = None, field: str | None = None):
        # a junk token can be megabytes long: every part of the message is cut short
        self.path = str(path)
        self.line = line
        self.record = None if record is None else shorten(record, 60)
        self.field = None if field is None else shorten(field, 60)
        self.reason = shorten(reason, 1000)
        record, field, reason = self.record, self.field, self.reason
        where = self.path if line is None else f"{self.path}:{line}"
        what = " ".join(
            part for part in (record, None if field is None else f"field {field!r}") if part
        )
        super().__init__(f"{where}: {what + ': ' if what else ''}{reason}")

    def __reduce__(self):  # picklable despite the keyword-only arguments
        return (_rebuild_log_error, (self.path, self.line, self.reason, self.record, self.field))


def _rebuild_log_error(path, line, reason, record, field):
    return LogError(path, line, reason, record=record, field=field)


@dataclass
class ReadStats:
    """What a reader did, filled in as it goes (final once iteration ends).

    Attributes
    ----------
    source : str
        Path read (or ``<stream>`` for a file object).
    format : str
        ``carmen``, ``rosbag1`` or ``rosbag2``.
    lines : int
        Lines read (CARMEN) or messages read on the topic (bags).
    scans : int
        Scans returned.
    readings : int
        Range readings in the returned scans.
    no_return : int
        Readings at or above the record's ``range_max`` (CARMEN's max-range code such
        as fr079's 81.91, or a bag's ``range_max``), set to ``+inf`` (REP 117); a
        reading that already was ``+inf`` counts too.
    erroneous : int
        Erroneous readings (REP 117), ``NaN`` in the scans: finite readings ≤ 0 in
        CARMEN logs, which record no minimum range, and readings written as ``nan``.
    skipped : int
        Bad lines or messages skipped because ``lenient=True`` (plus one for a VERTEX2
        count that does not match the scans, which lenient mode tolerates).
    skipped_lines : list of str
        The error message of each skipped line (the first :data:`MAX_SKIPPED_KEPT`,
        each cut to :data:`MAX_SKIPPED_CHARS` characters).
    ignored : dict of str to int
        Lines of known record types that are not the selected laser (``EDGE2``,
        ``ODOM``, ``PARAM``, ``#`` comments, other lasers, ...), by type; for bags,
        poses of a frame at a stamp it already had (the first in the bag is kept),
        as ``"<pose topic> (<frame>): pose at a repeated stamp"``.
    poses : dict of str to int
        Scans by where their pose came from: ``VERTEX2`` (corrected), ``logged`` (the
        pose fields of the laser record) or ``none``.
    laser : str or None
        Record type (CARMEN) or topic (bags) the scans came from.
    pose_topic : str or None
        Bags: the topic the poses came from (``None``: no poses read; CARMEN logs).
    dropped : int
        Bags: scans left out because their stamp lies outside the time range of the
        poses (no extrapolation); always 0 for CARMEN logs.
    truncated : bool
        The file ended early (a ``.gz`` cut short or corrupt); in lenient mode the
        scans read before that are kept, and the error is the last skipped line.
    variance_model : dict
        :meth:`~gradedge.io.VarianceModel.to_dict` of the model the variances came from.
    """

    source: str
    format: str
    lines: int = 0
    scans: int = 0
    readings: int = 0
    no_return: int = 0
    erroneous: int = 0
    skipped: int = 0
    skipped_lines: list[str] = field(default_factory=list)
    ignored: dict[str, int] = field(default_factory=dict)
    poses: dict[str, int] = field(default_factory=dict)
    laser: str | None = None
    pose_topic: str | None = None
    dropped: int = 0
    truncated: bool = False
    variance_model: dict[str, Any] = field(default_factory=dict)

    def skip(self, error: LogError) -> None:
        """Count a bad line skipped in lenient mode."""
        self.skipped += 1
        if len(self.skipped_lines) < MAX_SKIPPED_KEPT:
            self.skipped_lines.append(shorten(error, MAX_SKIPPED_CHARS))

    def ignore(self, record: str) -> None:
        self.ignored[record] = self.ignored.get(record, 0) + 1

    def count_scan(self, scan: Scan, pose_source: str) -> None:
        self.scans += 1
        self.readings += len(scan)
        self.no_return += int(scan.meta.get("no_return", 0))
        self.erroneous += int(scan.meta.get("erroneous", 0))
        self.poses[pose_source] = self.poses.get(pose_source, 0) + 1

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready copy."""
        return {
            "source": self.source,
            "format": self.format,
            "lines": self.lines,
            "scans": self.scans,
            "readings": self.readings,
            "no_return": self.no_return,
            "erroneous": self.erroneous,
            "skipped": self.skipped,
            "skipped_lines": list(self.skipped_lines),
            "ignored": dict(self.ignored),
            "poses": dict(self.poses),
            "laser": self.laser,
            "pose_topic": self.pose_topic,
            "dropped": self.dropped,
            "truncated": self.truncated,
            "variance_model": dict(self.variance_model),
        }


@dataclass
class ScanLog:
    """A whole log in memory: its scans and the reader's statistics."""

    scans: list[Scan]
    stats: ReadStats

    def __len__(self) -> int:
        return len(self.scans)

    def __iter__(self) -> Iterator[Scan]:
        return iter(self.scans)

    def __getitem__(self, index):
        return self.scans[index]


def mark_no_return(ranges: np.ndarray, range_max: float) -> int:
    """Set readings ``>= range_max`` to ``+inf`` in place (REP 117); return how many."""
    with np.errstate(invalid="ignore"):
        hit = ranges >= range_max
    count = int(np.count_nonzero(hit))
    if count:
        ranges[hit] = np.inf
    return count
