"""The per-feature repeatability protocol (experiments/scoring/protocol.py) on constructed scans.

A convex room seen from a few poses: every sample of every scan is visible from every
pose, its corners are known, so an oracle's features, a random detector's and a
degraded oracle's are built by hand and the protocol's numbers checked against what
they must be."""

import math

import numpy as np
import pytest

from gradedge.experiments.scoring import protocol as P
from gradedge.experiments.sources.log_windows import visible_in_scan
from tests.helpers import ray_polygon

GAMMA = math.radians(0.5)
ROOM = np.array([[-6.0, -4.0], [7.0, -5.0], [8.0, 3.0], [1.0, 6.0], [-5.0, 5.0]])
POSES = [(0.0, 0.0, 0.0), (1.0, 0.5, 0.3), (-0.8, 0.7, -0.5), (0.5, -1.0, 1.0)]


def _scan_points(pose):
    b = np.arange(720) * GAMMA
    r = ray_polygon(ROOM, pose[:2], b + pose[2])
    return np.column_stack([pose[0] + r * np.cos(b + pose[2]), pose[1] + r * np.sin(b + pose[2])])


def _corner_samples(points):
    """Per corner of the room, the sample nearest it (the oracle's features)."""
    d = np.linalg.norm(points[None, :, :] - ROOM[:, None, :], axis=2)
    return np.unique(np.argmin(d, axis=1))


def _view(pose, index, strength=None, feature_points=None, visible=None):
    pts = _scan_points(pose)
    n = len(pts)
    index = np.asarray(index, dtype=np.int64)
    return P.ScanView(pts, np.ones(n, bool), np.ones((len(POSES), n), bool) if visible is None else visible,
                      index, np.ones(len(index)) if strength is None else np.asarray(strength, float),
                      np.zeros(len(index), bool), pose, feature_points)


def _oracle(rng, jitter=0.0, drop=0.0, false=0):
    views = []
    for pose in POSES:
        pts = _scan_points(pose)
        idx = _corner_samples(pts)
        idx = idx[rng.random(idx.size) >= drop]
        extra = rng.choice(np.setdiff1d(np.arange(len(pts)), idx), size=false, replace=False)
        allidx = np.concatenate([idx, extra])
        fp = pts[allidx] + rng.normal(0.0, jitter, (allidx.size, 2)) * (np.arange(allidx.size) < idx.size)[:, None]
        views.append(_view(pose, allidx, strength=rng.random(allidx.size), feature_points=fp))
    return views


def _headline(windows, seed=0, draws=40, bootstrap=200):
    return P.score(windows, [seed], eps=(0.2,), counts=(20,), draws=draws, bootstrap=bootstrap).headline()


def test_suppression_keeps_the_strongest_one_per_place_in_strength_order():
    pts = np.array([[0.0, 0.0], [0.15, 0.0], [0.3, 0.0], [2.0, 0.0], [2.125, 0.0]])
    view = P.ScanView(pts, np.ones(5, bool), np.ones((1, 5), bool), np.arange(5),
                      np.array([1.0, 5.0, 2.0, np.nan, 3.0]), np.zeros(5, bool))
    # strongest first: 1 (5.0) blocks 0 and 2 (within 0.2); 4 (3.0) blocks 3
    assert P.select(view, 0.2, None).tolist() == [1, 4]
    assert P.select(view, 0.2, 1).tolist() == [1]
    assert P.select(view, 0.1, None).tolist() == [1, 4, 2, 0, 3]  # NaN strength is the weakest
    tie = P.ScanView(pts, np.ones(5, bool), np.ones((1, 5), bool), np.array([3, 0]), np.array([1.0, 1.0]),
                     np.zeros(2, bool))
    assert P.select(tie, 0.1, None).tolist() == [0, 3]  # equal strengths: by sample index


def test_features_without_a_strength_are_spread_along_the_scan_not_taken_in_index_order():
    n = 400
    view = P.ScanView(np.arange(n, dtype=float)[:, None] * [1.0, 0.0], np.ones(n, bool), np.ones((1, n), bool),
                      np.arange(n), np.full(n, np.nan), np.zeros(n, bool))
    first = P.select(view, 0.5, 20)
    assert len(first) == 20 and np.ptp(first) > n / 2 and first.tolist() != list(range(20))
    assert P.select(view, 0.5, 20).tolist() == first.tolist()  # a fixed order


