"""Windows of scans along a real trajectory: the poses of one repeatability window.

How windows are chosen
----------------------
Greedy along the path, then cut into consecutive blocks (:func:`choose_windows`):

1. *Travel* is the path length of the robot poses (``Scan.pose`` x, y: VERTEX2 when
   the log has them), summed over consecutive scans of the log — all of them, not
   only the chosen ones.
2. The *chain*: the first scan with a pose is chosen; after it, each scan whose travel
   since the last chosen scan is at least ``spacing`` (default 1 m; 1e-9 m
   tolerance for rounding) is chosen too.  Consecutive chain scans are therefore at
   least ``spacing`` of travel apart (and usually less than ``spacing`` plus one
   scan-to-scan step: fr079's median step is 0.31 m).
3. Window ``w`` is the chain scans ``w·stride … w·stride + window − 1``.  The default
   ``stride = window`` gives non-overlapping windows, each starting ``spacing`` of
   travel after the previous one ended; ``stride < window`` gives overlapping ones
   (``stride = 1``: a sliding window).  A trailing part shorter than ``window`` is
   dropped.  ``max_windows`` stops reading once that many windows are full.

Travel, not straight-line distance: a robot that turns on the spot travels nothing
and contributes no new window scan; one that drives back and forth does.
"""

from __future__ import annotations

import math

import numpy as np

import gradedge as ge
from gradedge.experiments.sources.log_config import WindowConfig

__all__ = ["TRAVEL_TOLERANCE", "Chain", "choose_windows", "scan_index", "no_window_reason", "visible_in_scan"]

#: Travel shortfall tolerated when comparing with ``spacing`` (m): sums of steps round.
TRAVEL_TOLERANCE = 1e-9


class Chain:
    """Streaming form of steps 1–2 of the window rule: offer scans in log order."""

    def __init__(self, spacing: float):
        self.spacing = spacing
        self.travel = 0.0  # path length from the first posed scan (m)
        self._last_xy = None
        self._chosen_at = None  # travel of the last chosen scan

    def offer(self, xy) -> bool:
        """Add the next scan's robot position (m); True when it joins the chain."""
        x, y = float(xy[0]), float(xy[1])
        if self._last_xy is not None:
            self.travel += math.hypot(x - self._last_xy[0], y - self._last_xy[1])
        self._last_xy = (x, y)
        if self._chosen_at is None or self.travel - self._chosen_at >= self.spacing - TRAVEL_TOLERANCE:
            self._chosen_at = self.travel
            return True
        return False


def choose_windows(positions, spacing: float = 1.0, window: int = 5, stride: int | None = None,
                   max_windows: int | None = None) -> list[tuple[int, ...]]:
    """Windows of scans along a trajectory (the rule of the module docstring).

    Parameters
    ----------
    positions : (n, 2) float
        Robot positions (m) of the log's scans in order.
    spacing : float
        Least travel between consecutive scans of a window (m), >= 0.
    window : int
        Scans per window, >= 2.
    stride : int, optional
        Chain scans between the starts of consecutive windows; default ``window``
        (non-overlapping).
    max_windows : int, optional

    Returns
    -------
    list of tuple of int
        Each window as indices into ``positions``, increasing.
    """
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 2:
        raise ValueError(f"positions must have shape (n, 2), got {pos.shape}")
    if not np.all(np.isfinite(pos)):
        raise ValueError("positions must be finite (m)")
    cfg = WindowConfig(spacing, window, stride, max_windows)
    chain_rule = Chain(cfg.spacing)
    chain = [i for i, p in enumerate(pos) if chain_rule.offer(p)]
    out = []
    start = 0
    while start + cfg.window <= len(chain) and (cfg.max_windows is None or len(out) < cfg.max_windows):
        out.append(tuple(chain[start:start + cfg.window]))
        start += cfg.stride
    return out


def scan_index(scan: ge.Scan, fallback: int) -> int:
    return int(scan.meta.get("index", fallback))


def no_window_reason(path, n_scans: int, travel: float, wcfg, stats) -> str:
    """Why a log gives no window, naming the cause and the fix that fits it: poses that
    never move because their stamps repeat (a writer's bug: the poses at a stamp already
    seen are ignored, ``read.ignored``), poses that never move, scans outside the poses'
    time range (``read.dropped``), or too little travel for the spacing."""
    repeated = sum(n for key, n in (stats.ignored or {}).items() if "repeated stamp" in key)
    head = f"{path}: {n_scans} scans over {travel:.2f} m of travel give no window of {wcfg.window} scans"
    if travel < 1e-9 and repeated:
        return (f"{head}: the poses never move because their stamps repeat — {repeated} poses at a stamp already "
                f"seen were ignored (read.ignored); the log's pose stamps are broken: fix them where it was written")
    if travel < 1e-9:
        return f"{head}: the poses never move (a robot standing still); repeatability needs scans from other places"
    if stats.dropped and n_scans < wcfg.window:
        return (f"{head}: {stats.dropped} scans fell outside the poses' time range and were left out "
                f"(read.dropped); check the pose topic (--pose-topic) and the stamps")
    return (f"{head} >= {wcfg.spacing:g} m apart (needs >= {(wcfg.window - 1) * wcfg.spacing:g} m of travel); "
            f"lower --spacing or --window")


def visible_in_scan(points: np.ndarray, scan_xy, heading: float, angle_min: float, angle_increment: float,
                    ranges: np.ndarray, tolerance: float = 0.1) -> np.ndarray:
    """(k,) bool: which world ``points`` (k, 2) a real scan would see — inside its field
    of view, and not behind its return along their bearing by more than ``tolerance``
    (m).  The return is the nearest sample's; a no-return (+inf, REP 117) sees through
    to the sensor's range, a NaN or −inf sample sees nothing.  For real logs, where no
    mesh says what is visible from where: scan j itself says it."""
    points = np.asarray(points, dtype=np.float64)
    d = points - np.asarray(scan_xy, dtype=np.float64)[None, :2]
    dist = np.hypot(d[:, 0], d[:, 1])
    # the bearing from the first beam, in [-γ/2, 2π - γ/2): a field of view of any
    # width (a 270° scanner's too) is one interval from 0 there
    bearing = np.arctan2(d[:, 1], d[:, 0]) - heading - angle_min
    half = 0.5 * angle_increment
    bearing = np.mod(bearing + half, 2.0 * math.pi) - half
    n = len(ranges)
    k = np.rint(bearing / angle_increment).astype(np.int64)
    full = n * angle_increment >= 2.0 * math.pi - 1e-9
    if full:
        k %= n
        inside = np.ones(len(points), dtype=bool)
    else:
        inside = (k >= 0) & (k < n)
        k = np.clip(k, 0, n - 1)
    r = np.asarray(ranges, dtype=np.float64)[k]
    with np.errstate(invalid="ignore"):
        seen = np.where(np.isposinf(r), True, dist <= r + tolerance)
    return inside & seen & ~np.isnan(r) & ~np.isneginf(r)
