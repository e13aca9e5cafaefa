"""Truth visibility (gradedge.sim.truth_visibility) and the one scan height shared by scenes and sim."""

import math
import tomllib

import numpy as np
import pytest

import gradedge.scenes as scenes
import gradedge.sim as sim

# A wall along x from (0, 0) to (10, 0), 0.3 m thick, 2 m high, and a post of radius
# 0.1 m at (5, 5): from (5, -5) the wall hides the post, from (5, 10) nothing does.
WALL_POST = """
[scene]
name = "wall_post"
poses_deg = [[5.0, -5.0, 90.0], [5.0, 10.0, -90.0], [-5.0, -3.0, 0.0]]

[[objects]]
name = "wall"
kind = "brick_wall"
pose = { x = 0.0, y = 0.0 }
[objects.params]
length = 10.0
thickness = 0.3
height = 2.0

[[objects]]
name = "post"
kind = "post"
pose = { x = 5.0, y = 5.0 }
[objects.params]
radius = 0.1
height = 2.5
"""


@pytest.fixture(scope="module")
def wall_post():
    scene = scenes.loads(WALL_POST)
    with sim.World(scene) as world:
        yield scene, world


@pytest.fixture(scope="module")
def paper(paper_world):
    return paper_world  # the session's paper_outdoor world (tests/conftest.py)


def _point(scene, xy, tol=1e-9):
    """Index of the truth point at ``xy``."""
    d = np.linalg.norm(scene.truth.points - np.asarray(xy), axis=1)
    (i,) = np.flatnonzero(d < tol)
    return int(i)


# --------------------------------------------------------------------------- small scenes


def test_point_behind_a_wall_is_not_visible(wall_post):
    scene, world = wall_post
    vis = sim.scene_truth_visibility(scene, world)
    post = _point(scene, (5.0, 5.0))
    assert scene.truth.kind[post] == "post"
    assert vis[post].tolist() == [False, True, True]  # behind the wall from (5, -5) only


def test_wall_end_corners_facing_the_sensor_are_visible(wall_post):
    scene, world = wall_post
    vis = sim.scene_truth_visibility(scene, world)
    front0, back0 = _point(scene, (0.0, -0.15)), _point(scene, (0.0, 0.15))
    front1, back1 = _point(scene, (10.0, -0.15)), _point(scene, (10.0, 0.15))
    # from (5, -5), facing the front: both front corners, neither back corner (the
    # ray to a back corner runs through the wall's own 0.3 m thickness)
    assert vis[[front0, front1, back0, back1], 0].tolist() == [True, True, False, False]
    # from (5, 10) the back face is the one seen
    assert vis[[front0, front1, back0, back1], 1].tolist() == [False, False, True, True]
    # from (-5, -3), beyond the x = 0 end: both corners of that end's cap, and the far front corner
    assert vis[[front0, back0, front1, back1], 2].tolist() == [True, True, True, False]


def test_range_limits_use_the_surface_of_a_post(wall_post):
    scene, world = wall_post
    T = scene.truth
    post = _point(scene, (5.0, 5.0))
    pts, rad, obj = T.points[[post]], T.radius[[post]], T.object_index[[post]]
    pose = [scene.poses[1]]  # 5 m from the centre, 4.9 m from the surface
    kw = dict(object_index=obj, radius=rad)
    assert sim.truth_visibility(world, pts, pose, 0.5, range_max=4.95, **kw)[0, 0]
    assert not sim.truth_visibility(world, pts, pose, 0.5, range_max=4.85, **kw)[0, 0]
    assert not sim.truth_visibility(world, pts, pose, 0.5, range_min=4.95, **kw)[0, 0]
    # the paper scene's points are 11-35 m away: a 10 m ladar sees none of them
    scene_p = scenes.load("paper_outdoor")
    short = sim.scene_truth_visibility(scene_p, ladar=sim.LadarConfig(range_max=10.0))
    assert short.shape == (len(scene_p.truth), 5) and not short.any()


def test_field_of_view(wall_post):
    scene, world = wall_post
    # from (5, 10) heading -90° (south) the post is straight ahead; heading north it is behind
    post = _point(scene, (5.0, 5.0))
    narrow = sim.LadarConfig(fov=math.radians(90.0))
    ahead = sim.scene_truth_visibility(scene, world, ladar=narrow, poses=[(5.0, 10.0, -math.pi / 2)])
    behind = sim.scene_truth_visibility(scene, world, ladar=narrow, poses=[(5.0, 10.0, math.pi / 2)])
    assert ahead[post, 0] and not behind[post, 0]


