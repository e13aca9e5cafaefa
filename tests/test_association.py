"""The association rule of issue 4 on hand-made cases, and its invariances."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gradedge.experiments.scoring import assoc_dispatch, association
from gradedge.experiments.scoring.association import DEFAULT_RADII, associate, counts_by_radius


def P(*xy):
    """One pose's features from (x, y) pairs."""
    return np.array(xy, dtype=float).reshape(-1, 2)


def group_sets(a):
    return {frozenset(g) for g in a.groups}


def check_invariants(a, points):
    """Properties any result must have, whatever the input."""
    seen = set()
    for gi, g in enumerate(a.groups):
        poses = [p for p, _ in g]
        assert len(g) >= 2
        assert len(set(poses)) == len(poses), "a pose contributes twice to a group"
        assert poses == sorted(poses)
        for pair in g:
            assert pair not in seen, "a feature is in two groups"
            seen.add(pair)
            assert a.labels[pair[0]][pair[1]] == gi
        # Complete linkage: every pair within the radius.
        xy = np.array([points[p][f] for p, f in g])
        d = np.sqrt(((xy[:, None, :] - xy[None, :, :]) ** 2).sum(-1))
        assert d.max() <= a.radius
        assert a.diameters[gi] == pytest.approx(d.max())
        np.testing.assert_allclose(a.centres[gi], xy.mean(axis=0))
    n_labelled = sum(int((lab >= 0).sum()) for lab in a.labels)
    assert n_labelled == len(seen)
    assert a.sizes.tolist() == [len(g) for g in a.groups]
    assert a.repeated_at_least_two == len(a.groups)
    assert a.repeated_all == sum(len(g) == len(points) for g in a.groups)


# ------------------------------------------------------------------ hand-made cases


def test_obvious_five_pose_cluster():
    pts = [P((10.0 + 0.1 * i, 5.0 - 0.05 * i), (30.0 + 7 * i, -20.0)) for i in range(5)]
    a = associate(pts, 1.0)
    check_invariants(a, pts)
    assert a.groups == (((0, 0), (1, 0), (2, 0), (3, 0), (4, 0)),)
    assert a.repeated_all == 1
    assert a.repeated_at_least_two == 1
    for lab in a.labels:
        assert lab.tolist() == [0, -1]
    np.testing.assert_allclose(a.centres[0], [10.2, 4.9])
    assert a.diameters[0] == pytest.approx(math.hypot(0.4, 0.2))
    assert a.size_counts() == {2: 0, 3: 0, 4: 0, 5: 1}


def test_chain_is_not_one_group_under_complete_linkage():
    # a–b 0.6 m, b–c 0.6 m, a–c 1.2 m > radius: single linkage would join all three.
    pts = [P((0.0, 0.0)), P((0.6, 0.0)), P((1.2, 0.0))]
    a = associate(pts, 1.0)
    check_invariants(a, pts)
    assert a.repeated_all == 0
    assert a.repeated_at_least_two == 1
    # a–b and b–c tie on diameter (0.6); the tie goes to the lexicographically
    # smaller sorted coordinates, ((0, 0), (0.6, 0)) < ((0.6, 0), (1.2, 0)).
    assert a.groups == (((0, 0), (1, 0)),)
    assert a.labels[2].tolist() == [-1]


def test_chain_tie_is_broken_by_coordinates_not_pose_order():
    # The same chain with the poses listed the other way round picks the same pair.
    pts = [P((1.2, 0.0)), P((0.6, 0.0)), P((0.0, 0.0))]
    a = associate(pts, 1.0)
    assert a.groups == (((1, 0), (2, 0)),)


