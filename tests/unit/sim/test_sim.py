"""The simulated world: closed-form ranges, PyBullet batch limits, mesh splitting, culling."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

import gradedge.scenes as scenes
import gradedge.sim as sim
from gradedge import Scan
from gradedge.sim.world import _split_faces


def _scene(objects, poses=((0.0, 0.0, 0.0),), **settings):
    data = {"scene": {"name": "test", "poses_deg": [list(q) for q in poses], **settings}, "objects": objects}
    return scenes.from_dict(data)


ROOM = _scene([{"name": "room", "kind": "brick_wall", "pose": {"x": 0.0, "y": 0.0},
                "params": {"path": [[-5, -3], [5, -3], [5, 3], [-5, 3]], "closed": True, "thickness": 0.2}}])


@pytest.fixture(scope="module")
def room_world():
    with sim.World(ROOM) as w:
        yield w


@pytest.fixture(scope="module")
def paper(paper_world):
    return paper_world  # the session's paper_outdoor world (tests/conftest.py)


def _room_closed_form(x0, y0, az):
    """Range from (x0, y0) along world azimuth az to the inside of the box |x| = 4.9, |y| = 2.9."""
    c, s = np.cos(az), np.sin(az)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (4.9 - x0) / c, (-4.9 - x0) / c)
        ty = np.where(s > 0, (2.9 - y0) / s, (-2.9 - y0) / s)
    return np.minimum(np.where(np.isfinite(tx), tx, np.inf), np.where(np.isfinite(ty), ty, np.inf))


def test_box_room_matches_closed_form(room_world):
    ladar = sim.Ladar(noise="ideal")
    pose = (0.3, -0.2, 0.4)
    scan = ladar.scan(room_world, pose)
    assert isinstance(scan, Scan) and len(scan) == 1440
    expect = _room_closed_form(0.3, -0.2, pose[2] + scan.bearings)
    assert np.max(np.abs(scan.ranges - expect)) < 1e-9
    assert np.array_equal(scan.ranges, scan.true_range)
    assert np.all(scan.object_id == 0) and np.all(scan.valid)
    assert np.allclose(scan.variances, 1e-6)
    assert scan.origin == (0.3, -0.2, 0.5) and scan.pose == pose


def test_bearing_zero_is_the_heading():
    scene = scenes.load("wall")  # wall face at y = 7.85, x in [-6, 6]
    with sim.World(scene) as w:
        scan = sim.Ladar(noise="ideal").scan(w, (0.0, 0.0, math.pi / 2))
    i0 = int(np.argmin(np.abs(scan.bearings)))
    assert abs(scan.bearings[i0]) < 1e-12
    assert abs(scan.ranges[i0] - 7.85) < 1e-9
    assert np.isposinf(scan.ranges[0])  # bearing -π looks away from the wall: no return


def test_wall_at_an_angle_matches_closed_form():
    yaw = math.radians(30.0)
    scene = _scene([{"name": "w", "kind": "brick_wall", "pose": {"x": 2.0, "y": 5.0, "yaw_deg": 30.0},
                     "params": {"length": 10.0, "thickness": 0.3}}])
    ladar = sim.Ladar(noise="ideal", fov=math.radians(120), angle_min=math.radians(20), angle_increment=math.radians(0.1))
    with sim.World(scene) as w:
        scan = ladar.scan(w, (-1.0, 0.5, 0.0))
    # the face the sensor sees: the right face (y_local = -0.15) of the wall
    t = np.array([math.cos(yaw), math.sin(yaw)])
    nrm = np.array([-t[1], t[0]])
    a = np.array([2.0, 5.0]) - 0.15 * nrm
    o = np.array([-1.0, 0.5])
    d = np.column_stack((np.cos(scan.bearings), np.sin(scan.bearings)))
    rng = ((a - o) @ nrm) / (d @ nrm)  # ray-plane distance
    along = (o + rng[:, None] * d - a) @ t
    inside = (along > 0.01) & (along < 9.99)
    assert inside.sum() > 100
    assert np.max(np.abs(scan.ranges[inside] - rng[inside])) < 1e-9
    # beyond the far end (and not on the end cap): nothing
    beyond = (along > 10.05) | (rng < 0)
    assert np.all(np.isposinf(scan.ranges[beyond]))


def _ray_polygon(o, d, poly):
    """Smallest positive distance from o along unit d to the closed polygon (k, 2)."""
    best = np.full(d.shape[0], np.inf)
    for a, b in zip(poly, np.roll(poly, -1, axis=0)):
        e = b - a
        den = d[:, 0] * (-e[1]) - d[:, 1] * (-e[0])
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((a[0] - o[0]) * (-e[1]) - (a[1] - o[1]) * (-e[0])) / den
            s = (d[:, 0] * (a[1] - o[1]) - d[:, 1] * (a[0] - o[0])) / den
        ok = (den != 0) & (t > 0) & (s >= 0) & (s <= 1)
        best = np.where(ok & (t < best), t, best)
    return best


def test_trunk_matches_its_polygon_and_the_circle():
    objs = [{"name": "t1", "kind": "trunk", "pose": {"x": 6.0, "y": 1.0}, "seed": 3,
             "params": {"radius": 0.35, "irregularity": 0.25, "facets": 40}},
            {"name": "t2", "kind": "trunk", "pose": {"x": -5.0, "y": -2.0},
             "params": {"radius": 0.3, "irregularity": 0.0, "facets": 64}}]
    scene = _scene(objs)
    ladar = sim.Ladar(noise="ideal", angle_increment=math.radians(0.05))
    with sim.World(scene) as w:
        scan = ladar.scan(w, (0.0, 0.0, 0.0))
    d = np.column_stack((np.cos(scan.bearings), np.sin(scan.bearings)))
    o = np.zeros(2)
    for k, obj in enumerate(scene.objects):
        exact = _ray_polygon(o, d, obj.info["polygons"][0])
        on = scan.object_id == k
        assert on.sum() > 20
        assert np.array_equal(on, np.isfinite(exact) & (np.abs(np.arange(len(d)) - np.flatnonzero(on).mean()) < 200))
        assert np.max(np.abs(scan.ranges[on] - exact[on])) < 1e-9
    # the regular trunk lies between its inscribed and circumscribed circles
    c, R, n = np.array([-5.0, -2.0]), 0.3, 64
    on = scan.object_id == 1
    b = d[on] @ c
    def circle(radius):
        disc = b**2 - (c @ c - radius**2)
        return b - np.sqrt(np.where(disc >= 0, disc, np.nan))
    r = scan.ranges[on]
    assert np.all(r >= circle(R) - 1e-9)
    inner = circle(R * math.cos(math.pi / n))
    assert np.all(np.isnan(inner) | (r <= inner + 1e-9))
    # away from grazing the error is the sag R (1 - cos(π/n)) over cos(incidence)
    sag = R * (1 - math.cos(math.pi / n))
    facing = scan.incidence[on] < math.radians(60.0)
    assert facing.sum() > 10 and np.max((r - circle(R))[facing]) <= sag / math.cos(math.radians(60.0))


@pytest.mark.parametrize("n", [16_383, 16_384, 16_385])
def test_batch_sizes_across_the_limit(room_world, n):
    az = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    origins = np.tile([0.1, 0.2, 0.5], (n, 1))
    dirs = np.column_stack((np.cos(az), np.sin(az), np.zeros(n)))
    hits = room_world.cast(origins, dirs, 60.0)
    assert hits.distance.shape == (n,)
    assert np.max(np.abs(hits.distance - _room_closed_form(0.1, 0.2, az))) < 1e-9
    raw = p.rayTestBatch(origins, origins + 60.0 * dirs, numThreads=0, physicsClientId=room_world.client) \
        if n <= 16_384 else None
    if n == 16_384:
        # The PyBullet trap our chunking avoids: exactly MAX_RAY_INTERSECTION_BATCH_SIZE rays return nothing.
        assert len(raw) == 0
    elif n == 16_383:
        assert len(raw) == n


def test_tessellation_stops_hits_beyond_a_face_end():
    """Bullet accepts hits ~1e-4 × triangle size outside an edge; tessellation bounds the overshoot."""
    def beyond_hits(max_edge):
        scene = _scene([{"name": "w", "kind": "brick_wall", "pose": {"x": 0.0, "y": 0.0},
                         "params": {"length": 20.0, "height": 3.0, "thickness": 0.2}}], max_edge=max_edge)
        rng = np.random.default_rng(0)
        n = 8000
        off = rng.uniform(0.0, 2e-3, n)
        z = rng.uniform(0.1, 2.9, n)
        src = np.column_stack((np.full(n, 10.0), np.full(n, -10.0), z))
        tgt = np.column_stack((20.0 + off, np.full(n, -0.1), z))  # just past the end of the front face
        d = tgt - src
        d /= np.linalg.norm(d, axis=1)[:, None]
        with sim.World(scene) as w:
            hits = w.cast(src, d, 50.0)
        hit = np.isfinite(hits.distance)
        return off[hit].max() if hit.any() else 0.0
    assert beyond_hits(100.0) > 5e-4  # a 20 m face in two triangles: hits up to ~1 mm past the end
    assert beyond_hits(0.25) < 4e-5  # the default tessellation: < 40 µm


def test_large_meshes_are_split_and_give_the_same_ranges():
    scene = scenes.load("small")
    V = scene.objects[0].mesh.vertices
    F = scene.objects[0].mesh.faces
    pieces = list(_split_faces(V, F, 200, 900))
    assert len(pieces) > 1 and sum(len(f) for _, f in pieces) == len(F)
    assert all(len(v) < 200 and f.size < 900 for v, f in pieces)
    ladar = sim.Ladar(noise="ideal")
    with sim.World(scene) as a, sim.World(scene, max_vertices=200, max_indices=900) as b:
        assert b.n_bodies > a.n_bodies
        sa, sb = ladar.scan(a, scene.poses[0]), ladar.scan(b, scene.poses[0])
    assert np.array_equal(sa.ranges, sb.ranges) and np.array_equal(sa.object_id, sb.object_id)


def test_a_mesh_within_the_limits_is_one_piece_as_the_remapping_gives_it():
    # every vertex used: the piece is the mesh itself; an unused vertex: dropped, faces renumbered
    scene = scenes.load("small")
    V, F = np.asarray(scene.objects[0].mesh.vertices), np.asarray(scene.objects[0].mesh.faces, dtype=np.int64)
    (Vk, Fk), = _split_faces(V, F, len(V) + 1, F.size + 1)
    assert np.array_equal(Vk, V) and np.array_equal(Fk, F) and Fk.dtype == np.int32
    V = np.array([[0.0, 0, 0], [9, 9, 9], [1, 0, 0], [0, 1, 0]])
    (Vk, Fk), = _split_faces(V, np.array([[0, 2, 3]]), 10, 10)
    assert np.array_equal(Vk, V[[0, 2, 3]]) and Fk.tolist() == [[0, 1, 2]]


def test_paper_outdoor_is_split_below_the_per_call_limits(paper):
    scene, world = paper
    assert world.n_bodies >= len(scene.objects)
    assert set(world.body_object.values()) == set(range(len(scene.objects)))


def test_several_worlds_and_closing():
    ladar = sim.Ladar(noise="ideal")
    s1, s2 = scenes.load("small"), scenes.load("wall")
    w1, w2 = sim.World(s1), sim.World(s2)
    assert w1.client != w2.client
    a1 = ladar.scan(w1, s1.poses[0])
    a2 = ladar.scan(w2, s2.poses[0])
    w2.close()
    assert not p.isConnected(physicsClientId=w2.client if w2.client >= 0 else 99)
    b1 = ladar.scan(w1, s1.poses[0])
    assert np.array_equal(a1.ranges, b1.ranges) and not np.array_equal(a1.ranges, a2.ranges)
    with w1:
        cid = w1.client
    assert w1.client == -1 and not p.isConnected(physicsClientId=cid)
    with pytest.raises(RuntimeError, match="closed"):
        ladar.scan(w1, s1.poses[0])


def test_pose_inside_an_object_is_an_error():
    scene = scenes.load("small")
    ladar = sim.Ladar(noise="ideal")
    with sim.World(scene) as w:
        with pytest.raises(sim.PoseError, match="inside object 'block'"):
            ladar.scan(w, (6.0, -2.0, 0.0))
        with pytest.raises(sim.PoseError, match="inside object 'wall'"):
            ladar.scan(w, (0.0, 6.05, 0.0))  # within the 0.3 m wall's thickness
        ladar.scan(w, (0.0, 5.5, 0.0))  # just in front: fine
    outdoor = scenes.load("paper_outdoor")
    with sim.World(outdoor) as w:
        ladar.scan(w, (46.0, 8.0, 0.0))  # inside the ring of the enclosure is open ground


def _fields(scan):
    return [getattr(scan, f).tobytes() for f in
            ("ranges", "variances", "intensities", "true_range", "object_id", "hit_normal", "incidence")]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["paper_outdoor", "built_up", "trees", "cliff", "wall", "small"])
def test_culled_scans_equal_full_casts_byte_for_byte(name):
    """Skipping the samples that meet no patch changes nothing: every hit of a full cast
    lies in a kept sample, at the shipped poses and at random ones, headings, elevations
    and fields of view."""
    scene = scenes.load(name)
    rng = np.random.default_rng(11)
    (x0, y0, _), (x1, y1, _) = scene.bounds()
    poses = [tuple(q) for q in scene.poses]
    poses += [(rng.uniform(x0 - 5, x1 + 5), rng.uniform(y0 - 5, y1 + 5), rng.uniform(-4, 4)) for _ in range(4)]
    poses += [(poses[0][0], poses[0][1], 1e4 + 0.3), (poses[0][0], poses[0][1], -3e14)]  # headings of many turns
    configs = [{}, {"noise": "ideal"}, {"elevation": math.radians(4.0), "beam_divergence": 0.006, "sub_rays": 7},
               {"fov": math.radians(190.0), "angle_increment": math.radians(0.5), "angle_min": 1.0},
               {"angle_increment": math.radians(0.7)}]  # a full turn that is not a whole number of samples
    culled_some = False
    with sim.World(scene) as w:
        for kw in configs:
            fast, full = sim.Ladar(**kw), sim.Ladar(**kw)
            full._cull = False
            for i, pose in enumerate(poses):
                try:
                    a = fast.scan(w, pose, np.random.default_rng(i))
                except sim.PoseError:
                    continue
                b = full.scan(w, pose, np.random.default_rng(i))
                assert _fields(a) == _fields(b), (name, kw, pose)
                kept = fast.rays(w, pose)[2]
                culled_some |= kept is not None and len(kept) < fast.config.n_samples
    assert culled_some


def test_a_sweep_that_meets_nothing_casts_nothing():
    scene = scenes.load("wall")
    with sim.World(scene) as w:
        x, y, h = scene.poses[0]
        ladar = sim.Ladar(fov=math.radians(10.0))
        looks = [h + k * math.pi / 8 for k in range(16)]
        empty = [hd for hd in looks if (lambda k: k is not None and len(k) == 0)(ladar.rays(w, (x, y, hd))[2])]
        assert empty, "some heading should look at open sky only"
        scan = ladar.scan(w, (x, y, empty[0]), np.random.default_rng(0))
        assert np.all(scan.ranges == np.inf) and np.all(np.isnan(scan.variances))
        assert np.all(scan.object_id == -1) and np.all(np.isnan(scan.hit_normal))
        full = sim.Ladar(fov=math.radians(10.0))
        full._cull = False
        assert _fields(full.scan(w, (x, y, empty[0]), np.random.default_rng(0))) == _fields(scan)


def _corner_interval(lo, hi, q):
    """Brute force: the angular span of a box's four corners about the direction of its centre."""
    corners = np.array([[x, y] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])]) - q
    centre = math.atan2(*(0.5 * (lo + hi) - q)[::-1])
    rel = (np.arctan2(corners[:, 1], corners[:, 0]) - centre + math.pi) % (2 * math.pi) - math.pi
    return centre + rel.min(), centre + rel.max()


