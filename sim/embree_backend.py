"""The Embree ray casting backend of :class:`gradedge.sim.World` (``backend="embree"``).

Embree (through the optional ``embreex`` package, in float32) picks the triangle each
ray meets first; the distance is then recomputed in float64 on that triangle's plane,
``t = n·(v0 − o) / n·d``, which is what an exact intersection gives, so a hit agrees
with PyBullet's to ~1e-12 m wherever both pick the same triangle
(``tests/unit/sim/test_embree.py``).

Around the bare Embree call (``EmbreeScene.run``) a cast does only this: the rays to
float32 (two numpy conversions), then one pass over the rays, :func:`finish`, that
gathers each hit's row of one contiguous table of the scene's triangles
(:attr:`EmbreeCaster.planes`, indexed by a global primitive id) and writes distance,
object and normal.  The pass is compiled (``_embree_hits.c``, optional, an exact port of
:func:`finish_numpy`): :data:`KERNEL` is ``"c"`` when it is built and
``GRADEDGE_KERNEL=python`` is not set, else ``"python"``.  Both give the same bits
(``tests/unit/sim/test_embree_pinned.py``); ``benchmarks/raycast.py`` times the cast
against the bare call.
"""

from __future__ import annotations

import math
import os

import numpy as np

try:  # the optional compiled pass (setup.py; exact port of finish_numpy)
    from gradedge.sim import _embree_hits

    #: Why :mod:`gradedge.sim._embree_hits` is not used, or ``None`` when it is importable.
    EMBREE_HITS_UNAVAILABLE: str | None = None
except ImportError as exc:  # not built (no C compiler at install): numpy's pass
    _embree_hits = None
    EMBREE_HITS_UNAVAILABLE = str(exc) or "not built"

__all__ = ["EmbreeCaster", "finish", "finish_numpy", "KERNEL", "EMBREE_HITS_UNAVAILABLE", "PLANE_COLUMNS"]

#: "c": :func:`finish` runs the compiled pass; "python": :func:`finish_numpy` (read at each
#: call: the tests switch it).
KERNEL = "c" if _embree_hits is not None and os.environ.get("GRADEDGE_KERNEL", "auto") != "python" else "python"

#: The columns of :attr:`EmbreeCaster.planes`, per triangle: its normal n = (v1 − v0) × (v2 − v0)
#: (not normalised; m²), its vertex v0 (m, world frame) and its unit normal.
PLANE_COLUMNS = ("nx", "ny", "nz", "v0x", "v0y", "v0z", "ux", "uy", "uz")


def finish(planes: np.ndarray, geom_offset: np.ndarray, geom_object: np.ndarray, geom: np.ndarray,
           prim: np.ndarray, origins: np.ndarray, directions: np.ndarray, lengths: np.ndarray):
    """Object, distance and normal of each ray from the triangle Embree picked.

    Parameters
    ----------
    planes : (f, 9) float64, C-contiguous
        The triangles' table (:data:`PLANE_COLUMNS`).
    geom_offset, geom_object : (g + 1,) int64
        Per Embree geometry: the row of its first triangle in ``planes`` and its object
        index; the last entry (geometry -1, a miss) is 0 and -1.
    geom, prim : (n,) int32
        Embree's geometry and primitive ids (-1: a miss).
    origins : (n, 3) or (1, 3) float64
        Ray starts (m), one per ray or one for all.
    directions : (n, 3) float64
        Directions (unit for ``t`` to be a distance in m).
    lengths : (n,) or (1,) float64
        Rays end there (m); an exact ``t`` beyond is a miss.

    Returns
    -------
    object_id (n,) int64 (-1 miss), distance (n,) float64 (``+inf`` miss), normal
    (n, 3) float64 (unit, facing the ray's start; NaN miss).
    """
    if KERNEL != "c" or _embree_hits is None:
        return finish_numpy(planes, geom_offset, geom_object, geom, prim, origins, directions, lengths)
    n = geom.shape[0]
    dist, obj, normal = np.empty(n), np.empty(n, dtype=np.int64), np.empty((n, 3))
    _embree_hits.finish(planes, geom_offset, geom_object, geom, prim, origins, directions, lengths, dist, obj, normal)
    return obj, dist, normal