def test_two_clusters_compete_for_one_feature():
    # Cluster L near x=0 and cluster R near x=1.6; pose 2 has a single feature at
    # x=0.75 that is within 1 m of both clusters but cannot join both.  It is
    # closer to L, so the tighter all-pose group is L's.
    L = [(0.0, 0.0), (0.1, 0.0)]
    R = [(1.6, 0.0), (1.5, 0.0)]
    pts = [P(L[0], R[0]), P(L[1], R[1]), P((0.75, 0.0))]
    a = associate(pts, 1.0)
    check_invariants(a, pts)
    assert a.repeated_all == 1
    assert a.groups[0] == ((0, 0), (1, 0), (2, 0))
    # R is left as a pair from poses 0 and 1.
    assert a.groups[1:] == (((0, 1), (1, 1)),)
    assert a.repeated_at_least_two == 2


def test_all_pose_groups_are_formed_before_pairs():
    # Pose 0's feature q is the closest partner of pose 1's p (0.1 m), but pairing
    # them would leave no all-pose group; the rule forms the 3-group first.
    pts = [P((0.0, 0.0)), P((0.1, 0.0)), P((0.9, 0.0))]
    a = associate(pts, 1.0)
    assert a.groups == (((0, 0), (1, 0), (2, 0)),)


def test_pose_with_two_features_near_a_cluster_gives_only_one():
    # Pose 1 has two features near the cluster; the one that gives the tighter
    # group joins, the other stays unassigned (it cannot form a group alone).
    pts = [P((0.0, 0.0)), P((0.05, 0.0), (0.5, 0.0)), P((0.1, 0.0))]
    a = associate(pts, 1.0)
    check_invariants(a, pts)
    assert a.groups == (((0, 0), (1, 0), (2, 0)),)
    assert a.labels[1].tolist() == [0, -1]


def test_features_of_one_pose_never_group_with_each_other():
    pts = [P((0.0, 0.0), (0.1, 0.0)), P((50.0, 0.0))]
    a = associate(pts, 1.0)
    assert a.groups == ()
    assert a.labels[0].tolist() == [-1, -1]


def test_empty_pose_means_no_all_pose_group():
    cluster = (3.0, 4.0)
    pts = [P(cluster), P(cluster), np.zeros((0, 2)), P(cluster)]
    a = associate(pts, 0.5)
    check_invariants(a, pts)
    assert a.n_poses == 4
    assert a.repeated_all == 0
    assert a.repeated_at_least_two == 1
    assert a.sizes.tolist() == [3]
    assert a.labels[2].shape == (0,)


def test_all_poses_empty():
    a = associate([np.zeros((0, 2)), np.zeros((0, 2))], 1.0)
    assert a.groups == ()
    assert a.centres.shape == (0, 2)
    assert a.diameters.shape == (0,)
    assert a.counts() == {"radius_m": 1.0, "repeated_all": 0, "repeated_at_least_two": 0}


def test_distance_exactly_at_radius_counts():
    pts = [P((0.0, 0.0)), P((0.5, 0.0))]
    assert associate(pts, 0.5).repeated_all == 1
    assert associate(pts, np.nextafter(0.5, 0.0)).repeated_all == 0


def test_groups_are_ordered_by_size_then_diameter():
    pts = [
        P((0.0, 0.0), (10.0, 0.0), (20.0, 0.0)),
        P((0.3, 0.0), (10.1, 0.0), (20.5, 0.0)),
        P((40.0, 0.0), (10.2, 0.0), (20.2, 0.0)),
    ]
    a = associate(pts, 1.0)
    check_invariants(a, pts)
    # Sizes first (3, 3, 2), then tightest: the 10 m group (0.2) before the 20 m one.
    assert a.sizes.tolist() == [3, 3, 2]
    np.testing.assert_allclose(a.diameters, [0.2, 0.5, 0.3])
    np.testing.assert_allclose(a.centres, [[10.1, 0.0], [60.7 / 3, 0.0], [0.15, 0.0]])