def test_bearing_intervals_match_the_corners_of_each_box(room_world):
    rng = np.random.default_rng(5)
    saved = room_world._patch_boxes
    try:
        for _ in range(2000):
            c, s = rng.uniform(-5, 5, 2), rng.uniform(0.01, 3.0, 2)
            if rng.random() < 0.4:  # a box edge through q, on either axis and side
                k = rng.integers(0, 2)
                c[k] = rng.choice([-1.0, 1.0]) * s[k] / 2
            lo, hi = c - s / 2, c + s / 2
            room_world._patch_boxes = tuple(np.array([v]) for v in (lo[0], hi[0], lo[1], hi[1]))
            got = room_world.bearing_intervals((0.0, 0.0))
            if np.all(lo <= 0.0) and np.all(hi >= 0.0):
                assert got is None
                continue
            (a,), (b,) = got
            ea, eb = _corner_interval(lo, hi, np.zeros(2))
            assert 0.0 <= b - a < math.pi
            assert abs((a - ea + math.pi) % (2 * math.pi) - math.pi) < 1e-12
            assert abs((b - eb + math.pi) % (2 * math.pi) - math.pi) < 1e-12
    finally:
        room_world._patch_boxes = saved


def test_bearing_intervals_contain_every_hit(paper):
    """Independent of the ladar's sample mapping: the azimuth of every hit of a dense fan
    of rays lies inside some patch's interval."""
    scene, world = paper
    rng = np.random.default_rng(2)
    for pose in scene.poses:
        q = np.array([pose[0], pose[1], 0.5])
        az = rng.uniform(-math.pi, math.pi, 20_000)
        el = rng.uniform(-0.2, 0.2, az.shape[0])
        d = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=1)
        hits = world.cast(q, d, 60.0, normals=False)
        lo, hi = world.bearing_intervals(q)
        got = az[hits.object_id >= 0]
        rel = (got[:, None] - lo[None, :]) % (2 * math.pi)
        assert np.all(np.any(rel <= (hi - lo)[None, :], axis=1))
        assert 0 < got.shape[0] < az.shape[0]