def test_sensor_above_an_object_does_not_see_its_truth(wall_post):
    """A wall 2 m high has no surface at 2.2 m: its truth points are not seen, the post's is."""
    scene, world = wall_post
    high = sim.scene_truth_visibility(scene, world, ladar=sim.LadarConfig(sensor_height=2.2))
    wall = scene.truth.object_index == scene.index("wall")
    assert not high[wall].any()
    assert high[~wall].all()  # and the wall no longer hides the post


def test_shape_dtype_empty_and_determinism(paper, wall_post):
    scene, world = paper
    a = sim.scene_truth_visibility(scene, world)
    assert a.shape == (len(scene.truth), len(scene.poses)) and a.dtype == bool
    assert np.array_equal(a, sim.scene_truth_visibility(scene, world))
    assert np.array_equal(a, sim.scene_truth_visibility(scene))  # in a fresh world
    e = sim.truth_visibility(world, np.empty((0, 2)), scene.poses, 0.5)
    assert e.shape == (0, 5) and e.dtype == bool
    assert sim.truth_visibility(world, scene.truth.points, [], 0.5).shape == (len(scene.truth), 0)


@pytest.mark.parametrize("kwargs, name", [
    (dict(points=np.zeros((3, 3))), "points"),
    (dict(points=[[np.nan, 0.0]]), "points"),
    (dict(poses=np.zeros((2, 4))), "poses"),
    (dict(height=math.inf), "height"),
    (dict(radius=[-1.0]), "radius"),
    (dict(object_index=[7]), "object_index"),
    (dict(range_min=-1.0), "range_min"),
    (dict(range_max=0.0), "range_max"),
    (dict(fov=0.0), "fov"),
    (dict(min_tolerance=-0.1), "min_tolerance"),
])
def test_bad_arguments_are_named(wall_post, kwargs, name):
    _, world = wall_post
    args = dict(points=[[5.0, 5.0]], poses=[(5.0, 10.0, 0.0)], height=0.5) | kwargs
    with pytest.raises(ValueError, match=name):
        sim.truth_visibility(world, **args)


def test_scene_truth_visibility_checks_world_and_ladar(wall_post, paper):
    scene, _ = wall_post
    with pytest.raises(ValueError, match="world"):
        sim.scene_truth_visibility(scene, paper[1])
    with pytest.raises(ValueError, match="ladar"):
        sim.scene_truth_visibility(scene, ladar=3)


# --------------------------------------------------------------------------- analytic check


def _blocks_scene(boxes):
    """A scene of axis-aligned blocks (x0, y0, x1, y1, height)."""
    objects = []
    for k, (x0, y0, x1, y1, h) in enumerate(boxes):
        objects.append({"name": f"b{k}", "kind": "block", "pose": {"x": (x0 + x1) / 2, "y": (y0 + y1) / 2},
                        "params": {"length": x1 - x0, "width": y1 - y0, "height": h}})
    return scenes.from_dict({"scene": {"name": "blocks", "poses_deg": [[0.0, 0.0, 0.0]]}, "objects": objects})


def _segment_hits_box(p0, p1, box):
    """Whether the plan segment p0 -> p1 meets the closed box (x0, y0, x1, y1) (slab method)."""
    t0, t1 = 0.0, 1.0
    for axis, (lo, hi) in enumerate(((box[0], box[2]), (box[1], box[3]))):
        d = p1[axis] - p0[axis]
        if abs(d) < 1e-15:
            if not lo <= p0[axis] <= hi:
                return False
            continue
        a, b = (lo - p0[axis]) / d, (hi - p0[axis]) / d
        t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
    return t0 <= t1


