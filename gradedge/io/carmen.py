"""CARMEN log files: laser records in, :class:`gradedge.Scan` out (and back).

A CARMEN log holds one record per line, fields separated by spaces, the record type
first.  The laser records read (CARMEN ``readlog.c`` field order):

``FLASER`` / ``RLASER`` (old front / rear laser)
    ``n r_1 … r_n x y theta odom_x odom_y odom_theta ipc_timestamp hostname logger_timestamp``
    — no configuration is logged; as CARMEN does, the start angle is −π/2 and the
    increment is guessed from n (180/181 → 1°, 360/361 → 0.5°, 400/401 → 0.25°,
    else π/(n−1)), max range 80 m.  ``x y theta`` is the laser's pose, ``odom_*`` the
    robot's.
``RAWLASER1`` … ``RAWLASER4``
    ``laser_type start_angle field_of_view angular_resolution max_range accuracy
    remission_mode n r_1 … r_n m rem_1 … rem_m ipc_timestamp hostname logger_timestamp``
    — no pose.
``ROBOTLASER1`` / ``ROBOTLASER2``
    as ``RAWLASER`` up to the remissions, then ``laser_x laser_y laser_theta robot_x
    robot_y robot_theta tv rv forward_safety_dist side_safety_dist turn_axis
    ipc_timestamp hostname logger_timestamp``.
``VERTEX2 id x y theta``
    a corrected (SLAM-optimised) robot pose.  **The k-th VERTEX2 line belongs to the
    k-th laser record** (counting lines, also bad ones skipped in lenient mode), not
    to the scan whose index equals ``id``; ``id`` is kept in ``meta["vertex_id"]``.

Angles are in radians, ranges and positions in metres.

Poses
-----
``Scan.pose`` is the robot's pose ``(x, y, heading)``: the VERTEX2 pose when the log
has them, else the robot pose logged in the laser record (``odom_*`` for FLASER,
``robot_*`` for ROBOTLASER), else ``None`` (RAWLASER).  When the record logs the
laser's pose too, the laser's offset from the robot (``robot⁻¹ ⊕ laser``) gives
``Scan.origin`` (z = 0) from the chosen robot pose, and its rotation is added to the
start angle so that bearings stay relative to the robot's heading.
``meta["pose_source"]`` says which pose was used (``VERTEX2``, ``logged``, ``none``).

``poses="auto"`` (default) uses VERTEX2 poses when one comes before the first laser
record, the logged ones otherwise (and then a later VERTEX2 is an error: pass
``poses="corrected"``, which holds scans back until their VERTEX2 arrives, to pair
VERTEX2 records written after the scans).  ``poses="logged"`` ignores VERTEX2.

Readings
--------
Readings at or above the record's ``max_range`` field (fr079: field 50.0, no-return
code 81.91) mean "no return" and become ``+inf`` (REP 117); finite readings ≤ 0 (no
physical range; CARMEN logs no minimum range) become ``NaN`` ("erroneous"), and readings
written as ``nan`` are counted erroneous too.  Both
are counted per scan (``meta["no_return"]``, ``meta["erroneous"]``) and in the
reader's :class:`~gradedge.io.ReadStats`.  ``range_min`` is 0.  Variances come from a
:class:`~gradedge.io.VarianceModel` (CARMEN records none), stated in
``meta["variance_model"]``.  Remissions, when one per reading, become ``intensities``.

Other records
-------------
Known, ignored (counted in ``stats.ignored``): lines starting with ``#``, blank
lines (not counted), :data:`IGNORED_RECORDS` (CARMEN's other messages — ``PARAM``,
``SYNC``, ``ODOM``, ``TRUEPOS``, GPS, sonar, ... — and graph records such as
``EDGE2``), and laser records of another type than the one read (a log with front
and rear lasers gives the first type seen unless ``laser=`` says otherwise).
Anything else is an unknown record: an error, or a skipped line when ``lenient``.

Bad input
---------
A truncated line, a reading count that does not match the line, a field that is not
a number (or not an integer where one is needed), an impossible value (increment 0,
non-finite pose, ...) or an unknown record type raises :class:`~gradedge.io.LogError`
naming the file, the line number and the field.  A laser record whose angle increment is π/6 or more in
magnitude (:data:`~gradedge.io.MAX_ANGLE_INCREMENT`: no detector takes it; for
FLASER, CARMEN's guess from too few readings) and one whose pose makes no finite
origin are that line's fault too.  With ``lenient=True`` such lines are skipped and
counted (``stats.skipped``, ``stats.skipped_lines``, each message cut to
:data:`~gradedge.io.MAX_SKIPPED_CHARS` characters).  An empty file or one without
laser scans is an error either way.  A UTF-8 byte order mark before the first record
is dropped.  A ``.gz`` log that is cut short or corrupt ends with a LogError at the
line it breaks off in; with ``lenient=True`` the scans before are kept,
``stats.truncated`` is set and the error is the last skipped line.

What fr079 contains (../shared/data/fr079/fr079.log)
---------------------------------------------------
1464 ``ROBOTLASER1`` records (laser type 0, start angle −π/2, 360 readings every
0.008727 rad, max_range field 50.0, no remissions), each right after its
``VERTEX2`` (ids 0…1463 in order), then 2307 ``EDGE2`` records under ``#SEQUENTIAL``
and ``#LOOP`` markers.  Its robot pose fields equal the VERTEX2 poses; its laser pose
fields are the robot pose moved 0.04 m backwards (the laser's mounting offset).
10528 readings (2 %) are the no-return code 81.91.
"""

