"""Truth matching: one-to-one within a tolerance, splits, and real groups."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from gradedge.experiments.scoring.truth_match import DEFAULT_TOLERANCE, NO_TRUTH, match_to_truth, real_groups


def A(*xy):
    return np.array(xy, dtype=float).reshape(-1, 2)


def test_simple_precision_recall_f1():
    truth = A((0, 0), (10, 0), (20, 0))
    feats = A((0.1, 0), (10, 0.2), (5, 5), (30, 0))
    m = match_to_truth(feats, truth)
    assert m.feature_truth.tolist() == [0, 1, -1, -1]
    assert m.truth_feature.tolist() == [0, 1, -1]
    np.testing.assert_allclose(m.distances[:2], [0.1, 0.2])
    assert np.isnan(m.distances[2:]).all()
    assert m.matched == 2
    assert m.metrics["precision"] == pytest.approx(0.5)
    assert m.metrics["recall"] == pytest.approx(2 / 3)
    assert m.metrics["f1"] == pytest.approx(2 * 0.5 * (2 / 3) / (0.5 + 2 / 3))
    assert m.metrics["tolerance_m"] == DEFAULT_TOLERANCE
    json.dumps(m.metrics, allow_nan=False)


def test_tolerance_is_inclusive_and_a_parameter():
    truth, feats = A((0, 0)), A((0.25, 0))
    assert match_to_truth(feats, truth, 0.25).matched == 1
    assert match_to_truth(feats, truth, 0.2).matched == 0
    assert match_to_truth(feats, truth, 1.0).metrics["tolerance_m"] == 1.0


def test_one_to_one_nearest_pair_first():
    # Two features near one true point: only the nearer matches.
    m = match_to_truth(A((0.2, 0), (0.05, 0)), A((0, 0)))
    assert m.feature_truth.tolist() == [-1, 0]
    assert m.metrics["precision"] == 0.5 and m.metrics["recall"] == 1.0
    # Two true points near one feature: only the nearer is found.
    m = match_to_truth(A((0, 0)), A((0.2, 0), (-0.1, 0)))
    assert m.truth_feature.tolist() == [-1, 0]


def test_greedy_nearest_first_documented_case():
    # f0 is 0.1 from t0; f1 is 0.2 from t0 and 0.29 from t1.  Nearest first: (f0, t0),
    # then (f1, t0) is refused (t0 taken), then (f1, t1).
    m = match_to_truth(A((0.1, 0), (0.2, 0)), A((0, 0), (0.49, 0)))
    assert m.feature_truth.tolist() == [0, 1]
    # Two features only near t0: the nearer takes it, whatever the input order.
    m = match_to_truth(A((-0.2, 0), (0.05, 0)), A((0, 0)))
    assert m.feature_truth.tolist() == [-1, 0]
    m = match_to_truth(A((0.05, 0), (-0.2, 0)), A((0, 0)))
    assert m.feature_truth.tolist() == [0, -1]


def test_exact_ties_do_not_depend_on_feature_order():
    # Two features exactly equidistant from one true point: the one with the smaller
    # (x, y) wins, whatever the input order.
    truth = A((0, 0))
    a = match_to_truth(A((0.125, 0), (-0.125, 0)), truth)
    b = match_to_truth(A((-0.125, 0), (0.125, 0)), truth)
    assert a.feature_truth.tolist() == [-1, 0]
    assert b.feature_truth.tolist() == [0, -1]


def test_permuting_features_permutes_the_match():
    rng = np.random.default_rng(0)
    truth = rng.uniform(0, 10, size=(30, 2))
    feats = np.concatenate([truth[:20] + rng.normal(0, 0.1, (20, 2)), rng.uniform(0, 10, (15, 2))])
    m = match_to_truth(feats, truth)
    assert m.matched >= 15  # the case is not trivial
    perm = rng.permutation(len(feats))
    p = match_to_truth(feats[perm], truth)
    np.testing.assert_array_equal(p.feature_truth, m.feature_truth[perm])
    assert p.metrics == m.metrics
    # Each match is within tolerance and one-to-one.
    matched = m.feature_truth[m.feature_truth >= 0]
    assert len(set(matched.tolist())) == matched.size
    ok = m.feature_truth >= 0
    d = np.linalg.norm(feats[ok] - truth[m.feature_truth[ok]], axis=1)
    assert (d <= DEFAULT_TOLERANCE).all()
    np.testing.assert_array_equal(m.truth_feature[m.feature_truth[ok]], np.flatnonzero(ok))


def test_empty_inputs_give_none_not_nan():
    m = match_to_truth(np.zeros((0, 2)), np.zeros((0, 2)))
    assert m.metrics["precision"] is None
    assert m.metrics["recall"] is None
    assert m.metrics["f1"] is None
    m = match_to_truth(np.zeros((0, 2)), A((0, 0)))
    assert m.metrics["precision"] is None and m.metrics["recall"] == 0.0
    assert m.metrics["f1"] == 0.0
    m = match_to_truth(A((0, 0)), np.zeros((0, 2)))
    assert m.metrics["precision"] == 0.0 and m.metrics["recall"] is None
    assert m.metrics["f1"] == 0.0
    json.dumps(m.metrics, allow_nan=False)


def test_splits_by_label_and_class():
    truth = A((0, 0), (10, 0), (20, 0), (30, 0))
    labels = np.array(["view_independent", "view_dependent", "view_independent", "view_dependent"])
    classes = np.array(["wall", "trees", "wall", "rock"])
    # f0 matches t0 (wall, vi); f1 matches t1 (trees, vd); f2 is unmatched and
    # nearest to t2 (wall, vi); f3 is unmatched and nearest to t3 (rock, vd).
    feats = A((0.1, 0), (10.1, 0), (21.0, 0), (33.0, 0))
    m = match_to_truth(feats, truth, truth_labels=labels, truth_classes=classes)
    by_label, by_class = m.metrics["by_label"], m.metrics["by_class"]
    assert set(by_label) == {"view_independent", "view_dependent"}
    vi = by_label["view_independent"]
    assert (vi["n_truth"], vi["n_features"], vi["matched"]) == (2, 2, 1)
    assert vi["precision"] == 0.5 and vi["recall"] == 0.5 and vi["f1"] == 0.5
    vd = by_label["view_dependent"]
    assert (vd["n_truth"], vd["n_features"], vd["matched"]) == (2, 2, 1)
    assert set(by_class) == {"wall", "trees", "rock"}
    assert by_class["wall"] == {
        "n_truth": 2, "n_features": 2, "matched": 1, "precision": 0.5, "recall": 0.5, "f1": 0.5,
    }
    assert by_class["trees"]["recall"] == 1.0 and by_class["trees"]["precision"] == 1.0
    assert by_class["rock"]["matched"] == 0 and by_class["rock"]["precision"] == 0.0
    json.dumps(m.metrics, allow_nan=False)


def test_split_without_features_has_undefined_precision():
    m = match_to_truth(A((0, 0)), A((0, 0), (50, 0)), truth_classes=["wall", "rock"])
    rock = m.metrics["by_class"]["rock"]
    assert rock["n_features"] == 0 and rock["precision"] is None and rock["f1"] == 0.0


def test_splits_add_up_to_the_totals():
    rng = np.random.default_rng(4)
    truth = rng.uniform(0, 20, (40, 2))
    feats = np.concatenate([truth[::2] + rng.normal(0, 0.15, (20, 2)), rng.uniform(0, 20, (25, 2))])
    classes = rng.choice(["trees", "rock", "enclosure", "wall"], size=40)
    m = match_to_truth(feats, truth, 0.3, truth_classes=classes)
    split = m.metrics["by_class"]
    assert sum(s["n_features"] for s in split.values()) == len(feats)
    assert sum(s["n_truth"] for s in split.values()) == len(truth)
    assert sum(s["matched"] for s in split.values()) == m.matched > 0


def test_no_truth_features_go_to_none():
    m = match_to_truth(A((0, 0), (1, 1)), np.zeros((0, 2)), truth_labels=np.array([], dtype=str))
    assert m.metrics["by_label"] == {
        NO_TRUTH: {"n_truth": 0, "n_features": 2, "matched": 0, "precision": 0.0,
                   "recall": None, "f1": 0.0},
    }


@pytest.mark.parametrize("tol", [0, -0.1, float("nan"), float("inf"), None])
def test_bad_tolerance(tol):
    with pytest.raises(ValueError, match="tolerance"):
        match_to_truth(A((0, 0)), A((0, 0)), tol)
    with pytest.raises(ValueError, match="tolerance"):
        real_groups(A((0, 0)), A((0, 0)), np.array([True]), tol)


def test_bad_shapes():
    with pytest.raises(ValueError, match=r"features must have shape \(n, 2\)"):
        match_to_truth(np.zeros(4), A((0, 0)))
    with pytest.raises(ValueError, match="truth must hold finite"):
        match_to_truth(A((0, 0)), A((np.inf, 0)))
    with pytest.raises(ValueError, match=r"truth_labels must have shape \(2,\)"):
        match_to_truth(A((0, 0)), A((0, 0), (1, 1)), truth_labels=["a"])
    with pytest.raises(ValueError, match=r"truth_classes must have shape \(1,\)"):
        match_to_truth(A((0, 0)), A((0, 0)), truth_classes=[["wall"]])


# --------------------------------------------------------------------- real groups


def test_real_groups():
    truth = A((0, 0), (10, 0), (20, 0))
    vi = np.array([True, False, True])
    centres = A((0.2, 0), (10.0, 0.1), (19.0, 0), (-0.1, 0.1))
    g = real_groups(centres, truth, vi)
    # The group at the view-dependent point is not real, even at distance 0.1.
    assert g.real.tolist() == [True, False, False, True]
    assert g.nearest.tolist() == [0, 0, 2, 0]
    np.testing.assert_allclose(g.distance, [0.2, math.hypot(10, 0.1), 1.0, math.hypot(0.1, 0.1)])
    s = g.summary()
    assert s == {
        "tolerance_m": DEFAULT_TOLERANCE, "groups": 4, "real": 2, "not_real": 2,
        "real_fraction": 0.5, "distinct_corners": 1,
    }
    s = g.summary(np.array([False, True, True, False]))
    assert s["groups"] == 2 and s["real"] == 0 and s["real_fraction"] == 0.0
    json.dumps(s, allow_nan=False)
    assert real_groups(centres, truth, vi, 1.0).real.tolist() == [True, False, True, True]


def test_real_groups_without_view_independent_truth_or_groups():
    g = real_groups(A((0, 0)), A((0, 0)), np.array([False]))
    assert g.nearest.tolist() == [-1] and g.real.tolist() == [False]
    assert np.isinf(g.distance).all()
    g = real_groups(np.zeros((0, 2)), A((0, 0)), np.array([True]))
    assert g.summary()["real_fraction"] is None


def test_real_groups_bad_input():
    with pytest.raises(ValueError, match="view_independent"):
        real_groups(A((0, 0)), A((0, 0), (1, 0)), np.array([True]))
    with pytest.raises(ValueError, match="view_independent"):
        real_groups(A((0, 0)), A((0, 0)), np.array([1]))
    with pytest.raises(ValueError, match="centres"):
        real_groups(np.zeros((2, 4)), A((0, 0)), np.array([True]))
    with pytest.raises(ValueError, match="centres have 3 coordinates and truth 2"):
        real_groups(np.zeros((2, 3)), A((0, 0)), np.array([True]))
    g = real_groups(A((0, 0)), A((0, 0)), np.array([True]))
    with pytest.raises(ValueError, match="select"):
        g.summary(np.array([1]))


def test_coarser_truth_equals_recomputing_at_that_crease():
    """The truth curve takes each crease angle's truth from the finest one; it must be
    scan_truth at that angle, record for record."""
    import gradedge.scenes as scenes
    import gradedge.sim as sim
    from gradedge.experiments.config import ExperimentConfig
    from gradedge.experiments.scoring.truth_curve import CREASE_GRID_DEG, coarser_truth
    from gradedge.experiments.sources.frames import SceneSource

    cfg = ExperimentConfig()
    scene = scenes.load("built_up")
    window = next(SceneSource(scene, cfg.ladar_config(), 2, visibility=False).windows())
    for scan in (f.rings[0] for f in window.frames):
        finest = sim.scan_truth(scan, scene, crease_deg=CREASE_GRID_DEG[0])
        for crease in CREASE_GRID_DEG + (43.0, 61.0, 89.0):
            want = sim.scan_truth(scan, scene, crease_deg=crease)
            got = coarser_truth(finest, crease)
            for name in want.__dataclass_fields__:
                np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)
        assert (finest.kind == "crease").any()


# ------------------------------------------------- dense table against scipy's k-d tree


def _inputs():
    """Random, and tie-heavy: integer grids, where many distances equal the radius exactly."""
    rng = np.random.default_rng(11)
    for n, m in ((1, 1), (7, 3), (40, 25), (120, 90)):
        yield rng.uniform(-3, 3, (n, 2)), rng.uniform(-3, 3, (m, 2)), 0.3
        yield rng.integers(-4, 5, (n, 2)).astype(float), rng.integers(-4, 5, (m, 2)).astype(float), 1.0
        # 3-4-5 triangles: distance exactly 5 (== the radius) and 5 + 1e-15 away
        f = rng.integers(-3, 4, (n, 2)) * 5.0
        t = np.concatenate([f[: m // 2] + [3.0, 4.0], f[: m - m // 2] + [0.0, 5.0 + 1e-15]])[:m]
        yield f, t, 5.0
        yield rng.uniform(-1, 1, (n, 3)), rng.uniform(-1, 1, (m, 3)), 0.5


def _filtered(pairs, a, b, r):
    from gradedge.experiments.scoring.truth_match import _dist

    i, j = pairs
    keep = _dist(a[i], b[j]) <= r
    return sorted(zip(i[keep].tolist(), j[keep].tolist()))


def test_pairs_within_dense_and_tree_agree(monkeypatch):
    import gradedge.experiments.scoring.truth_match as truth

    for a, b, r in _inputs():
        tree = _filtered(truth._pairs_within(a, b, r, dense=False), a, b, r)
        assert tree == _filtered(truth._pairs_within(a, b, r, dense=True), a, b, r)
        monkeypatch.setattr(truth, "DENSE_MAX_PAIRS", 7)  # several blocks of the table
        assert tree == _filtered(truth._pairs_within(a, b, r, dense=True), a, b, r)
        monkeypatch.undo()
    # the exact-radius cases are there: pairs at distance exactly 5 kept, 5 + 1e-15 not
    f, t = np.array([[0.0, 0.0]]), np.array([[3.0, 4.0], [0.0, 5.0 + 1e-15]])
    assert _filtered(truth._pairs_within(f, t, 5.0, dense=True), f, t, 5.0) == [(0, 0)]


def test_nearest_distance_dense_and_tree_agree():
    from gradedge.experiments.scoring.truth_match import nearest_distance

    for a, b, _ in _inputs():
        assert np.array_equal(nearest_distance(a, b, dense=True), nearest_distance(a, b, dense=False))


@pytest.mark.parametrize("labels", [False, True])
def test_match_to_truth_same_by_table_or_tree(monkeypatch, labels):
    import gradedge.experiments.scoring.truth_match as truth

    at_radius = 0
    for f, t, r in _inputs():
        kw = {"truth_labels": np.arange(len(t)) % 2, "truth_classes": np.arange(len(t)) % 3} if labels else {}
        results = []
        for limit in (0, 10**12):  # every pair by the tree, then by the table
            monkeypatch.setattr(truth, "DENSE_MAX_PAIRS", limit)
            results.append(truth.match_to_truth(f, t, r, **kw))
        a, b = results
        assert np.array_equal(a.feature_truth, b.feature_truth) and np.array_equal(a.truth_feature, b.truth_feature)
        assert np.array_equal(a.distances, b.distances, equal_nan=True) and a.metrics == b.metrics
        at_radius += int(np.count_nonzero(a.distances == r))
    assert at_radius > 0  # matches exactly at the tolerance were among them


@pytest.mark.parametrize("q, pts, match", [
    ([[0.0, 0.1]], [[0.0, 0.0], [np.nan, 1.0]], "pts must hold finite"),
    ([[np.inf, 0.1]], [[0.0, 0.0]], "q must hold finite"),
    ([[0.0, 0.1]], np.empty((0, 2)), "at least one point"),
    ([[0.0, 0.1, 0.0]], [[0.0, 0.0]], "3 coordinates and pts 2"),
    ([0.0, 0.1], [[0.0, 0.0]], r"q must have shape \(n, 2\) or \(n, 3\)"),
])
def test_nearest_distance_refuses_bad_input_on_both_paths(q, pts, match):
    from gradedge.experiments.scoring.truth_match import nearest_distance

    for dense in (True, False):
        with pytest.raises(ValueError, match=match):
            nearest_distance(q, pts, dense=dense)