def test_agrees_with_analytic_segment_box_intersection():
    boxes = [(2.0, 1.0, 5.0, 3.0, 3.0), (7.0, -2.0, 8.0, 4.0, 2.0), (-3.0, 5.0, 1.0, 6.5, 1.0),
             (3.0, 7.0, 6.0, 9.0, 4.0), (-2.0, -4.0, 0.0, -2.0, 0.3)]  # the last is lower than the sensor
    scene = _blocks_scene(boxes)
    rng = np.random.default_rng(7)
    poses = []
    while len(poses) < 40:  # sensors outside every box, with room to spare
        q = rng.uniform([-6.0, -7.0], [11.0, 12.0])
        if all(not (b[0] - 0.2 <= q[0] <= b[2] + 0.2 and b[1] - 0.2 <= q[1] <= b[3] + 0.2) for b in boxes):
            poses.append((q[0], q[1], 0.0))
    h, tol = 0.5, sim.visibility.MIN_TOLERANCE
    with sim.World(scene) as world:
        T = scene.truth
        got = sim.truth_visibility(world, T.points, poses, h, object_index=T.object_index, radius=T.radius)
    want = np.zeros_like(got)
    for i, (q, o) in enumerate(zip(T.points, T.object_index)):
        if boxes[o][4] < h:
            continue  # no surface at the sensor's height
        for k, pose in enumerate(poses):
            s = np.array(pose[:2])
            d = np.linalg.norm(q - s)
            end = s + (q - s) * (d - tol) / d
            want[i, k] = not any(_segment_hits_box(s, end, b) for b in boxes if b[4] >= h)
    assert got.shape == (4 * len(boxes), 40)
    assert np.array_equal(got, want)
    assert 0.2 < got.mean() < 0.8  # both answers are common


# --------------------------------------------------------------------------- paper_outdoor


def test_paper_outdoor_hidden_corners(paper):
    """Rock slab B's back corners, and wall D's outer corner, against plan geometry.

    The east back corner of B and D's outer corner are seen from no pose.  The west
    back corner is *not* hidden from every pose: from (18, 19) the sensor lies
    outside the line of B's west end cap (at 1.7° to it), so it sees along the cap
    to the back corner, which is then B's silhouette from there.
    """
    scene, world = paper
    vis = sim.scene_truth_visibility(scene, world)
    T = scene.truth
    b = np.flatnonzero(T.object_index == scene.index("B"))
    assert len(b) == 4  # front and back end points of either end, in builder order
    east_front, east_back, west_front, west_back = b
    assert not vis[east_back].any()
    assert vis[east_front].all() and vis[west_front].all()
    # west end cap: segment front -> back; the slab lies on one side of its line, a
    # pose that sees the back corner must lie on the other
    f, k = T.points[west_front], T.points[west_back]
    cross = lambda u, v: u[0] * v[1] - u[1] * v[0]  # noqa: E731
    inward = T.points[east_back] - k  # towards the slab's interior
    outside = np.array([cross(k - f, np.array(p[:2]) - f) * cross(k - f, inward) < 0 for p in scene.poses])
    assert np.array_equal(vis[west_back], outside)
    assert vis[west_back].tolist() == [False, True, False, False, False]
    outer = _point(scene, (-0.15, -0.15))
    assert T.object_name[outer] == "D" and not vis[outer].any()


def test_truth_matched_by_scans_is_visible(paper):
    """Every truth point that a simulated scan's truth matches is visible from that pose."""
    scene, world = paper
    vis = sim.scene_truth_visibility(scene, world)
    ladar = sim.Ladar(noise="ideal")
    matched = np.zeros_like(vis)
    for k, pose in enumerate(scene.poses):
        st = sim.scan_truth(ladar.scan(world, pose), scene)
        matched[st.truth_index[st.truth_index >= 0], k] = True
    assert matched.any()
    assert not (matched & ~vis).any()


def test_timing_is_small(paper):
    import time
    scene, world = paper
    t = time.perf_counter()
    sim.scene_truth_visibility(scene, world)
    assert time.perf_counter() - t < 0.5  # one batch of 70 rays: well under a millisecond


# --------------------------------------------------------------------------- one height


def test_sensor_height_defaults_to_the_scenes(wall_post):
    c = sim.LadarConfig()
    assert c.sensor_height is None
    assert "sensor_height" not in c.to_dict()
    assert sim.LadarConfig.from_dict(c.to_dict()) == c
    raised = sim.LadarConfig(sensor_height=0.8)
    assert raised.to_dict()["sensor_height"] == 0.8 and sim.LadarConfig.from_dict(raised.to_dict()) == raised
    scene, world = wall_post
    assert c.height_for(scene) == scene.scan_height == 0.5 and raised.height_for(scene) == 0.8
    scan = sim.Ladar(noise="ideal").scan(world, scene.poses[0])
    assert scan.meta["sensor_height"] == scan.origin[2] == 0.5 == sim.scan_sensor_height(scan)
    with pytest.raises(ValueError, match="sensor_height"):
        sim.LadarConfig(sensor_height="high")