from __future__ import annotations

import gzip
import math
import os
import zlib
from collections import deque
from contextlib import contextmanager, nullcontext, suppress
from typing import IO, Iterable, Iterator

import numpy as np

from gradedge.io.base import MAX_LINE_CHARS, LogError, ReadStats, ScanLog, mark_no_return, regular_file
from gradedge.io.carmen_records import LaserRecord, Line, compose, parse_laser, parse_vertex, relative
from gradedge.io.variance import DEFAULT_VARIANCE, VarianceModel
from gradedge.scan import Scan

__all__ = [
    "CarmenReader", "read_carmen", "write_carmen",
    "LASER_RECORDS", "IGNORED_RECORDS", "POSE_MODES",
]

#: Laser record types read, by layout.
LASER_RECORDS: dict[str, str] = {
    "FLASER": "flaser", "RLASER": "flaser",
    "RAWLASER1": "rawlaser", "RAWLASER2": "rawlaser", "RAWLASER3": "rawlaser", "RAWLASER4": "rawlaser",
    "ROBOTLASER1": "robotlaser", "ROBOTLASER2": "robotlaser",
}

#: Legitimate CARMEN (and TORO/g2o graph) record types that carry no laser scan:
#: skipped and counted in ``ReadStats.ignored``.
IGNORED_RECORDS = frozenset({
    "PARAM", "SYNC", "ODOM", "TRUEPOS", "ROBOTVELOCITY", "VECTORMOVE", "BASEVELOCITY",
    "FOLLOWTRAJECTORY", "SONAR", "BUMPER", "SCANMARK", "POSITIONLASER", "IMU",
    "GPSNMEA", "NMEAGGA", "NMEARMC", "LASER3", "LASER4", "REARLASER",
    "EDGE2", "EDGE3", "VERTEX3", "EDGE", "VERTEX", "VERTEX_SE2", "EDGE_SE2", "FIX",
})

#: Accepted values of the ``poses`` argument.
POSE_MODES = ("auto", "corrected", "logged")

