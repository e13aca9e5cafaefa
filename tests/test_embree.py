"""The embree backend (gradedge.sim.World(..., backend="embree")) against PyBullet, hit for hit.

Every shipped scene, every pose, the default ladar's rays (every sub-ray, unculled)
and a VLP-16's (28,800 rays a pose): the same hit or miss, the same object and ranges
within 1e-6 m on all but a few rays in 100,000.  Those few are settled by the exact
float64 Möller–Trumbore intersection with the object's triangles: Bullet accepts hits
a little beyond a triangle's edge (shared/notes/engine-facts.md; a few µm off on the
ground, 0.13 mm at a groove of paper_outdoor's wall), where Embree is exact; on a ray
through an edge exactly, Embree's float32 may pass on the other side (a miss or the
surface behind), where Bullet is exact.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import gradedge.scenes as scenes
import gradedge.sim as sim
from gradedge.sim.world import BackendError, embree_available

needs_embree = pytest.mark.skipif(not embree_available(), reason="embreex is not installed (pip install "
                                  "'gradedge[embree]')")


def _exact_first_hit(T: np.ndarray, o: np.ndarray, d: np.ndarray) -> tuple[float, float]:
    """Nearest t > 0 of the ray o + t d over triangles T ((f, 3, 3)), float64, edges
    included, and how far inside its triangle the hit lies (m; 0 on an edge)."""
    e1, e2 = T[:, 1] - T[:, 0], T[:, 2] - T[:, 0]
    pv = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, pv)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        tv = o - T[:, 0]
        u = np.einsum("ij,ij->i", tv, pv) * inv
        q = np.cross(tv, e1)
        v = (q @ d) * inv
        t = np.einsum("ij,ij->i", e2, q) * inv
        margin = np.minimum(np.minimum(u, v), 1.0 - u - v)
        ok = (margin >= -1e-12) & (t > 0)
    if not ok.any():
        return math.inf, math.inf
    j = np.flatnonzero(ok)
    k = j[np.argmin(t[j])]
    return float(t[k]), float(max(margin[k], 0.0) * min(np.linalg.norm(e1[k]), np.linalg.norm(e2[k])))


@needs_embree
@pytest.mark.parametrize("name", scenes.available())
def test_embree_hits_equal_pybullet_on_every_shipped_scene(name):
    """Where the engines differ (hit/miss, object, or range by more than 1e-6 m), the exact
    intersection settles it: Embree is exact, or the ray passes exactly through an edge
    (hit 1e-9 m or less inside its triangle), where Bullet's answer is exact and Embree's
    float32 may take the other side; such rays are rarer than 1 in 10,000."""
    scene = scenes.load(name)
    lad = sim.Ladar()
    lad._cull = False
    vlp = sim.MultiBeamLadar(sim.sensor_preset("vlp16", sensor_height=1.8))
    with sim.World(scene) as wb, sim.World(scene, backend="embree") as we:
        assert we.client == -1 and we.backend == "embree"
        n_rays = n_off = n_edge = n_hits = n_other_face = 0
        T_all = np.concatenate([np.asarray(o.mesh.triangles) for o in scene.objects])
        for pose in scene.poses:
            o, d, _ = lad.rays(wb, pose)
            for origin, dirs in [(o, d), vlp.rays(wb, pose)]:
                a, b = wb.cast(origin, dirs, 100.0), we.cast(origin, dirs, 100.0)
                hit_a, hit_b = np.isfinite(a.distance), np.isfinite(b.distance)
                assert np.isnan(b.normal[~hit_b]).all()
                n_rays += dirs.shape[0]
                with np.errstate(invalid="ignore"):
                    diff = np.where(hit_a & hit_b, np.abs(a.distance - b.distance), 0.0)
                off = (hit_a != hit_b) | (a.object_id != b.object_id) | (diff > 1e-6)
                for i in np.flatnonzero(off):
                    n_off += 1
                    exact, margin = _exact_first_hit(T_all, origin, dirs[i])
                    exact = exact if exact <= 100.0 else math.inf
                    if exact == b.distance[i] or abs(exact - b.distance[i]) < 1e-9:
                        continue  # Embree exact
                    assert abs(exact - a.distance[i]) < 1e-9 and margin <= 1e-9, \
                        (name, pose, i, a.distance[i], b.distance[i], exact, margin)
                    n_edge += 1
                # normals (facing the ray's start) agree where the ranges do, but on a ray
                # through a shared edge, where each engine may take either triangle
                same = np.flatnonzero(hit_a & ~off & (diff <= 1e-9))
                n_hits += same.size
                n_other_face += int(np.count_nonzero(np.abs(a.normal[same] - b.normal[same]).max(axis=1) > 1e-9))
        assert n_off < 1e-4 * n_rays, (name, n_off, n_rays)
        assert n_edge <= 2e-5 * n_rays, (name, n_edge, n_rays)
        assert n_other_face < 2e-3 * n_hits, (name, n_other_face, n_hits)


@needs_embree
def test_embree_scans_and_segments_equal_pybullet():
    scene = scenes.load("small")
    with sim.World(scene) as wb, sim.World(scene, backend="embree") as we:
        lad = sim.Ladar()
        for pose in scene.poses:
            a, b = lad.scan(wb, pose, np.random.default_rng(1)), lad.scan(we, pose, np.random.default_rng(1))
            fin = np.isfinite(a.ranges)
            assert np.array_equal(fin, np.isfinite(b.ranges)) and np.array_equal(a.object_id, b.object_id)
            assert np.max(np.abs(a.ranges[fin] - b.ranges[fin])) < 1e-6
        seen_b = sim.scene_truth_visibility(scene, wb)
        seen_e = sim.scene_truth_visibility(scene, we)
        assert np.array_equal(seen_b, seen_e) and seen_b.any()
        rng = np.random.default_rng(0)
        s = rng.uniform(-20, 20, (5000, 3)) * [1, 1, 0.05] + [0, 0, 1]
        e = rng.uniform(-20, 20, (5000, 3)) * [1, 1, 0.05] + [0, 0, 1]
        e[0] = s[0]  # a zero-length segment: a miss on both
        ha, hb = wb.cast_segments(s, e), we.cast_segments(s, e)
        assert np.array_equal(np.isfinite(ha.distance), np.isfinite(hb.distance))
        fin = np.isfinite(ha.distance)
        assert fin.sum() > 20 and np.max(np.abs(ha.distance[fin] - hb.distance[fin])) < 1e-6
    with pytest.raises(RuntimeError, match="closed"):
        we.cast(np.zeros(3), np.array([[1.0, 0, 0]]), 10.0)


def test_unknown_or_missing_backend_is_a_clear_error(monkeypatch):
    scene = scenes.load("small")
    with pytest.raises(BackendError, match="unknown ray casting backend 'optix'; expected one of pybullet, embree"):
        sim.World(scene, backend="optix")
    import builtins

    real = builtins.__import__

    def no_embreex(name, *args, **kwargs):
        if name.startswith("embreex"):
            raise ImportError("no embreex")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_embreex)
    with pytest.raises(BackendError, match=r"needs the optional embreex package: pip install 'gradedge\[embree\]'"):
        sim.World(scene, backend="embree")
    assert not embree_available()
