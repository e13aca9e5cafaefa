"""Scans on disk (``.npz`` with the fields of :class:`gradedge.Scan`) and event tables."""

from __future__ import annotations

import csv
import json
import math
import os
import tempfile
import zipfile
import zlib
from pathlib import Path

import numpy as np

import gradedge as ge
from gradedge.errors import GradedgeError

__all__ = ["ScanFileError", "check_scan_path", "save_scan", "load_scan", "write_events"]


class ScanFileError(GradedgeError):
    """A scan file that cannot be read: missing, truncated, corrupt or not a gradedge scan."""

_ARRAYS = ("ranges", "variances", "intensities", "true_range", "object_id", "hit_normal", "incidence")
_SCALARS = ("angle_min", "angle_increment", "range_min", "range_max", "elevation", "time_increment", "scan_time")


def _scan_path(path) -> Path:
    path = Path(path)
    return path if path.suffix == ".npz" else path.with_suffix(path.suffix + ".npz")


def check_scan_path(path, force: bool = False) -> Path:
    """The file :func:`save_scan` would write; a :class:`~gradedge.experiments.results.ResultsError` if it
    exists and not ``force`` (call it before simulating)."""
    from gradedge.experiments.results import ResultsError

    if Path(path).is_dir():  # a folder named as the file: its name plus .npz would land beside it
        raise ResultsError(f"{path} is a folder: name the scan file to write, e.g. {Path(path) / 'scan.npz'}")
    path = _scan_path(path)
    if not force and os.path.lexists(path):
        raise ResultsError(f"{path} exists; use --force to overwrite it")
    if force and path.is_dir():
        raise ResultsError(f"{path} is a folder, not a scan file")
    return path


def save_scan(scan: ge.Scan, path, force: bool = False) -> Path:
    """Write ``scan`` to ``path`` (``.npz`` appended if missing); returns the path.

    Atomic: written to a temporary file beside it, then moved into place, so ``path`` is
    the whole scan or untouched.  An existing ``path`` is a
    :class:`~gradedge.experiments.results.ResultsError` unless ``force``.
    """
    path = check_scan_path(path, force)
    data = {k: getattr(scan, k) for k in _ARRAYS if getattr(scan, k) is not None}
    data.update({k: np.float64(getattr(scan, k)) for k in _SCALARS})
    for k in ("pose", "origin"):
        if getattr(scan, k) is not None:
            data[k] = np.asarray(getattr(scan, k), dtype=np.float64)
    data["meta_json"] = np.array(json.dumps(scan.meta, default=str))
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        with os.fdopen(fd, "wb") as fh:
            np.savez_compressed(fh, **data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        if force:
            os.replace(tmp, path)
        else:
            try:
                os.link(tmp, path)  # fails if path exists (appeared meanwhile): never overwrites
            except FileExistsError:
                raise
            except OSError:  # no hard links on this file system: check, then rename
                if os.path.lexists(path):
                    raise FileExistsError from None
                os.replace(tmp, path)
            else:
                os.unlink(tmp)
        tmp = None
    except FileExistsError:
        from gradedge.experiments.results import ResultsError

        raise ResultsError(f"{path} exists; use --force to overwrite it") from None
    except OSError as exc:
        raise OSError(f"cannot write scan to {path}: {exc.strerror or exc}") from None
    finally:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def load_scan(path) -> ge.Scan:
    """Read a scan written by :func:`save_scan`; a :class:`ScanFileError` naming the
    file if it is not one (missing, truncated, corrupt, other arrays)."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as npz:
            files = set(npz.files)
            missing = [k for k in ("ranges", "variances", "angle_min", "angle_increment") if k not in files]
            if missing:
                raise ScanFileError(f"{path}: not a gradedge scan file, missing {', '.join(missing)}")
            kw = {k: npz[k] for k in _ARRAYS if k in files}
            kw.update({k: float(npz[k]) for k in _SCALARS if k in files})
            for k in ("pose", "origin"):
                if k in files:
                    kw[k] = tuple(float(v) for v in npz[k])
            meta = json.loads(str(npz["meta_json"])) if "meta_json" in files else {}
    except ScanFileError:
        raise
    except FileNotFoundError:
        raise ScanFileError(f"{path}: no such scan file") from None
    except (zipfile.BadZipFile, zlib.error, EOFError) as exc:
        raise ScanFileError(f"{path}: truncated or corrupt .npz scan file ({type(exc).__name__}: {exc})") from None
    except (OSError, ValueError, TypeError, KeyError) as exc:
        raise ScanFileError(f"{path}: cannot read as a .npz scan file ({type(exc).__name__}: "
                            f"{str(exc)[:200]})") from None
    if not isinstance(meta, dict):
        raise ScanFileError(f"{path}: meta_json must be a JSON object, got {type(meta).__name__}")
    try:
        return ge.Scan(**kw, meta=meta)
    except ValueError as exc:
        raise ScanFileError(f"{path}: {exc}") from None


def write_events(scan: ge.Scan, result: ge.DetectionResult, path) -> Path:
    """One row per event: index, kind, bearing, range, D, both sides, world x y if posed."""
    path = Path(path)
    pts = scan.points() if scan.pose is not None else None
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["index", "kind", "bearing_rad", "range_m", "D", "last_index", "next_index", "near_index",
                    "x_m", "y_m"])
        for e in result.events:
            near = e.near_index
            xy = pts[near] if (pts is not None and near is not None) else (math.nan, math.nan)
            w.writerow([e.index, e.kind, f"{scan.bearings[e.index]:.6f}", e.range,
                        "" if e.D is None else f"{e.D:.3f}", "" if e.last_index is None else e.last_index,
                        "" if e.next_index is None else e.next_index, "" if near is None else near,
                        "" if math.isnan(xy[0]) else f"{xy[0]:.4f}", "" if math.isnan(xy[1]) else f"{xy[1]:.4f}"])
    return path
