"""A scene loaded into its own PyBullet physics client, for ray casting.

PyBullet traps handled here (measured, ``shared/notes/engine-facts.md``):

* every call passes ``physicsClientId``: several worlds live in one process;
* meshes are given as ``vertices=``/``indices=``, which always builds a static
  concave triangle mesh (BVH); loading from a file would give a convex hull;
* one ``createCollisionShape`` takes fewer than 131,072 vertices and 524,288
  indices: larger meshes are split into several bodies;
* ``rayTestBatch`` takes at most 16,383 rays: a batch of exactly 16,384
  (``MAX_RAY_INTERSECTION_BATCH_SIZE``) silently returns an empty tuple and more
  raise, so rays are cast in chunks of at most :data:`MAX_BATCH` rays.
"""

from __future__ import annotations

import itertools
import math
import operator
from dataclasses import dataclass, field

import numpy as np

from gradedge.errors import GradedgeError
from gradedge.scenes import Scene


def _quiet_import_pybullet():
    """``import pybullet`` without its "pybullet build time" banner, which its C module
    prints to the process's standard error (file descriptor 2) on every import and
    which would otherwise open every command's output, ``config dump`` included."""
    import os
    import sys

    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):  # no usable fd 2 (an embedding host): import as is
        import pybullet

        return pybullet
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        import pybullet
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)
    return pybullet


p = _quiet_import_pybullet()

__all__ = ["World", "RayHits", "BACKENDS", "BackendError", "embree_available", "MAX_BATCH", "MAX_MESH_VERTICES", "MAX_MESH_INDICES", "PATCH_SIZE", "PATCH_PAD",
           "PATCH_PAD_RATIO", "cast_raw"]

#: Largest ray batch that works: 16,384 returns nothing, 16,385 raises.
MAX_BATCH = 16_383
#: Per-call mesh limits of ``createCollisionShape`` (exclusive).
MAX_MESH_VERTICES = 131_072
MAX_MESH_INDICES = 524_288

#: Ray casting engines of :class:`World`: PyBullet (the default) and Embree through embreex.
BACKENDS = ("pybullet", "embree")


class BackendError(GradedgeError):
    """A ray casting backend that is unknown or not installed."""


def embree_available() -> bool:
    """Whether the optional ``embreex`` package (the ``embree`` extra) imports."""
    try:
        import embreex.rtcore_scene  # noqa: F401
    except ImportError:
        return False
    return True


_uid_of, _frac_of, _normal_of = operator.itemgetter(0), operator.itemgetter(2), operator.itemgetter(4)
_chain = itertools.chain.from_iterable


@dataclass(frozen=True, eq=False)
class RayHits:
    """Results of casting n rays.

    Attributes
    ----------
    distance : (n,) float
        Distance (m) from the ray's start to the hit; ``+inf`` for no hit.
    object_id : (n,) int
        Index into ``scene.objects``; -1 for no hit.
    normal : (n, 3) float or None
        Surface normal at the hit, unit, facing the ray's start (PyBullet flips it
        towards the ray); NaN for no hit.  None when cast with ``normals=False``:
        then :meth:`normals_at` parses only the rays asked for (parsing every
        normal costs ~15 % of the cast itself).
    """

    distance: np.ndarray
    object_id: np.ndarray
    normal: np.ndarray | None
    raw: list | None = field(default=None, repr=False)

    def normals_at(self, idx: np.ndarray) -> np.ndarray:
        """(k, 3) float: normals of rays ``idx`` ((k,) int), which should be hits
        (a miss gives NaN if the normals were parsed at the cast, else PyBullet's
        (0, 0, 0))."""
        idx = np.asarray(idx, dtype=np.int64)
        if self.normal is not None:
            return self.normal[idx]
        if idx.shape[0] == 0:
            return np.empty((0, 3))
        raw = self.raw
        rows = operator.itemgetter(*idx.tolist())(raw) if idx.shape[0] > 1 else (raw[int(idx[0])],)
        return np.fromiter(_chain(map(_normal_of, rows)), np.float64, 3 * idx.shape[0]).reshape(-1, 3)


