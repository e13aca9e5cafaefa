"""Mesh objects (``kind = "mesh"``): every file format, truth from the mesh against the
built-in kinds, ranges against exact geometry, bad files, and the shipped example."""

from __future__ import annotations

import json
import math
import tomllib
from fnmatch import fnmatch
from pathlib import Path

import numpy as np
import pytest
import trimesh

import gradedge.scenes as scenes
import gradedge.sim as sim
from gradedge.experiments import cli
from gradedge.scenes import SceneError, limits, meshes
from gradedge.scenes.builders import KINDS
from gradedge.scenes.kind_spec import BuildContext
from tests.helpers import ray_polygon

ROOT = Path(__file__).resolve().parents[3]
FORMATS = ("obj", "stl", "ply", "off", "glb", "gltf")  # gltf: JSON beside its .bin buffers
BOX = (4.0, 2.0, 3.0)  # length (x), width (y), height (m)


def _box_file(tmp_path: Path, ext: str, extents=BOX) -> Path:
    """A box like the built-in ``block``: centred in plan, from z = 0 up."""
    box = trimesh.creation.box(extents=extents)
    box.apply_translation((0.0, 0.0, extents[2] / 2.0))
    path = tmp_path / f"box.{ext}"
    box.export(path)
    return path


def _scene_file(tmp_path: Path, objects: str, poses="[[0.0, 0.0, 0.0]]", name="scene.toml", scene_keys="") -> Path:
    p = tmp_path / name
    p.write_text(f'[scene]\nname = "m"\nposes_deg = {poses}\n{scene_keys}\n{objects}', encoding="utf-8")
    return p


def _mesh_object(file: str, x=6.0, y=1.0, yaw=30.0, extra="") -> str:
    return (f'[[objects]]\nname = "m"\nkind = "mesh"\npose = {{ x = {x}, y = {y}, yaw_deg = {yaw} }}\n'
            f'reflectance = 0.7\n[objects.params]\nfile = "{file}"\n{extra}\n')


def _block_truth(x, y, yaw, length=BOX[0], width=BOX[1], height=BOX[2]):
    scene = scenes.from_dict({"scene": {"name": "b", "poses_deg": [[0, 0, 0]]}, "objects": [
        {"name": "b", "kind": "block", "pose": {"x": x, "y": y, "yaw_deg": yaw},
         "params": {"length": length, "width": width, "height": height}}]})
    return scene


