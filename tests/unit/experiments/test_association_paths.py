"""The association's fast paths against the exhaustive code they replaced (pinned by its
results): listing and search, Python and compiled, bit for bit."""

from __future__ import annotations

from functools import lru_cache
from types import SimpleNamespace

import numpy as np
import pytest

from gradedge.experiments.scoring import assoc_dispatch, association
from gradedge.experiments.scoring.association import DEFAULT_RADII, associate, associate_radii, repeat_counts
from tests import pinned
from tests.unit.experiments.test_association import P, check_invariants, kernel  # noqa: F401 (kernel: a fixture)

needs_c = pytest.mark.skipif(assoc_dispatch._assoc is None,
                             reason="gradedge.experiments.scoring._assoc is not built (no C compiler at install)")


# ------------------------------------------- the fast paths against the old enumeration
#
# The exhaustive implementation this module had before the search (it listed every
# candidate) is pinned in tests/fixtures/association.json.gz: its results on seeded
# random cases (see tests/fixtures/README.md).  The new code must give the same groups,
# labels, sizes, diameters and centres, bit for bit, on both of its paths (the array
# listing, few candidates, and the search, forced by ENUMERATION_LIMIT=0) and on both
# kernels.

PATHS = ["listing", "search"]


@pytest.fixture(params=PATHS)
def path(request, monkeypatch):
    if request.param == "search":
        monkeypatch.setattr(association, "ENUMERATION_LIMIT", 0)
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


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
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
    from gradedge.experiments.scoring.association import associate, repeat_counts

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