def _split_faces(V: np.ndarray, F: np.ndarray, max_vertices: int, max_indices: int):
    """Yield (V_k, F_k) pieces each with < max_vertices vertices and < max_indices indices."""
    max_faces = (max_indices - 1) // 3
    start, n = 0, F.shape[0]
    if 0 < n <= max_faces and V.shape[0] < max_vertices:
        used = np.zeros(V.shape[0], dtype=bool)
        used[F.ravel()] = True
        if used.all():  # one piece using every vertex: what np.unique below would give, without its sort
            yield V, F.astype(np.int32)
            return
    step = max(1, min(max_faces, n))
    while start < n:
        stop = min(n, start + step)
        used, inverse = np.unique(F[start:stop], return_inverse=True)
        if used.shape[0] >= max_vertices and stop - start > 1:
            step = max(1, (stop - start) // 2)  # faces are spatially local: halve and retry
            continue
        yield V[used], inverse.reshape(-1, 3).astype(np.int32)
        start = stop


def cast_raw(client: int, origins: np.ndarray, ends: np.ndarray) -> list:
    """Bare ``rayTestBatch`` over (n, 3) float64 origins/ends, chunked to :data:`MAX_BATCH`.

    Returns PyBullet's list of ``(uid, link, fraction, position, normal)`` tuples.
    """
    out: list = []
    for s in range(0, origins.shape[0], MAX_BATCH):
        chunk = p.rayTestBatch(origins[s:s + MAX_BATCH], ends[s:s + MAX_BATCH], numThreads=0, physicsClientId=client)
        if len(chunk) != min(MAX_BATCH, origins.shape[0] - s):  # the silent-empty trap; must never happen here
            raise RuntimeError(f"rayTestBatch returned {len(chunk)} results for {min(MAX_BATCH, origins.shape[0] - s)} rays")
        out.extend(chunk)
    return out


class World:
    """A :class:`gradedge.scenes.Scene` in its own PyBullet DIRECT client.

    Use as a context manager (or call :meth:`close`)::

        with gradedge.sim.World(scene) as world:
            scan = ladar.scan(world, scene.poses[0], rng)

    ``backend="embree"`` casts through Embree (the optional ``embreex`` package,
    the ``embree`` extra) instead of PyBullet: the same hits (``tests/unit/sim/test_embree.py``),
    several times faster per ray (``benchmarks/raycast.py``).

    Attributes
    ----------
    scene : Scene
    backend : str
        "pybullet" (default) or "embree".
    client : int
        PyBullet physics client id (-1 for the embree backend).
    body_object : dict[int, int]
        Body uid -> object index (a large object may span several bodies).
    """

    def __init__(self, scene: Scene, *, backend: str = "pybullet", max_vertices: int = MAX_MESH_VERTICES,
                 max_indices: int = MAX_MESH_INDICES):
        if backend not in BACKENDS:
            raise BackendError(f"unknown ray casting backend {backend!r}; expected one of {', '.join(BACKENDS)}")
        self.scene = scene
        self.backend = backend
        self.client = -1
        self._open = False
        self.body_object: dict[int, int] = {}
        self._triangles = [o.triangles for o in scene.objects]
        if backend == "embree":
            self._init_embree()
        else:
            self._init_pybullet(max_vertices, max_indices)
        self._open = True
        self._bounds = [np.asarray(o.bounds) for o in scene.objects]
        self._inside_cache: dict[tuple[float, float, float], int] = {}
        self._patch_boxes = _patch_boxes(self._triangles)  # x0, x1, y0, y1: (k,) each

    def _init_pybullet(self, max_vertices: int, max_indices: int) -> None:
        self.client = p.connect(p.DIRECT)
        if self.client < 0:
            raise RuntimeError("pybullet could not open a DIRECT client")
        try:
            for i, obj in enumerate(self.scene.objects):
                V = np.ascontiguousarray(obj.vertices, dtype=np.float64)
                F = np.asarray(obj.faces, dtype=np.int64)
                for Vk, Fk in _split_faces(V, F, max_vertices, max_indices):
                    # Lists, not arrays: PyBullet reads a numpy array element by element through
                    # the sequence protocol, which took half of this world's build (0.44 s against
                    # 0.22 s on paper_outdoor, benchmarks/sim.py); the floats are the same.
                    cs = p.createCollisionShape(p.GEOM_MESH, vertices=Vk.tolist(), indices=Fk.ravel().tolist(),
                                                physicsClientId=self.client)
                    uid = p.createMultiBody(baseMass=0, baseCollisionShapeIndex=cs, physicsClientId=self.client)
                    self.body_object[uid] = i
        except BaseException:
            self.close()
            raise
        # uid -> object lookup table; index -1 (a miss) hits the last slot, which is -1
        lut = np.full(max(self.body_object, default=-1) + 2, -1, dtype=np.int64)
        for uid, i in self.body_object.items():
            lut[uid] = i
        self._lut = lut

    def _init_embree(self) -> None:
        """The scene in Embree (:class:`gradedge.sim.embree_backend.EmbreeCaster`): Embree
        only picks the triangle; the distance is then recomputed in float64 on that
        triangle's plane (:meth:`_cast_embree`)."""
        from gradedge.sim.embree_backend import EmbreeCaster

        try:
            self._embree = EmbreeCaster(self.scene.objects, self._triangles)
        except ImportError:
            raise BackendError("the 'embree' ray casting backend needs the optional embreex package: "
                               "pip install 'gradedge[embree]'") from None

    # ----------------------------------------------------------------- culling
    def bearing_intervals(self, point) -> tuple[np.ndarray, np.ndarray] | None:
        """Azimuth intervals outside which a ray from ``point`` cannot hit the scene.

        Every object's triangles are grouped at load time into patches by a
        :data:`PATCH_SIZE` grid in the x-y plane, each bounded by its box there,
        padded (:data:`PATCH_PAD`, :data:`PATCH_PAD_RATIO`: Bullet accepts hits a
        little beyond a face).
        A hit point lies on the ray, so its x-y projection lies at the ray's
        azimuth from ``point``'s: a ray whose azimuth is outside every patch's
        interval misses, whatever its elevation and length.

        Parameters
        ----------
        point : (2,) or (3,) float
            Ray start (m); only x and y are used.

        Returns
        -------
        (lo, hi) : two (k,) float arrays, or None
            Absolute azimuths (rad, counter-clockwise from +x), one interval per
            patch, ``lo <= hi < lo + π``; None when ``point`` lies inside a patch's
            box, where every azimuth may hit.
        """
        qx, qy = float(point[0]), float(point[1])
        x0, x1, y0, y1 = self._patch_boxes
        # which side of q each box lies on, per axis: -1 below, 0 across (a box edge
        # through q counts as across), 1 above
        sx = (x0 > qx).astype(np.int64) - (x1 < qx)
        sy = (y0 > qy).astype(np.int64) - (y1 < qy)
        region = 3 * sx + sy + 4
        if (region == 4).any():
            return None
        # The clockwise- and counter-clockwise-most corners of a box follow from q's region.
        pick = _SILHOUETTE[:, region]  # (4, k)
        a, b = np.arctan2(np.where(pick[1::2], y1, y0) - qy, np.where(pick[0::2], x1, x0) - qx)
        b[b < a] += 2.0 * math.pi  # the box straddles the -x axis
        return a, b

    # ----------------------------------------------------------------- lifetime
    def close(self) -> None:
        """Disconnect the client, or free the Embree scene (idempotent)."""
        self._open = False
        if getattr(self, "_embree", None) is not None:
            self._embree.close()
        if getattr(self, "client", -1) >= 0:
            try:
                p.disconnect(physicsClientId=self.client)
            finally:
                self.client = -1

    def __enter__(self) -> "World":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:  # a forgotten world should not leak a client
        try:
            self.close()
        except Exception:
            pass

    @property
    def n_bodies(self) -> int:
        return len(self.body_object)

    def _cast_embree(self, origins: np.ndarray, directions: np.ndarray, lengths):
        """Object index ((n,) int, -1 miss), distance ((n,) float, inf miss) and unit normal
        facing the ray's start ((n, 3), NaN miss) of rays ``origins + t directions``
        (``origins`` (n, 3) or (3,)), 0 < t <= ``lengths`` (a float or (n,)), through Embree.

        Embree (float32) picks the triangle; ``t`` is then ``n·(v0 - o) / n·d`` on that
        triangle's plane in float64, which is what an exact intersection gives, so
        a hit agrees with PyBullet's to ~1e-12 m wherever both pick the same
        triangle.  A hit whose exact ``t`` lies beyond ``lengths`` is a miss.
        """
        return self._embree.cast(origins, directions, lengths)

    # ----------------------------------------------------------------- rays
    def cast(self, origins: np.ndarray, directions: np.ndarray, max_distance: float, normals: bool = True) -> RayHits:
        """Cast rays and return the first hit of each.

        Parameters
        ----------
        origins : (n, 3) or (3,) float
            Ray starts (m), world frame; one point for rays that all start there.
        directions : (n, 3) float
            Unit directions.
        max_distance : float
            Rays end there (m); hits beyond are misses.
        normals : bool
            Parse every hit normal now (else on demand, :meth:`RayHits.normals_at`).
        """
        if not self._open:
            raise RuntimeError("world is closed")
        directions = np.asarray(directions, dtype=np.float64)
        origins = np.asarray(origins, dtype=np.float64)
        if directions.ndim != 2 or directions.shape[1] != 3 or origins.shape not in ((3,), directions.shape):
            raise ValueError(f"directions must be (n, 3) and origins (n, 3) or (3,), got {directions.shape}, "
                             f"{origins.shape}")
        n = directions.shape[0]
        if self.backend == "embree":
            obj, dist, normal = self._cast_embree(origins, directions, float(max_distance))
            return RayHits(distance=dist, object_id=obj, normal=normal)
        if origins.ndim == 1:
            # column by column: numpy broadcasts a 3-vector over rows ~5x slower
            point, origins = origins, np.empty((n, 3))
            origins[:, 0], origins[:, 1], origins[:, 2] = point
        else:
            origins = np.ascontiguousarray(origins)
        ends = origins + directions * max_distance
        res = cast_raw(self.client, origins, ends)
        uid = np.fromiter(map(_uid_of, res), np.int64, n)
        frac = np.fromiter(map(_frac_of, res), np.float64, n)
        miss = uid < 0
        dist = frac * max_distance
        dist[miss] = math.inf
        if not normals:
            return RayHits(distance=dist, object_id=self._lut[uid], normal=None, raw=res)
        normal = np.fromiter(_chain(map(_normal_of, res)), np.float64, 3 * n).reshape(n, 3)
        normal[miss] = np.nan
        return RayHits(distance=dist, object_id=self._lut[uid], normal=normal)

    def cast_segments(self, starts: np.ndarray, ends: np.ndarray) -> RayHits:
        """First hit of each segment ``starts[i] -> ends[i]`` (one ``rayTestBatch``, chunked).

        Parameters
        ----------
        starts, ends : (n, 3) float
            Segment ends (m), world frame.  A hit beyond ``ends[i]`` is a miss.

        Returns
        -------
        RayHits
            ``distance`` from ``starts[i]`` (m, ``+inf`` for a miss), ``object_id``;
            ``normal`` is None (:meth:`RayHits.normals_at` parses on demand).
        """
        if not self._open:
            raise RuntimeError("world is closed")
        starts = np.ascontiguousarray(starts, dtype=np.float64)
        ends = np.ascontiguousarray(ends, dtype=np.float64)
        if starts.ndim != 2 or starts.shape[1] != 3 or ends.shape != starts.shape:
            raise ValueError(f"starts and ends must both be (n, 3), got {starts.shape}, {ends.shape}")
        n = starts.shape[0]
        if n == 0:
            return RayHits(distance=np.empty(0), object_id=np.empty(0, dtype=np.int64), normal=None, raw=[])
        if self.backend == "embree":
            seg = ends - starts
            length = np.linalg.norm(seg, axis=1)
            with np.errstate(invalid="ignore", divide="ignore"):
                unit = np.where(length[:, None] > 0.0, seg / length[:, None], 0.0)  # length 0: a miss
            obj, dist, normal = self._cast_embree(starts, unit, length)
            return RayHits(distance=dist, object_id=obj, normal=normal)
        res = cast_raw(self.client, starts, ends)
        uid = np.fromiter(map(_uid_of, res), np.int64, n)
        dist = np.fromiter(map(_frac_of, res), np.float64, n) * np.linalg.norm(ends - starts, axis=1)
        dist[uid < 0] = math.inf
        return RayHits(distance=dist, object_id=self._lut[uid], normal=None, raw=res)

    # ----------------------------------------------------------------- containment
    def inside(self, point) -> int:
        """Index of the object whose solid contains ``point`` (x, y, z), else -1.

        Parity of ray crossings with each closed mesh, voted over three generic ray
        directions, only for objects whose bounding box contains the point.  Cached
        per point.  PyBullet cannot tell this: it hits back faces and reports the
        normal flipped towards the ray.
        """
        key = tuple(float(v) for v in point)
        if key in self._inside_cache:
            return self._inside_cache[key]
        q = np.array(key)
        found = -1
        for i, (b, T) in enumerate(zip(self._bounds, self._triangles)):
            if np.all(q >= b[0]) and np.all(q <= b[1]) and _parity_inside(q, T):
                found = i
                break
        self._inside_cache[key] = found
        return found


# Silhouette corners of a box seen from q, by q's region: index 3 sx + sy + 4 with
# sx = -1 if the box lies west of q (x < q.x), 0 across, 1 east (sy alike, south and
# north); entries (x, y of the clockwise-most corner, x, y of the counter-clockwise-
# most), 0 = lo, 1 = hi; stored transposed.
_SILHOUETTE = np.array([
    [0, 1, 1, 0],  # sx -1, sy -1: box to the SW of q
    [1, 1, 1, 0],  # -1, 0: W
    [1, 1, 0, 0],  # -1, 1: NW
    [0, 1, 1, 1],  # 0, -1: S
    [0, 0, 0, 0],  # 0, 0: q inside (not used)
    [1, 0, 0, 0],  # 0, 1: N
    [0, 0, 1, 1],  # 1, -1: SE
    [0, 0, 0, 1],  # 1, 0: E
    [1, 0, 0, 1],  # 1, 1: NE
], dtype=bool).T.copy()  # (4, 9): rows x cw, y cw, x ccw, y ccw

#: Side (m) of the x-y grid cells that group an object's faces into culling patches
#: (:meth:`World.bearing_intervals`).  Culling costs a few numpy calls per sweep
#: whatever the patch count; on paper_outdoor 0.5 m, 1 m and 2 m cells keep 739,
#: 745 and 754 of the default ladar's 1440 samples from the first pose, of which
#: 724 return something.
PATCH_SIZE = 1.0
#: Least padding (m) of the patches' boxes.  Bullet accepts hits up to ~1e-4 of a
#: triangle's height beyond its edges (shared/notes/engine-facts.md), so a patch
#: is padded by the larger of this and PATCH_PAD_RATIO times its largest face's
#: extent.
PATCH_PAD = 0.01
PATCH_PAD_RATIO = 1e-3


def _triangle_boxes(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(f, 3) lower and upper corners of each of the (f, 3, 3) triangles' boxes.

    The same numbers as ``T.min(axis=1)``, ``T.max(axis=1)``, 4–5 times faster: numpy
    reduces a short middle axis slowly, and this runs on every face of a scene when
    its world is built (paper_outdoor: 116k faces).
    """
    a, b, c = T[:, 0], T[:, 1], T[:, 2]
    return np.minimum(np.minimum(a, b), c), np.maximum(np.maximum(a, b), c)


def _patch_boxes(triangles: list[np.ndarray]) -> tuple[np.ndarray, ...]:
    """x-y boxes of patches, padded: x0, x1, y0, y1, (k,) float each.

    A patch is the faces of one object whose centroids fall in one PATCH_SIZE grid
    cell; its box bounds those faces whole, so it may reach past the cell.
    """
    boxes, pads = [], []
    for T in triangles:
        if T.shape[0] == 0:
            continue
        # the centroid as T[:, :, :2].mean(axis=1) computes it, (a + b) + c then / 3, without its slow reduction
        cell = np.floor((T[:, 0, :2] + T[:, 1, :2] + T[:, 2, :2]) / 3.0 / PATCH_SIZE).astype(np.int64)
        # One int64 key per cell, ordered as the (cx, cy) rows lexicographically:
        # a 1-D stable sort instead of np.unique(axis=0)'s row sort (10x slower).
        cell -= cell.min(axis=0)
        key = cell[:, 0] * (int(cell[:, 1].max()) + 1) + cell[:, 1]
        order = np.argsort(key, kind="stable")
        starts = np.flatnonzero(np.r_[True, np.diff(key[order]) != 0])
        lo, hi = (corner[order] for corner in _triangle_boxes(T))  # (f, 3) each face's box
        boxes.append(np.concatenate([np.minimum.reduceat(lo[:, :2], starts, axis=0),
                                     np.maximum.reduceat(hi[:, :2], starts, axis=0)], axis=1))
        pads.append(np.maximum.reduceat((hi - lo).max(axis=1), starts))
    if not boxes:
        return tuple(np.empty(0) for _ in range(4))
    box, pad = np.concatenate(boxes), np.maximum(PATCH_PAD, PATCH_PAD_RATIO * np.concatenate(pads))
    return box[:, 0] - pad, box[:, 2] + pad, box[:, 1] - pad, box[:, 3] + pad


# Generic directions: an axis-aligned ray from a "round" point runs along the
# grid lines of a tessellated wall, hits shared edges twice and breaks parity.
_PARITY_DIRECTIONS = np.array([[0.8374, 0.5237, 0.1563], [-0.3917, 0.9121, -0.1211], [-0.6733, -0.7289, 0.1237]])
_PARITY_DIRECTIONS /= np.linalg.norm(_PARITY_DIRECTIONS, axis=1)[:, None]


def _parity_inside(q: np.ndarray, T: np.ndarray) -> bool:
    """Majority vote of crossing parity along three generic rays from q.

    Triangles are pre-filtered by a slab test of their bounding boxes, then
    intersected with Möller–Trumbore.
    """
    lo, hi = _triangle_boxes(T)
    votes = 0
    for d in _PARITY_DIRECTIONS:
        with np.errstate(divide="ignore", invalid="ignore"):
            t0, t1 = (lo - q) / d, (hi - q) / d
        t_in = np.minimum(t0, t1).max(axis=1)
        t_out = np.maximum(t0, t1).min(axis=1)
        tri = T[(t_out >= np.maximum(t_in, 0.0))]
        e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
        pv = np.cross(d, e2)
        det = np.einsum("ij,ij->i", e1, pv)
        ok = np.abs(det) > 1e-15
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        tv = q - tri[:, 0]
        u = np.einsum("ij,ij->i", tv, pv) * inv
        qv = np.cross(tv, e1)
        v = (qv @ d) * inv
        t = np.einsum("ij,ij->i", e2, qv) * inv
        hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
        votes += int(np.count_nonzero(hit)) % 2
    return votes >= 2
