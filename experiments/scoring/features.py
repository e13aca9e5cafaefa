"""Where a detector's events lie in the world: one feature per sample of a scan.

A ``gradient`` event is a break between the last sample of the ended track and the
first of the next.  ``side = "near"`` (default) places it on the nearer of the two —
the occluding edge, which stays put when the sensor moves; ``"far"`` on the first
sample of the new track, where the gate broke (the start of a shadow, which moves).
With ``gaps = true`` a track ended by no return (+inf, REP 117) is a feature at its
last valid sample, and a track started after no return one at its first: edges
against open sky.  Gaps made of other invalid values (NaN, −inf) are not features.

One feature per sample: two events placed on the same sample of a scan (a lone
valid sample between two no-returns gives a ``resume`` and a ``gap`` on it; a
break and a sky edge can share their near sample) are one feature, the first
event's.

*Free* features are those the ``null`` detector (:class:`gradedge.NullDetector`)
places on the same scan: edges against open sky, found without any detection.
:func:`free_mask` marks them among a detector's features so that a score can
separate what the detector found from what the scan gave away.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

import gradedge as ge

__all__ = ["Features", "features_from_events", "free_features", "free_mask"]


@dataclass(frozen=True, eq=False)
class Features:
    """The features of one scan, one row each, at most one per sample.

    Attributes (m rows): ``index`` (sample the feature is placed at), ``event_index``
    (sample where the event was noted), ``kind`` (a feature kind of :data:`gradedge.FEATURE_KINDS`, or "gap" | "resume"),
    ``bearing`` (rad, vehicle frame), ``range`` (m), ``xy`` (m, (m, 2)) world,
    ``D`` (Eq. 11, NaN for gaps and for detectors without a statistic).
    """

    index: np.ndarray
    event_index: np.ndarray
    kind: np.ndarray
    bearing: np.ndarray
    range: np.ndarray
    xy: np.ndarray
    D: np.ndarray

    def __len__(self):
        return int(self.index.size)

    def select(self, mask) -> "Features":
        return Features(**{k: getattr(self, k)[mask] for k in self.__dataclass_fields__})


def features_from_events(scan: ge.Scan, result: ge.DetectionResult, side: str = "near",
                         gaps: bool = True) -> Features:
    """Place the events of a detector run in the world (see the module docstring).

    Rows are in event order; an event placed on a sample that already holds a
    feature is dropped.
    """
    if side not in ("near", "far"):
        raise ValueError(f"side must be 'near' or 'far', got {side!r}")
    rows = []
    seen = set()
    ranges = scan.ranges

    def add(i, e, D):
        if i not in seen:
            seen.add(i)
            rows.append((i, e.index, e.kind, D))

    for e in result.events:
        if e.kind in ge.FEATURE_KINDS:
            add(e.near_index if side == "near" else e.next_index, e, math.nan if e.D is None else e.D)
        elif gaps and e.kind == "gap" and e.last_index is not None and e.range == math.inf:
            add(e.last_index, e, math.nan)
        elif gaps and e.kind == "resume" and ranges[e.index - 1] == math.inf:
            add(e.index, e, math.nan)
    index = np.array([r[0] for r in rows], dtype=np.int64)
    xy = scan.points()[index] if rows else np.zeros((0, 2))
    return Features(
        index=index,
        event_index=np.array([r[1] for r in rows], dtype=np.int64),
        kind=np.array([r[2] for r in rows], dtype="<U8"),
        bearing=scan.bearings[index],
        range=ranges[index],
        xy=xy,
        D=np.array([r[3] for r in rows], dtype=np.float64),
    )


def free_features(scan: ge.Scan, side: str = "near", gaps: bool = True) -> Features:
    """The features the ``null`` detector gives on ``scan``: its free edges."""
    return features_from_events(scan, ge.detect_scan(scan, detector="null"), side, gaps)


def free_mask(features: Features, free: Features) -> np.ndarray:
    """(m,) bool: which of ``features`` lie on a sample where ``free`` has one."""
    return np.isin(features.index, free.index)