def test_counts_by_radius(kernel):
    # Pose offsets of 0.125 m (exact in binary, so the pair distances tie exactly):
    # within 0.2 m only neighbours pair up, within 0.5 m all four form one group.
    pts = [P((0.125 * i, 0.0)) for i in range(4)]
    out = counts_by_radius(pts)
    assert [c["radius_m"] for c in out] == list(DEFAULT_RADII)
    by_r = {c["radius_m"]: c for c in out}
    assert by_r[0.1] == {"radius_m": 0.1, "repeated_all": 0, "repeated_at_least_two": 0}
    assert by_r[0.2]["repeated_all"] == 0
    assert by_r[0.2]["repeated_at_least_two"] == 2
    assert by_r[0.5]["repeated_all"] == 1
    assert by_r[1.0]["repeated_all"] == 1
    for c in out:
        assert all(type(v) in (int, float) for v in c.values())
    assert counts_by_radius(pts, [0.5]) == [by_r[0.5]]


# ----------------------------------------------------------------------- invariances


def clustered_points(rng, n_poses=5, n_clusters=12, spread=0.35, clutter=6):
    """Clusters seen from most poses with jitter, plus per-pose clutter."""
    centres = rng.uniform(0, 20, size=(n_clusters, 2))
    pts = []
    for _ in range(n_poses):
        seen = centres[rng.random(n_clusters) < 0.8]
        extra = rng.uniform(0, 20, size=(rng.integers(0, clutter + 1), 2))
        # Some poses see a cluster twice (e.g. both sides of a thin trunk).
        dup = seen[: rng.integers(0, 3)]
        p = np.concatenate([seen, dup, extra])
        p = p + rng.normal(0, spread, size=p.shape)
        pts.append(p)
    return pts


def permute(rng, pts):
    """Shuffle poses and features; return the new points and the maps back."""
    pose_perm = rng.permutation(len(pts))
    feat_perm = [rng.permutation(len(pts[p])) for p in pose_perm]
    new = [pts[p][fp] for p, fp in zip(pose_perm, feat_perm)]
    return new, pose_perm, feat_perm


def mapped_back(a, pose_perm, feat_perm):
    return [
        tuple(sorted((int(pose_perm[p]), int(feat_perm[p][f])) for p, f in g)) for g in a.groups
    ]


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("radius", [0.2, 0.5, 1.0])
def test_result_does_not_depend_on_pose_or_feature_order(seed, radius):
    rng = np.random.default_rng(seed)
    pts = clustered_points(rng)
    a = associate(pts, radius)
    check_invariants(a, pts)
    for _ in range(3):
        new, pose_perm, feat_perm = permute(rng, pts)
        b = associate(new, radius)
        check_invariants(b, new)
        # Same groups, in the same order, with bit-identical centres and diameters.
        assert mapped_back(b, pose_perm, feat_perm) == list(a.groups)
        np.testing.assert_array_equal(b.centres, a.centres)
        np.testing.assert_array_equal(b.diameters, a.diameters)
        for q, p in enumerate(pose_perm):
            np.testing.assert_array_equal(b.labels[q], a.labels[p][feat_perm[q]])


def test_deterministic():
    rng = np.random.default_rng(3)
    pts = clustered_points(rng)
    a, b = associate(pts, 1.0), associate([p.copy() for p in pts], 1.0)
    assert a.groups == b.groups
    assert a.repeated_all > 0  # the case is not trivial


def test_greedy_matches_exhaustive_search_on_small_cases():
    # On tiny inputs, compare with a brute force of the documented rule: at each size
    # from n_poses down, take the tightest remaining candidate (ties by sorted
    # coordinates) until none is left.
    rng = np.random.default_rng(11)
    for _ in range(30):
        n_poses = int(rng.integers(2, 5))
        pts = [rng.uniform(0, 2, size=(int(rng.integers(0, 4)), 2)) for _ in range(n_poses)]
        a = associate(pts, 0.8)
        check_invariants(a, pts)
        assert [frozenset(g) for g in a.groups] == brute_force(pts, 0.8)


