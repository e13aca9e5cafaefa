"""The one run over every source (experiments/pipeline/run.py, sources/frames.py), and
the proof of its score on an oracle ladder.

Small settings keep each run well under a second: one cell of the protocol's table
(ε 0.2 m, 20 features a scan), few chance draws and bootstrap resamples, the scenes
with few poses.  The full grid is the same code at other settings."""

import json
import math

import numpy as np
import pytest

import gradedge.scenes as scenes
import gradedge.sim as sim
from gradedge.experiments.config import DetectorConfig
from gradedge.experiments.pipeline.oracle import Oracle
from gradedge.experiments.pipeline.run import ProtocolSettings, run
from gradedge.experiments.sources.frames import LogSource, SceneSource, sample_candidates
from gradedge.experiments.sources.log_config import WindowConfig

QUICK = ProtocolSettings(eps_m=(0.2,), counts=(20,), draws=20, bootstrap=200)


def _kappa(source_factory, detector, settings=QUICK, seed=0):
    return run(source_factory(), detector, settings, seed=seed).metrics()["repeatability"]["headline"]


@pytest.fixture(scope="module")
def built_up():
    return scenes.load("built_up")


def test_window_0_is_the_papers_experiment_and_later_ones_new_noise(built_up):
    windows = list(SceneSource(built_up, repeats=2).windows())
    ladar = sim.Ladar(sim.LadarConfig())
    with sim.World(built_up) as world:  # the paper's experiment: pose i draws from default_rng([seed, i])
        legacy = [ladar.scan(world, pose, np.random.default_rng([0, i])) for i, pose in enumerate(built_up.poses)]
    assert [w.index for w in windows] == [0, 1] and len(windows[0].frames) == len(built_up.poses)
    for frame, scan in zip(windows[0].frames, legacy):
        np.testing.assert_array_equal(frame.rings[0].ranges, scan.ranges)
    assert not np.array_equal(windows[1].frames[0].rings[0].ranges, legacy[0].ranges)
    assert [f.index for f in windows[1].frames] == [3, 4, 5]  # numbered through the run
    for w in windows:
        for i, (f, vis) in enumerate(zip(w.frames, w.visible)):
            assert vis.shape == (len(w.frames), len(f.points))
            np.testing.assert_array_equal(vis[i], f.valid)  # a scan sees what it measured
            assert not vis[:, ~f.valid].any()


def test_the_oracle_scores_near_the_top_and_falls_steadily_as_it_is_degraded(built_up):
    def k(**kw):
        return _kappa(lambda: SceneSource(built_up, repeats=4), Oracle(**kw))["kappa"]

    top = k()
    assert top >= 0.8
    for key, values in (("jitter_m", (0.05, 0.1, 0.3)), ("drop", (0.25, 0.5)), ("false_rate", (0.5, 1.0))):
        ladder = [top] + [k(**{key: v}) for v in values]
        assert all(a > b for a, b in zip(ladder, ladder[1:])), (key, ladder)


def test_the_oracle_scores_near_the_top_on_the_papers_scene_too():
    """paper_outdoor's wall ends and rock tops are seen against a farther surface from one
    pose and against the sky from another: without counting a place a pose sees only as a
    free edge as not visible from it, the oracle scored 0.73 there."""
    assert _kappa(lambda: SceneSource(scenes.load("paper_outdoor"), repeats=4), Oracle())["kappa"] >= 0.8


def test_a_place_another_pose_sees_only_as_a_free_edge_is_not_visible_from_it():
    from gradedge.experiments.pipeline.run import FREE_EDGE_RADIUS_M, window_views
    from gradedge.experiments.sources.frames import sample_candidates

    window = next(SceneSource(scenes.load("paper_outdoor"), repeats=1).windows())
    _, views = window_views(window, Oracle(), 0)  # the views a run scores
    hidden = 0
    for i, (view, raw) in enumerate(zip(views, window.visible)):
        assert not (view.visible & ~raw).any()  # only ever fewer places
        for j, other in enumerate(window.frames):
            if j == i:
                assert np.array_equal(view.visible[j], raw[j])
                continue
            free = other.points[other.valid & ~sample_candidates(other)]
            gone = np.flatnonzero(raw[j] & ~view.visible[j])
            hidden += gone.size
            for s in gone:  # each within the radius of one of scan j's free edges
                assert np.min(np.linalg.norm(free - window.frames[i].points[s], axis=1)) <= FREE_EDGE_RADIUS_M
    assert hidden > 0


