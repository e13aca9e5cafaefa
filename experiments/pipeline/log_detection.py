"""The on-line detector over every scan of a real log or bag (no association).

:func:`detect_log` streams a log or bag scan by scan through
:func:`gradedge.io.open_scans` (never loading it whole) and builds the events table;
:func:`write_log_detection` writes it as ``events.csv`` with ``metrics.json``.
"""

from __future__ import annotations

import csv
import math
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
    events : dict of str to (m,) array
        The events table, one row per event, columns :data:`EVENT_COLUMNS`: ``scan``
        (the scan's index in the log, ``meta["index"]``), ``index`` (sample where the
        event was noted), ``kind``, ``bearing_rad`` (of ``index``, robot frame),
        ``range_m`` (of ``index`` as received: ±inf/NaN for a gap), ``D`` (Eq. 11,
        NaN unless ``gradient``), ``last_index``/``next_index``/``near_index`` (the
        event's sides, -1 when unknown), ``x_m``/``y_m`` (world position of the
        near-side sample; NaN when the scan has no pose).
    scans : int
        Scans run.
    posed_scans : int
        Scans with a pose (their events have world x, y).
    events_per_scan : (scans,) int
    timings : dict
    """

    source: str
    detector: DetectorConfig
    read: ReadOptions
    stats: object
    events: dict
    scans: int
    posed_scans: int
    events_per_scan: np.ndarray
    max_scans: int | None = None
    timings: dict = field(default_factory=dict)
    noise_estimate: dict | None = None

    def __len__(self):
        return int(self.events["scan"].size)

    def metrics(self) -> dict:
        """JSON-ready summary (no timings: the same log and options give the same bytes)."""
        kinds = self.events["kind"]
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
            "events_by_kind": {k: int(np.count_nonzero(kinds == k)) for k in ge.EVENT_KINDS},
            "events_per_scan": spread_stats(per.tolist()),
            "read": self.stats.to_dict(),
        }


def detect_log(path, detector: DetectorConfig | None = None, read: ReadOptions | None = None, *,
               max_scans: int | None = None, progress=None) -> LogDetection:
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

    Errors of the log (:class:`gradedge.io.LogError`, a ValueError) propagate.
    """
    detector = detector or DetectorConfig()
    asked = read or ReadOptions()
    read, estimate = asked.resolve(path)
    if max_scans is not None:
        max_scans = check_number(max_scans, None, "max_scans", lo=1, integer=True)
    cols = {k: [] for k in EVENT_COLUMNS}
    per_scan = []
    posed = 0
    t0 = time.perf_counter()
    reader = read.open(path)
    for k, scan in enumerate(reader):
        s = scan_index(scan, k)
        result = ge.detect_scan(scan, detector=detector.name, **detector_kwargs(detector, 0, s))
        pts = scan.points() if scan.pose is not None else None
        posed += scan.pose is not None
        bearings = scan.bearings
        for e in result.events:
            near = e.near_index()
            xy = pts[near] if (pts is not None and near is not None) else (math.nan, math.nan)
            cols["scan"].append(s)
            cols["index"].append(e.index)
            cols["kind"].append(e.kind)
            cols["bearing_rad"].append(bearings[e.index])
            cols["range_m"].append(e.range)
            cols["D"].append(math.nan if e.D is None else e.D)
            cols["last_index"].append(-1 if e.last_index is None else e.last_index)
            cols["next_index"].append(-1 if e.next_index is None else e.next_index)
            cols["near_index"].append(-1 if near is None else near)
            cols["x_m"].append(xy[0])
            cols["y_m"].append(xy[1])
        per_scan.append(len(result.events))
        if progress is not None:
            progress(scans=1)
        if max_scans is not None and len(per_scan) >= max_scans:
            break
    ints = ("scan", "index", "last_index", "next_index", "near_index")
    events = {k: np.array(v, dtype=np.int64 if k in ints else ("<U8" if k == "kind" else np.float64))
              for k, v in cols.items()}
    return LogDetection(source=str(path), detector=detector, read=read, stats=reader.stats, events=events,
                        scans=len(per_scan), posed_scans=posed, events_per_scan=np.array(per_scan, dtype=np.int64),
                        max_scans=max_scans, timings={"detect_s": time.perf_counter() - t0},
                        noise_estimate=estimate)


def _f(value, digits):
    """CSV text of a float: fixed digits, ``inf``/``-inf``/``nan`` spelled, NaN for D empty."""
    return f"{value:.{digits}f}" if math.isfinite(value) else repr(float(value))


def write_log_detection(det: LogDetection, run_dir) -> dict:
    """``events.csv``, ``metrics.json`` (read stats and counts) and ``run.json`` into ``run_dir``."""
    from gradedge.experiments.results import write_json, write_run_json

    run_dir = Path(run_dir)
    ev = det.events
    with open(run_dir / "events.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(EVENT_COLUMNS)
        for j in range(len(det)):
            w.writerow([int(ev["scan"][j]), int(ev["index"][j]), ev["kind"][j], f"{ev['bearing_rad'][j]:.6f}",
                        _f(ev["range_m"][j], 4), "" if math.isnan(ev["D"][j]) else f"{ev['D'][j]:.3f}",
                        *("" if ev[k][j] < 0 else int(ev[k][j]) for k in ("last_index", "next_index", "near_index")),
                        *("" if math.isnan(ev[k][j]) else f"{ev[k][j]:.4f}" for k in ("x_m", "y_m"))])
    metrics = det.metrics()
    write_json(run_dir / "metrics.json", metrics)
    write_run_json(run_dir, det.timings)
    return metrics