def finish_numpy(planes: np.ndarray, geom_offset: np.ndarray, geom_object: np.ndarray, geom: np.ndarray,
                 prim: np.ndarray, origins: np.ndarray, directions: np.ndarray, lengths: np.ndarray):
    """:func:`finish` in numpy: the reference of the compiled pass.

    Each dot product of three is summed ``(x0 y0 + x2 y2) + x1 y1``: the order in which
    numpy's ``einsum("ij,ij->i")`` sums three products, which the backend's first float64
    version used (``tests/fixtures/embree_hits.npz`` pins its output).
    """
    n = geom.shape[0]
    idx = np.flatnonzero(geom >= 0)
    g = geom[idx]
    P = planes.take(geom_offset[g] + prim[idx], axis=0)  # (k, 9): one gather
    d = directions.take(idx, axis=0)
    nx, ny, nz = P[:, 0], P[:, 1], P[:, 2]
    den = nx * d[:, 0]  # Embree's plane times the direction, n·d
    den += nz * d[:, 2]
    den += ny * d[:, 1]
    if origins.shape[0] == 1:
        ox, oy, oz = (float(v) for v in origins[0])
    else:
        q = origins.take(idx, axis=0)
        ox, oy, oz = q[:, 0], q[:, 1], q[:, 2]
    num = nx * (P[:, 3] - ox)  # n·(v0 − o)
    num += nz * (P[:, 5] - oz)
    num += ny * (P[:, 4] - oy)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = num / den
    length = lengths[0] if lengths.shape[0] == 1 else lengths[idx]
    ok = (t > 0.0) & (t <= length)  # NaN fails both
    if lengths.shape[0] > 1 or not math.isfinite(length):
        ok &= np.isfinite(t)
    hit = idx[ok]
    dist = np.full(n, math.inf)
    dist[hit] = t[ok]
    obj = np.full(n, -1, dtype=np.int64)
    obj[hit] = geom_object[g[ok]]
    flip = np.where(den[ok] > 0.0, -1.0, 1.0)  # face the ray's start, as PyBullet does
    unit = P.compress(ok, axis=0)[:, 6:9]
    turned = np.empty((hit.shape[0], 3))
    for j in range(3):  # column by column: numpy broadcasts over rows of 3 slowly
        np.multiply(unit[:, j], flip, out=turned[:, j])
    normal = np.full((n, 3), np.nan)
    # rows copied whole, as 24-byte items: 2-3 times faster than numpy's row scatter
    np.put(normal.view("V24").reshape(n), hit, turned.view("V24").reshape(-1))
    return obj, dist, normal


