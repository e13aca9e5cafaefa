"""3-D truth: the true edges of a scene's meshes and where a multi-beam sensor's rings cross them.

The 3-D counterpart of :mod:`gradedge.sim.scan_truth` (a 2-D sweep's per-sample truth).
:func:`scene_edges` gives the view-independent edges of the meshes: creases (adjacent
faces at more than ``crease_deg``; classed ``vertical`` — building and wall corners
and ends, ``top`` — roof lines and wall tops, else ``crease``) and the feet of the
objects on the ground (``foot``: an object's bottom outline lifted onto the terrain,
a concave crease no single mesh has); :func:`silhouette_edges`, per sensor origin, the
silhouettes (an edge between a face turned to the sensor and one turned away; the
trunks' outlines).  A ring sees an edge where its cone crosses it
(:func:`ring_crossings`: the intersections of the ring's elevation cone with each edge
segment) and the point is in range with a clear line of sight (:func:`visible_points`).

Truth needs a level sensor (each ring a cone about the vertical).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["EDGE_KINDS", "Edges", "SweepTruth", "scene_edges", "silhouette_edges", "ring_crossings", "visible_points",
           "sweep_truth"]


#: Kinds of true 3-D edges.
EDGE_KINDS = ("vertical", "top", "crease", "foot", "silhouette")


# --------------------------------------------------------------------------- truth
@dataclass(frozen=True, eq=False)
class Edges:
    """Line segments of true discontinuities.

    ``a``, ``b`` (e, 3) float: ends (m, world); ``object_index`` (e,) int; ``label``
    (e,) str: the object's class; ``kind`` (e,) str, one of :data:`EDGE_KINDS`.
    """

    a: np.ndarray
    b: np.ndarray
    object_index: np.ndarray
    label: np.ndarray
    kind: np.ndarray

    def __len__(self):
        return int(self.a.shape[0])

    @staticmethod
    def concat(parts: list["Edges"]) -> "Edges":
        parts = [p for p in parts if len(p)]
        if not parts:
            return Edges(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, np.int64), np.zeros(0, "<U10"),
                         np.zeros(0, "<U10"))
        return Edges(*(np.concatenate([getattr(p, f) for p in parts]) for f in ("a", "b", "object_index", "label",
                                                                                  "kind")))


def _ground_height(scene):
    """A function (x, y) -> ground height (m) from the scene's terrain objects (max over
    them; 0 where there is none), by bilinear interpolation of their height grids."""
    grounds = [o for o in scene.objects if o.kind == "terrain"]

    def height(x, y):
        h = np.zeros_like(np.asarray(x, dtype=np.float64))
        for o in grounds:
            gx, gy, z = o.info["grid_x"], o.info["grid_y"], o.info["heights"]
            ox, oy, yaw = o.pose
            c, s = math.cos(yaw), math.sin(yaw)
            u = c * (x - ox) + s * (y - oy)  # world -> local
            v = -s * (x - ox) + c * (y - oy)
            inside = (u >= gx[0]) & (u <= gx[-1]) & (v >= gy[0]) & (v <= gy[-1])
            i = np.clip(np.searchsorted(gx, u) - 1, 0, len(gx) - 2)
            j = np.clip(np.searchsorted(gy, v) - 1, 0, len(gy) - 2)
            fu = np.clip((u - gx[i]) / (gx[i + 1] - gx[i]), 0, 1)
            fv = np.clip((v - gy[j]) / (gy[j + 1] - gy[j]), 0, 1)
            hz = (z[i, j] * (1 - fu) * (1 - fv) + z[i + 1, j] * fu * (1 - fv) + z[i, j + 1] * (1 - fu) * fv
                  + z[i + 1, j + 1] * fu * fv)
            h = np.where(inside, np.maximum(h, hz), h)
        return h

    return height


def scene_edges(scene, crease_deg: float = 60.0, foot_step: float = 0.5) -> Edges:
    """The view-independent true edges of ``scene``: creases and feet (module docstring).

    Ground objects (kind ``terrain``) have no edges of their own.  Crease edges whose
    two ends lie at or below z = 0.01 m are an object's bottom outline: they become
    ``foot`` edges, cut to at most ``foot_step`` (m) and lifted onto the ground.
    """
    limit = math.radians(crease_deg)
    height = _ground_height(scene)
    parts = []
    for idx, o in enumerate(scene.objects):
        if o.kind == "terrain":
            continue
        m = o.mesh
        ang = m.face_adjacency_angles
        sel = ang > limit
        e = m.face_adjacency_edges[sel]
        V = np.asarray(m.vertices)
        a, b = V[e[:, 0]], V[e[:, 1]]
        bottom = (a[:, 2] <= 0.01) & (b[:, 2] <= 0.01)
        d = b - a
        length = np.linalg.norm(d, axis=1)
        vertical = np.abs(d[:, 2]) >= 0.9 * length
        top = ~vertical & (np.minimum(a[:, 2], b[:, 2]) >= float(V[:, 2].max()) - 0.05)
        kind = np.where(vertical, "vertical", np.where(top, "top", "crease"))
        keep = ~bottom
        parts.append(Edges(a[keep], b[keep], np.full(int(keep.sum()), idx), np.full(int(keep.sum()), o.label),
                           kind[keep].astype("<U10")))
        # feet: the bottom outline, cut and lifted onto the ground
        fa, fb = a[bottom], b[bottom]
        if fa.shape[0]:
            n_cut = np.maximum(1, np.ceil(np.linalg.norm(fb - fa, axis=1) / foot_step)).astype(np.int64)
            rep = np.repeat(np.arange(fa.shape[0]), n_cut)
            k = np.concatenate([np.arange(c) for c in n_cut])
            t0, t1 = (k / n_cut[rep])[:, None], ((k + 1) / n_cut[rep])[:, None]
            p0 = fa[rep] + t0 * (fb[rep] - fa[rep])
            p1 = fa[rep] + t1 * (fb[rep] - fa[rep])
            p0[:, 2] = height(p0[:, 0], p0[:, 1])
            p1[:, 2] = height(p1[:, 0], p1[:, 1])
            parts.append(Edges(p0, p1, np.full(rep.shape[0], idx), np.full(rep.shape[0], o.label),
                               np.full(rep.shape[0], "foot", dtype="<U10")))
    return Edges.concat(parts)


def silhouette_edges(scene, origin, crease_deg: float = 60.0) -> Edges:
    """Edges between a face turned to ``origin`` ((3,) m) and one turned away, that are
    no crease (those are in :func:`scene_edges`) and not at an object's bottom."""
    origin = np.asarray(origin, dtype=np.float64)
    limit = math.radians(crease_deg)
    parts = []
    for idx, o in enumerate(scene.objects):
        if o.kind == "terrain":
            continue
        m = o.mesh
        adj = m.face_adjacency
        N = m.face_normals
        C = m.triangles_center
        facing = np.einsum("ij,ij->i", N, C - origin) < 0.0
        sel = (facing[adj[:, 0]] != facing[adj[:, 1]]) & (m.face_adjacency_angles <= limit)
        e = m.face_adjacency_edges[sel]
        V = np.asarray(m.vertices)
        a, b = V[e[:, 0]], V[e[:, 1]]
        keep = ~((a[:, 2] <= 0.01) & (b[:, 2] <= 0.01))
        n = int(keep.sum())
        parts.append(Edges(a[keep], b[keep], np.full(n, idx), np.full(n, o.label),
                           np.full(n, "silhouette", dtype="<U10")))
    return Edges.concat(parts)


