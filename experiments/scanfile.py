"""Scans on disk (``.npz`` with the fields of :class:`gradedge.Scan`) and event tables."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

import gradedge as ge

__all__ = ["save_scan", "load_scan", "write_events"]

_ARRAYS = ("ranges", "variances", "intensities", "true_range", "object_id", "hit_normal", "incidence")
_SCALARS = ("angle_min", "angle_increment", "range_min", "range_max", "elevation", "time_increment", "scan_time")


def save_scan(scan: ge.Scan, path) -> Path:
    """Write ``scan`` to ``path`` (``.npz`` appended if missing); returns the path."""
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_suffix(path.suffix + ".npz")
    data = {k: getattr(scan, k) for k in _ARRAYS if getattr(scan, k) is not None}
    data.update({k: np.float64(getattr(scan, k)) for k in _SCALARS})
    for k in ("pose", "origin"):
        if getattr(scan, k) is not None:
            data[k] = np.asarray(getattr(scan, k), dtype=np.float64)
    data["meta_json"] = np.array(json.dumps(scan.meta, default=str))
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(path, **data)
    except OSError as exc:
        raise OSError(f"cannot write scan to {path}: {exc.strerror or exc}") from None
    return path


def load_scan(path) -> ge.Scan:
    """Read a scan written by :func:`save_scan`; a clear ValueError if it is not one."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as npz:
            files = set(npz.files)
            missing = [k for k in ("ranges", "variances", "angle_min", "angle_increment") if k not in files]
            if missing:
                raise ValueError(f"{path}: not a gradedge scan file, missing {', '.join(missing)}")
            kw = {k: npz[k] for k in _ARRAYS if k in files}
            kw.update({k: float(npz[k]) for k in _SCALARS if k in files})
            for k in ("pose", "origin"):
                if k in files:
                    kw[k] = tuple(float(v) for v in npz[k])
            meta = json.loads(str(npz["meta_json"])) if "meta_json" in files else {}
    except FileNotFoundError:
        raise ValueError(f"{path}: no such scan file") from None
    except (OSError, EOFError) as exc:
        raise ValueError(f"{path}: cannot read as a .npz scan file ({exc})") from None
    try:
        return ge.Scan(**kw, meta=meta)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None


def write_events(scan: ge.Scan, result: ge.DetectionResult, path) -> Path:
    """One row per event: index, kind, bearing, range, D, both sides, world x y if posed."""
    path = Path(path)
    pts = scan.points() if scan.pose is not None else None
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["index", "kind", "bearing_rad", "range_m", "D", "last_index", "next_index", "near_index",
                    "x_m", "y_m"])
        for e in result.events:
            near = e.near_index()
            xy = pts[near] if (pts is not None and near is not None) else (math.nan, math.nan)
            w.writerow([e.index, e.kind, f"{scan.bearings[e.index]:.6f}", e.range,
                        "" if e.D is None else f"{e.D:.3f}", "" if e.last_index is None else e.last_index,
                        "" if e.next_index is None else e.next_index, "" if near is None else near,
                        "" if math.isnan(xy[0]) else f"{xy[0]:.4f}", "" if math.isnan(xy[1]) else f"{xy[1]:.4f}"])
    return path