def test_the_oracle_fires_only_where_the_truth_is(built_up):
    r = run(SceneSource(built_up, repeats=1), Oracle(), QUICK)
    own = r.metrics()["truth"]["own"]
    assert own["precision"] == 1.0 and own["localisation_m"]["max"] == 0.0
    with pytest.raises(ValueError, match="drop must be below 1"):
        Oracle(drop=1.0)
    with pytest.raises(ValueError, match="jitter_m must be a finite number >= 0"):
        Oracle(jitter_m=-0.1)


def test_a_detector_that_never_fires_is_reported_as_no_features(built_up):
    m = run(SceneSource(built_up, repeats=2), DetectorConfig("null"), QUICK).metrics()
    head = m["repeatability"]["headline"]
    assert head["kappa"] is None and head["rate"] is None and head["pairs"] == 0
    assert m["repeatability"]["table"][0]["note"] == "no features"
    assert m["own_features_per_scan"] == 0.0 and m["truth"]["own"]["precision"] is None
    assert m["truth"]["own"]["free_edge"]["n_features"] > 0  # its free edges, reported apart


@pytest.mark.slow
@pytest.mark.parametrize("name", scenes.available())
def test_a_random_detectors_interval_holds_zero_on_every_shipped_scene(name):
    scene = scenes.load(name)
    if scene.name == "outdoor_3d" or len(scene.poses) < 2:
        pytest.skip("the 2-D scenes; outdoor_3d's 3-D run is below")
    head = _kappa(lambda: SceneSource(scene, repeats=6), DetectorConfig("random"))
    lo, hi = head["kappa_ci95"]
    assert lo <= 0.0 <= hi, head


def test_the_same_config_and_seed_give_the_same_numbers(built_up):
    a = run(SceneSource(built_up, repeats=2, seed=3), DetectorConfig("gradient"), QUICK, seed=3).metrics()
    b = run(SceneSource(built_up, repeats=2, seed=3), DetectorConfig("gradient"), QUICK, seed=3).metrics()
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)
    c = run(SceneSource(built_up, repeats=2, seed=4), DetectorConfig("gradient"), QUICK, seed=4).metrics()
    assert c["repeatability"]["headline"] != a["repeatability"]["headline"]


def test_a_real_log_runs_through_the_same_pipeline(fr079):
    src = LogSource(fr079, windows=WindowConfig(max_windows=4))
    m = run(src, DetectorConfig("gradient"), QUICK).metrics()
    assert m["source"] == {"kind": "log", "name": str(fr079), "dimension": 2} and m["n_windows"] == 4
    assert m["truth"] is None and m["own_features_per_scan"] > 10
    head = m["repeatability"]["headline"]
    assert 0.0 < head["chance"] < 1.0 and head["kappa"] is not None and head["interval_unit"] == "windows"
    assert src.stats is not None and src.stats.scans > 0
    windows = list(LogSource(fr079, windows=WindowConfig(max_windows=2)).windows())
    for w in windows:
        assert len(w.frames) == 5
        for i, vis in enumerate(w.visible):
            assert vis[i].sum() == w.frames[i].valid.sum()
            assert (vis.sum(axis=1) > 0).sum() >= 3  # most of the other scans see some of it