def test_rays_are_the_ones_scan_casts(paper, monkeypatch):
    scene, world = paper
    ladar = sim.Ladar()
    pose = scene.poses[0]
    origin, dirs, kept = ladar.rays(world, pose)
    cast = []
    real = world.cast
    monkeypatch.setattr(world, "cast", lambda o, d, *a, **k: cast.append((o, d)) or real(o, d, *a, **k))
    scan = ladar.scan(world, pose, np.random.default_rng(0))
    monkeypatch.undo()
    (o, d), = cast
    assert np.array_equal(o, origin) and np.array_equal(d, dirs)
    m = ladar.config.sub_rays
    assert kept is not None and 0 < len(kept) < ladar.config.n_samples and np.all(np.diff(kept) > 0)
    assert np.array_equal(origin, [pose[0], pose[1], scene.scan_height])  # sensor_height None: the scene's
    full = ladar.directions(pose[2])  # (n, m, 3): sample-major, as cast
    assert np.allclose(dirs, full[kept].reshape(-1, 3), rtol=0.0, atol=1e-15)
    outside = np.setdiff1d(np.arange(ladar.config.n_samples), kept)
    assert np.all(scan.ranges[outside] == np.inf) and np.all(scan.object_id[outside] == -1)
    assert dirs.shape == (m * len(kept), 3)