def test_experiment_config_toml_has_no_null_height():
    from gradedge.experiments.config import ExperimentConfig, dump_toml
    text = dump_toml(ExperimentConfig().to_dict())
    back = tomllib.loads(text)
    assert "sensor_height" not in back["ladar"]
    assert sim.LadarConfig.from_dict(back["ladar"]) == ExperimentConfig().ladar_config()


def test_truth_uses_the_height_the_scan_used():
    scene = scenes.loads(WALL_POST)
    with sim.World(scene) as world:
        raised = sim.Ladar(noise="ideal", sensor_height=0.8).scan(world, scene.poses[0])
        assert raised.meta["sensor_height"] == 0.8
        with pytest.raises(ValueError, match="scan_height"):
            sim.scan_truth(raised, scene)
    high = scenes.loads(WALL_POST, scan_height=0.8)  # the same scene, its truth built at 0.8 m
    assert high.scan_height == 0.8
    with sim.World(high) as world:
        scan = sim.Ladar(noise="ideal").scan(world, high.poses[0])
        assert scan.origin[2] == 0.8
        truth = sim.scan_truth(scan, high)
        assert len(truth.view_independent) > 0
        assert np.array_equal(sim.scene_truth_visibility(high, world),
                              sim.scene_truth_visibility(scene, ladar=sim.LadarConfig(sensor_height=0.8)))
    with pytest.raises(ValueError, match="scan_height"):
        scenes.loads(WALL_POST, scan_height=-1.0)


def test_scan_visibility_sees_a_wall_from_its_side_only(wall_post):
    scene, world = wall_post
    ladar = sim.Ladar()
    scans = [ladar.scan(world, pose, np.random.default_rng([0, i])) for i, pose in enumerate(scene.poses)]
    vis = sim.scan_visibility(world, scans, scene.poses, ladar.config)
    assert [v.shape for v in vis] == [(3, len(s)) for s in scans]
    south = scans[0]
    on_wall = south.valid & (south.object_id == 0)
    assert on_wall.sum() > 50
    np.testing.assert_array_equal(vis[0][0], south.valid)  # a scan sees what it measured
    assert not vis[0][1][on_wall].any()  # the north pose is behind the wall
    assert vis[0][2][on_wall].mean() > 0.5  # the west pose sees the south face at a slant
    assert not vis[0][:, ~south.valid].any()  # an invalid sample is visible from nowhere
    # the same answer as truth_visibility point by point, at the places the beams hit
    pts = south.points(south.true_range)[on_wall]
    ref = sim.truth_visibility(world, pts, scene.poses, south.meta["sensor_height"])
    np.testing.assert_array_equal(vis[0][1:, on_wall], ref.T[1:])


def test_scan_visibility_judges_a_sample_by_where_its_beam_hit_not_its_measured_point(wall_post):
    """A mixed pixel's measured point can float off its surface; its place is the hit."""
    import dataclasses

    scene, world = wall_post
    ladar = sim.Ladar()
    scans = [ladar.scan(world, pose, np.random.default_rng([0, i])) for i, pose in enumerate(scene.poses)]
    south = scans[0]
    on_wall = np.flatnonzero(south.valid & (south.object_id == 0))
    # the wall's samples measured 3 m long: in the free space behind the wall, where the
    # north pose would "see" them although it cannot see the south face they hit
    ranges = np.array(south.ranges)
    ranges[on_wall] += 3.0
    moved = dataclasses.replace(south, ranges=ranges)
    vis = sim.scan_visibility(world, [moved] + scans[1:], scene.poses, ladar.config)
    ref = sim.scan_visibility(world, scans, scene.poses, ladar.config)
    np.testing.assert_array_equal(vis[0], ref[0])  # the same places: the beams hit the same wall
    no_truth = dataclasses.replace(moved, true_range=None)  # a real scan: only its measured points
    vis_measured = sim.scan_visibility(world, [no_truth] + scans[1:], scene.poses, ladar.config)
    assert vis_measured[0][1, on_wall].mean() > 0.5 and not ref[0][1, on_wall].any()