def test_a_multi_beam_scene_runs_through_the_same_pipeline():
    scene = scenes.load("outdoor_3d")
    sensor = sim.sensor_preset("vlp16", sensor_height=1.8, azimuth_increments=(math.radians(0.8),) * 16)
    src = SceneSource(scene, sensor, repeats=2)
    assert src.dimension == 3
    m = run(src, DetectorConfig("gradient"), QUICK).metrics()
    assert m["source"]["dimension"] == 3 and m["truth"] is None
    head = m["repeatability"]["headline"]
    assert head["kappa"] is not None and head["kappa"] > 0.05 and head["kappa_ci95"][0] > 0.0


def test_chance_candidates_are_surface_samples():
    scan_r = np.array([np.inf, 5.0, 5.0, 5.0, np.inf, 5.0, 5.0, np.nan, 5.0, 5.0])
    import gradedge as ge
    from gradedge.experiments.sources.frames import Frame

    scan = ge.Scan(scan_r, np.full(10, 1e-4), 0.0, 0.01, pose=(0.0, 0.0, 0.0))
    f = Frame(0, (0.0, 0.0, 0.0), (scan,), scan.points(), np.array([0, 10]), np.zeros(2))
    # every valid sample but a free edge (a return beside +inf, REP 117: no return)
    assert np.flatnonzero(sample_candidates(f)).tolist() == [2, 6, 8, 9]


def test_each_ring_of_a_random_control_draws_its_own_numbers():
    from gradedge.experiments.pipeline.run import frame_features

    scene = scenes.load("outdoor_3d")
    sensor = sim.sensor_preset("vlp16", sensor_height=1.8, azimuth_increments=(math.radians(0.8),) * 16)
    frame = next(SceneSource(scene, sensor).windows()).frames[0]
    ff = frame_features(frame, DetectorConfig("random", params={"rate": 0.05}), 0)
    per_ring = [set((ff.index[(ff.index >= a) & (ff.index < b)] - a).tolist())
                for a, b in zip(frame.ring_starts[:-1], frame.ring_starts[1:])]
    # the ground rings return on the same columns: one stream for all would fire on the same ones
    valid = [frame.rings[k].valid for k in range(2)]
    assert np.array_equal(valid[0], valid[1]) and min(len(per_ring[0]), len(per_ring[1])) > 10
    assert len(per_ring[0] & per_ring[1]) < 0.5 * min(len(per_ring[0]), len(per_ring[1]))


def test_a_table_without_the_headline_cell_has_no_headline(built_up):
    m = run(SceneSource(built_up, repeats=2), DetectorConfig("gradient"),
            ProtocolSettings(eps_m=(0.5,), counts=(10,), draws=5, bootstrap=20)).metrics()
    assert m["repeatability"]["headline"] is None and m["repeatability"]["table"][0]["eps_m"] == 0.5


def test_the_free_edge_neighbour_test_equals_all_pairs_distances():
    from gradedge.experiments.pipeline.run import _near_any  # noqa: PLC2701 - the function under test

    rng = np.random.default_rng(5)
    for d in (2, 3):
        pts = rng.uniform(-20, 20, size=(3000, d))
        others = rng.uniform(-20, 20, size=(40, d))
        others[0] = pts[7] + 0.2 / np.sqrt(d) * (1 - 1e-9)  # just within the radius
        want = (np.linalg.norm(pts[:, None] - others[None], axis=2) <= 0.2).any(axis=1)
        got = _near_any(pts, others, 0.2)
        assert got[7] and np.array_equal(got, want)
    assert not _near_any(pts, np.zeros((0, 3)), 0.2).any()


def test_the_own_truth_curve_points_are_own_truths_headlines(built_up):
    from gradedge.experiments.config import DetectorConfig
    from gradedge.experiments.pipeline.run import TRUTH_CURVE_DEG, own_prf, own_truth

    r = run(SceneSource(built_up, repeats=1), DetectorConfig("gradient"), QUICK)
    every = [ff for w in r.features for ff in w]
    for c in (TRUTH_CURVE_DEG[0], 45.0, TRUTH_CURVE_DEG[-1]):
        full = own_truth(every, 0.3, c)
        assert own_prf(every, 0.3, c) == {k: full[k] for k in ("precision", "recall", "f1")}