def ring_crossings(edges: Edges, origin, elevations) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where each ring's cone crosses the edges.

    Ring ``k`` of a level sensor at ``origin`` ((3,) m) sweeps the cone of points at
    elevation ``elevations[k]`` (rad) seen from there.  On the segment
    ``p(t) = a + t (b - a)``, t in [0, 1], the cone is
    ``(z(t) - z_o)² = tan² e · |p_xy(t) - o_xy|²`` with ``z(t) - z_o`` of the sign of e:
    a quadratic in t, solved per edge and ring.

    Returns
    -------
    points : (c, 3) float
        Crossing points (m).
    edge : (c,) int
        Index of the edge crossed.
    ring : (c,) int
        Ring index.
    """
    o = np.asarray(origin, dtype=np.float64)
    A = edges.a - o
    D = edges.b - edges.a
    pts, eidx, ridx = [], [], []
    Dxy2 = D[:, 0] ** 2 + D[:, 1] ** 2
    AD = A[:, 0] * D[:, 0] + A[:, 1] * D[:, 1]
    Axy2 = A[:, 0] ** 2 + A[:, 1] ** 2
    for k, e in enumerate(elevations):
        T2 = math.tan(e) ** 2
        c2 = D[:, 2] ** 2 - T2 * Dxy2
        c1 = 2.0 * (A[:, 2] * D[:, 2] - T2 * AD)
        c0 = A[:, 2] ** 2 - T2 * Axy2
        with np.errstate(invalid="ignore", divide="ignore"):
            disc = c1 * c1 - 4.0 * c2 * c0
            quad = np.abs(c2) > 1e-12 * (np.abs(c1) + np.abs(c0) + 1e-300)
            sq = np.sqrt(np.maximum(disc, 0.0))
            r1 = np.where(quad, (-c1 - sq) / (2.0 * c2), -c0 / c1)
            r2 = np.where(quad, (-c1 + sq) / (2.0 * c2), np.nan)
            r2 = np.where(r2 == r1, np.nan, r2)  # a double root (the horizontal ring, a tangent) counts once
        ok_disc = ~quad | (disc >= 0.0)
        for r in (r1, r2):
            good = ok_disc & np.isfinite(r) & (r >= 0.0) & (r <= 1.0)
            i = np.flatnonzero(good)
            if i.size == 0:
                continue
            p = edges.a[i] + r[i, None] * D[i]
            dz = p[:, 2] - o[2]
            good2 = (np.sign(dz) == np.sign(e)) | (np.abs(dz) < 1e-9)  # the cone's own nappe
            pts.append(p[good2])
            eidx.append(i[good2])
            ridx.append(np.full(int(good2.sum()), k))
    if not pts:
        return np.zeros((0, 3)), np.zeros(0, np.int64), np.zeros(0, np.int64)
    return np.concatenate(pts), np.concatenate(eidx), np.concatenate(ridx)


def visible_points(world, origin, points, range_min: float, range_max: float, margin: float = 0.05) -> np.ndarray:
    """(c,) bool: ``points`` ((c, 3) m) in range from ``origin`` with nothing in the way
    (a segment to ``margin`` m short of the point meets no surface)."""
    o = np.asarray(origin, dtype=np.float64)
    d = points - o
    dist = np.linalg.norm(d, axis=1)
    ok = (dist >= range_min) & (dist <= range_max) & (dist > 2 * margin)
    out = np.zeros(points.shape[0], bool)
    i = np.flatnonzero(ok)
    if i.size:
        ends = o + d[i] * ((dist[i] - margin) / dist[i])[:, None]
        hits = world.cast_segments(np.broadcast_to(o, (i.size, 3)).copy(), ends)
        out[i] = ~np.isfinite(hits.distance)
    return out


@dataclass(frozen=True, eq=False)
class SweepTruth:
    """What one sweep sees of the true edges: ``points`` (c, 3) m, the crossings of the
    rings with the edges in range and in sight; ``ring`` (c,) int; ``kind`` (c,) str
    (:data:`EDGE_KINDS`); ``label`` (c,) str, the object's class."""

    points: np.ndarray
    ring: np.ndarray
    kind: np.ndarray
    label: np.ndarray


def sweep_truth(world, scene, origin, elevations, range_min: float, range_max: float, crease_deg: float = 60.0,
                edges: Edges | None = None) -> SweepTruth:
    """The true edges a level sensor at ``origin`` ((3,) m) sees with rings at
    ``elevations`` (rad): the scene's edges (``edges``, :func:`scene_edges` at
    ``crease_deg`` when None) and this origin's silhouettes, crossed by each ring's cone
    (:func:`ring_crossings`), in range and in sight (:func:`visible_points`)."""
    edges = scene_edges(scene, crease_deg) if edges is None else edges
    allowed = Edges.concat([edges, silhouette_edges(scene, origin, crease_deg)])
    pts, eidx, ring = ring_crossings(allowed, origin, elevations)
    seen = visible_points(world, origin, pts, range_min, range_max)
    return SweepTruth(pts[seen], ring[seen], allowed.kind[eidx[seen]], allowed.label[eidx[seen]])