def test_pybullet_banner_is_not_printed():
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", "import sim; print('ready')"], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0 and out.stdout == "ready\n"
    assert "pybullet build time" not in out.stderr + out.stdout


def test_patch_boxes_equal_a_per_cell_construction():
    # Brute force: group faces by the grid cell of their centroid in a dict, box each
    # group whole and pad it; the vectorised keys must give the same boxes in the
    # same (cx, cy) lexicographic order, negative cells included.
    from gradedge.sim import world as W

    rng = np.random.default_rng(4)
    tris = [rng.uniform(-30, 30, size=(400, 3, 3)), np.zeros((0, 3, 3)),
            rng.uniform(5, 9, size=(50, 3, 3)) * [1, -1, 1]]
    got = W._patch_boxes(tris)
    want = []
    for T in tris:
        cells = {}
        for f, tri in enumerate(T):
            c = tuple(np.floor(tri[:, :2].mean(axis=0) / W.PATCH_SIZE).astype(int))
            cells.setdefault(c, []).append(f)
        for c in sorted(cells):
            F = T[cells[c]]
            lo, hi = F.min(axis=(0, 1)), F.max(axis=(0, 1))
            pad = max(W.PATCH_PAD, W.PATCH_PAD_RATIO * (F.max(axis=1) - F.min(axis=1)).max())
            want.append((lo[0] - pad, hi[0] + pad, lo[1] - pad, hi[1] + pad))
    want = np.array(want).T
    for g, w in zip(got, want):
        np.testing.assert_allclose(g, w, rtol=0, atol=1e-12)
