"""Scenes: shipped files, mesh properties, scene truth, and every kind of bad file."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import gradedge.scenes as scenes
from gradedge.scenes import SceneError
from tests.helpers import examples

SHIPPED = ("wall", "cliff", "trees", "built_up", "paper_outdoor", "small")


@pytest.fixture(scope="module")
def loaded():
    return {name: scenes.load(name) for name in SHIPPED}


def test_available_lists_shipped_scenes():
    assert set(SHIPPED) <= set(scenes.available())


def test_shipped_meshes_are_closed_outward_and_tessellated(loaded):
    for name, scene in loaded.items():
        assert scene.scan_height == 0.5
        for obj in scene.objects:
            m = obj.mesh
            assert m.is_watertight, (name, obj.name)
            assert m.volume > 0.0, (name, obj.name)  # faces wound outward
            # every face a horizontal ray can hit (not the caps) has short edges:
            # Bullet's edge tolerance then overshoots a face's end by < ~25 µm
            side = np.abs(m.face_normals[:, 2]) < 0.5
            tri = m.triangles[side]
            edges = np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2)
            assert edges.max() <= math.sqrt(2.0) * scene.max_edge * (1 + 1e-9), (name, obj.name, edges.max())  # quad diagonals


def test_paper_outdoor_layout(loaded):
    scene = loaded["paper_outdoor"]
    assert [o.name for o in scene.objects] == ["A", "B", "C", "D"]
    assert [o.label for o in scene.objects] == ["tree", "rock", "enclosure", "wall"]
    assert len(scene.poses) == 5
    assert any(math.isclose(x, 23.0) and math.isclose(y, 15.0) for x, y, _ in scene.poses)
    for obj in scene.objects:
        xy = obj.mesh.vertices[:, :2]
        for x, y, _ in scene.poses:
            assert np.min(np.hypot(xy[:, 0] - x, xy[:, 1] - y)) > 10.0, (obj.name, x, y)
    kinds = set(scene.truth.kind)
    assert {"end", "corner", "opening"} <= kinds
    assert set(scene.truth.object_name) == {"B", "C", "D"}  # trees have no view-independent truth


def test_wall_truth_is_its_four_end_corners(loaded):
    t = loaded["wall"].truth
    expect = np.array([[-6.0, 8.15], [-6.0, 7.85], [6.0, 8.15], [6.0, 7.85]])
    assert len(t) == 4 and set(t.kind) == {"end"}
    for q in expect:
        assert np.min(np.linalg.norm(t.points - q, axis=1)) < 1e-12


def test_built_up_walls_meet_at_a_corner(loaded):
    t = loaded["built_up"].truth
    walls = t.object_name == "walls"
    assert sorted(t.kind[walls]) == ["corner", "corner", "end", "end", "end", "end"]
    corners = t.points[walls & (t.kind == "corner")]
    assert np.all(np.linalg.norm(corners - [6.0, -15.0], axis=1) < 0.3)


@pytest.mark.parametrize("path, corners", [([[0, 0], [3, 0], [6, 0]], 0),   # a vertex on a straight run
                                           ([[0, 0], [3, 0], [6, 0.5]], 0),  # a 9.5° bend: no crease
                                           ([[0, 0], [3, 0], [3, 3]], 2)])   # 90°: a corner, both faces
def test_a_wall_path_has_a_corner_only_where_it_turns_as_a_crease(path, corners):
    # every interior vertex was a corner: a straight three-point path had two corners no
    # detector could find (recall 0.667 where the same wall given by length had 1.0)
    text = ('[scene]\nname = "p"\nposes_deg = [[1.0, -4.0, 90.0], [2.0, -4.0, 90.0]]\n'
            '[[objects]]\nname = "w"\nkind = "brick_wall"\npose = { x = 0.0, y = 0.0 }\n'
            f'[objects.params]\npath = {path}\nheight = 2.0\nthickness = 0.3\n')
    t = scenes.loads(text).truth
    assert sorted(t.kind) == ["corner"] * corners + ["end"] * 4


def test_tree_radii_and_determinism():
    a = scenes.load("trees")
    b = scenes.load("trees")
    for oa, ob in zip(a.objects, b.objects):
        assert np.array_equal(oa.mesh.vertices, ob.mesh.vertices)
        radii = oa.info["radii"]
        assert np.all((radii >= 0.1) & (radii <= 0.5))
        irr = oa.params["irregularity"]
        for c, poly, r0 in zip(oa.info["centres"], oa.info["polygons"], radii):
            rr = np.linalg.norm(poly - c, axis=1)
            assert np.all(rr <= r0 * (1 + irr) + 1e-9) and np.all(rr >= r0 * (1 - irr) - 1e-9)
            assert rr.std() > 0.0  # irregular, not a cylinder
            assert rr.min() >= 0.1 - 1e-12 and rr.max() <= 0.5 + 1e-12


def _rock(seed):
    return scenes.from_dict({
        "scene": {"name": "r", "poses_deg": [[0, 0, 0]]},
        "objects": [{"name": "rock", "kind": "rock_face", "pose": {"x": 0, "y": 5}, "seed": seed,
                     "params": {"length": 6.0, "height": 2.0}}],
    })


def test_rock_is_seeded_and_its_end_truth_lies_on_the_mesh():
    r1, r2, r3 = _rock(1), _rock(1), _rock(2)
    assert np.array_equal(r1.objects[0].mesh.vertices, r2.objects[0].mesh.vertices)
    assert not np.array_equal(r1.objects[0].mesh.vertices, r3.objects[0].mesh.vertices)
    d = r1.objects[0].info["displacement"]
    assert d.min() >= 0.0 and d.max() <= 0.6 + 1e-12 and d.std() > 0.01
    # four end corners; the front ones sit on the displaced front, the back ones on y = 5 - thickness
    t = r1.truth
    assert len(t) == 4 and set(t.kind) == {"end"}
    assert np.sum(np.isclose(t.points[:, 1], 5.0 - 1.0)) == 2
    assert np.all(t.points[:, 1] <= 5.0 + 0.6 + 1e-12)


# --------------------------------------------------------------------------- errors

GOOD = """
[scene]
name = "t"
poses_deg = [[0.0, 0.0, 0.0]]