def _same_points(a, b, tol=1e-9) -> bool:
    """Equal point sets (k, 2) to within ``tol`` (m), whatever their order."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 2)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 2)
    if a.shape != b.shape:
        return False
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    return bool(np.all(d.min(axis=1) <= tol) and np.all(d.min(axis=0) <= tol))


@pytest.mark.parametrize("ext", FORMATS)
def test_every_format_loads_placed_tessellated_with_the_block_truth(tmp_path, ext):
    _box_file(tmp_path, ext)
    scene = scenes.load(_scene_file(tmp_path, _mesh_object(f"box.{ext}")))
    (obj,) = scene.objects
    assert obj.kind == "mesh" and obj.label == "mesh" and obj.reflectance == 0.7
    assert obj.params["file"] == str(tmp_path / f"box.{ext}")  # relative to the scene file
    m = obj.mesh
    assert m.is_watertight and math.isclose(m.volume, np.prod(BOX), rel_tol=1e-9)
    edges = np.linalg.norm(m.triangles - np.roll(m.triangles, 1, axis=1), axis=2)
    assert edges.max() <= scene.max_edge * (1 + 1e-9)
    block = _block_truth(6.0, 1.0, 30.0)
    assert np.allclose(m.bounds, block.objects[0].mesh.bounds, atol=1e-12)
    assert list(scene.truth.kind) == ["corner"] * 4 and np.all(scene.truth.radius == 0.0)
    assert _same_points(scene.truth.points, block.truth.points)


def test_scale_vector_and_scalar(tmp_path):
    _box_file(tmp_path, "obj", extents=(1.0, 1.0, 1.0))
    vec = scenes.load(_scene_file(tmp_path, _mesh_object("box.obj", yaw=0.0, extra="scale = [4.0, 2.0, 3.0]")))
    assert np.allclose(vec.objects[0].mesh.bounds, [[4.0, 0.0, 0.0], [8.0, 2.0, 3.0]], atol=1e-12)
    assert _same_points(vec.truth.points, _block_truth(6.0, 1.0, 0.0).truth.points, tol=1e-12)
    sc = scenes.load(_scene_file(tmp_path, _mesh_object("box.obj", yaw=0.0, extra="scale = 2.5")))
    assert np.allclose(sc.objects[0].mesh.extents, [2.5, 2.5, 2.5])


def test_tessellation_count_is_bounded_and_keeps_the_truth():
    box = trimesh.creation.box(extents=(10.0, 3.0, 2.0))
    V, F = np.asarray(box.vertices), np.asarray(box.faces)
    for e in (0.25, 0.7, 3.0, 20.0):
        Vt, Ft = meshes.tessellate(V, F, e)
        bound = meshes.tessellated_count(V, F, e)
        assert bound / 4 <= Ft.shape[0] <= bound
        tri = Vt[Ft]
        assert np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2).max() <= e * (1 + 1e-9)
        assert meshes.mesh_truth(Vt, Ft, 0.3) == meshes.mesh_truth(V, F, 0.3)


# --------------------------------------------------------------------------- truth: mesh vs built-in


def _built(kind, params, height=0.5, max_edge=0.25):
    k = KINDS[kind]
    full = {name: p.default for name, p in k.params.items()}
    full.update(params)
    return k.build(full, np.random.default_rng(0), BuildContext(max_edge=max_edge, scan_height=height))


@pytest.mark.parametrize("kind, params", [
    ("block", {"length": 4.0, "width": 2.0, "height": 3.0}),
    ("block", {"length": 10.0, "width": 6.0, "height": 6.0}),
    ("car", {"chamfer": 0.3}),              # 45° creases
    ("car", {"chamfer": 0.0}),
    ("brick_wall", {"path": [[0, 6], [0, 0], [8, 0], [10, 3]], "thickness": 0.3}),  # 90° and 56° corners, ends
    ("brick_wall", {"path": [[0, 0], [6, 0], [6, 4], [0, 4]], "closed": True}),
    ("enclosure", {"radius": 6.0, "opening": 2.0, "opening_deg": 40.0}),
])
def test_truth_from_the_built_mesh_equals_the_builders_listed_truth(kind, params):
    """Two independent derivations: the builder lists its discontinuities by
    construction; :func:`mesh_truth` finds them from the triangles it built."""
    built = _built(kind, params)
    listed = [(x, y) for x, y, _, _ in built.truth]
    derived = meshes.mesh_truth(built.vertices, built.faces, 0.5)
    assert {k for *_, k, _ in derived} == {"corner"} and {r for *_, r in derived} == {0.0}  # closed solids
    assert _same_points([(x, y) for x, y, _, _ in derived], listed)


def _fold(turn_deg):
    """A sheet of two 3 m panels, 2 m high, the second turned by ``turn_deg``."""
    t = math.radians(turn_deg)
    plan = [(0.0, 0.0), (3.0, 0.0), (3.0 + 3.0 * math.cos(t), 3.0 * math.sin(t))]
    V = np.array([(x, y, z) for x, y in plan for z in (0.0, 2.0)])
    F = np.array([[0, 2, 3], [0, 3, 1], [2, 4, 5], [2, 5, 3]])
    return V, F


def test_crease_threshold_separates_corners_from_facets():
    for turn, corners in ((25.0, 0), (29.0, 0), (31.0, 1), (60.0, 1)):
        truth = meshes.mesh_truth(*_fold(turn), 1.0)
        assert [k for *_, k, _ in truth].count("corner") == corners, turn
        assert [k for *_, k, _ in truth].count("end") == 2
    assert len(meshes.mesh_truth(*_fold(29.0), 1.0, crease_deg=20.0)) == 3
    # a post's 16 facets turn by 22.5°: no truth; 6 facets turn by 60°: six corners
    post = _built("post", {"facets": 16})
    assert meshes.mesh_truth(post.vertices, post.faces, 0.5) == []
    six = _built("post", {"facets": 6})
    assert len(meshes.mesh_truth(six.vertices, six.faces, 0.5)) == 6


def test_open_surface_ends_and_a_mixed_winding():
    V = np.array([[0, 0, 0], [3, 0, 0], [3, 0, 2], [0, 0, 2], [3, 3, 0], [3, 3, 2]], dtype=np.float64)
    F = np.array([[0, 1, 2], [0, 2, 3], [1, 4, 5], [1, 5, 2]])
    truth = meshes.mesh_truth(V, F, 1.0)
    assert truth == [(0.0, 0.0, "end", 0.0), (3.0, 0.0, "corner", 0.0), (3.0, 3.0, "end", 0.0)]
    flipped = F.copy()
    flipped[1] = flipped[1, ::-1]  # a file that winds one triangle of a flat panel the other way
    assert meshes.mesh_truth(V, flipped, 1.0) == truth
    # the plane below or above the sheet, or along its top edge, meets nothing with a single point
    assert meshes.mesh_truth(V, F, -0.1) == [] and meshes.mesh_truth(V, F, 2.5) == []


def test_truth_follows_the_scan_height(tmp_path):
    _box_file(tmp_path, "ply")
    path = _scene_file(tmp_path, _mesh_object("box.ply"))
    block = _block_truth(6.0, 1.0, 30.0)
    for h in (0.01, 2.0, 2.99):
        assert _same_points(scenes.load(path, scan_height=h).truth.points, block.truth.points)
    # above the 3 m box the plane meets no edge: no truth, where the built-in block lists its corners anyway
    assert len(scenes.load(path, scan_height=3.5).truth) == 0 and len(block.truth) == 4


def test_a_scene_mixes_mesh_and_built_in_objects(tmp_path):
    _box_file(tmp_path, "stl")
    text = _mesh_object("box.stl") + ('[[objects]]\nname = "p"\nkind = "post"\npose = { x = -3.0, y = 2.0 }\n')
    scene = scenes.load(_scene_file(tmp_path, text))
    assert [o.kind for o in scene.objects] == ["mesh", "post"]
    assert list(scene.truth.object_name) == ["m"] * 4 + ["p"]
    assert list(scene.truth.object_index) == [0] * 4 + [1]


# --------------------------------------------------------------------------- simulator vs exact geometry


def test_ranges_to_a_mesh_object_match_its_exact_polygon(tmp_path):
    _box_file(tmp_path, "glb")
    scene = scenes.load(_scene_file(tmp_path, _mesh_object("box.glb", x=5.0, y=1.0, yaw=25.0)))
    block = _block_truth(5.0, 1.0, 25.0)
    corners = block.truth.points  # the block's plan polygon in world coordinates, CCW
    pose = (-1.0, 0.5, 0.2)
    with sim.World(scene) as world:
        scan = sim.Ladar(noise="ideal", angle_increment=math.radians(0.1)).scan(world, pose)
    expect = ray_polygon(corners, pose[:2], pose[2] + scan.bearings)
    hit = np.isfinite(expect)
    assert hit.sum() > 50
    assert np.array_equal(np.isfinite(scan.true_range) & (scan.object_id == 0), hit)
    assert np.max(np.abs(scan.true_range[hit] - expect[hit])) < 1e-9


# --------------------------------------------------------------------------- bad mesh files


def _expect_file_error(tmp_path, mesh_name, match, key="params.file"):
    scene = _scene_file(tmp_path, _mesh_object(mesh_name))
    with pytest.raises(SceneError) as info:
        scenes.load(scene)
    msg = str(info.value)
    assert str(scene) in msg and str(tmp_path / mesh_name) in msg and info.value.key == key, msg
    assert "\n" not in msg
    assert match in msg, msg
    return msg


def test_missing_unreadable_broken_empty_and_non_finite_files(tmp_path):
    _expect_file_error(tmp_path, "nowhere.obj", "cannot read mesh file")
    (tmp_path / "adir.obj").mkdir()
    _expect_file_error(tmp_path, "adir.obj", "not a file")
    (tmp_path / "bad.glb").write_bytes(b"glTF\x07\x00\x00\x00garbage")
    _expect_file_error(tmp_path, "bad.glb", "cannot read as a .glb mesh")
    (tmp_path / "bad.ply").write_text("ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2\n")
    _expect_file_error(tmp_path, "bad.ply", "cannot read as a .ply mesh")
    (tmp_path / "empty.obj").write_text("")
    _expect_file_error(tmp_path, "empty.obj", "empty mesh")
    (tmp_path / "garbage.stl").write_bytes(bytes(range(256)) * 3)
    _expect_file_error(tmp_path, "garbage.stl", "")
    (tmp_path / "nan.obj").write_text("v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n")
    _expect_file_error(tmp_path, "nan.obj", "non-finite")
    (tmp_path / "inf.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 inf 0\nf 1 2 3\n")
    _expect_file_error(tmp_path, "inf.obj", "non-finite")
    (tmp_path / "index.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n")  # no vertex 9
    # named by its line (trimesh's parser failed with numpy's IndexError, naming none)
    _expect_file_error(tmp_path, "index.obj", "line 4: face refers to vertex 9; the file has 3 vertices")
    (tmp_path / "back.obj").write_text("v 0 0 0\nv 1 0 0\nf -1 -2 -3\nv 0 1 0\n")  # -3 before the third vertex
    _expect_file_error(tmp_path, "back.obj", "line 3: face refers to vertex -3; the file has 3 vertices, 2 of them")
    (tmp_path / "box.xyz").write_text("0 0 0\n1 0 0\n")
    _expect_file_error(tmp_path, "box.xyz", "not a mesh file format")


def test_over_large_meshes(tmp_path, monkeypatch):
    ball = trimesh.creation.icosphere(subdivisions=2)  # 320 triangles
    ball.export(tmp_path / "ball.ply")
    monkeypatch.setattr(meshes, "MAX_FILE_TRIANGLES", 319)
    _expect_file_error(tmp_path, "ball.ply", "320 triangles, more than the limit 319")
    monkeypatch.undo()
    # a small file whose tessellation to max_edge would be too large: refused before it is built
    big = trimesh.Trimesh([[0, 0, 0], [2000, 0, 0], [0, 0, 2000]], [[0, 1, 2]])
    big.export(tmp_path / "big.obj")
    with pytest.raises(SceneError, match=r"objects\[0\] \('m'\): would have about [\d,]+ triangles, more than the "
                                         r"limit 500,000 per object"):
        scenes.load(_scene_file(tmp_path, _mesh_object("big.obj")))
    with pytest.raises(SceneError, match=r"params.scale: .*big.obj: scaled vertices reach 2e\+07 m"):
        scenes.load(_scene_file(tmp_path, _mesh_object("big.obj", extra="scale = 1e4")))
    monkeypatch.setattr(meshes, "MAX_FILE_BYTES", 100)
    _expect_file_error(tmp_path, "ball.ply", "larger than the limit 100")


@pytest.mark.parametrize("extra, key, match", [
    ("scale = 0.0", "params.scale", "must be > 0"),
    ("scale = -1.0", "params.scale", "must be > 0"),
    ("scale = [1.0, 2.0]", "params.scale", "a number or [sx, sy, sz]"),
    ('scale = "big"', "params.scale", "must be a number"),
    ("scale = nan", "params.scale", "must be finite"),
    ("colour = 1", "params.colour", "unknown parameter of mesh"),
])
def test_bad_mesh_parameters(tmp_path, extra, key, match):
    _box_file(tmp_path, "obj")
    with pytest.raises(SceneError) as info:
        scenes.load(_scene_file(tmp_path, _mesh_object("box.obj", extra=extra)))
    assert info.value.key == key and match in str(info.value), str(info.value)


def test_file_must_be_a_string_and_is_required(tmp_path):
    for body, match in (("file = 3", "must be a file path"), ("", "missing parameter")):
        text = '[[objects]]\nname = "m"\nkind = "mesh"\npose = { x = 1.0, y = 1.0 }\n[objects.params]\n' + body
        with pytest.raises(SceneError, match=match) as info:
            scenes.load(_scene_file(tmp_path, text))
        assert info.value.key == "params.file"


# --------------------------------------------------------------------------- the shipped example


def test_shipped_example_and_its_package_data():
    scene = scenes.load("mesh_example")
    kinds = [o.kind for o in scene.objects]
    assert kinds.count("mesh") == 2 and "brick_wall" in kinds
    house, fence = scene.objects[0], scene.objects[1]
    assert house.mesh.is_watertight and house.params["file"].endswith("l_building.obj")
    assert len(trimesh.load(house.params["file"], force="mesh").faces) <= 300  # a small file
    t = scene.truth
    assert list(t.kind[t.object_name == "house"]) == ["corner"] * 6  # the L's six plan corners
    assert sorted(t.kind[t.object_name == "fence"]) == ["corner", "corner", "end", "end"]
    # the mesh files are package data (pyproject), so an installed package has them
    data = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    package_data = data["tool"]["setuptools"]["package-data"]
    for obj in scene.objects:
        if obj.kind == "mesh":
            # the file's package: gradedge.scenes, or a data folder listed as its own package
            rel = Path(obj.params["file"]).relative_to(ROOT / "scenes")
            package = ".".join(("gradedge.scenes", *rel.parent.parts))
            globs = package_data[package]
            assert any(fnmatch(rel.name, g) for g in globs), (package, rel.name, globs)


def test_shipped_mesh_files_are_what_the_script_writes(tmp_path):
    """``scenes/assets/make_assets.py`` documents the files: it must still write them."""
    import runpy

    ns = runpy.run_path(str(ROOT / "scenes" / "assets" / "make_assets.py"))
    b = ns["l_building"]()
    assert trimesh.exchange.obj.export_obj(b, include_normals=False, header=None) == \
        (ROOT / "scenes" / "assets" / "l_building.obj").read_text()
    assert trimesh.exchange.ply.export_ply(ns["fence"](), encoding="ascii") == \
        (ROOT / "scenes" / "assets" / "fence.ply").read_bytes()


def test_cli_repeatability_on_the_mesh_example(tmp_path, capsys):
    assert cli.main(["repeatability", "--scene", "mesh_example", "--no-figures", "--quiet", "--out",
                     str(tmp_path)]) == 0
    metrics = json.loads((tmp_path / "latest" / "metrics.json").read_text())
    truth = metrics["truth"]
    assert truth["precision"] is not None and truth["recall"] is not None
    assert 0.0 < truth["precision"] <= 1.0 and 0.0 < truth["recall"] <= 1.0


# --------------------------------------------------------------------------- malformed files, named


def _box_stl():
    return trimesh.exchange.stl.export_stl(trimesh.creation.box())


def test_a_truncated_binary_stl_names_its_count_and_size(tmp_path):
    data = _box_stl()
    path = tmp_path / "cut.stl"
    path.write_bytes(data[:-30])
    with pytest.raises(meshes.MeshError, match=r"cut\.stl: truncated or malformed binary STL: its header claims 12 "
                                        r"triangles \(684 bytes\), the file has 654 bytes"):
        meshes.read_mesh(path)
    path.write_bytes(data[:40])
    with pytest.raises(meshes.MeshError, match="shorter than a binary STL's 84-byte header"):
        meshes.read_mesh(path)


def test_a_binary_stl_claiming_too_many_triangles_is_refused_unread(tmp_path):
    import struct

    data = _box_stl()
    path = tmp_path / "huge.stl"
    path.write_bytes(data[:80] + struct.pack("<I", 2**32 - 1) + data[84:])
    with pytest.raises(meshes.MeshError, match="claims 4294967295 triangles, more than the limit"):
        meshes.read_mesh(path)


def test_binary_bytes_in_a_text_mesh_format_are_named_not_an_encoding_module(tmp_path):
    rng = np.random.default_rng(0)
    junk = bytes(rng.integers(128, 256, 400, dtype=np.uint8))
    for name, data in (("junk.obj", junk), ("junk.off", junk), ("solid.stl", b"solid x\n" + b"v 1 2 3\n" + junk)):
        path = tmp_path / name
        path.write_bytes(data)
        with pytest.raises(meshes.MeshError) as err:
            meshes.read_mesh(path)
        assert name in str(err.value) and "Module" not in str(err.value), str(err.value)


def test_whole_binary_and_ascii_stls_still_read(tmp_path):
    box = trimesh.creation.box()
    (tmp_path / "b.stl").write_bytes(_box_stl())
    (tmp_path / "a.stl").write_text(trimesh.exchange.stl.export_stl_ascii(box))
    for name in ("a.stl", "b.stl"):
        V, F = meshes.read_mesh(tmp_path / name)
        assert F.shape == (12, 3) and V.shape == (8, 3)


def test_an_ascii_stl_named_in_utf8_reads(tmp_path):
    text = trimesh.exchange.stl.export_stl_ascii(trimesh.creation.box()).replace("solid", "solid Würfel", 1)
    (tmp_path / "w.stl").write_text(text, encoding="utf-8")
    V, F = meshes.read_mesh(tmp_path / "w.stl")
    assert F.shape == (12, 3)
