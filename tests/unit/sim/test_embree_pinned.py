"""The embree backend against its own earlier output, bit for bit.

``tests/fixtures/embree_hits.npz`` holds what ``World(..., backend="embree")`` gave
before its float64 re-intersection was rewritten (one table of planes gathered by
the global primitive id, compiled; see tests/fixtures/README.md): the object id, the
distance and the normal of every ray of :func:`pinned_rays` on the 2-D scene
``paper_outdoor`` and the 3-D scene ``outdoor_3d`` (a 2-D ladar's sweep and a
VLP-16's, and seeded segments through ``cast_segments``).  Embree picks the
triangle; the rewrite recomputes the same float64 operations on it in the same
order, so the hits must be identical, on the compiled path and on numpy's.
"""

from __future__ import annotations

import numpy as np
import pytest

import gradedge.scenes as scenes
import gradedge.sim as sim
import gradedge.sim.embree_backend as EB
from gradedge.sim.world import embree_available
from tests import pinned

#: The scenes pinned: the 2-D benchmark scene and the 3-D one.
SCENES = ("paper_outdoor", "outdoor_3d")


def _round(x: np.ndarray) -> np.ndarray:
    """Rounded to 12 decimals: the rays do not depend on the last bit of a libm cos."""
    return np.round(x, 12)


def pinned_rays(name: str) -> list[tuple[str, np.ndarray, np.ndarray, float | np.ndarray]]:
    """The casts pinned on scene ``name``: (kind, origins, directions, length) with kind
    "rays" (``World.cast``: origin (3,), unit directions (n, 3), length the range in m)
    or "segments" (``World.cast_segments``: starts, ends (n, 3) m; length unused).

    2-D scene: from each of its first two poses, 1440 bearings of 0.25° × 5 sub-rays
    (elevations 0, ±1.5, ±3 mrad, as the default ladar's beam) at 0.5 m, to 60 m;
    3-D scene: from its first pose a VLP-16 sweep (16 rings −15°…15°, 1800 azimuths of
    0.2°) at 1.8 m, to 100 m; each: 1000 seeded segments across the scene (0.1 mm grid).
    """
    scene = scenes.load(name)
    out = []
    if name == "paper_outdoor":
        az = np.radians(np.arange(1440) * 0.25 - 180.0)
        el = np.array([0.0, -1.5e-3, 1.5e-3, -3e-3, 3e-3])
        for pose in scene.poses[:2]:
            a, e = np.meshgrid(az + pose[2], el, indexing="ij")
            d = _round(np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], axis=-1).reshape(-1, 3))
            out.append(("rays", np.array([pose[0], pose[1], 0.5]), d, 60.0))
    else:
        pose = scene.poses[0]
        e, a = np.meshgrid(np.radians(np.arange(-15.0, 16.0, 2.0)), np.radians(np.arange(1800) * 0.2 - 180.0),
                           indexing="ij")
        d = _round(np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], axis=-1).reshape(-1, 3))
        out.append(("rays", np.array([pose[0], pose[1], 1.8]), d, 100.0))
    lo, hi = np.min([o.bounds[0] for o in scene.objects], axis=0), np.max([o.bounds[1] for o in scene.objects], axis=0)
    rng = np.random.default_rng(23)
    pts = np.round(rng.uniform(lo - 2.0, hi + 2.0, (2, 1000, 3)), 4)
    out.append(("segments", pts[0], pts[1], 0.0))
    return out


needs_embree = pytest.mark.skipif(not embree_available(), reason="embreex is not installed (pip install "
                                  "'gradedge[embree]')")


def _kernels():
    """The passes to run: numpy's always, the compiled one where it is built."""
    return ["python", pytest.param("c", marks=pytest.mark.skipif(EB.EMBREE_HITS_UNAVAILABLE is not None,
                                                                  reason="gradedge.sim._embree_hits is not built"))]


def _bits(a: np.ndarray) -> np.ndarray:
    """The bytes of ``a``: NaN's bits and -0.0's sign compared too."""
    return np.ascontiguousarray(a).view(np.uint8)


def _assert_same_bits(got: np.ndarray, want: np.ndarray, what: str) -> None:
    assert got.shape == want.shape, (what, got.shape, want.shape)
    same = np.all((_bits(got) == _bits(want)).reshape(got.shape[0], -1), axis=1)
    assert same.all(), (what, int((~same).sum()), np.flatnonzero(~same)[:5])


@needs_embree
@pytest.mark.parametrize("kernel", _kernels())
@pytest.mark.parametrize("name", SCENES)
def test_embree_hits_are_the_pinned_ones_bit_for_bit(name, kernel, monkeypatch):
    monkeypatch.setattr(EB, "KERNEL", kernel)
    want = pinned.load_arrays("embree_hits")
    n_hits = 0
    with sim.World(scenes.load(name), backend="embree") as world:
        for k, (kind, a, b, length) in enumerate(pinned_rays(name)):
            hits = world.cast(a, b, length) if kind == "rays" else world.cast_segments(a, b)
            assert hits.object_id.dtype == np.int64 and hits.distance.dtype == np.float64
            _assert_same_bits(hits.object_id, want[f"{name}/{k}/object_id"].astype(np.int64), (name, k, "object_id"))
            _assert_same_bits(hits.distance, want[f"{name}/{k}/distance"], (name, k, "distance"))
            _assert_same_bits(hits.normal, want[f"{name}/{k}/normal"], (name, k, "normal"))
            n_hits += int(np.count_nonzero(hits.object_id >= 0))
    assert n_hits > 3000  # the casts meet the scene: the comparison is not one of misses