def test_free_features_never_enter_the_selection():
    view = P.ScanView(np.arange(10.0)[:, None] * [1.0, 0.0], np.ones(10, bool), np.ones((1, 10), bool),
                      np.array([2, 5, 7]), np.array([9.0, 1.0, 2.0]), np.array([True, False, False]))
    assert P.select(view, 0.5, None).tolist() == [7, 5]


def test_matching_is_one_to_one_closest_first():
    a = np.array([[0.0, 0.0], [0.3, 0.0]])
    b = np.array([[0.15, 0.0]])
    assert P.match_count(a, b, 0.2) == 1  # b can match only one of them
    assert P.match_count(a, np.array([[0.1, 0.0], [0.29, 0.0]]), 0.2) == 2
    # greedy by distance: (a1, b0) at 0.01 first, then a0 has b1 at 0.18
    assert P.match_count(a, np.array([[0.31, 0.0], [0.18, 0.0]]), 0.2) == 2
    assert P.match_count(a, np.zeros((0, 2)), 0.2) == 0
    assert P.match_count(a, np.array([[0.2, 0.0]]), 0.2) == 1  # inclusive


def test_features_another_pose_cannot_see_are_not_counted_against_it():
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    vis_a = np.array([[True] * 3, [True, False, False]])  # pose 1 sees only sample 0 of scan 0
    a = P.ScanView(pts, np.ones(3, bool), vis_a, np.array([0, 1, 2]), np.ones(3), np.zeros(3, bool))
    b = P.ScanView(pts, np.ones(3, bool), np.ones((2, 3), bool), np.array([0]), np.ones(1), np.zeros(1, bool))
    pairs = P.window_pairs([a, b], [np.array([0, 1, 2]), np.array([0])], 0.2)
    assert pairs.tolist() == [[1.0, 1.0, 1.0]]


@pytest.mark.slow
def test_an_oracle_scores_near_one_and_random_placement_near_zero():
    rng = np.random.default_rng(1)
    windows = [_oracle(rng) for _ in range(4)]
    h = _headline(windows)
    assert h["rate"] == 1.0 and h["kappa"] > 0.9 and h["kappa_ci95"][0] > 0.8 and h["p_value"] < 0.05
    assert h["interval_unit"] == "windows"
    kappas, covered = [], 0
    for seed in range(12):
        g = np.random.default_rng(100 + seed)
        wins = [[_view(pose, g.choice(720, size=5, replace=False), strength=g.random(5)) for pose in POSES]
                for _ in range(4)]
        hr = _headline(wins, seed=seed)
        kappas.append(hr["kappa"])
        covered += hr["kappa_ci95"][0] <= 0.0 <= hr["kappa_ci95"][1]
    assert abs(float(np.mean(kappas))) < 0.05
    assert covered >= 9  # a 95 % interval: about 11 of 12 should hold 0


def test_kappa_falls_steadily_as_the_oracle_is_degraded():
    def k(**kw):
        rng = np.random.default_rng(7)
        return _headline([_oracle(rng, **kw) for _ in range(4)])["kappa"]

    jitter = [k(jitter=j) for j in (0.0, 0.05, 0.1, 0.3)]
    drop = [k(drop=d) for d in (0.0, 0.25, 0.5)]
    false = [k(false=f) for f in (0, 3, 10)]
    for ladder in (jitter, drop, false):
        assert all(a > b for a, b in zip(ladder, ladder[1:])), ladder


def test_no_features_is_reported_as_such_not_as_a_score():
    wins = [[_view(pose, []) for pose in POSES]]
    h = _headline(wins)
    assert h["kappa"] is None and h["rate"] is None and h["pairs"] == 0
    row = P.score(wins, [0], eps=(0.2,), counts=(20,), draws=5, bootstrap=10).row(0.2, 20)
    assert row["note"] == "no features"


def test_the_same_seed_gives_the_same_numbers_and_another_seed_other_draws():
    rng = np.random.default_rng(3)
    wins = [[_view(pose, rng.choice(720, 12, replace=False), strength=rng.random(12)) for pose in POSES]
            for _ in range(3)]
    a, b, c = _headline(wins, seed=5), _headline(wins, seed=5), _headline(wins, seed=6)
    assert a == b
    assert a["rate"] == c["rate"] and a["chance"] != c["chance"]


def test_a_single_window_falls_back_to_pairs_and_says_so():
    h = _headline([_oracle(np.random.default_rng(2), jitter=0.05)])
    assert h["interval_unit"] == "pairs" and h["kappa_ci95"][0] <= h["kappa"] <= h["kappa_ci95"][1]


