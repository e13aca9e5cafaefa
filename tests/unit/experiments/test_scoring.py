"""The scoring pipeline and its controls: null gets no credit, random gets chance.

A score is trusted only once a detector that never fires scores nothing from it
and a detector that fires at random scores what chance gives (issue 10).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import gradedge as ge
from gradedge.experiments.config import ExperimentConfig
from gradedge.experiments.scoring.features import features_from_events, free_features
from gradedge.experiments.scoring.metrics import _ratio, format_ratio, score_metrics
from gradedge.experiments.scoring.window import scan_features, score_window

RADII = (0.1, 0.2, 0.5, 1.0)


@pytest.fixture(scope="module")
def outdoor():
    """paper_outdoor's five default scans and the scene's truth visibility."""
    import gradedge.scenes as scenes
    from gradedge.experiments.pipeline.experiment import shared_windows
    from gradedge.experiments.run_config import RunConfig

    cfg = ExperimentConfig()
    scene = scenes.load(cfg.scene)
    windows, visible = shared_windows(RunConfig(cfg), scene=scene)
    return cfg, scene, [f.rings[0] for f in windows[0].frames], (windows, visible)


def _window(scans, detector, draws=200, seed=0, **params):
    scored = []
    for i, scan in enumerate(scans):
        kw = dict(params)
        if detector == "random":
            kw.setdefault("seed", [seed, i])
        det = ge.detect_scan(scan, detector=detector, **kw)
        scored.append(scan_features(scan, det, variants=False, scan_id=i))
    return score_window(scored, RADII, [seed, 1000], draws)


def test_null_detector_never_fires_and_reports_the_streams_edges():
    r = np.array([5.0, 5.0, math.inf, 6.0, 6.0, 6.0, math.nan, 7.0, 7.0])
    det = ge.NullDetector(0.01)
    res = det.run(r, np.full(r.size, 1e-4))
    assert [e.kind for e in res.events] == ["gap", "resume", "gap", "resume"]
    assert res.indices.size == 0 and np.all(res.phase == 0)
    # the gap/resume events are exactly the gradient detector's on the same stream
    ref = [(e.index, e.kind, e.last_index, e.next_index) for e in ge.GradientEdgeDetector(0.01).run(r, np.full(r.size, 1e-4)).events
           if e.kind != "gradient"]
    assert [(e.index, e.kind, e.last_index, e.next_index) for e in res.events] == ref


def test_random_detector_rate_seed_and_chunks():
    rng = np.random.default_rng(0)
    r = rng.uniform(1, 10, 20000)
    r[rng.random(r.size) < 0.1] = math.inf
    v = np.full(r.size, 1e-4)
    a = ge.RandomDetector(0.01, rate=0.05, seed=3).run(r, v)
    b = ge.RandomDetector(0.01, rate=0.05, seed=3).run(r, v)
    assert a.indices.tolist() == b.indices.tolist()
    valid = np.isfinite(r)
    assert a.indices.size == pytest.approx(0.05 * valid.sum(), rel=0.1)
    assert np.all(valid[a.indices])
    # chunked on-line feeding gives the same features
    d = ge.RandomDetector(0.01, rate=0.05, seed=3)
    events = []
    for lo in range(0, r.size, 777):
        events += d.feed(r[lo:lo + 777], v[lo:lo + 777])
    assert [e.index for e in events if e.kind == "random"] == a.indices.tolist()
    assert ge.RandomDetector(0.01, rate=0.05, seed=4).run(r, v).indices.tolist() != a.indices.tolist()
    for bad in (-0.1, 1.5, "x", True):
        with pytest.raises(ValueError, match="rate"):
            ge.RandomDetector(0.01, rate=bad)
    with pytest.raises(ValueError, match="seed"):
        ge.RandomDetector(0.01, seed=-1)


def test_one_feature_per_sample():
    # a lone return between two no-returns: a resume and a gap on the same sample
    r = np.array([math.inf, math.inf, 5.0, math.inf, 6.0, 6.0, 6.0, 6.0])
    scan = ge.Scan(ranges=r, variances=np.full(r.size, 1e-4), angle_min=0.0, angle_increment=0.01,
                   range_min=0.0, range_max=50.0, pose=(0.0, 0.0, 0.0))
    res = ge.detect_scan(scan, detector="null")
    placed = [e for e in res.events if e.kind in ("gap", "resume")]
    assert [(e.kind, e.near_index) for e in placed][:2] == [("resume", 2), ("gap", 2)]
    f = features_from_events(scan, res)
    assert f.index.tolist() == [2, 4] and len(set(f.index.tolist())) == len(f)


@pytest.mark.slow
def test_null_gains_nothing_at_every_radius(outdoor):
    cfg, scene, scans, shared = outdoor
    from gradedge.experiments.pipeline.experiment import run_experiment
    from gradedge.experiments.run_config import RunConfig

    m = run_experiment(RunConfig(cfg.replace(detector={"name": "null"})), shared=shared, scene=scene).metrics()
    assert sum(m["free_features_per_pose"]) == sum(m["features_per_pose"]) > 0
    for row in m["by_radius"]:
        assert row["gain_all"] == 0
        assert row["chance_gain_all"] == 0.0 and row["chance_gain_all_ci95"] == [0.0, 0.0]
        assert not any("at_least_two" in k for k in row)  # a fragmentation count: not reported
        assert row["ratio_gain_all"] is None and row["ratio_gain_all_gt"] is None
        # the free edges alone are what the plain count credits today
        assert row["repeated_all"] == row["null_repeated_all"]
    assert m["null_repeated_all"] > 0  # the sky edges that used to be counted as found


def test_free_features_are_the_detectors_gap_edges(outdoor):
    _, _, scans, _ = outdoor
    for scan in scans:
        free = free_features(scan)
        s = scan_features(scan, ge.detect_scan(scan), variants=False)
        assert set(free.index.tolist()) <= set(s.features.index.tolist())
        assert int(s.free.sum()) == len(free)
        assert len(s.own_candidates) == int(scan.valid.sum()) - len(free)


@pytest.mark.slow
def test_random_detector_scores_chance(outdoor):
    """Over 20 seeds the random control's gain stays within chance's band.

    (10 seeds were too few for a 3-sigma bound on the mean z once the chance draws
    were batched, with chance means that agree with the old sampler's to 0.01 over
    10,000 draws.)  Scored at 1 m and at 0.5 m, where the all-pose gain is not 0.
    """
    _, _, scans, _ = outdoor
    z_by, outside = {1.0: [], 0.5: []}, 0
    for seed in range(20):
        window = _window(scans, "random", seed=seed, rate=0.015)
        for radius, z in z_by.items():
            m = score_metrics([window], radius)
            lo, hi = m["chance_gain_all_ci95"]
            outside += not (lo <= m["gain_all"] <= hi)
            row = next(r for r in m["by_radius"] if r["radius_m"] == radius)
            z.append((m["gain_all"] - m["chance_gain_all"]) / max(row["chance_gain_all_std"], 0.5))
    # 40 comparisons with 95 % bands: 2 expected outside; 7 or more is p < 0.004
    assert outside <= 6
    for z in z_by.values():
        assert abs(np.mean(z)) < 3.0 / math.sqrt(len(z))


def test_gradient_detector_beats_chance_on_paper_outdoor(outdoor):
    _, _, scans, _ = outdoor
    m = score_metrics([_window(scans, "gradient")], 1.0)
    assert m["gain_all"] > m["chance_gain_all_ci95"][1]
    assert m["repeated_all"] == m["null_repeated_all"] + m["gain_all"]


def test_chance_intervals_and_determinism(outdoor):
    _, _, scans, _ = outdoor
    w = _window(scans, "gradient", draws=50)
    a = score_metrics([w], 1.0)
    assert a == score_metrics([_window(scans, "gradient", draws=50)], 1.0)
    gain_draws = w.chance_gain.all_counts - w.null_counts[0][None, :]
    for j, row in enumerate(a["by_radius"]):
        # the interval is the 2.5 / 97.5 percentiles of the draws (the mean may lie
        # outside it when one draw in 50 hits)
        assert row["chance_repeated_all_ci95"] == list(np.percentile(w.chance.all_counts[:, j], [2.5, 97.5]))
        assert row["chance_gain_all_ci95"] == list(np.percentile(gain_draws[:, j], [2.5, 97.5]))
        assert row["chance_gain_all"] == pytest.approx(gain_draws[:, j].mean())
    assert a["chance_draws"] == 50 and a["n_windows"] == 1


def test_ratio_with_no_chance_hit_is_a_lower_bound():
    assert _ratio(4.0, np.zeros(200), 200) == (None, pytest.approx(4 * 200 / 3))
    assert _ratio(0.0, np.zeros(200), 200) == (None, None)
    assert _ratio(2.0, np.array([0, 1, 0, 1]), 4) == (4.0, None)
    assert _ratio(2.0, np.array([-1, 0, 0, 0]), 4) == (None, None)  # a negative chance gain has no ratio
    assert format_ratio({"r": None, "r_gt": 266.7}, "r") == "> 267"
    assert format_ratio({"r": None, "r_gt": 2.5}, "r") == "> 2.5"
    assert format_ratio({"r": 12.34, "r_gt": None}, "r") == "12.3"
    assert format_ratio({"r": None, "r_gt": None}, "r") == "n/a"


def test_many_windows_mean_and_per_draw_chance(outdoor):
    _, _, scans, _ = outdoor
    w0 = _window(scans, "gradient", draws=20, seed=0)
    w1 = _window(scans, "gradient", draws=20, seed=1)
    w1.index = 1
    one = [score_metrics([w], 1.0) for w in (w0, w1)]
    both = score_metrics([w0, w1], 1.0)
    assert both["gain_all"] == pytest.approx(np.mean([m["gain_all"] for m in one]))
    assert both["chance_gain_all"] == pytest.approx(np.mean([m["chance_gain_all"] for m in one]))
    assert both["spread"]["gain_all"]["n"] == 2 and both["n_windows"] == 2
    # the interval of a mean over windows is narrower than that of one window
    width = lambda m: m["chance_repeated_all_ci95"][1] - m["chance_repeated_all_ci95"][0]
    assert max(width(m) for m in one) > 0  # chance varies from draw to draw here: the check can fail
    assert width(both) <= max(width(m) for m in one)