def _table(rng, n_tri: int) -> np.ndarray:
    """A random plane table (EB.PLANE_COLUMNS) with some degenerate faces (n = 0, unit NaN)."""
    T = rng.normal(0.0, 5.0, (n_tri, 3, 3))
    T[::7, 2] = T[::7, 1]  # degenerate: two vertices the same
    n = np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0])
    planes = np.empty((n_tri, 9))
    planes[:, 0:3], planes[:, 3:6] = n, T[:, 0]
    with np.errstate(invalid="ignore", divide="ignore"):
        planes[:, 6:9] = n / np.linalg.norm(n, axis=1)[:, None]
    return planes


@pytest.mark.skipif(EB.EMBREE_HITS_UNAVAILABLE is not None, reason="gradedge.sim._embree_hits is not built")
@pytest.mark.parametrize("seed", range(6))
def test_compiled_pass_equals_numpys_bit_for_bit(seed):
    # Embree's picks made up: misses, every geometry, rays behind or beyond their plane,
    # planes edge-on (n·d = 0), degenerate faces, one origin or one per ray, one length
    # or one per ray (inf and NaN among them).
    rng = np.random.default_rng(seed)
    counts = [40, 1, 25]
    planes = _table(rng, sum(counts))
    goff = np.array([0, 40, 41, 0], dtype=np.int64)
    gobj = np.array([2, 0, 5, -1], dtype=np.int64)
    n = 500
    geom = rng.integers(-1, 3, n).astype(np.int32)
    prim = np.where(geom >= 0, (rng.random(n) * np.take([40, 1, 25], np.maximum(geom, 0))).astype(np.int32), -1)
    prim = prim.astype(np.int32)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    tri = goff[np.maximum(geom, 0)] + np.maximum(prim, 0)
    d[::11] = np.cross(planes[tri[::11], 0:3], rng.normal(size=(len(tri[::11]), 3)))  # edge-on: n·d = 0
    one_origin = rng.normal(size=(1, 3))
    origins = [one_origin, rng.normal(0.0, 3.0, (n, 3))]
    lengths = [np.array([8.0]), np.array([np.inf]), rng.uniform(0.0, 12.0, n)]
    lengths[2][::13], lengths[2][5::17] = np.inf, np.nan
    for o in origins:
        for L in lengths:
            args = (planes, goff, gobj, geom, prim, o, d, L)
            a, b = EB.finish_numpy(*args), None
            with pytest.MonkeyPatch.context() as mp:
                mp.setattr(EB, "KERNEL", "c")
                b = EB.finish(*args)
            hits = int(np.count_nonzero(a[0] >= 0))
            assert 0 < hits < n
            for got, want, what in zip(b, a, ("object_id", "distance", "normal")):
                _assert_same_bits(got, want, (seed, o.shape, L.shape, what))


@pytest.mark.skipif(EB.EMBREE_HITS_UNAVAILABLE is not None, reason="gradedge.sim._embree_hits is not built")
def test_compiled_pass_refuses_ids_outside_its_table():
    planes = _table(np.random.default_rng(0), 4)
    goff, gobj = np.array([0, 0], dtype=np.int64), np.array([0, -1], dtype=np.int64)
    o, d, L = np.zeros((1, 3)), np.array([[1.0, 0.0, 0.0]] * 2), np.array([10.0])
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(EB, "KERNEL", "c")
        for geom, prim in (([0, 1], [0, 0]), ([0, 0], [0, 4]), ([0, 0], [-2, 0])):
            with pytest.raises(ValueError, match="not in the table"):
                EB.finish(planes, goff, gobj, np.array(geom, np.int32), np.array(prim, np.int32), o, d, L)
        with pytest.raises(ValueError, match="geom must be a contiguous int32"):
            EB.finish(planes, goff, gobj, np.array([0, 0]), np.array([0, 0], np.int32), o, d, L)
        with pytest.raises(ValueError, match="inconsistent array sizes"):
            EB.finish(planes, goff, gobj, np.zeros(2, np.int32), np.zeros(2, np.int32), np.zeros((2, 3)), d[:1], L)


@needs_embree
@pytest.mark.parametrize("kernel", _kernels())
def test_embree_casts_of_no_ray_and_of_misses_only(kernel, monkeypatch):
    monkeypatch.setattr(EB, "KERNEL", kernel)
    with sim.World(scenes.load("small"), backend="embree") as world:
        none = world.cast(np.zeros(3), np.empty((0, 3)), 10.0)
        assert none.distance.shape == (0,) and none.object_id.shape == (0,) and none.normal.shape == (0, 3)
        up = world.cast(np.array([0.0, 0.0, 50.0]), np.array([[0.0, 0.0, 1.0]] * 3), 10.0)  # above everything
        assert np.isinf(up.distance).all() and (up.object_id == -1).all() and np.isnan(up.normal).all()
