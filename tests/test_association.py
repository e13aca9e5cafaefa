"""The association rule of issue 4 on hand-made cases, and its invariances."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gradedge.experiments import association
from gradedge.experiments.association import DEFAULT_RADII, associate, counts_by_radius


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


# ------------------------------------------- the fast paths against the old enumeration
#
# The exhaustive implementation this module had before the search (it listed every
# candidate) is pinned in tests/fixtures/association.json.gz: its results on seeded
# random cases (see tests/fixtures/README.md).  The new code must give the same groups,
# labels, sizes, diameters and centres, bit for bit, on both of its paths (the array
# listing, few candidates, and the search, forced by ENUMERATION_LIMIT=0) and on both
# kernels.

from functools import lru_cache  # noqa: E402
from types import SimpleNamespace  # noqa: E402

from gradedge.experiments.association import associate_radii, repeat_counts  # noqa: E402
from tests import pinned  # noqa: E402

PATHS = ["listing", "search"]


@pytest.fixture(params=PATHS)
def path(request, monkeypatch):
    if request.param == "search":
        monkeypatch.setattr(association, "ENUMERATION_LIMIT", 0)
    return request.param


KERNELS = ["python", "c"]
needs_c = pytest.mark.skipif(association._assoc is None,
                             reason="gradedge.experiments._assoc is not built (no C compiler at install)")


@pytest.fixture(params=KERNELS)
def kernel(request, monkeypatch):
    """Run repeat_counts, associate_radii and associate on the Python path or on the
    compiled one (experiments._assoc)."""
    if request.param == "c" and association._assoc is None:
        pytest.skip("gradedge.experiments._assoc is not built (no C compiler at install)")
    monkeypatch.setattr(association, "KERNEL", request.param)
    return request.param


def assert_same(new, old):
    assert new.radius == old.radius and new.n_poses == old.n_poses
    assert new.groups == old.groups
    assert len(new.labels) == len(old.labels)
    for p, q in zip(new.labels, old.labels):
        np.testing.assert_array_equal(p, q)
    np.testing.assert_array_equal(new.sizes, old.sizes)
    np.testing.assert_array_equal(new.diameters, old.diameters)
    np.testing.assert_array_equal(new.centres, old.centres)


@lru_cache(maxsize=None)
def _pinned_sets():
    return pinned.load("association")["sets"]


def pinned_cases(name):
    """The cases of one pinned set as (points, {radius: old result}); an old result is
    None where the old code refused (its candidate limit), else an object with the
    attributes of an Association."""
    out = []
    for case in _pinned_sets()[name]:
        pts = [np.array(p, dtype=np.float64).reshape(-1, 2) for p in case["points"]]
        old = {}
        for run in case["runs"]:
            old[run["radius"]] = None if "refused" in run else SimpleNamespace(
                radius=run["radius"], n_poses=run["n_poses"],
                groups=tuple(tuple(tuple(pf) for pf in g) for g in run["groups"]),
                labels=tuple(np.array(lab, dtype=np.int64) for lab in run["labels"]),
                sizes=np.array(run["sizes"], dtype=np.int64),
                diameters=np.array(run["diameters"], dtype=np.float64).reshape(len(run["groups"])),
                centres=np.array(run["centres"], dtype=np.float64).reshape(len(run["groups"]), 2),
                repeated_all=sum(size == run["n_poses"] for size in run["sizes"]),
                repeated_at_least_two=len(run["groups"]))
        out.append((pts, old))
    return out


def random_case(rng, kind, n_poses):
    """Point sets of several shapes: uniform, clustered, grid (ties, duplicates), walls."""
    if kind == "uniform":
        side = rng.uniform(0.5, 10)
        return [rng.uniform(0, side, size=(int(rng.integers(0, 12)), 2)) for _ in range(n_poses)]
    if kind == "clustered":
        centres = rng.uniform(0, 6, size=(int(rng.integers(1, 8)), 2))
        spread = rng.uniform(0.01, 0.4)
        out = []
        for _ in range(n_poses):
            seen = centres[rng.random(len(centres)) < 0.8]
            out.append(np.concatenate([seen + rng.normal(0, spread, seen.shape),
                                       rng.uniform(0, 6, size=(int(rng.integers(0, 4)), 2))]))
        return out
    if kind == "grid":
        # Quarter-metre grid: exact ties in diameter and coincident points.
        return [rng.integers(0, 5, size=(int(rng.integers(0, 6)), 2)) / 4.0 for _ in range(n_poses)]
    if kind == "duplicates":
        # The same few points seen exactly from several poses, plus some others.
        base = rng.uniform(0, 2, size=(4, 2))
        return [np.concatenate([base[rng.random(4) < 0.7], rng.uniform(0, 2, (int(rng.integers(0, 3)), 2))])
                for _ in range(n_poses)]
    # "walls": points on two walls, like random valid beams (chains of clusters).
    out = []
    for _ in range(n_poses):
        t = rng.uniform(0, 8, int(rng.integers(0, 10)))
        out.append(np.where(t[:, None] < 4, np.c_[t, 0 * t], np.c_[4 + 0 * t, t - 4]))
    return out


KINDS = ["uniform", "clustered", "grid", "duplicates", "walls"]


@pytest.mark.parametrize("kind", KINDS)
def test_same_as_reference_on_random_cases(kind, path, kernel):
    # 40 cases of 2-8 poses, each at 1 mm … 2.5 m.
    cases = pinned_cases(f"random/{kind}")
    assert len(cases) == 40
    for pts, old in cases:
        assert list(old) == [1e-3, 0.05, 0.25, 0.5, 1.0, 2.5]
        for r, want in old.items():
            if want is not None:  # None: the old code's own candidate limit
                assert_same(associate(pts, r), want)


@pytest.mark.parametrize("kind", KINDS)
def test_radii_and_counts_same_as_reference(kind, path, kernel):
    radii = (0.5, 0.05, 1.0, 0.25, 0.5)  # unsorted, with a repeat
    cases = pinned_cases(f"radii/{kind}")
    assert len(cases) == 25
    for pts, old in cases:
        by_r = associate_radii(pts, radii)
        assert list(by_r) == [0.5, 0.05, 1.0, 0.25]
        for r in by_r:
            assert_same(by_r[r], old[r])
        n_all, n_two = repeat_counts(pts, radii)
        assert n_all.dtype == np.int64 and n_two.dtype == np.int64
        assert n_all.shape == n_two.shape == (len(radii),)
        assert n_all.tolist() == [old[r].repeated_all for r in radii]
        assert n_two.tolist() == [old[r].repeated_at_least_two for r in radii]


def test_same_as_reference_on_grid_points(path, kernel):
    # Grid points: ties in diameter everywhere and coincident points (2-6 poses of up
    # to 5 points on the quarter-metre grid 0 … 1.5 m, and the edge cases made on
    # purpose: empty poses, one point from every pose, repeats, a dense block, a line),
    # each at seven radii.
    cases = pinned_cases("grid")
    assert len(cases) > 100
    for pts, old in cases:
        for radius, want in old.items():
            assert_same(associate(pts, radius), want)
            n_all, n_two = repeat_counts(pts, [radius])
            assert (n_all[0], n_two[0]) == (want.repeated_all, want.repeated_at_least_two)


@pytest.mark.parametrize("n_poses", [6, 9])
def test_same_as_reference_with_more_poses(n_poses, path, kernel):
    # The same world points from every pose with noise, plus clutter.
    for pts, old in pinned_cases(f"more_poses/{n_poses}"):
        assert len(pts) == n_poses
        for r in (0.05, 0.1, 0.2, 0.5):
            assert_same(associate(pts, r), old[r])


def test_dense_clusters_of_many_poses_same_as_reference(path, kernel):
    # Up to 16 poses with 1-4 features each in a 1.6 m square: at 1 m one dense
    # cluster with large cliques, the case the clique bound, the pose bound and the
    # greedy first member of the search are for (rounds skipped, searches refused,
    # cliques taken without a search).
    cases = pinned_cases("dense")
    assert len(cases) == 12
    for pts, old in cases:
        for r in (0.5, 1.0):
            assert_same(associate(pts, r), old[r])


def test_fr079_like_windows_same_as_reference(path, kernel):
    # Five poses, ~50 features each along walls, at the default radii.
    for pts, old in pinned_cases("fr079_like"):
        by_r = associate_radii(pts, DEFAULT_RADII)
        for r in DEFAULT_RADII:
            assert_same(by_r[r], old[r])
        n_all, n_two = repeat_counts(pts, DEFAULT_RADII)
        assert n_all.tolist() == [old[r].repeated_all for r in DEFAULT_RADII]
        assert n_two.tolist() == [old[r].repeated_at_least_two for r in DEFAULT_RADII]


def test_many_poses_are_associated(kernel):
    # 30 poses see the same 15 points (0.05 m noise) plus clutter: the reference
    # refuses this; every world point must come out as one all-pose group at 0.5 m.
    rng = np.random.default_rng(30)
    world = rng.uniform(0, 30, size=(15, 2))
    pts = [np.concatenate([world + rng.normal(0, 0.05, world.shape), rng.uniform(0, 30, (5, 2))])
           for _ in range(30)]
    a = associate(pts, 0.5)
    check_invariants(a, pts)
    assert a.repeated_all == 15
    # Each all-pose group sits on its own world point.
    near = np.linalg.norm(a.centres[:15, None, :] - world[None], axis=-1).argmin(axis=1)
    assert sorted(near.tolist()) == list(range(15))
    n_all, n_two = repeat_counts(pts, [0.5])
    assert (n_all[0], n_two[0]) == (a.repeated_all, a.repeated_at_least_two)


def test_repeat_counts_bad_input(kernel):
    pts = [P((0.0, 0.0)), P((0.1, 0.0))]
    with pytest.raises(ValueError, match=r"radii\[1\]"):
        repeat_counts(pts, [0.5, 0.0])
    with pytest.raises(ValueError, match="radii"):
        associate_radii(pts, [])
    with pytest.raises(ValueError, match="at least 2 poses"):
        repeat_counts([P((0.0, 0.0))], [0.5])
    n_all, n_two = repeat_counts([np.zeros((0, 2)), np.zeros((0, 2))], 1.0)
    assert n_all.tolist() == [0] and n_two.tolist() == [0]


def test_search_refuses_past_its_budget(monkeypatch, kernel):
    # The search keeps the explosion guard, counted exactly alike on both kernels: 4
    # poses of 3 features within 3 cm need 4 search nodes (the clique bound of round 4
    # and its searches), so a budget of 3 refuses and 4 answers.
    monkeypatch.setattr(association, "ENUMERATION_LIMIT", 0)
    pts = [np.zeros((3, 2)) + 0.01 * np.arange(3)[:, None] for _ in range(4)]
    monkeypatch.setattr(association, "MAX_CANDIDATES", 3)
    with pytest.raises(ValueError, match="radius is too large.*groups of up to 4 features"):
        repeat_counts(pts, [1.0])
    monkeypatch.setattr(association, "MAX_CANDIDATES", 4)
    n_all, n_two = repeat_counts(pts, [1.0])
    assert n_all.tolist() == [3] and n_two.tolist() == [3]


def test_points_in_three_dimensions(kernel):
    """(n, 3) points associate by their 3-D distance: the same x, y at another height is
    another feature (a roof edge above a wall's foot), and 2-D results are unchanged."""
    from gradedge.experiments.association import associate, repeat_counts

    rng = np.random.default_rng(4)
    base = rng.uniform(0, 30, (25, 3))
    pts = [base + rng.normal(0, 0.03, base.shape) for _ in range(4)]
    a = associate(pts, 0.5)
    assert a.repeated_all == 25 and a.centres.shape == (25, 3)
    assert repeat_counts(pts, (0.5,))[0].tolist() == [25]
    lifted = [p + [0.0, 0.0, 2.0 * (i % 2)] for i, p in enumerate(pts)]  # alternate poses 2 m higher
    assert associate(lifted, 1.0).repeated_all == 0 and associate([p[:, :2] for p in lifted], 1.0).repeated_all == 25
    with pytest.raises(ValueError, match=r"shape \(n, 3\)"):
        associate([pts[0], pts[1][:, :2]], 1.0)
