"""The uneven ground (gradedge.scenes.terrain, kind "terrain") and the shipped 3-D scene."""

from __future__ import annotations

import numpy as np
import pytest

import gradedge.scenes as scenes
from gradedge.scenes.loader import SceneError


def _ground(**params):
    data = {"scene": {"name": "g", "poses_deg": [[0.0, 0.0, 0.0]]},
            "objects": [{"name": "G", "kind": "terrain", "pose": {"x": 1.0, "y": 2.0}, "seed": 7, "params": params}]}
    return scenes.from_dict(data).objects[0]


def test_terrain_is_a_closed_seeded_height_field():
    g = _ground(length=20.0, width=10.0, amplitude=0.4, offset=0.1, resolution=0.5)
    m = g.mesh
    assert m.is_watertight and m.is_winding_consistent and m.volume > 0
    z = g.info["heights"]
    assert z.shape == (41, 21)
    assert z.min() == pytest.approx(0.1) and z.max() == pytest.approx(0.5)  # offset .. offset + amplitude
    assert np.ptp(np.diff(z, axis=0)) > 0  # uneven
    assert np.allclose(m.bounds[:, :2], [[-9.0, -3.0], [11.0, 7.0]])  # centred on the pose
    again = _ground(length=20.0, width=10.0, amplitude=0.4, offset=0.1, resolution=0.5)
    assert np.array_equal(again.mesh.vertices, m.vertices)  # same seed, same ground
    other = scenes.from_dict({"scene": {"name": "g", "poses_deg": [[0.0, 0.0, 0.0]]}, "objects": [
        {"name": "G", "kind": "terrain", "pose": {"x": 1.0, "y": 2.0}, "seed": 8,
         "params": {"length": 20.0, "width": 10.0, "amplitude": 0.4, "offset": 0.1, "resolution": 0.5}}]})
    assert not np.array_equal(other.objects[0].info["heights"], z)
    flat = _ground(amplitude=0.0, offset=-0.2, resolution=5.0)
    assert np.all(flat.info["heights"] == -0.2) and flat.mesh.is_watertight
    assert flat.label == "ground"


def test_bad_terrain_parameters_name_the_key():
    with pytest.raises(SceneError, match="amplitude"):
        _ground(amplitude=-1.0)
    with pytest.raises(SceneError, match="resolution"):
        _ground(resolution=0.0)


def test_outdoor_3d_scene():
    sc = scenes.load("outdoor_3d")
    assert len(sc.poses) >= 5
    kinds = {o.kind for o in sc.objects}
    assert {"terrain", "block", "brick_wall", "rock_face", "tree_cluster"} <= kinds
    ground = sc.objects[sc.index("G")]
    for x, y, _ in sc.poses:  # the ground is under every pose, the scan plane above it
        assert ground.mesh.bounds[0][0] < x < ground.mesh.bounds[1][0]
        assert ground.mesh.bounds[0][1] < y < ground.mesh.bounds[1][1]
    assert ground.mesh.bounds[1][2] < sc.scan_height
    assert sc.objects[sc.index("H")].mesh.bounds[1][2] == pytest.approx(6.0)  # the roof edge