class EmbreeCaster:
    """A scene's triangles in one Embree scene, and their float64 table.

    One embreex triangle mesh per object (geometry ids in object order, objects without
    faces skipped), in float32 about the scene's centre (Embree works in single
    precision: centring keeps its rounding ~1e-6 of the scene's half-size).

    Parameters
    ----------
    objects : sequence of scene objects
        Each with ``vertices`` (v, 3) float (m) and ``faces`` (f, 3) int
        (:class:`gradedge.scenes.Scene`'s objects).
    triangles : list of (f, 3, 3) float64
        Each object's ``vertices[faces]`` (m), as :class:`gradedge.sim.World` holds them.

    Attributes
    ----------
    centre : (3,) float64
        The centre (m) of the scene's box, subtracted from every float32 coordinate.
    planes : (F, 9) float64
        One row per triangle of the scene, geometry by geometry (:data:`PLANE_COLUMNS`).
    geom_offset, geom_object : (G + 1,) int64
        Per Embree geometry its first row in ``planes`` and its object index; a last
        entry 0, -1 for Embree's geometry id -1 (a miss).
    """

    def __init__(self, objects, triangles: list[np.ndarray]):
        from embreex import rtcore_scene  # ImportError without the embree extra: World says which
        from embreex.mesh_construction import TriangleMesh

        tris = list(triangles)
        allv = np.concatenate([T.reshape(-1, 3) for T in tris if T.shape[0]]) if tris else np.zeros((1, 3))
        self.centre = 0.5 * (allv.min(axis=0) + allv.max(axis=0))
        self._escene = rtcore_scene.EmbreeScene()
        geom_obj, offsets = [], [0]
        for i, obj in enumerate(objects):
            if len(obj.faces) == 0:
                continue
            V = (np.asarray(obj.vertices, dtype=np.float64) - self.centre).astype(np.float32)
            TriangleMesh(scene=self._escene, vertices=V, indices=np.asarray(obj.faces, dtype=np.int32))
            geom_obj.append(i)
            offsets.append(offsets[-1] + len(obj.faces))
        self.geom_object = np.array(geom_obj + [-1], dtype=np.int64)
        self.geom_offset = np.array(offsets[:-1] + [0], dtype=np.int64)
        T = np.concatenate([tris[i] for i in geom_obj]) if geom_obj else np.zeros((0, 3, 3))
        n = np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0])
        self.planes = np.empty((T.shape[0], 9))
        self.planes[:, 0:3] = n
        self.planes[:, 3:6] = T[:, 0]
        with np.errstate(invalid="ignore", divide="ignore"):  # a degenerate face: NaN, and never a hit (n·d = 0)
            self.planes[:, 6:9] = n / np.linalg.norm(n, axis=1)[:, None]

    def close(self) -> None:
        """Free the Embree scene (idempotent)."""
        self._escene = None

    def run(self, origins: np.ndarray, directions: np.ndarray, far) -> dict:
        """The bare Embree call on float32 rays, as :meth:`cast` makes it: ``origins`` and
        ``directions`` (n, 3) float32 (about :attr:`centre`), ``far`` a float or (n,)
        float32 (overwritten).  Returns embreex's dict (``geomID``, ``primID``, ...)."""
        return self._escene.run(origins, directions, dists=far, output=1)

    def cast(self, origins: np.ndarray, directions: np.ndarray, lengths: float | np.ndarray):
        """Object index ((n,) int64, -1 miss), distance ((n,) float64 m, inf miss) and unit
        normal facing the ray's start ((n, 3) float64, NaN miss) of rays
        ``origins + t directions``, 0 < t <= ``lengths``.

        ``origins`` (n, 3) or (3,) float64 (m), ``directions`` (n, 3) float64 (unit),
        ``lengths`` a float or (n,) float64 (m).  A hit whose exact ``t`` lies beyond
        its length is a miss.
        """
        n = directions.shape[0]
        origins = np.ascontiguousarray(origins, dtype=np.float64).reshape(-1, 3)
        directions = np.ascontiguousarray(directions, dtype=np.float64)
        o32 = np.empty((n, 3), dtype=np.float32)
        if origins.shape[0] == 1:  # one origin for all rays: column by column (numpy broadcasts a row slowly)
            row = (origins[0] - self.centre).astype(np.float32)
            o32[:, 0], o32[:, 1], o32[:, 2] = row
        else:
            o32[:] = origins - self.centre
        # a little beyond the end: float32 rounding must not lose a hit that lies within it
        lengths = np.array([float(lengths)]) if np.ndim(lengths) == 0 else np.ascontiguousarray(lengths, np.float64)
        far = (lengths * (1.0 + 1e-5) + 1e-3).astype(np.float32)
        if far.shape[0] == 1:  # one length for all: embreex fills its own array with it
            far = float(far[0])
        res = self.run(o32, directions.astype(np.float32), far)
        return finish(self.planes, self.geom_offset, self.geom_object, res["geomID"], res["primID"], origins,
                      directions, lengths)
