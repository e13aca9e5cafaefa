"""Repeatability against pose separation (gradedge.experiments.scoring.separation)."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from gradedge.experiments.scoring.separation import by_separation, pair_separations


def test_pair_separations_in_the_protocols_pair_order():
    poses = [(0.0, 0.0, 0.0), (3.0, 4.0, math.radians(350.0)), (0.0, 12.0, math.radians(100.0))]
    d, h = pair_separations(poses)
    np.testing.assert_allclose(d, [5.0, 12.0, math.hypot(3.0, 8.0)])
    np.testing.assert_allclose(h, [10.0, 100.0, 110.0])  # wrapped to [0, 180]


def test_bins_hold_their_pairs_rates_and_kappa_against_the_given_chance():
    # one window of three poses: pairs (0,1) 5 m apart, (0,2) 12 m, (1,2) 8.5 m
    poses = [(0.0, 0.0, 0.0), (3.0, 4.0, 0.0), (0.0, 12.0, math.radians(45.0))]
    pairs = np.array([[3, 4, 5], [0, 0, 2], [1, 2, 2]], dtype=float)  # rates 3/4, none (|A| = 0), 1/2
    score = SimpleNamespace(cells={(0.2, 20): [SimpleNamespace(pairs=pairs)]}, poses=[poses])
    out = by_separation(score, 0.2, 20, chance=0.5)
    dist = {(b["low"], b["high"]): b for b in out["distance_m"]}
    assert dist[(5.0, 10.0)]["pairs"] == 2 and dist[(5.0, 10.0)]["rate"] == pytest.approx(0.75 / 2 + 0.25)
    assert dist[(10.0, 20.0)] == {"low": 10.0, "high": 20.0, "pairs": 0, "rate": None, "kappa": None}
    assert dist[(5.0, 10.0)]["kappa"] == pytest.approx((0.625 - 0.5) / 0.5)
    head = {(b["low"], b["high"]): b for b in out["heading_deg"]}
    assert head[(0.0, 10.0)]["rate"] == 0.75 and head[(30.0, 90.0)]["rate"] == 0.5  # the pair with no rate left out
    assert sum(b["pairs"] for b in out["distance_m"]) == sum(b["pairs"] for b in out["heading_deg"]) == 2


def test_a_window_whose_pairs_do_not_match_its_poses_is_refused():
    score = SimpleNamespace(cells={(0.2, 20): [SimpleNamespace(pairs=np.zeros((2, 3)))]}, poses=[[(0, 0, 0)] * 3])
    with pytest.raises(ValueError, match="3 poses has 2 pairs"):
        by_separation(score, 0.2, 20, 0.1)