def test_paired_difference_of_a_detector_with_itself_is_zero_and_oracle_beats_random():
    rng = np.random.default_rng(4)
    oracle = P.score([_oracle(rng) for _ in range(5)], [0], eps=(0.2,), counts=(20,), draws=30, bootstrap=200)
    same = P.paired_difference(oracle, oracle, seed=[1], bootstrap=200)
    assert same["kappa_diff"] == 0.0 and same["ci95_low"] == 0.0 == same["ci95_high"]
    g = np.random.default_rng(9)
    random = P.score([[_view(pose, g.choice(720, 5, replace=False), strength=g.random(5)) for pose in POSES]
                      for _ in range(5)], [0], eps=(0.2,), counts=(20,), draws=30, bootstrap=200)
    d = P.paired_difference(oracle, random, seed=[1], bootstrap=200)
    assert d["kappa_diff"] > 0.5 and d["ci95_low"] > 0.3 and d["p_value"] < 0.05
    with pytest.raises(ValueError, match="not the same scans"):
        P.paired_difference(oracle, P.score([_oracle(rng)], [0], eps=(0.2,), counts=(20,), draws=2, bootstrap=2))


def test_visibility_from_a_real_scan():
    # a wall at x = 5 seen by a 180-degree scan facing +x from the origin
    b = np.arange(-90, 91) * math.radians(1.0)
    with np.errstate(divide="ignore"):
        r = np.where(np.cos(b) > 0.01, 5.0 / np.cos(b), np.inf)
    pts = np.array([[4.0, 0.0], [5.0, 0.0], [5.05, 0.0], [6.0, 0.0], [-3.0, 0.0], [4.0, 4.0]])
    seen = visible_in_scan(pts, (0.0, 0.0), 0.0, -math.pi / 2, math.radians(1.0), r, tolerance=0.1)
    # in front of the wall, on it, within the tolerance behind: seen; behind it, behind the sensor: not
    assert seen.tolist() == [True, True, True, False, False, True]
    r2 = r.copy()
    r2[90] = np.nan  # an erroneous sample sees nothing
    assert not visible_in_scan(pts[:1], (0.0, 0.0), 0.0, -math.pi / 2, math.radians(1.0), r2)[0]
    r2[90] = np.inf  # a no-return sees through
    assert visible_in_scan(pts[3:4], (0.0, 0.0), 0.0, -math.pi / 2, math.radians(1.0), r2)[0]


def test_neighbour_lists_equal_a_dense_table():
    rng = np.random.default_rng(0)
    for d in (2, 3):
        pts = rng.normal(0.0, 2.0, (300, d))
        pts[::13] = np.nan
        for eps in (0.05, 0.3, 1.0):
            starts, members = P._neighbour_lists(pts, eps)  # noqa: SLF001 - checked against its definition
            dist = np.sqrt(np.sum((pts[:, None] - pts[None]) ** 2, axis=2))
            for s in range(len(pts)):
                expected = np.flatnonzero(dist[s] <= eps) if np.all(np.isfinite(pts[s])) else []
                assert np.sort(members[starts[s]:starts[s + 1]]).tolist() == list(expected)


def test_bad_views_are_refused_naming_the_field():
    pts = np.zeros((3, 2))
    with pytest.raises(ValueError, match="same samples"):
        P.ScanView(pts, np.ones(4, bool), np.ones((1, 3), bool), np.array([0]), np.ones(1), np.zeros(1, bool))
    with pytest.raises(ValueError, match="one entry per feature"):
        P.ScanView(pts, np.ones(3, bool), np.ones((1, 3), bool), np.array([0]), np.ones(2), np.zeros(1, bool))
    with pytest.raises(ValueError, match="each sample once"):
        P.ScanView(pts, np.ones(3, bool), np.ones((1, 3), bool), np.array([0, 0]), np.ones(2), np.zeros(2, bool))
    with pytest.raises(ValueError, match=r"lie in \[0, 3\)"):
        P.ScanView(pts, np.ones(3, bool), np.ones((1, 3), bool), np.array([3]), np.ones(1), np.zeros(1, bool))


