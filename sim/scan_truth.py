"""Per-scan truth: the true discontinuities one simulated sweep sees.

From the per-sample truth of a simulated :class:`gradedge.Scan` (``true_range``,
``object_id``, ``hit_normal``), every pair of neighbouring samples ``(i, i+1)``
(and ``(n-1, 0)`` for a full sweep) is classified:

jump
    Both returned but on different objects, or on the same object with ranges
    differing by more than ``jump_ratio · γ · min(r_i, r_{i+1})`` (a continuous
    surface seen at incidence ψ changes range by about ``r γ tan ψ`` per sample, so
    the default ratio 10 calls surfaces steeper than ψ ≈ 84° a jump).  Two records:
    ``side="near"`` at the nearer sample (the occluding edge) and ``side="far"`` at
    the farther one (where the shadow starts).
sky
    One returned, the other had no true return (miss or beyond ``range_max``):
    one record ``side="sky"`` at the sample that returned.
crease
    Same object, no jump, surface normals turning by more than ``crease_deg``
    (default ``gradedge.scenes.meshes.CREASE_DEG``, 30°, the angle a mesh object's truth
    creases are taken at): one record ``side="crease"`` at sample i (``other`` = i+1).

View dependence: the far side of a jump (shadow start) always moves with the
sensor.  A near or sky edge is *view-independent* when it lies at one of the
scene's true discontinuities (``scene.truth``: wall ends and corners, enclosure
opening, building and car corners, posts) of the same object, within
``max(0.02 m, 1.5 × local sample spacing) + radius``; otherwise it is a silhouette
(a trunk, a bump of the rock) and view-dependent.  A crease is a property of the
surface and view-independent, except on trees and posts, whose facets only
approximate a smooth surface.

``scene.truth`` is given in the plane z = ``scene.scan_height``, the height the
ladar scans at by default (``LadarConfig.sensor_height=None``).  A scan taken at
another height (``scan.meta["sensor_height"]``, else ``scan.origin[2]``) is
refused: its truth needs the scene built at that height
(``gradedge.scenes.load(name, scan_height=h)``), so that the scan, its truth and
:func:`gradedge.sim.truth_visibility` use one height.  For a tilted scan (elevation ≠ 0)
the matching is only as good as the objects are vertical (walls, enclosure,
blocks, trunks are; the rock face is not).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gradedge import Scan
from gradedge.scenes import Scene
from gradedge.scenes.meshes import CREASE_DEG

__all__ = ["ScanTruth", "scan_truth", "scan_sensor_height"]

# Sensor and truth heights agree when closer than this (m): rounding only.
_HEIGHT_TOL = 1e-9


def scan_sensor_height(scan: Scan) -> float | None:
    """The sensor height (m) a scan was taken at: ``meta["sensor_height"]`` (recorded
    by :meth:`gradedge.sim.Ladar.scan`), else ``origin[2]``; None if neither is known."""
    h = scan.meta.get("sensor_height") if scan.meta else None
    if h is None and scan.origin is not None and len(scan.origin) == 3:
        h = scan.origin[2]
    return None if h is None else float(h)


@dataclass(frozen=True, eq=False)
class ScanTruth:
    """The true discontinuities of one scan, sorted by sample index.

    Attributes (m records)
    ----------------------
    index : (m,) int
        Sample the record is at.
    other : (m,) int
        The neighbouring sample across the edge.
    kind : (m,) str
        "jump", "sky" or "crease".
    side : (m,) str
        "near" / "far" (jump), "sky", "crease".
    view_dependent : (m,) bool
    point : (m, 2) float
        World-plane point of the true hit of ``index`` (m).
    range : (m,) float
        True range of ``index`` (m).
    object_id : (m,) int
        Object index of ``index``'s hit.
    label : (m,) str
        Object class of ``index``'s hit ("wall", "tree", ...).
    truth_index : (m,) int
        Index into ``scene.truth`` of the matching view-independent point, -1 if none.
    truth_kind : (m,) str
        ``scene.truth.kind`` of that point ("end", "corner", "opening", "post"), "" if none.
    turn : (m,) float
        Crease: angle between the normals (rad); NaN otherwise.
    """

    index: np.ndarray
    other: np.ndarray
    kind: np.ndarray
    side: np.ndarray
    view_dependent: np.ndarray
    point: np.ndarray
    range: np.ndarray
    object_id: np.ndarray
    label: np.ndarray
    truth_index: np.ndarray
    truth_kind: np.ndarray
    turn: np.ndarray

    def __len__(self) -> int:
        return int(self.index.shape[0])

    def select(self, mask: np.ndarray) -> "ScanTruth":
        """The records where ``mask`` (m,) bool is true."""
        return ScanTruth(**{k: getattr(self, k)[mask] for k in self.__dataclass_fields__})

    @property
    def view_independent(self) -> "ScanTruth":
        return self.select(~self.view_dependent)


def scan_truth(scan: Scan, scene: Scene, crease_deg: float = CREASE_DEG, jump_ratio: float = 10.0) -> ScanTruth:
    """Classify the true discontinuities of ``scan`` (see module docstring).

    ``scan`` must carry simulator truth (``true_range``, ``object_id``,
    ``hit_normal``) and come from ``scene``, at its ``scan_height``.
    """
    if scan.true_range is None or scan.object_id is None or scan.hit_normal is None:
        raise ValueError("scan_truth needs a simulated scan with true_range, object_id and hit_normal")
    height = scan_sensor_height(scan)
    if height is not None and abs(height - scene.scan_height) > _HEIGHT_TOL:
        raise ValueError(f"scan: taken at sensor height {height:g} m, but scene {scene.name!r} has its truth at "
                         f"scan_height {scene.scan_height:g} m; load the scene with scan_height={height:g} "
                         f"(scenes.load(..., scan_height=...)) or scan with sensor_height=None")
    if not (crease_deg > 0.0 and jump_ratio > 0.0):
        raise ValueError(f"crease_deg and jump_ratio must be > 0, got {crease_deg!r}, {jump_ratio!r}")
    n = len(scan)
    r = scan.true_range
    obj = scan.object_id
    ret = (obj >= 0) & np.isfinite(r) & (r <= scan.range_max)
    pts = scan.points(np.where(ret, r, np.nan))
    i = np.arange(n - 1)
    full = bool(scan.meta.get("full_sweep", False)) or abs(n * scan.angle_increment - 2.0 * math.pi) < 1e-9
    if full:
        i = np.arange(n)
    j = (i + 1) % n
    gamma = scan.angle_increment
    both = ret[i] & ret[j]
    with np.errstate(invalid="ignore"):
        jump = both & ((obj[i] != obj[j]) | (np.abs(r[i] - r[j]) > jump_ratio * gamma * np.minimum(r[i], r[j])))
        sky = ret[i] ^ ret[j]
        cosang = np.clip(np.einsum("ij,ij->i", scan.hit_normal[i], scan.hit_normal[j]), -1.0, 1.0)
        turn = np.arccos(cosang)
    crease = both & ~jump & (turn > math.radians(crease_deg))

    rows = []  # (index, other, kind, side, turn)
    for a, b in zip(i[jump], j[jump]):
        near, far = (a, b) if r[a] <= r[b] else (b, a)
        rows.append((near, far, "jump", "near", math.nan))
        rows.append((far, near, "jump", "far", math.nan))
    for a, b in zip(i[sky], j[sky]):
        rows.append((a, b, "sky", "sky", math.nan) if ret[a] else (b, a, "sky", "sky", math.nan))
    for a, b, t in zip(i[crease], j[crease], turn[crease]):
        rows.append((a, b, "crease", "crease", float(t)))
    rows.sort(key=lambda row: (row[0], row[1]))

    labels = scene.labels
    T = scene.truth
    m = len(rows)
    index = np.array([row[0] for row in rows], dtype=np.int64)
    other = np.array([row[1] for row in rows], dtype=np.int64)
    kind = np.array([row[2] for row in rows], dtype="<U6")
    side = np.array([row[3] for row in rows], dtype="<U6")
    turn_out = np.array([row[4] for row in rows], dtype=np.float64)
    truth_index = np.full(m, -1, dtype=np.int64)
    view_dep = np.zeros(m, dtype=bool)
    for k in range(m):
        a, b = index[k], other[k]
        if side[k] == "far":
            view_dep[k] = True
        o = obj[a]
        cand = np.flatnonzero(T.object_index == o) if len(T) else np.empty(0, dtype=np.int64)
        if cand.size:
            # local spacing: to the neighbour on the same surface, away from the edge
            inward = (a - (b - a)) % n if full else a - (b - a)
            if 0 <= inward < n and ret[inward] and obj[inward] == o:
                spacing = float(np.linalg.norm(pts[a] - pts[inward]))
            else:
                spacing = r[a] * gamma
            probe = [pts[a]] + ([pts[b]] if side[k] == "crease" else [])
            d = np.min([np.linalg.norm(T.points[cand] - q, axis=1) for q in probe], axis=0)
            tol = max(0.02, 1.5 * spacing) + T.radius[cand]
            ok = d <= tol
            if ok.any():
                truth_index[k] = cand[ok][np.argmin(d[ok])]
        if side[k] in ("near", "sky"):
            view_dep[k] = truth_index[k] < 0
        elif side[k] == "crease":
            view_dep[k] = labels[o] in ("tree", "post")
    return ScanTruth(
        index=index,
        other=other,
        kind=kind,
        side=side,
        view_dependent=view_dep,
        point=pts[index] if m else np.empty((0, 2)),
        range=r[index] if m else np.empty(0),
        object_id=obj[index] if m else np.empty(0, dtype=np.int64),
        label=np.array([labels[o] for o in obj[index]], dtype="<U10") if m else np.empty(0, dtype="<U10"),
        truth_index=truth_index,
        truth_kind=np.array([T.kind[t] if t >= 0 else "" for t in truth_index], dtype="<U8"),
        turn=turn_out,
    )
