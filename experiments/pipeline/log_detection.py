"""The on-line detector over every scan of a real log or bag (no association).

:func:`detect_log` streams a log or bag scan by scan through
:func:`gradedge.io.open_scans` (never loading it whole) and writes each scan's rows of
``events.csv`` as they are detected (or keeps the table, for the API);
:func:`write_log_detection` writes ``metrics.json`` beside it.
"""

from __future__ import annotations

import contextlib
import csv
import math
from array import array
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import gradedge as ge
from gradedge.experiments.config import DetectorConfig, check_number
from gradedge.experiments.sources.log_config import ReadOptions
from gradedge.experiments.sources.log_windows import scan_index
from gradedge.experiments.scoring.metrics import spread_stats
from gradedge.experiments.scoring.window import detector_kwargs

__all__ = ["EVENT_COLUMNS", "LogDetection", "detect_log", "write_log_detection", "noise_metrics"]


def noise_metrics(read: ReadOptions, estimate: dict | None) -> dict:
    """``metrics.json``'s ``noise``: the range-noise model used (``model``), whether it
    was estimated from the log (``source``) and, if so, ``sigma_estimated`` (m) and
    the estimate's details."""
    out = {"source": "estimated from the log" if estimate is not None else "given",
           "model": read.range_sigma.to_dict()}
    if estimate is not None:
        out["sigma_estimated"] = estimate["sigma_m"]
        out["estimate"] = estimate
    return out

EVENT_COLUMNS = ("scan", "index", "kind", "bearing_rad", "range_m", "D", "last_index", "next_index", "near_index",
                 "x_m", "y_m")


@dataclass(eq=False)
class LogDetection:
    """The on-line detector over every scan of a log.

    Attributes
    ----------
    source : str
        The log or bag read.
    detector : DetectorConfig
    read : ReadOptions
    stats : gradedge.io.ReadStats
        What the reader did (final: the whole log was read, unless ``max_scans``).
    events : dict of str to (m,) array, or None
        The events table, one row per event, columns :data:`EVENT_COLUMNS`: ``scan``
        (the scan's index in the log, ``meta["index"]``), ``index`` (sample where the
        event was noted), ``kind``, ``bearing_rad`` (of ``index``, robot frame),
        ``range_m`` (of ``index`` as received: ±inf/NaN for a gap), ``D`` (Eq. 11,
        NaN unless ``gradient``), ``last_index``/``next_index``/``near_index`` (the
        event's sides, -1 when unknown), ``x_m``/``y_m`` (world position of the
        near-side sample; NaN when the scan has no pose).  None when the rows were
        streamed to ``events_csv`` instead of kept.
    events_by_kind : dict of str to int
        Events of each kind of ``gradedge.EVENT_KINDS``.
    scans : int
        Scans run.
    posed_scans : int
        Scans with a pose (their events have world x, y).
    events_per_scan : (scans,) int
    events_csv : Path or None
        Where the rows were written as they were detected (:func:`detect_log`).
    timings : dict
    """

    source: str
    detector: DetectorConfig
    read: ReadOptions
    stats: object
    events: dict | None
    events_by_kind: dict
    scans: int
    posed_scans: int
    events_per_scan: np.ndarray
    max_scans: int | None = None
    timings: dict = field(default_factory=dict)
    noise_estimate: dict | None = None
    events_csv: Path | None = None

    def __len__(self):
        return int(self.events_per_scan.sum())

    def metrics(self) -> dict:
        """JSON-ready summary (no timings: the same log and options give the same bytes)."""
        per = self.events_per_scan
        return {
            "source": self.source,
            "detector": self.detector.name,
            "detector_config": self.detector.kwargs(),
            "noise": noise_metrics(self.read, self.noise_estimate),
            "read_options": self.read.to_dict(),
            "max_scans": self.max_scans,
            "scans": self.scans,
            "posed_scans": self.posed_scans,
            "events": len(self),
            "events_by_kind": dict(self.events_by_kind),
            "events_per_scan": spread_stats(per.tolist()),
            "read": self.stats.to_dict(),
        }


def _scan_rows(scan, s: int, events) -> list[tuple]:
    """The rows (:data:`EVENT_COLUMNS` order) of one scan's ``events``; ``s`` its index."""
    pts = scan.points() if scan.pose is not None else None
    bearings = scan.bearings
    rows = []
    for e in events:
        near = e.near_index
        xy = pts[near] if (pts is not None and near is not None) else (math.nan, math.nan)
        rows.append((s, e.index, e.kind, bearings[e.index], e.range, math.nan if e.D is None else e.D,
                     -1 if e.last_index is None else e.last_index, -1 if e.next_index is None else e.next_index,
                     -1 if near is None else near, xy[0], xy[1]))
    return rows