class CarmenReader:
    """Stream the scans of a CARMEN log, one :class:`~gradedge.Scan` at a time.

    Parameters
    ----------
    source : path or iterable of str
        A file path (``.gz`` is decompressed) or an open text file / any iterable of
        lines.  Lines are read lazily: iterating yields each scan as soon as its line
        (and, for corrected poses, its VERTEX2) has been read.
    variance : VarianceModel, optional
        Range variance model (default :data:`~gradedge.io.DEFAULT_VARIANCE`, σ = 1 cm).
    lenient : bool
        Skip bad lines (counted in :attr:`stats`) instead of raising :class:`LogError`.
    poses : {"auto", "corrected", "logged"}
        Where ``Scan.pose`` comes from (see the module docstring).
    laser : str, optional
        Laser record type to read (e.g. ``"ROBOTLASER1"``); default the first seen.
    range_max : float, optional
        Override the record's max range (m): readings at or above it become ``+inf``.

    Attributes
    ----------
    stats : ReadStats
        Filled while iterating; complete when the iteration ends.  Each iteration over
        a path starts afresh; a file object can be iterated once.
    """

    def __init__(self, source, *, variance: VarianceModel | None = None, lenient: bool = False,
                 poses: str = "auto", laser: str | None = None, range_max: float | None = None):
        if poses not in POSE_MODES:
            raise ValueError(f"poses must be one of {', '.join(POSE_MODES)}, got {poses!r}")
        if laser is not None and laser not in LASER_RECORDS:
            raise ValueError(f"laser must be one of {', '.join(LASER_RECORDS)}, got {laser!r}")
        if range_max is not None and not (float(range_max) > 0.0):
            raise ValueError(f"range_max must be > 0, got {range_max!r}")
        if variance is None:
            variance = DEFAULT_VARIANCE
        if not isinstance(variance, VarianceModel):
            raise TypeError(f"variance must be a VarianceModel, got {type(variance).__name__}")
        if isinstance(source, (bytes, bytearray)) or (isinstance(source, os.PathLike)
                                                      and isinstance(os.fspath(source), bytes)):
            # iterated, bytes give ints as "lines"; a bytes path is no str path
            raise TypeError(f"source must be a path (str or os.PathLike of str) or lines of str, got "
                            f"{type(source).__name__}: decode it first")
        self.source = source
        self.path = os.fspath(source) if isinstance(source, (str, os.PathLike)) else getattr(source, "name", "<stream>")
        self.path = str(self.path)
        self.variance = variance
        self.lenient = bool(lenient)
        self.poses = poses
        self.laser = laser
        self.range_max = None if range_max is None else float(range_max)
        self.stats = self._fresh_stats()

    def _fresh_stats(self) -> ReadStats:
        return ReadStats(source=self.path, format="carmen", laser=self.laser,
                         variance_model=self.variance.to_dict())

    @contextmanager
    def _lines(self) -> Iterator[Iterable[str]]:
        if isinstance(self.source, (str, os.PathLike)):
            why = regular_file(self.path)
            if why is not None:
                if os.path.isdir(self.path):  # a ROS 2 bag is a folder, one with its metadata.yaml
                    why += " (nor a ROS 2 bag: it holds no metadata.yaml)"
                raise LogError(self.path, None, f"cannot read as a log: {why}")
            try:
                # utf-8-sig: a byte order mark before the first record is not part of its type
                if self.path.endswith(".gz"):
                    handle: IO[str] = gzip.open(self.path, "rt", encoding="utf-8-sig", errors="replace")
                else:
                    handle = open(self.path, encoding="utf-8-sig", errors="replace")
            except OSError as exc:
                raise LogError(self.path, None, f"cannot open: {exc.strerror or exc}") from None
            with handle:
                yield self._guarded(handle)
        else:
            with nullcontext(self.source) as lines:
                yield self._guarded(lines)

    def _guarded(self, handle) -> Iterator[str]:
        """The lines of ``handle``; a read that fails part-way (a ``.gz`` cut short or
        corrupt, an I/O error) ends them and leaves the reason in ``self._broken``."""
        try:
            if not hasattr(handle, "readline"):  # lines given as an iterable of str
                for k, line in enumerate(handle):
                    if not isinstance(line, str):
                        raise TypeError(f"line {k + 1} of the lines given is {type(line).__name__}, not str: "
                                        f"decode the lines first")
                    yield line
                return
            k = 0
            while True:
                # a bounded read: a file with no newline must not be read whole into one line
                line = handle.readline(MAX_LINE_CHARS + 1)
                if not line:
                    return
                k += 1
                if k == 1 and not isinstance(line, str):
                    raise TypeError(f"the file given reads {type(line).__name__}, not str: open it in text mode "
                                    f"('r', or 'rt' for gzip.open)")
                if len(line) > MAX_LINE_CHARS and not line.endswith("\n"):
                    raise LogError(self.path, k, f"line longer than {MAX_LINE_CHARS:,} characters: not a CARMEN "
                                   "log (a binary file, or a file with no line breaks)")
                yield line
        except (EOFError, OSError, zlib.error) as exc:
            what = "truncated or corrupt compressed file" if self.path.endswith(".gz") else "read error"
            self._broken = f"{what}: {type(exc).__name__}: {exc}"

    def __iter__(self) -> Iterator[Scan]:
        self._broken = None
        self.stats = self._fresh_stats()
        with self._lines() as lines:
            yield from self._scans(lines)

    # -- the loop ---------------------------------------------------------------------

    def _scans(self, lines: Iterable[str]) -> Iterator[Scan]:
        stats, lenient, path = self.stats, self.lenient, self.path
        laser = self.laser
        decided = None if self.poses == "auto" else self.poses
        n_laser = n_vertex = 0
        vertices: dict[int, tuple[int, tuple[float, float, float]]] = {}
        pending: deque[tuple[int, LaserRecord]] = deque()
        any_content = False

        def fail(error: LogError) -> None:
            if not lenient:
                raise error
            stats.skip(error)

        def make(record: LaserRecord, k: int, vertex) -> Scan | None:
            try:
                return self._scan(record, k, vertex)
            except ValueError as exc:  # what Scan refuses (an origin overflowing to inf, ...)
                fail(exc if isinstance(exc, LogError) else
                     LogError(path, record.lineno, str(exc), record=record.record))
                return None

        lineno = 0
        for lineno, text in enumerate(lines, 1):
            stats.lines += 1
            if lineno == 1 and text.startswith("\ufeff"):  # a BOM read through a file object
                text = text[1:]
            tokens = text.split()
            if not tokens:
                continue
            any_content = True
            name = tokens[0]
            if name.startswith("#"):
                stats.ignore("#")
                continue
            layout = LASER_RECORDS.get(name)
            if layout is not None:
                if laser is None:
                    laser = stats.laser = name
                if name != laser:
                    stats.ignore(name)
                    continue
                k, n_laser = n_laser, n_laser + 1
                if decided is None:
                    decided = "corrected" if n_vertex else "logged"
                try:
                    record = parse_laser(Line(path, lineno, tokens), layout)
                except LogError as error:
                    fail(error)
                    vertices.pop(k, None)
                    continue
                if decided == "logged":
                    scan = make(record, k, None)
                elif k < n_vertex and not pending:
                    scan = make(record, k, vertices.pop(k, None))
                else:
                    scan = None
                    pending.append((k, record))
                if scan is not None:
                    yield scan
            elif name == "VERTEX2":
                if decided == "logged":
                    if self.poses == "logged":
                        stats.ignore(name)
                    else:
                        fail(LogError(path, lineno, (
                            f"a VERTEX2 after {n_laser} {laser} records that had none: pass poses='corrected' "
                            "to pair VERTEX2 records written after their scans, or poses='logged' to ignore them"
                        ), record=name))
                    continue
                j, n_vertex = n_vertex, n_vertex + 1
                try:
                    vertices[j] = parse_vertex(Line(path, lineno, tokens))
                except LogError as error:
                    fail(error)
                while pending and pending[0][0] < n_vertex:
                    k, record = pending.popleft()
                    scan = make(record, k, vertices.pop(k, None))
                    if scan is not None:
                        yield scan
            elif name in IGNORED_RECORDS:
                stats.ignore(name)
            else:
                fail(LogError(path, lineno, (
                    "unknown record type; laser records read: " + ", ".join(LASER_RECORDS)
                    + "; other CARMEN records are ignored (gradedge.io.IGNORED_RECORDS)"
                ), record=name, field="type"))

        if self._broken is not None and not lenient:  # strict: the cut is the error, before what it explains
            stats.truncated = True
            fail(LogError(path, lineno + 1, f"{self._broken}; the file ends here, after {lineno} complete lines"))
        if pending and self._broken is not None:  # lenient: the cut took the last scan's VERTEX2
            pending.pop()
        if pending:
            fail(LogError(path, None, (
                f"{len(pending)} of {n_laser} {laser} records have no VERTEX2 ({n_vertex} VERTEX2 records; "
                "the k-th VERTEX2 belongs to the k-th scan)"
            ), record="VERTEX2"))
            while pending:
                k, record = pending.popleft()
                scan = make(record, k, None)
                if scan is not None:
                    yield scan
        if decided == "corrected" and n_vertex > n_laser + (self._broken is not None):  # a cut explains one
            fail(LogError(path, None, (
                f"{n_vertex} VERTEX2 records for {n_laser} {laser} records (the k-th VERTEX2 belongs to the k-th scan)"
            ), record="VERTEX2"))
        if self._broken is not None:  # lenient: the last line skipped, the reason the log ends
            # the line reached is the one the file breaks off in
            stats.truncated = True
            fail(LogError(path, lineno + 1, f"{self._broken}; the file ends here, after {lineno} complete lines"
                                            " (the scans before are kept: lenient)"))
        if stats.scans == 0:
            if not any_content:
                raise LogError(path, None, "empty log: no records")
            found = ", ".join(f"{key} ×{value}" for key, value in sorted(stats.ignored.items())) or "none readable"
            raise LogError(path, None, f"no laser scans in the log (records found: {found}; "
                                       f"{stats.skipped} bad lines skipped)")

    def _scan(self, record: LaserRecord, index: int, vertex) -> Scan:
        ranges = record.ranges
        increment, start_angle = record.increment, record.start_angle
        intensities = record.remissions
        meta = dict(record.meta)
        if increment < 0.0:  # sweep clockwise: store it counter-clockwise
            start_angle += increment * (ranges.shape[0] - 1)
            increment = -increment
            ranges = ranges[::-1].copy()
            intensities = None if intensities is None else intensities[::-1].copy()
            meta["reversed"] = True
        with np.errstate(invalid="ignore"):
            bad = np.isfinite(ranges) & (ranges <= 0.0)
        # a reading written as NaN is erroneous as well (counted; it stays NaN)
        erroneous = int(np.count_nonzero(bad)) + int(np.count_nonzero(np.isnan(ranges)))
        if erroneous:
            ranges[bad] = np.nan
        range_max = record.max_range if self.range_max is None else self.range_max
        no_return = mark_no_return(ranges, range_max)

        pose = origin = None
        pose_source = "none"
        robot, laser = record.robot_pose, record.laser_pose
        if vertex is not None:
            meta["vertex_id"] = vertex[0]
            pose, pose_source = vertex[1], "VERTEX2"
        elif robot is not None:
            pose, pose_source = robot, "logged"
        if robot is not None:
            meta["logged_pose"] = robot
        if laser is not None:
            meta["laser_pose"] = laser
            if robot is not None and pose is not None:
                offset = relative(robot, laser)
                x, y, _ = compose(pose, offset)
                origin = (x, y, 0.0)
                start_angle += offset[2]
        meta.update({
            "source": self.path, "format": "carmen", "record": record.record, "line": record.lineno,
            "index": index, "pose_source": pose_source, "no_return": no_return, "erroneous": erroneous,
            "max_range_field": record.max_range, "variance_model": self.variance.to_dict(),
        })
        scan = Scan(
            ranges=ranges, variances=self.variance.variances(ranges), angle_min=start_angle,
            angle_increment=increment, range_min=0.0, range_max=range_max, intensities=intensities,
            pose=pose, origin=origin, meta=meta,
        )
        self.stats.count_scan(scan, pose_source)
        return scan