[[objects]]
name = "w"
kind = "brick_wall"
pose = { x = 0.0, y = 5.0 }
[objects.params]
length = 4.0
"""


def _write(tmp_path, text, name="bad.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_good_file_loads(tmp_path):
    s = scenes.load(_write(tmp_path, GOOD, "good.toml"))
    assert s.name == "t" and len(s.objects) == 1 and s.source.endswith("good.toml")


@pytest.mark.parametrize(
    "old, new, table, key",
    [
        ('kind = "brick_wall"', 'kind = "castle"', "objects[0]", "kind"),
        ('name = "w"\n', "", "objects[0]", "name"),
        ("length = 4.0", "length = 4.0\nlenght = 3.0", "objects[0] ('w')", "params.lenght"),
        ("length = 4.0", 'length = "four"', "objects[0] ('w')", "params.length"),
        ("length = 4.0", "length = -4.0", "objects[0] ('w')", "params.length"),
        ("pose = { x = 0.0, y = 5.0 }", "pose = { x = 0.0 }", "objects[0] ('w')", "pose.y"),
        ("pose = { x = 0.0, y = 5.0 }", "pose = { x = 0.0, y = 5.0, z = 1.0 }", "objects[0] ('w')", "pose.z"),
        ('name = "w"', 'name = "w"\ncolour = "red"', "objects[0] ('w')", "colour"),
        ('name = "w"', 'name = "w"\nreflectance = 1.5', "objects[0] ('w')", "reflectance"),
        ('name = "w"', 'name = "w"\nseed = -1', "objects[0] ('w')", "seed"),
        ("poses_deg = [[0.0, 0.0, 0.0]]", "poses_deg = [[0.0, 0.0]]", "[scene]", "poses_deg[0]"),
        ("poses_deg = [[0.0, 0.0, 0.0]]", "", "[scene]", "poses_deg"),
        ("poses_deg = [[0.0, 0.0, 0.0]]", "poses = [[0.0, 0.0, 0.0]]", "[scene]", "poses"),
        ('name = "t"', 'name = "t"\nscan_height = -0.5', "[scene]", "scan_height"),
        ('name = "t"', 'name = "t"\nunits = "feet"', "[scene]", "units"),
        ("length = 4.0", "length = 4.0\npath = [[0, 0], [1, 0]]", "objects[0] ('w')", "params.path"),
        ("length = 4.0", "length = 4.0\nclosed = 1", "objects[0] ('w')", "params.closed"),
    ],
)
def test_bad_file_names_file_table_and_key(tmp_path, old, new, table, key):
    assert old in GOOD
    path = _write(tmp_path, GOOD.replace(old, new, 1))
    with pytest.raises(SceneError) as info:
        scenes.load(path)
    msg = str(info.value)
    assert str(path) in msg and table in msg and key in msg, msg
    assert info.value.file == str(path) and info.value.key == key


def test_error_in_a_later_object_loads_nothing(tmp_path):
    text = GOOD + '\n[[objects]]\nname = "t2"\nkind = "trunk"\npose = { x = 3.0, y = 3.0 }\n[objects.params]\nradius = -0.2\n'
    with pytest.raises(SceneError, match=r"objects\[1\] \('t2'\): params.radius"):
        scenes.load(_write(tmp_path, text))


def test_duplicate_names_and_builder_errors(tmp_path):
    dup = GOOD + '\n[[objects]]\nname = "w"\nkind = "post"\npose = { x = 3.0, y = 3.0 }\n'
    with pytest.raises(SceneError, match="duplicate"):
        scenes.load(_write(tmp_path, dup))
    crowded = GOOD.replace('kind = "brick_wall"', 'kind = "tree_cluster"').replace("length = 4.0", "count = 50\nspread = 0.5")
    with pytest.raises(SceneError, match=r"params.count"):
        scenes.load(_write(tmp_path, crowded, "crowded.toml"))


def test_unknown_name_lists_available_and_bad_toml():
    with pytest.raises(SceneError) as info:
        scenes.load("no_such_scene")
    for name in SHIPPED:
        assert name in str(info.value)
    with pytest.raises(SceneError, match="invalid TOML"):
        scenes.loads("[scene\nname=", source="x.toml")
    with pytest.raises(SceneError, match="no such scene file"):
        scenes.load("/nonexistent/dir/x.toml")


_SIZES = [(k, name) for k, kind in scenes.KINDS.items() for name, p in kind.params.items()
          if p.type == "float" and p.lo == 0.0 and p.lo_open]


@settings(max_examples=examples(30), deadline=None)
@given(which=st.sampled_from(_SIZES), value=st.floats(max_value=0.0, allow_nan=False))
def test_any_non_positive_size_is_rejected(which, value):
    kind, param = which
    data = {"scene": {"name": "h", "poses_deg": [[0, 0, 0]]},
            "objects": [{"name": "o", "kind": kind, "pose": {"x": 0, "y": 0}, "params": {param: value}}]}
    with pytest.raises(SceneError) as info:
        scenes.from_dict(data)
    assert f"params.{param}" in str(info.value)
