"""The 3-D experiment (gradedge.experiments.pipeline.three_d_run): truth edges and ring crossings against
closed forms, chance per ring, and the run end to end (controls, determinism, CLI)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import gradedge.scenes as scenes
from gradedge.errors import GradedgeError
import gradedge.sim as sim
from gradedge.experiments.scoring.association import repeat_counts
from gradedge.experiments.pipeline.three_d_run import (PoseFeatures, RingFeatures, ThreeDConfig, ThreeDError,
                                                        chance_per_ring, run_repeatability3d)
from gradedge.sim.edge_truth import Edges, ring_crossings, scene_edges, silhouette_edges
from gradedge.sim.world import embree_available

BACKEND = "embree" if embree_available() else "pybullet"


def _scene(objects):
    return scenes.from_dict({"scene": {"name": "t", "poses_deg": [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]}, "objects": objects})


BLOCK = _scene([{"name": "H", "kind": "block", "pose": {"x": 10.0, "y": 0.0},
                 "params": {"length": 4.0, "width": 2.0, "height": 5.0}},
                {"name": "G", "kind": "terrain", "pose": {"x": 0.0, "y": 0.0}, "seed": 3,
                 "params": {"length": 40.0, "width": 40.0, "amplitude": 0.3, "resolution": 1.0}}])


def _edges(a, b, kind="vertical"):
    a, b = np.atleast_2d(a).astype(float), np.atleast_2d(b).astype(float)
    n = a.shape[0]
    return Edges(a, b, np.zeros(n, np.int64), np.full(n, "x"), np.full(n, kind))


def test_ring_crossings_of_vertical_and_horizontal_edges():
    o = np.array([1.0, 2.0, 1.8])
    els = np.radians([-15.0, -5.0, 0.0, 5.0, 15.0])
    # a vertical edge 10 m away, 0..6 m tall: ring e crosses at z = 1.8 + 10 tan e
    pts, edge, ring = ring_crossings(_edges([11.0, 2.0, 0.0], [11.0, 2.0, 6.0]), o, els)
    # -15° meets z = 1.8 - 2.68 < 0: below the edge's foot
    assert sorted(ring) == [1, 2, 3, 4] and set(edge) == {0}
    assert np.allclose(pts[np.argsort(ring), 2], 1.8 + 10.0 * np.tan(els[1:]), atol=1e-12)
    assert np.allclose(pts[:, :2], [11.0, 2.0])
    # +15° crosses at 4.48 m: not on an edge 4 m tall
    pts, _, ring = ring_crossings(_edges([11.0, 2.0, 0.0], [11.0, 2.0, 4.0]), o, els)
    assert 4 not in ring and 3 in ring
    # a horizontal edge at z = 6, along y, 8 m ahead: ring e > 0 meets it where the horizontal
    # distance is 4.2 / tan e (48 m at 5°), twice; rings at or below 0 never
    pts, _, ring = ring_crossings(_edges([9.0, -60.0, 6.0], [9.0, 60.0, 6.0]), o, els)
    assert set(ring) == {3, 4} and np.bincount(ring, minlength=5)[3:].tolist() == [2, 2]
    horiz = np.hypot(pts[:, 0] - o[0], pts[:, 1] - o[1])
    assert np.allclose(horiz, 4.2 / np.tan(els[ring]), atol=1e-9)


def test_scene_edges_of_a_block_on_uneven_ground():
    e = scene_edges(BLOCK)
    H = BLOCK.index("H")
    assert set(e.object_index) == {H}  # the ground has no edges
    kinds = {k: e.kind == k for k in ("vertical", "top", "foot")}
    assert set(e.kind) == {"vertical", "top", "foot"}
    # the four corners, 5 m each, and the roof outline of 12 m at z = 5
    vert = np.abs(e.b[kinds["vertical"]] - e.a[kinds["vertical"]])[:, 2].sum()
    assert vert == pytest.approx(4 * 5.0)
    top = e.a[kinds["top"]]
    assert np.allclose(top[:, 2], 5.0)
    assert np.linalg.norm(e.b[kinds["top"]] - e.a[kinds["top"]], axis=1).sum() == pytest.approx(12.0)
    # the feet lie on the ground, which is uneven there
    feet = e.a[kinds["foot"]]
    assert np.all(feet[:, 2] >= 0.0) and np.all(feet[:, 2] <= 0.3) and np.ptp(feet[:, 2]) > 0.01
    with sim.World(BLOCK, backend=BACKEND) as w:  # a ray straight down from above a foot meets the ground there
        probe = feet.copy()
        probe[:, :2] += np.sign(probe[:, :2] - [10.0, 0.0]) * 0.05  # just outside the block
        hits = w.cast_segments(probe + [0.0, 0.0, 5.0], probe - [0.0, 0.0, 1.0])
        ground_z = (probe[:, 2] + 5.0) - hits.distance
    assert np.max(np.abs(ground_z - feet[:, 2])) < 0.02


def test_trunk_silhouettes_are_its_tangent_lines():
    sc = _scene([{"name": "T", "kind": "trunk", "pose": {"x": 10.0, "y": 0.0},
                  "params": {"radius": 0.5, "height": 4.0, "facets": 64}}])
    s = silhouette_edges(sc, [0.0, 0.0, 1.0])
    assert len(s) > 0 and set(s.kind) == {"silhouette"}
    # every silhouette edge is vertical, at a tangent point: bearing asin(r / d) off the centre
    assert np.allclose(s.a[:, :2], s.b[:, :2])
    bearing = np.abs(np.arctan2(s.a[:, 1], s.a[:, 0]))
    assert np.allclose(bearing, math.asin(0.5 / 10.0), atol=math.radians(0.3))
    assert {bool(v) for v in s.a[:, 1] > 0} == {True, False}  # both sides


def _ring(k, pts, free=None, cand=None):
    pts = np.asarray(pts, float)
    free = np.zeros(len(pts), bool) if free is None else np.asarray(free)
    cand = pts if cand is None else np.asarray(cand, float)
    return RingFeatures(k, pts, np.arange(len(pts)), np.full(len(pts), "gradient"), free, pts[free],
                        cand, cand)


def test_chance_per_ring_keeps_each_rings_density():
    """With each ring's candidates exactly its features, every draw is the detector's own
    features: the counts must equal them; drawing per pose instead would mix rings."""
    rng = np.random.default_rng(0)
    base = rng.uniform(0, 20, (30, 3))
    poses = []
    for p in range(3):
        pts = base + rng.normal(0, 0.05, base.shape)
        poses.append(PoseFeatures((0, 0, 0), np.zeros(3), [_ring(0, pts[:10]), _ring(1, pts[10:])]))
    ch = chance_per_ring(poses, (0.5, 1.0), np.random.default_rng(1), 5, gain=False)
    want = repeat_counts([pf.points for pf in poses], (0.5, 1.0))
    assert np.all(ch.all_counts == want[0]) and np.all(ch.two_counts == want[1])
    assert ch.features_per_pose == (30, 30, 30)
    # ring 0 draws only from its own 10 samples: with 10 candidates and k = 10 nothing else can come
    far = [PoseFeatures((0, 0, 0), np.zeros(3), [_ring(0, pf.rings[0].points),
                                                 _ring(1, pf.rings[1].points[:3], cand=pf.rings[1].points + 100)])
           for pf in poses]
    ch2 = chance_per_ring(far, (1.0,), np.random.default_rng(2), 20, gain=False)
    assert np.all(ch2.all_counts[:, 0] >= repeat_counts([pf.rings[0].points for pf in far], (1.0,))[0][0])
    with pytest.raises(GradedgeError, match="ring 1 has 5 features but 2 samples"):
        chance_per_ring([PoseFeatures((0, 0, 0), np.zeros(3), [_ring(1, base[:5], cand=base[:2])])] * 2,
                        (1.0,), np.random.default_rng(0), 2, gain=False)


def test_level_sensors_are_the_level_presets():
    from gradedge.experiments.pipeline.three_d_run import LEVEL_SENSORS
    from gradedge.sim.sensors import SENSOR_PRESETS, sensor_preset

    assert set(LEVEL_SENSORS) == {n for n in SENSOR_PRESETS if sensor_preset(n).level}


def test_bad_3d_configs_name_the_key():
    with pytest.raises(ThreeDError, match="sensor: unknown sensor preset 'lidar'"):
        ThreeDConfig(sensor="lidar")
    with pytest.raises(ThreeDError, match="radius 0.7 must be one of radii"):
        ThreeDConfig(radius=0.7)
    with pytest.raises(ThreeDError, match="crease_deg"):
        ThreeDConfig(crease_deg=0)
    with pytest.raises(ThreeDError, match="backend must be one of"):
        ThreeDConfig(backend="optix")
    with pytest.raises(GradedgeError, match="not level"):  # refused by the run's config, before any scan
        run_repeatability3d(ThreeDConfig(sensor="nodding"))


@pytest.fixture(scope="module")
def gradient_run():
    return run_repeatability3d(ThreeDConfig(draws=20, backend=BACKEND))


def test_the_3d_run_controls_and_truth(gradient_run):
    m = json.loads(json.dumps(gradient_run.metrics()))
    assert m["dimension"] == 3 and m["n_poses"] == 6 and m["sensor"]["rings"] == 16
    assert m["gain_all"] > 10 and m["ratio_gain_all"] is not None and m["ratio_gain_all"] > 2
    tr = m["truth"]
    assert tr["n_truth"] > 300 and tr["recall"] > 0.5 and tr["precision"] > 0.3
    assert {"building", "wall", "rock", "tree"} <= set(tr["by_class"])
    assert {"vertical", "top", "silhouette", "foot"} <= set(tr["by_kind"])
    assert [r["ring"] for r in tr["by_ring"]] == list(range(16))
    assert sum(r["matched"] for r in tr["by_ring"]) == tr["matched"]
    assert sum(v["n_features"] for v in tr["by_class"].values()) == tr["n_features"]
    null = run_repeatability3d(ThreeDConfig(draws=20, backend=BACKEND, detector="null")).metrics()
    assert null["repeated_all"] == null["null_repeated_all"] and null["gain_all"] == 0
    assert all(row["gain_all"] == 0 and row["chance_gain_all"] == 0 for row in null["by_radius"])
    # the random control (fires at random valid samples) gains what chance per ring gives
    rnd = run_repeatability3d(ThreeDConfig(draws=50, backend=BACKEND, detector="random")).metrics()
    for row in rnd["by_radius"]:
        lo, hi = row["chance_gain_all_ci95"]
        assert lo <= row["gain_all"] <= hi, row["radius_m"]


def test_the_3d_cli_writes_a_complete_deterministic_run(gradient_run, tmp_path, capsys):
    from gradedge.experiments.cli import main

    assert main(["repeatability3d", "--draws", "20", "--backend", BACKEND, "--out", str(tmp_path)]) == 0
    run = tmp_path / "latest"
    assert json.loads((run / "run.json").read_text())["complete"] is True
    assert (run / "repeatability3d.png").stat().st_size > 10_000
    from gradedge.experiments.results import write_json

    write_json(tmp_path / "direct.json", gradient_run.metrics())
    assert (run / "metrics.json").read_bytes() == (tmp_path / "direct.json").read_bytes()
    assert "vlp16 (16 rings) on outdoor_3d" in capsys.readouterr().out
    assert main(["repeatability3d", "--sensor", "nope", "--out", str(tmp_path)]) == 2
    assert "unknown sensor preset 'nope'" in capsys.readouterr().err


def test_docs_list_every_key_of_a_3d_run(gradient_run):
    from tests.integration.test_docs import _table

    rows = _table("`gradedge repeatability3d`: `metrics.json`")
    documented = {k for keys, cells in rows for k in keys if cells[0] == "3-D"}
    m = gradient_run.metrics()
    assert set(m) == documented
    truth_row = next(cells for keys, cells in rows if keys[:1] == ["truth"])
    for key in list(m["truth"]) + list(m["sensor"]):
        assert f"`{key}`" in (truth_row[1] if key in m["truth"] else next(
            c for k, c in rows if k[:1] == ["sensor"])[1]), key


def test_three_d_takes_plugin_detectors_by_module_and_class():
    # the one resolver of gradedge.plugin, as every other command
    assert ThreeDConfig(detector="tests.unit.gradedge.test_multiring:_RaisesAtSample5").detector.endswith(":_RaisesAtSample5")
    with pytest.raises(ThreeDError, match="detector: .*no_such_module"):
        ThreeDConfig(detector="no_such_module:Thing")


def test_chance_per_ring_replays_its_documented_draw_order():
    # One block: per pose, per ring in order, a (draws, m) array of uniform keys and the
    # k smallest chosen (replayed with argsort, not the code's argpartition); fixed
    # (free) points first in each pose.  Each draw's counts are repeat_counts of that.
    rng = np.random.default_rng(3)
    poses = []
    for p in range(3):
        rings = [_ring(k, rng.uniform(0, 10, (4, 3)), cand=rng.uniform(0, 10, (25, 3))) for k in range(2)]
        poses.append(PoseFeatures((0, 0, 0), np.zeros(3), rings))
    ch = chance_per_ring(poses, (1.0,), np.random.default_rng(8), 6, gain=False)
    g = np.random.default_rng(8)
    keys = [[g.random((6, rf.candidates.shape[0])) for rf in pf.rings] for pf in poses]
    for d in range(6):
        pts = [np.concatenate([np.zeros((0, 3))] + [rf.candidates[np.argsort(kk[d], kind="stable")[:rf.points.shape[0]]]
                                                     for rf, kk in zip(pf.rings, key)])
               for pf, key in zip(poses, keys)]
        a, t = repeat_counts(pts, (1.0,))
        assert ch.all_counts[d, 0] == a[0] and ch.two_counts[d, 0] == t[0]


def test_the_3d_console_table_is_aligned_whole_and_wrapped(gradient_run):
    from gradedge.experiments.pipeline.summaries import three_d_summary

    text = three_d_summary(gradient_run.metrics())
    lines = text.splitlines()
    assert max(len(line) for line in lines) <= 120  # the per-ring line was 1,000 characters
    rows = [line for line in lines if line.lstrip().split(" ", 1)[0].endswith("m") and "|" in line]
    assert len(rows) == len(gradient_run.metrics()["by_radius"]) >= 2
    assert len({line.index("|") for line in rows + [lines[1]]}) == 1  # the columns line up with the header
    for line in rows:  # a chance interval of counts is printed in whole numbers
        band = line.split("[", 1)[1].split("]", 1)[0]
        assert all(part.strip().lstrip("-").isdigit() for part in band.split(",")), line
    assert "(0)" not in text and "none " not in text  # no class row without truth
    assert any(line.startswith("  by ring") for line in lines) and any(line.startswith("    ") for line in lines)