def read_carmen(source, **options) -> ScanLog:
    """Read a whole CARMEN log into memory: ``ScanLog(scans, stats)``.

    ``options`` are those of :class:`CarmenReader`.  For long logs prefer iterating a
    :class:`CarmenReader`, which holds one scan at a time.
    """
    reader = CarmenReader(source, **options)
    scans = list(reader)
    return ScanLog(scans=scans, stats=reader.stats)


def _number(value: float) -> str:
    return repr(float(value))


def write_carmen(dest, scans: Iterable[Scan], *, record: str = "ROBOTLASER1", vertices: bool = True,
                 no_return_code: float | None = None, hostname: str = "gradedge") -> int:
    """Write scans as a CARMEN log; return the number of scans written.

    Parameters
    ----------
    dest : path or text file
        Where to write (a path is created or overwritten; one this call created is removed
        again when a scan is refused).
    scans : iterable of Scan
    record : str
        ``ROBOTLASER1``/``ROBOTLASER2`` (config, robot and laser pose),
        ``RAWLASER1``…``4`` (config, no pose) or ``FLASER``/``RLASER`` (poses, no config:
        only scans whose angles match CARMEN's guesses read back the same).
    vertices : bool
        Write ``VERTEX2 k x y theta`` before the k-th scan, so that :class:`CarmenReader`
        reads the same poses back as corrected poses: every scan must have a pose then, or
        none (the reader pairs them in order; a mix is a ``ValueError``).
    no_return_code : float, optional
        Value written for ``+inf`` readings; default each scan's ``range_max`` (must be
        finite then).  ``-inf`` and ``NaN`` are written as ``-inf`` and ``nan``.
    hostname : str
        Written where CARMEN puts the logging host.

    Notes
    -----
    A finite reading at exactly ``range_max`` is written as it is and reads back as no
    return (``+inf``): CARMEN's readers take every reading at or above ``max_range`` as
    none, so a log cannot tell the two apart.  Variances are not written (CARMEN has no
    field for them): a reader recomputes them from its variance model.  The laser pose is ``origin`` (x, y; z is dropped)
    with the robot's heading plus ``angle_min`` minus the written start angle (the
    same, so 0 offset); a scan without ``origin`` gets the robot pose there.  A scan
    without ``pose`` written as ROBOTLASER/FLASER gets the pose (0, 0, 0): use
    RAWLASER for pose-less scans.  Timestamps come from ``meta["timestamp"]`` (default
    the scan index).
    """
    layout = LASER_RECORDS.get(record)
    if layout is None:
        raise ValueError(f"record must be one of {', '.join(LASER_RECORDS)}, got {record!r}")
    if any(ch.isspace() for ch in hostname) or not hostname:
        raise ValueError(f"hostname must be one word, got {hostname!r}")
    if hasattr(dest, "write"):
        return _write_carmen(dest, scans, layout, record, vertices, no_return_code, hostname)
    path = os.fspath(dest)
    made = not os.path.lexists(path)
    try:
        with open(path, "w", encoding="utf-8") as out:
            return _write_carmen(out, scans, layout, record, vertices, no_return_code, hostname)
    except BaseException:
        if made:  # a refused scan leaves no half a log this call created
            with suppress(OSError):
                os.unlink(path)
        raise