def test_visibility_across_a_field_of_view_wider_than_a_half_turn():
    inc = math.radians(0.25)
    n = 1081  # 270 degrees, from -135
    r = np.full(n, 30.0)
    bearings = np.radians([-134.0, -90.0, 0.0, 44.0, 46.0, 100.0, 130.0, 134.9, 140.0, 180.0])
    pts = 10.0 * np.column_stack([np.cos(bearings), np.sin(bearings)])
    seen = visible_in_scan(pts, (0.0, 0.0), 0.0, math.radians(-135.0), inc, r)
    assert seen.tolist() == [True] * 8 + [False, False]  # outside the 270 degrees: the last two
    # the same with the sensor turned: bearings are relative to its heading
    turn = 1.0
    rot = np.array([[math.cos(turn), -math.sin(turn)], [math.sin(turn), math.cos(turn)]])
    assert visible_in_scan(pts @ rot.T, (0.0, 0.0), turn, math.radians(-135.0), inc, r).tolist() == seen.tolist()


def test_one_window_gives_no_interval_for_a_paired_difference():
    rng = np.random.default_rng(4)
    a = P.score([_oracle(rng)], [0], eps=(0.2,), counts=(20,), draws=10, bootstrap=50)
    b = P.score([_oracle(rng, jitter=0.2)], [0], eps=(0.2,), counts=(20,), draws=10, bootstrap=50)
    d = P.paired_difference(a, b, bootstrap=50)
    assert d["kappa_diff"] > 0 and d["ci95_low"] is None and d["p_value"] is None and d["windows"] == 1


def test_a_run_whose_only_scored_window_is_not_the_first_falls_back_to_its_pairs():
    import warnings

    empty = [_view(pose, []) for pose in POSES]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        h = _headline([empty, _oracle(np.random.default_rng(6), jitter=0.05)])
    assert h["interval_unit"] == "pairs" and h["kappa_ci95"] is not None
    assert h["kappa_ci95"][0] <= h["kappa"] <= h["kappa_ci95"][1]


@pytest.mark.parametrize("kernel", ["python", "c"])
def test_a_cell_computed_alone_has_the_numbers_it_has_inside_the_full_table(monkeypatch, kernel):
    # the generators are seeded by the cell's values (eps, count), not its place in the
    # table: the headline alone is the headline of the full table, draw for draw
    monkeypatch.setattr(P, "KERNEL", kernel)
    rng = np.random.default_rng(12)
    wins = [[_view(pose, rng.choice(720, 30, replace=False), strength=rng.random(30)) for pose in POSES]
            for _ in range(3)]
    full = P.score(wins, [2], draws=6, bootstrap=40)
    alone = P.score(wins, [2], eps=(0.2,), counts=(20,), draws=6, bootstrap=40)
    assert alone.rows == [full.row(0.2, 20)] and alone.headline() == full.headline()
    for a, b in zip(alone.cells[(0.2, 20)], full.cells[(0.2, 20)], strict=True):
        assert a.uniform.tolist() == b.uniform.tolist() and a.rotated.tolist() == b.rotated.tolist()
    # a count no scan reaches selects what None does: the same cell, whichever the table holds
    few = [[_view(pose, rng.choice(720, 8, replace=False), strength=rng.random(8)) for pose in POSES]
           for _ in range(3)]
    table = P.score(few, [2], eps=(0.2,), counts=(20, None), draws=6, bootstrap=40)
    for counts in ((20,), (None,)):
        one = P.score(few, [2], eps=(0.2,), counts=counts, draws=6, bootstrap=40)
        for row in (table.row(0.2, 20), table.row(0.2, None)):
            got = {k: v for k, v in one.rows[0].items() if k not in ("count", "scans_below_count")}
            assert got == {k: v for k, v in row.items() if k not in ("count", "scans_below_count")}
    moved = P.score(wins, [2], eps=(1.0, 0.2), counts=(None, 20, 5), draws=6, bootstrap=40)  # another order
    assert moved.row(0.2, 20) == full.row(0.2, 20)


def test_the_t_quantile_and_tail_two_ways():
    # the closed forms of t_central against scipy's special functions (another algorithm:
    # the incomplete beta), and the quantile against scipy's inverse, at every ν up to 300
    # and far beyond: a table's third decimal, or the normal past 30, once narrowed
    # the shared log's intervals by 2 %
    from scipy import special, stats

    from gradedge.experiments.scoring.protocol_stats import t975, t_central

    for nu in [*range(1, 301), 511, 1000, 4096]:
        assert t975(nu) == pytest.approx(stats.t.ppf(0.975, nu), rel=1e-13)
        for z in (0.0, 0.3, 1.0, 1.96, 2.5, 6.0, 40.0):
            assert t_central(z, nu) == pytest.approx(1.0 - 2.0 * special.stdtr(nu, -z), rel=1e-12, abs=1e-14)
    assert t975(1) == pytest.approx(math.tan(0.475 * math.pi), rel=1e-13)  # the Cauchy's, by hand
    assert t975(2) == pytest.approx(math.sqrt(2.0 / (1.0 / 0.95**2 - 1.0)), rel=1e-13)  # sinθ = 0.95
    assert t975(30) == pytest.approx(2.042, abs=5e-4) and 1.96 < t975(10**4) < t975(63) < 2.0
    assert t_central(math.inf, 5) == 1.0 and math.isnan(t_central(math.nan, 5)) and math.isnan(t_central(math.nan, 1))
    assert t_central(2.0, 5.0) == t_central(2.0, np.int64(5)) == t_central(2.0, np.float64(5)) == t_central(2.0, 5)
    for bad in (0, -1, 2.5, math.nan, True, "5", None):
        with pytest.raises(ValueError, match="degrees of freedom"):
            t_central(1.0, bad)