def detect_log(path, detector: DetectorConfig | None = None, read: ReadOptions | None = None, *,
               max_scans: int | None = None, progress=None, events_csv=None) -> LogDetection:
    """Run the on-line detector over every scan of a CARMEN log or ROS bag.

    Parameters
    ----------
    path : path
        Log or bag (see :func:`gradedge.io.open_scans`).
    detector : DetectorConfig, optional
        Default the gradient detector with its default gate.
    read : ReadOptions, optional
        Variance model, leniency, topic, ...
    max_scans : int, optional
        Stop after this many scans (the read stats then cover what was read).
    progress : callable, optional
        Called as ``progress(scans=1)`` after each scan.
    events_csv : path, optional
        Write the events there (``events.csv``, as :func:`write_log_detection` would)
        scan by scan, as they are detected, and keep none (``events`` None): memory
        then does not grow with the log, but for ``events_per_scan`` (8 bytes a scan).
        Default: keep the table in ``events``.

    Errors of the log (:class:`gradedge.io.LogError`, a ValueError) propagate.
    """
    detector = detector or DetectorConfig()
    asked = read or ReadOptions()
    read, estimate = asked.resolve(path)
    if max_scans is not None:
        max_scans = check_number(max_scans, None, "max_scans", lo=1, integer=True)
    cols = {k: [] for k in EVENT_COLUMNS} if events_csv is None else None
    by_kind = dict.fromkeys(ge.EVENT_KINDS, 0)
    per_scan = array("q")
    posed = 0
    t0 = time.perf_counter()
    reader = read.open(path)
    with contextlib.ExitStack() as stack:
        if events_csv is not None:
            writer = csv.writer(stack.enter_context(open(events_csv, "w", newline="", encoding="utf-8")))
            writer.writerow(EVENT_COLUMNS)
        for k, scan in enumerate(reader):
            s = scan_index(scan, k)
            result = ge.detect_scan(scan, detector=detector.name, **detector_kwargs(detector, 0, s))
            posed += scan.pose is not None
            rows = _scan_rows(scan, s, result.events)
            for row in rows:
                if row[2] in by_kind:  # a plugin's own kind is in the table, not in these counts
                    by_kind[row[2]] += 1
            if cols is None:
                writer.writerows(_csv_row(row) for row in rows)
            else:
                for row in rows:
                    for name, value in zip(EVENT_COLUMNS, row):
                        cols[name].append(value)
            per_scan.append(len(rows))
            if progress is not None:
                progress(scans=1)
            if max_scans is not None and len(per_scan) >= max_scans:
                break
    events = None
    if cols is not None:
        ints = ("scan", "index", "last_index", "next_index", "near_index")
        events = {k: np.array(v, dtype=np.int64 if k in ints else ("<U8" if k == "kind" else np.float64))
                  for k, v in cols.items()}
    return LogDetection(source=str(path), detector=detector, read=read, stats=reader.stats, events=events,
                        events_by_kind=by_kind, scans=len(per_scan), posed_scans=posed,
                        events_per_scan=np.array(per_scan, dtype=np.int64), max_scans=max_scans,
                        timings={"detect_s": time.perf_counter() - t0}, noise_estimate=estimate,
                        events_csv=None if events_csv is None else Path(events_csv))


def _f(value, digits):
    """CSV text of a float: fixed digits, ``inf``/``-inf``/``nan`` spelled, NaN for D empty."""
    return f"{value:.{digits}f}" if math.isfinite(value) else repr(float(value))


def _csv_row(row) -> list:
    """One row of ``events.csv`` from a row of :data:`EVENT_COLUMNS` values: bearing to
    1e-6 rad, range and x, y to 0.1 mm, D to 1e-3; -1 indices and NaN D, x, y empty."""
    scan, index, kind, bearing, rng, D, last, nxt, near, x, y = row
    return [int(scan), int(index), kind, f"{bearing:.6f}", _f(rng, 4), "" if math.isnan(D) else f"{D:.3f}",
            *("" if i < 0 else int(i) for i in (last, nxt, near)),
            *("" if math.isnan(v) else f"{v:.4f}" for v in (x, y))]


def write_log_detection(det: LogDetection, run_dir) -> dict:
    """``events.csv`` (unless :func:`detect_log` streamed it there), ``metrics.json``
    (read stats and counts) and ``run.json`` into ``run_dir``."""
    from gradedge.experiments.results import write_json, write_run_json

    run_dir = Path(run_dir)
    target = run_dir / "events.csv"
    if det.events is None:
        if det.events_csv is None or Path(det.events_csv).resolve() != target.resolve():
            raise ValueError(f"the events of {det.source} were streamed to {det.events_csv}, not to {target}")
    else:
        ev = det.events
        with open(target, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(EVENT_COLUMNS)
            for j in range(len(det)):
                w.writerow(_csv_row(tuple(ev[k][j] for k in EVENT_COLUMNS)))
    metrics = det.metrics()
    write_json(run_dir / "metrics.json", metrics)
    write_run_json(run_dir, det.timings)
    return metrics
