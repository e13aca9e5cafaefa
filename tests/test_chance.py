"""The chance baseline: same density, random valid samples, seeded draws."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gradedge.experiments.scoring.association import associate
import gradedge.experiments.scoring.chance as chance_mod
from gradedge.experiments.scoring.chance import DEFAULT_DRAWS, chance_baseline, ratio_to_chance


def wall_scans(n_poses=5, n=400, seed=0):
    """Valid-sample points of a few scans along the same walls (two sides of a box)."""
    rng = np.random.default_rng(seed)
    scans = []
    for _ in range(n_poses):
        t = np.sort(rng.uniform(0, 40, n))
        xy = np.where(t[:, None] < 20, np.c_[t, np.zeros(n)], np.c_[np.full(n, 20.0), t - 20])
        scans.append(xy)
    return scans


def test_same_seed_gives_identical_numbers():
    cand = wall_scans()
    a = chance_baseline(cand, [30] * 5, rng=np.random.default_rng(7))
    b = chance_baseline(cand, [30] * 5, rng=np.random.default_rng(7))
    np.testing.assert_array_equal(a.all_counts, b.all_counts)
    np.testing.assert_array_equal(a.two_counts, b.two_counts)
    assert json.dumps(a.to_dict()) == json.dumps(b.to_dict())


def test_different_seeds_give_different_draws():
    cand = wall_scans()
    a = chance_baseline(cand, [30] * 5, rng=np.random.default_rng(1))
    b = chance_baseline(cand, [30] * 5, rng=np.random.default_rng(2))
    assert not np.array_equal(a.two_counts, b.two_counts)


def test_shapes_defaults_and_summary():
    cand = wall_scans()
    radii = (0.1, 0.2, 0.5, 1.0)
    c = chance_baseline(cand, [30, 25, 30, 20, 35], radii, rng=np.random.default_rng(0))
    assert c.draws == DEFAULT_DRAWS >= 20
    assert c.all_counts.shape == c.two_counts.shape == (DEFAULT_DRAWS, 4)
    assert c.features_per_pose == (30, 25, 30, 20, 35)
    np.testing.assert_allclose(c.all_mean, c.all_counts.mean(axis=0))
    np.testing.assert_allclose(c.two_std, c.two_counts.std(axis=0, ddof=1))
    # The at-least-two count includes the all-poses one, draw by draw.  (It is not
    # monotone in the radius: at a larger radius pairs merge into bigger groups.)
    assert np.all(c.two_counts >= c.all_counts)
    assert c.all_mean[-1] > c.all_mean[0]
    d = c.to_dict()
    json.dumps(d, allow_nan=False)
    assert [r["radius_m"] for r in d["by_radius"]] == list(radii)
    assert d["by_radius"][3]["chance_repeated_all"] == pytest.approx(c.all_mean[3])


def test_counts_match_association_of_the_drawn_points():
    # Replay the documented draw order -- per block of draws, for pose 0, 1, ... one
    # (b, m_i) array of uniform keys, the k_i smallest chosen -- with argsort (not the
    # code's argpartition) and check each draw's counts against associate() directly.
    cand = wall_scans(n_poses=3, n=200)
    ks = [15, 10, 12]
    c = chance_baseline(cand, ks, [0.5, 1.0], rng=np.random.default_rng(5), draws=4)
    rng = np.random.default_rng(5)
    keys = [rng.random((4, len(x))) for x in cand]
    for d in range(4):
        pts = [x[np.argsort(key[d], kind="stable")[:k]] for x, key, k in zip(cand, keys, ks)]
        for j, r in enumerate([0.5, 1.0]):
            a = associate(pts, r)
            assert c.all_counts[d, j] == a.repeated_all
            assert c.two_counts[d, j] == a.repeated_at_least_two


def test_draws_past_one_block_replay_block_by_block(monkeypatch):
    # Blocks of 3 draws (forced small): 7 draws are blocks of 3, 3, 1, each drawing
    # its keys pose by pose; the counts match a replay in that order, with fixed
    # points placed first in every pose.
    monkeypatch.setattr(chance_mod, "_BLOCK_KEYS", 3 * 120)
    cand = wall_scans(n_poses=3, n=120)
    fixed = [np.array([[1.0, 0.0]]), np.array([[1.05, 0.0]]), np.zeros((0, 2))]
    ks = [8, 6, 7]
    assert chance_mod.block_draws(120) == 3
    c = chance_baseline(cand, ks, [1.0], rng=np.random.default_rng(9), draws=7, fixed=fixed)
    rng = np.random.default_rng(9)
    for d0, b in [(0, 3), (3, 3), (6, 1)]:
        keys = [rng.random((b, len(x))) for x in cand]
        for t in range(b):
            pts = [np.concatenate([f, x[np.argsort(key[t], kind="stable")[:k]]])
                   for f, x, key, k in zip(fixed, cand, keys, ks)]
            a = associate(pts, 1.0)
            assert c.all_counts[d0 + t, 0] == a.repeated_all
            assert c.two_counts[d0 + t, 0] == a.repeated_at_least_two


def test_subsets_are_distinct_and_uniform():
    rng = np.random.default_rng(1)
    m, k, b = 20, 5, 4000
    idx = chance_mod.random_subsets(rng, b, m, k)
    assert idx.shape == (b, k)
    assert all(len(set(row)) == k for row in idx.tolist())
    assert idx.min() >= 0 and idx.max() < m
    # each index is in a row with probability k/m = 1/4: b*k/m = 1000 expected hits,
    # binomial sd sqrt(b * 1/4 * 3/4) ~ 27; 5 sd bounds every one of the 20 counts
    hits = np.bincount(idx.ravel(), minlength=m)
    assert np.all(np.abs(hits - b * k / m) < 5 * np.sqrt(b * (k / m) * (1 - k / m)))
    # pairs too: P(i and j both in) = k(k-1)/(m(m-1)) -- not just marginals
    both = np.zeros((m, m))
    for row in idx:
        both[np.ix_(row, row)] += 1
    p2 = k * (k - 1) / (m * (m - 1))
    off = both[~np.eye(m, dtype=bool)]
    assert np.all(np.abs(off - b * p2) < 5 * np.sqrt(b * p2 * (1 - p2)))
    assert chance_mod.random_subsets(rng, 3, 6, 0).shape == (3, 0)
    assert sorted(chance_mod.random_subsets(rng, 2, 6, 6)[1].tolist()) == list(range(6))


def test_block_keys_are_bounded_for_long_scans():
    assert chance_mod.block_draws(1440) == 256
    assert chance_mod.block_draws(10**6) == 4  # 4 M keys: 32 MiB
    assert chance_mod.block_draws(10**8) == 1


def test_all_samples_drawn_gives_the_association_of_the_whole_scan():
    # k_i = m_i leaves nothing to chance: every draw is the same set of points.
    cand = [np.array([[0.0, 0.0], [5.0, 0.0]]), np.array([[0.2, 0.0], [5.1, 0.0]])]
    c = chance_baseline(cand, [2, 2], 1.0, rng=np.random.default_rng(0), draws=3)
    assert c.all_counts[:, 0].tolist() == [2, 2, 2]
    assert c.all_std.tolist() == [0.0]


def test_zero_features_in_a_pose():
    cand = wall_scans(n_poses=3, n=50)
    c = chance_baseline(cand, [10, 0, 10], 1.0, rng=np.random.default_rng(0))
    assert np.all(c.all_counts == 0)


def test_more_features_than_valid_samples():
    cand = [np.zeros((5, 2)), np.zeros((3, 2))]
    with pytest.raises(ValueError, match=r"features_per_pose\[1\] = 4 exceeds the 3 valid"):
        chance_baseline(cand, [2, 4], rng=np.random.default_rng(0))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"features_per_pose": [1]}, "one count per pose"),
        ({"features_per_pose": [1, -1]}, r"features_per_pose\[1\]"),
        ({"features_per_pose": [1, 1.5]}, r"features_per_pose\[1\]"),
        ({"draws": 1}, "draws"),
        ({"draws": 20.0}, "draws"),
        ({"radii": [0.5, 0.0]}, r"radii\[1\]"),
        ({"radii": float("nan")}, "radii"),
    ],
)
def test_bad_arguments(kwargs, match):
    args = {
        "candidates": [np.zeros((5, 2)), np.ones((5, 2))],
        "features_per_pose": [1, 1],
        "rng": np.random.default_rng(0),
    }
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        chance_baseline(**args)


def test_bad_candidates_and_rng():
    with pytest.raises(ValueError, match=r"candidates\[0\]"):
        chance_baseline([np.zeros(5), np.zeros((5, 2))], [1, 1], rng=np.random.default_rng(0))
    with pytest.raises(TypeError, match="rng"):
        chance_baseline([np.zeros((5, 2))] * 2, [1, 1], rng=0)
    with pytest.raises(TypeError, match="rng"):
        chance_baseline([np.zeros((5, 2))] * 2, [1, 1], rng=np.random.RandomState(0))


def test_ratio_to_chance():
    assert ratio_to_chance(18, 1.5) == pytest.approx(12.0)
    assert ratio_to_chance(3, 0.0) is None
    assert ratio_to_chance(0, 0) is None
    with pytest.raises(ValueError, match="chance"):
        ratio_to_chance(1, float("nan"))
    with pytest.raises(ValueError, match="count"):
        ratio_to_chance(-1, 1.0)