def brute_force(pts, r):
    feats = [(p, f) for p, arr in enumerate(pts) for f in range(len(arr))]
    xy = {pf: tuple(pts[pf[0]][pf[1]]) for pf in feats}
    used, out = set(), []
    for k in range(len(pts), 1, -1):
        while True:
            best = None
            for combo in itertools.combinations(feats, k):
                if len({p for p, _ in combo}) < k or used & set(combo):
                    continue
                ds = [math.dist(xy[u], xy[v]) for u, v in itertools.combinations(combo, 2)]
                if max(ds) > r:
                    continue
                key = (max(ds), sorted(xy[c] for c in combo))
                if best is None or key < best[0]:
                    best = (key, combo)
            if best is None:
                break
            used |= set(best[1])
            out.append((k, best[0], frozenset(best[1])))
    out.sort(key=lambda t: (-t[0], t[1]))
    return [g for _, _, g in out]


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.lists(
            st.tuples(st.integers(0, 8), st.integers(0, 8)).map(lambda t: (t[0] / 4, t[1] / 4)),
            max_size=4,
        ),
        min_size=2,
        max_size=4,
    ),
    st.sampled_from([0.25, 0.5, 1.0]),
)
def test_invariants_hold_on_grid_points(raw, radius):
    # Grid points give exact ties in diameter, the hard case for the tie-break, and
    # coincident points, where the rule falls back to input order (documented).
    pts = [np.array(p, dtype=float).reshape(-1, 2) for p in raw]
    a = associate(pts, radius)
    check_invariants(a, pts)
    rng = np.random.default_rng(0)
    new, pose_perm, feat_perm = permute(rng, pts)
    b = associate(new, radius)
    check_invariants(b, new)
    all_xy = [tuple(xy) for p in pts for xy in p]
    if len(set(all_xy)) == len(all_xy):
        assert mapped_back(b, pose_perm, feat_perm) == list(a.groups)


# ----------------------------------------------------------------------- bad input


@pytest.mark.parametrize("radius", [0.0, -1.0, float("nan"), float("inf"), "abc", None, True])
def test_bad_radius(radius):
    pts = [P((0.0, 0.0)), P((0.1, 0.0))]
    with pytest.raises(ValueError, match="radius"):
        associate(pts, radius)


def test_bad_radii():
    pts = [P((0.0, 0.0)), P((0.1, 0.0))]
    with pytest.raises(ValueError, match=r"radii\[1\]"):
        counts_by_radius(pts, [0.5, -0.1])
    with pytest.raises(ValueError, match="radii"):
        counts_by_radius(pts, [])


@pytest.mark.parametrize(
    "bad, where",
    [
        ([np.zeros((3,)), np.zeros((1, 2))], r"points\[0\].*\(n, 2\)"),
        ([np.zeros((1, 2)), np.zeros((2, 3))], r"points\[1\].*\(n, 2\)"),
        ([np.zeros((1, 2)), np.zeros((1, 2, 1))], r"points\[1\]"),
        ([np.zeros((1, 2)), np.array([[np.nan, 0.0]])], r"points\[1\].*finite"),
        ([np.zeros((1, 2))], "at least 2 poses"),
        (np.zeros((2, 1, 2)), "list with one"),
    ],
)
def test_bad_shapes(bad, where):
    with pytest.raises(ValueError, match=where):
        associate(bad, 1.0)


def test_candidate_explosion_is_refused(monkeypatch):
    # 12 poses of 8 features in a 2.5 m square: at 1 m one dense cluster whose search
    # visits 100 nodes in its busiest round (counted on the Python path).
    pts = list(np.random.default_rng(0).uniform(0, 2.5, (12, 8, 2)))
    associate(pts, 1.0)  # within the default budget
    monkeypatch.setattr(association, "MAX_CANDIDATES", 50)
    with pytest.raises(ValueError, match=r"radius is too large.*groups of up to \d+ features.*more than 50"):
        associate(pts, 1.0)


KERNELS = ["python", "c"]

@pytest.fixture(params=KERNELS)
def kernel(request, monkeypatch):
    """Run repeat_counts, associate_radii and associate on the Python path or on the
    compiled one (gradedge.experiments.scoring._assoc)."""
    if request.param == "c" and assoc_dispatch._assoc is None:
        pytest.skip("gradedge.experiments.scoring._assoc is not built (no C compiler at install)")
    monkeypatch.setattr(association, "KERNEL", request.param)
    return request.param
