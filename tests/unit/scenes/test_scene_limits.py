"""Scene limits (issue 14): every runaway or unrepresentable request is refused up front,
naming the key and the limit; triangle estimates bound what the builders make."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import gradedge.scenes as scenes
from gradedge.experiments import cli
from gradedge.experiments.config import ConfigError, load_config
from gradedge.experiments.run_config import load_run_config
from gradedge.scenes import SceneError, limits
from gradedge.scenes.builders import KINDS
from gradedge.scenes.kind_spec import BuildContext
from tests.helpers import examples


def _data(objects=None, **scene):
    sc = {"name": "lim", "poses_deg": [[0.0, 0.0, 0.0]], **scene}
    objs = objects if objects is not None else [{"name": "o", "kind": "post", "pose": {"x": 3.0, "y": 0.0}}]
    return {"scene": sc, "objects": objs}


def _obj(kind, params=None, name="o", **pose):
    return {"name": name, "kind": kind, "pose": {"x": pose.get("x", 5.0), "y": pose.get("y", 0.0)},
            "params": params or {}}


def _refused(data, table, key, match):
    with pytest.raises(SceneError) as info:
        scenes.from_dict(data, source="lim.toml")
    msg = str(info.value)
    assert info.value.file == "lim.toml" and info.value.table == table and info.value.key == key, msg
    assert match in msg, msg


@pytest.mark.parametrize("data, table, key, match", [
    (_data(max_edge=1e-9), "[scene]", "max_edge", f"must be >= {limits.MIN_MAX_EDGE:g} m"),
    (_data(scan_height=1e300), "[scene]", "scan_height", "must be within ±10000"),
    (_data(poses_deg=[[float(i), 0.0, 0.0] for i in range(1000)]), "[scene]", "poses_deg", "1000 poses, more than the limit 50"),
    (_data(poses_deg=[[1e300, 0.0, 0.0]]), "[scene]", "poses_deg[0]", "must be within ±10000"),
    (_data(poses_deg=[[0.0, math.inf, 0.0]]), "[scene]", "poses_deg[0]", "must be finite"),
    (_data([_obj("trunk", {"facets": 10_000_000})]), "objects[0] ('o')", "params.facets", "must be <= 4096"),
    (_data([_obj("post", {"facets": 10_000_000})]), "objects[0] ('o')", "params.facets", "must be <= 4096"),
    (_data([_obj("tree_cluster", {"count": 100_000})]), "objects[0] ('o')", "params.count", "must be <= 1000"),
    (_data([_obj("brick_wall", {"path": [[math.inf, 0.0], [1.0, 0.0]]})]), "objects[0] ('o')", "params.path",
     "point 0 must be finite and within ±10000"),
    (_data([_obj("brick_wall", {"path": [[0.0, 0.0], [1.0, math.nan]]})]), "objects[0] ('o')", "params.path",
     "point 1 must be finite"),
    (_data([_obj("brick_wall", {"path": [[0.0, 0.0], [2e4, 0.0]]})]), "objects[0] ('o')", "params.path",
     "point 1 must be finite and within ±10000"),
    (_data([_obj("brick_wall", {"path": [[float(i), 0.0] for i in range(10_001)]})]), "objects[0] ('o')",
     "params.path", "10001 points, more than the limit 10000"),
    (_data([_obj("block", {"length": 1e300})]), "objects[0] ('o')", "params.length", "must be within ±10000"),
    (_data([_obj("rock_face", {"amplitude": 1e300})]), "objects[0] ('o')", "params.amplitude", "must be within"),
    (_data([_obj("enclosure", {"opening_deg": 1e300})]), "objects[0] ('o')", "params.opening_deg", "must be within"),
    (_data([_obj("block", x=1e5)]), "objects[0] ('o')", "pose.x", "must be within ±10000"),
    (_data([_obj("post", name=f"p{i}", x=float(i % 100), y=float(i // 100)) for i in range(1001)]), "[[objects]]",
     None, "1001 objects, more than the limit 1000"),
    # triangles: one object beyond the object limit, three within it but beyond the scene's
    (_data([_obj("brick_wall", {"length": 40.0, "height": 5.0})], max_edge=0.01), "objects[0] ('o')", None,
     "triangles, more than the limit 500,000 per object"),
    (_data([_obj("rock_face", {"resolution": 0.001})]), "objects[0] ('o')", None, "more than the limit 500,000"),
    (_data([_obj("block", {"length": 15.0, "width": 15.0, "height": 10.0}, name=f"b{i}", x=20.0 * i + 20.0)
            for i in range(3)], max_edge=0.05), "[scene]", "max_edge",
     "triangles, more than the limit 1,000,000 per scene"),
])
def test_limits_name_the_key_and_the_limit(data, table, key, match):
    _refused(data, table, key, match)


@pytest.mark.parametrize("second", [[0.0, 0.0, 0.0], [0.0, 0.0, 90.0], [0.006, -0.007, 0.0]],
                         ids=["identical", "turned on the spot", "9 mm away"])
def test_poses_closer_than_the_minimum_are_refused(second):
    """Issue 25 case 8: poses at one position score a repeatability experiment on the
    noise alone; the later pose is named with the one it is too close to."""
    _refused(_data(poses_deg=[[5.0, 5.0, 0.0], [0.0, 0.0, 0.0], second]), "[scene]", "poses_deg[2]",
             f"m from poses_deg[1], closer than {limits.MIN_POSE_SPACING:g} m (scenes.limits.MIN_POSE_SPACING)")


def test_poses_at_the_minimum_spacing_load():
    scene = scenes.from_dict(_data(poses_deg=[[0.0, 0.0, 0.0], [limits.MIN_POSE_SPACING, 0.0, 0.0],
                                              [0.0, -limits.MIN_POSE_SPACING, 45.0]]))
    assert len(scene.poses) == 3


def test_a_run_on_a_scene_with_repeated_poses_is_one_line_error(tmp_path, capsys):
    path = tmp_path / "twice.toml"
    path.write_text('[scene]\nname = "twice"\nposes_deg = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]\n'
                    '[[objects]]\nname = "p"\nkind = "post"\npose = { x = 3.0, y = 0.0 }\n', encoding="utf-8")
    code = cli.main(["repeatability", "--scene", str(path), "--no-figures", "--quiet", "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and str(path) in err and "poses_deg[1]" in err, err
    assert not (tmp_path / "r").exists() or not any((tmp_path / "r").iterdir())


def test_tree_count_that_cannot_fit_is_refused():
    # within the count limit but far too many for the disc: refused by area before any placement
    _refused(_data([_obj("tree_cluster", {"count": 200, "spread": 1.0, "facets": 8, "height": 0.5})]),
             "objects[0] ('o')", "params.count", "cannot place 200 trunks 0.4 m apart within spread 1.0 m: their discs")
    # fits by area but not by random placement: the placement gives up, naming the count
    _refused(_data([_obj("tree_cluster", {"count": 12, "spread": 1.0, "facets": 8, "height": 0.5})]),
             "objects[0] ('o')", "params.count", "cannot place 12 trunks")


def test_at_the_limits_a_scene_still_loads():
    scene = scenes.from_dict(_data([_obj("post", {"facets": limits.MAX_FACETS})],
                                   poses_deg=[[0.0, float(i), 0.0] for i in range(limits.MAX_POSES)],
                                   max_edge=limits.MIN_MAX_EDGE * 1000))
    assert len(scene.poses) == limits.MAX_POSES and len(scene.objects[0].mesh.faces) > 0


@pytest.mark.parametrize("content", [bytes(range(256)), b"\xff\xfe[scene]\n", "[scene]\nname = 'é'\n".encode("latin-1")])
def test_binary_scene_and_config_files_give_one_error_naming_the_file(tmp_path, capsys, content):
    path = tmp_path / "bin.toml"
    path.write_bytes(content)
    with pytest.raises(SceneError, match="not a UTF-8 text") as info:
        scenes.load(path)
    assert info.value.file == str(path)
    for loader in (load_config, load_run_config):
        with pytest.raises(ConfigError, match="not a UTF-8 text") as info:
            loader(path)
        assert str(path) in str(info.value)
    for argv in (["repeatability", "--scene", str(path)], ["repeatability", "--config", str(path)]):
        capsys.readouterr()
        assert cli.main(argv + ["--quiet", "--no-figures", "--out", str(tmp_path / "out")]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and str(path) in err and "UTF-8" in err, err


# --------------------------------------------------------------------------- estimates bound the builders


def _build_both(kind, params, max_edge, height=0.5):
    k = KINDS[kind]
    full = {name: p.default for name, p in k.params.items()}
    full.update(params)
    ctx = BuildContext(max_edge=max_edge, scan_height=height)
    est = k.estimate(full, ctx)
    built = k.build(full, np.random.default_rng(3), ctx)
    return est, built.faces.shape[0]


_CASES = st.one_of(
    st.builds(lambda L, W, H: ("block", {"length": L, "width": W, "height": H}),
              st.floats(0.2, 6.0), st.floats(0.2, 6.0), st.floats(0.2, 4.0)),
    st.builds(lambda L, W, c: ("car", {"length": L, "width": W, "chamfer": c}),
              st.floats(1.0, 5.0), st.floats(1.0, 3.0), st.floats(0.0, 0.45)),
    st.builds(lambda L, H, r, courses: ("brick_wall", {"length": L, "height": H, "relief": r, "courses": courses}),
              st.floats(0.5, 4.0), st.floats(0.2, 1.5), st.sampled_from([0.0, 0.005]), st.booleans()),
    st.builds(lambda a, b, T: ("brick_wall", {"path": [[0, 0], [a, 0], [a, b]], "thickness": T}),
              st.floats(1.0, 6.0), st.floats(1.0, 6.0), st.floats(0.1, 0.5)),
    st.builds(lambda L, H, res: ("rock_face", {"length": L, "height": H, "resolution": res}),
              st.floats(0.5, 4.0), st.floats(0.5, 3.0), st.floats(0.05, 0.5)),
    st.builds(lambda R, T, o: ("enclosure", {"radius": R, "thickness": T, "opening": o, "height": 1.0}),
              st.floats(1.0, 6.0), st.floats(0.1, 0.5), st.floats(0.0, 2.0)),
    st.builds(lambda f, H: ("post", {"facets": f, "height": H}), st.integers(6, 64), st.floats(0.2, 3.0)),
    st.builds(lambda f: ("trunk", {"facets": f, "irregularity": 0.2}), st.integers(8, 64)),
    st.builds(lambda n: ("tree_cluster", {"count": n, "facets": 12, "height": 1.0}), st.integers(1, 6)),
    st.builds(lambda L, W, res: ("terrain", {"length": L, "width": W, "resolution": res}),
              st.floats(1.0, 30.0), st.floats(1.0, 30.0), st.floats(0.3, 3.0)),
)


@settings(max_examples=examples(25), deadline=None)
@given(case=_CASES, max_edge=st.sampled_from([0.1, 0.25, 0.6]))
def test_triangle_estimates_bound_what_is_built(case, max_edge):
    kind, params = case
    est, actual = _build_both(kind, params, max_edge)
    assert actual <= est <= 2.5 * actual + 64, (kind, params, est, actual)


@pytest.mark.parametrize("name", ["paper_outdoor", "built_up", "small", "mesh_example", "outdoor_3d"])
def test_triangle_estimates_of_the_shipped_scenes(name):
    scene = scenes.load(name)
    ctx = BuildContext(max_edge=scene.max_edge, scan_height=scene.scan_height)
    for obj in scene.objects:
        est = KINDS[obj.kind].estimate(obj.params, ctx)
        assert len(obj.mesh.faces) <= est <= 2.5 * len(obj.mesh.faces) + 64, (name, obj.name)