def test_the_paired_p_value_is_the_intervals_t_test():
    from gradedge.experiments.scoring.protocol_stats import interval, t975, two_sided_p

    rng = np.random.default_rng(12)
    # closed forms of Student's t: 1 degree of freedom (Cauchy) and 2
    boots = rng.normal(0.0, 0.1, 400)
    se = float(np.std(boots, ddof=1)) * math.sqrt(2 / 1)
    for k in (0.0, 0.01, 0.1, 0.5, -0.3, 3.0):
        z = abs(k) / se
        assert two_sided_p(k, boots, 2) == pytest.approx(1.0 - 2.0 / math.pi * math.atan(z), rel=1e-9, abs=1e-15)
    se3 = float(np.std(boots, ddof=1)) * math.sqrt(3 / 2)
    for k in (0.0, 0.02, 0.2, -0.7):
        z = abs(k) / se3
        assert two_sided_p(k, boots, 3) == pytest.approx(1.0 - z / math.sqrt(2.0 + z * z), rel=1e-9, abs=1e-15)
    assert two_sided_p(0.0, np.zeros(5), 4) == 1.0 and two_sided_p(0.2, np.zeros(5), 4) == 0.0
    assert two_sided_p(math.nan, boots, 5) is None  # once 0.0: "significant"
    with np.errstate(invalid="ignore"):  # an SE that is no number says nothing
        assert two_sided_p(0.1, np.array([0.1, np.inf]), 5) is None
    # p < 0.05 where, and only where, the 95 % interval excludes 0, at every number of windows
    # (one t for both; a tie within the float's rounding is left out)
    for units in (2, 3, 5, 8, 20, 31, 32, 65, 400):
        t = t975(units - 1)
        for _ in range(60):
            boots, k = rng.normal(0.0, 0.1, 200), float(rng.normal(0.0, 0.4))
            lo, hi = interval(k, boots, units)
            p = two_sided_p(k, boots, units)
            ratio = abs(k) / (float(np.std(boots, ddof=1)) * math.sqrt(units / (units - 1)))
            if abs(ratio - t) > 1e-9 * t:
                assert (p < 0.05) == (lo > 0 or hi < 0), (units, k, p, lo, hi)
        # and at the boundary itself: k at t·SE gives p 0.05
        boots = rng.normal(0.0, 0.1, 200)
        se = float(np.std(boots, ddof=1)) * math.sqrt(units / (units - 1))
        assert two_sided_p(t * se, boots, units) == pytest.approx(0.05, abs=1e-12)


def test_a_paired_difference_is_significant_where_its_interval_excludes_0():
    rng = np.random.default_rng(21)
    sides = {True: 0, False: 0}  # significant, not: both sides of the boundary are met
    for _ in range(40):
        n = int(rng.integers(3, 12))
        a = tuple(rng.uniform(0.2, 0.7, n) for _ in range(3))
        shift = float(rng.choice([0.0, 0.15]))  # half of the pairs differ
        b = tuple(np.clip(v + shift + rng.normal(0, 0.1, n), 0.0, 0.95) for v in a)
        d = P.paired_difference_windows((a[0], a[1] * 0.3, a[2] * 0.3), (b[0], a[1] * 0.3, a[2] * 0.3),
                                        seed=[int(rng.integers(1 << 30))], bootstrap=300)
        if d["p_value"] is not None and abs(d["p_value"] - 0.05) > 1e-3:
            assert (d["p_value"] < 0.05) == (d["ci95_low"] > 0 or d["ci95_high"] < 0), d
            sides[d["p_value"] < 0.05] += 1
    assert sides[True] >= 5 and sides[False] >= 5, sides