def _write_carmen(out, scans, layout, record, vertices, no_return_code, hostname) -> int:
    """:func:`write_carmen`'s records, into the open text file ``out``."""
    count, posed = 0, None
    for k, scan in enumerate(scans):
        if not isinstance(scan, Scan):
            raise TypeError(f"scans[{k}] is a {type(scan).__name__}, not a Scan")
        if vertices:  # the reader pairs the k-th VERTEX2 with the k-th scan: all of them or none
            if posed is None:
                posed = scan.pose is not None
            elif posed != (scan.pose is not None):
                raise ValueError(f"scans[{k}] has {'no ' if posed else ''}pose but scans[0] "
                                 f"{'has one' if posed else 'has none'}: a log's VERTEX2 poses are "
                                 f"for every scan or for none (vertices=False writes none)")
        n = len(scan)
        if n == 0:
            raise ValueError(f"scans[{k}] has no readings")
        range_max = float(scan.range_max)
        code = range_max if no_return_code is None else float(no_return_code)
        ranges = np.array(scan.ranges, dtype=np.float64)
        if np.isposinf(ranges).any():
            if not (math.isfinite(code) and code >= range_max):
                raise ValueError(f"scans[{k}]: +inf readings need a finite no_return_code >= range_max "
                                 f"({range_max}), got {code}")
            ranges[np.isposinf(ranges)] = code
        if layout != "flaser" and not math.isfinite(range_max):
            raise ValueError(f"scans[{k}]: CARMEN records need a finite range_max, got {range_max}")
        pose = scan.pose if scan.pose is not None else (0.0, 0.0, 0.0)
        laser = (scan.origin[0], scan.origin[1], pose[2]) if scan.origin is not None else pose
        meta = scan.meta or {}
        stamp = float(meta.get("timestamp", k))
        tail_stamp = f"{_number(stamp)} {hostname} {_number(float(meta.get('logger_timestamp', stamp)))}"
        readings = " ".join(map(_number, ranges.tolist()))
        if vertices and scan.pose is not None:
            out.write(f"VERTEX2 {k} {' '.join(map(_number, scan.pose))}\n")
        if layout == "flaser":
            fields = [record, str(n), readings, *map(_number, laser), *map(_number, pose), tail_stamp]
        else:
            header = [
                record, str(int(meta.get("laser_type", 0))), _number(scan.angle_min),
                _number(scan.angle_increment * n), _number(scan.angle_increment), _number(range_max),
                _number(float(meta.get("accuracy", 0.01))), str(int(meta.get("remission_mode", 0))),
                str(n), readings,
            ]
            if scan.intensities is not None:
                header += [str(n), " ".join(map(_number, scan.intensities.tolist()))]
            else:
                header += ["0"]
            if layout == "robotlaser":
                header += [*map(_number, laser), *map(_number, pose), *(["0.0"] * 5)]
            fields = [*header, tail_stamp]
        out.write(" ".join(fields) + "\n")
        count += 1
    return count
