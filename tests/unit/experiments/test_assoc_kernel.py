"""The compiled greedy (gradedge.experiments.scoring._assoc) against the Python path.

repeat_counts takes only the counts from it; associate_radii and associate take the
groups (canonical order and accepted members with their diameters) and build the
result as from Python's groups, so they must agree bit for bit (groups, labels,
sizes, diameters, centres).

The Python path is itself tested against the pinned results of the exhaustive code it
replaced (tests/unit/experiments/test_association_paths.py, which also runs its count tests on both paths,
and tests/fixtures/association.json.gz); here the
two paths are compared directly on many more and larger inputs — 2-D and 3-D, ties,
coincident points, fr079-like chance draws — and on the search budget: with a small
MAX_CANDIDATES (and the Python listing off, which never raises) the compiled path
must answer exactly when the Python path answers and raise exactly when it raises.
Skipped when the extension is not built.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from gradedge.experiments.scoring import assoc_dispatch, association
from gradedge.experiments.scoring.association import DEFAULT_RADII, repeat_counts
from tests.unit.experiments.test_association_paths import KINDS, assert_same, pinned_cases, random_case

# twin: make test runs these, make test-quick does not (pyproject.toml)
pytestmark = [pytest.mark.twin,
              pytest.mark.skipif(assoc_dispatch._assoc is None,
                                 reason="gradedge.experiments.scoring._assoc is not built (no C compiler at install)")]


RADII = (1e-3, 0.05, 0.25, 0.5, 1.0, 2.5, 0.5)  # unsorted, with a repeat


def outcome(pts, radii, kernel):
    """(n_all, n_two) as lists on one path, or the ValueError message."""
    before = association.KERNEL
    association.KERNEL = kernel
    try:
        n_all, n_two = repeat_counts(pts, radii)
        assert n_all.dtype == np.int64 and n_two.dtype == np.int64
        return n_all.tolist(), n_two.tolist()
    except ValueError as exc:
        return str(exc)
    finally:
        association.KERNEL = before


def walls(rng, n_poses, n_lo=30, n_hi=60, noise=0.02):
    """fr079-like: ~50 features per pose along two corridor walls."""
    out = []
    for _ in range(n_poses):
        t = rng.uniform(0, 40, int(rng.integers(n_lo, n_hi + 1)))
        out.append(np.where(t[:, None] < 20, np.c_[t, 0 * t], np.c_[20 + 0 * t, t - 20])
                   + rng.normal(0, noise, (len(t), 2)))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
def test_same_counts_as_python_on_random_cases(kind):
    rng = np.random.default_rng(1000 + sum(map(ord, kind)))
    for _ in range(150):
        pts = random_case(rng, kind, int(rng.integers(2, 10)))
        assert outcome(pts, RADII, "c") == outcome(pts, RADII, "python")


def groups_on(pts, radii, kernel):
    before = association.KERNEL
    association.KERNEL = kernel
    try:
        return association.associate_radii(pts, radii)
    finally:
        association.KERNEL = before


@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
def test_same_groups_as_python_on_random_cases(kind):
    rng = np.random.default_rng(2000 + sum(map(ord, kind)))
    for _ in range(60):
        pts = random_case(rng, kind, int(rng.integers(2, 10)))
        if rng.random() < 0.3:
            pts = [np.c_[p, rng.uniform(0, 0.5, len(p))] for p in pts]  # 3-D
        c, p = groups_on(pts, RADII, "c"), groups_on(pts, RADII, "python")
        assert list(c) == list(p)
        for r in c:
            assert_same(c[r], p[r])


def test_same_groups_on_dense_walls():
    rng = np.random.default_rng(80)
    for _ in range(10):
        pts = walls(rng, 5, noise=rng.uniform(0.01, 0.5))
        c, p = groups_on(pts, DEFAULT_RADII, "c"), groups_on(pts, DEFAULT_RADII, "python")
        for r in DEFAULT_RADII:
            assert_same(c[r], p[r])


def test_same_counts_in_three_dimensions():
    rng = np.random.default_rng(3)
    for _ in range(60):
        n_poses = int(rng.integers(2, 8))
        side = rng.uniform(0.5, 4)
        pts = [rng.uniform(0, side, (int(rng.integers(0, 15)), 3)) for _ in range(n_poses)]
        if rng.random() < 0.3:  # grid: exact ties and coincident points in 3-D
            pts = [np.round(p * 4) / 4 for p in pts]
        assert outcome(pts, RADII, "c") == outcome(pts, RADII, "python")


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_same_groups_and_diameters_whichever_axis_is_swept(axis):
    # The compiled pair search sweeps along the coordinate of widest spread, with that
    # coordinate moved first; its distances must still be summed x, y, z as _dist
    # does (in 3-D the order changes the last bit), so the diameters are compared
    # bit for bit.
    rng = np.random.default_rng(40 + axis)
    for _ in range(15):
        n_poses = int(rng.integers(3, 7))
        scale = np.full(3, 1.5)
        scale[axis] = 8.0
        pts = [rng.uniform(0, 1, (int(rng.integers(5, 25)), 3)) * scale for _ in range(n_poses)]
        c, p = groups_on(pts, RADII, "c"), groups_on(pts, RADII, "python")
        for r in RADII:
            assert_same(c[r], p[r])
        assert sum(len(c[r].groups) for r in RADII) > 0


def test_same_counts_on_dense_walls():
    # The chance baseline's case: 5 poses × 30–60 points, 4 radii, many candidates
    # (the Python path takes its search here, not the listing).
    rng = np.random.default_rng(79)
    for _ in range(25):
        pts = walls(rng, 5, noise=rng.uniform(0.01, 0.5))
        assert outcome(pts, DEFAULT_RADII, "c") == outcome(pts, DEFAULT_RADII, "python")


def test_same_counts_with_many_poses_and_large_inputs():
    rng = np.random.default_rng(12)
    for n_poses, n in ((12, 40), (20, 30), (3, 400)):  # 400 × 3 points: bitsets of 19 words
        pts = walls(rng, n_poses, n, n, noise=0.05)
        assert outcome(pts, (0.1, 0.3, 0.6), "c") == outcome(pts, (0.1, 0.3, 0.6), "python")


def pinned_old(pts, name):
    """{radius: result} of the exhaustive code for the one case of pinned set ``name``,
    whose points must be ``pts`` bit for bit (signs of zeros included)."""
    (stored, old), = pinned_cases(name)
    assert [p.tobytes() for p in stored] == [np.asarray(p, dtype=np.float64).tobytes() for p in pts]
    return old


def test_points_exactly_at_the_radius_and_beyond_the_sweep():
    # Distances equal to the radius count; pairs just beyond it do not; the sweep
    # along the widest axis (here y) must not lose pairs at its window's edge.
    pts = [np.array([[0.0, 0.0], [0.0, 3.0]]), np.array([[0.0, 0.5], [0.0, 3.5 + 1e-15]]),
           np.array([[0.3, 0.4], [0.0, 10.0]])]
    for radii in ((0.5,), (0.5, 0.25), (np.nextafter(0.5, 0),)):
        assert outcome(pts, radii, "c") == outcome(pts, radii, "python")
    old = pinned_old(pts, "at_radius")[0.5]  # the exhaustive code's answer
    assert outcome(pts, (0.5,), "c") == ([old.repeated_all], [old.repeated_at_least_two])


def test_long_runs_of_ties():
    # Many equal distances and many equal x (runs longer than the insertion sort's):
    # the order of the pairs and of the points must still be Python's.
    rng = np.random.default_rng(8)
    g = np.array([(i / 4, j / 4) for i in range(6) for j in range(6)])
    for _ in range(6):
        pts = [g[rng.random(len(g)) < 0.6] for _ in range(int(rng.integers(3, 7)))]
        pts[0] = np.concatenate([pts[0], np.c_[np.zeros(40), np.arange(40) / 8]])  # 40 points at x = 0
        assert outcome(pts, (0.25, 0.3, 0.5, 1.0), "c") == outcome(pts, (0.25, 0.3, 0.5, 1.0), "python")


def test_signed_zeros_and_coincident_points():
    # -0.0 == 0.0: the canonical order falls through to pose, then index, as numpy's
    # lexsort does; coincident points across poses at distance 0.
    z = np.array([[0.0, -0.0], [-0.0, 0.0], [0.0, 0.0]])
    for radii in ((0.1,), (1e-300, 1.0)):
        pts = [z, z[::-1].copy(), z[:2].copy(), np.array([[-0.0, -0.0], [0.0, 1e-300]])]
        assert outcome(pts, radii, "c") == outcome(pts, radii, "python")
        old = pinned_old(pts, "signed_zeros")[radii[0]]  # the exhaustive code's answer
        assert outcome(pts, radii[:1], "c") == ([old.repeated_all], [old.repeated_at_least_two])


def test_budget_refuses_exactly_when_python_does(monkeypatch):
    # Both paths run the same search on the same clusters and count its nodes at the
    # same places (per cluster and round: the clique bound and the round's searches),
    # so with any budget the two paths answer alike or raise alike.
    monkeypatch.setattr(association, "ENUMERATION_LIMIT", 0)
    rng = np.random.default_rng(5)
    raised = answered = 0
    for _ in range(40):
        pts = walls(rng, int(rng.integers(3, 7)), 5, 25, noise=0.3)
        for budget in (0, 1, 2, 3, 5, 10, 30, 100):
            monkeypatch.setattr(association, "MAX_CANDIDATES", budget)
            got = outcome(pts, DEFAULT_RADII, "c")
            assert got == outcome(pts, DEFAULT_RADII, "python")
            raised += isinstance(got, str)
            answered += not isinstance(got, str)
    assert raised and answered  # both outcomes were exercised


def test_extension_reports_the_round_past_its_budget():
    # Past the budget the extension returns the round (group size) whose search ran
    # out, and the module raises with it; the Python path counts the same.
    pts = [np.zeros((3, 2)) + 0.01 * np.arange(3)[:, None] for _ in range(4)]
    xy = np.concatenate(pts)
    assert assoc_dispatch._assoc.repeat_counts(xy.reshape(-1), 2, [3] * 4, [1.0], 0) == 4
    rows = assoc_dispatch._assoc.repeat_counts(xy.reshape(-1), 2, [3] * 4, [1.0], 10**6)
    assert rows == ((0, 0, 3),)  # three all-pose groups (sizes 2, 3, 4)
    assert outcome(pts, (1.0,), "c") == outcome(pts, (1.0,), "python") == ([3], [3])


def test_kernel_switch():
    assert association.KERNEL in ("c", "python")
    env = {**os.environ, "GRADEDGE_KERNEL": "python"}
    out = subprocess.run([sys.executable, "-c", "from gradedge.experiments.scoring import association as a; print(a.KERNEL)"],
                         env=env, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "python"


@pytest.mark.slow
def test_same_counts_on_fr079_chance_draws(fr079):
    # Random valid samples of five real scans ~1 m of travel apart, as the chance
    # baseline draws them.
    from gradedge.io import read_scans

    scans = read_scans(fr079).scans
    rng = np.random.default_rng(79)
    chosen, travel, last, at = [], 0.0, None, None
    for i, s in enumerate(scans):
        if last is not None:
            travel += float(np.hypot(s.pose[0] - last[0], s.pose[1] - last[1]))
        last = s.pose
        if at is None or travel - at >= 1.0:
            chosen.append(i)
            at = travel
    for w in range(0, len(chosen) - 5, 37):
        cand = [scans[i].points()[scans[i].valid] for i in chosen[w:w + 5]]
        for _ in range(3):
            pts = [c[rng.choice(len(c), min(len(c), int(rng.integers(30, 61))), replace=False)] for c in cand]
            assert outcome(pts, DEFAULT_RADII, "c") == outcome(pts, DEFAULT_RADII, "python")


@pytest.mark.skipif(assoc_dispatch._assoc is None, reason="gradedge.experiments.scoring._assoc not built")
def test_batch_equals_one_call_per_draw_on_both_paths(monkeypatch):
    # repeat_counts_batch == repeat_counts of each draw, compiled and Python; and a
    # draw the compiled path declines (None: more points than its bitsets take) goes to
    # the Python path for that draw only.
    rng = np.random.default_rng(3)
    counts = [12, 9, 14, 11]
    xy = rng.uniform(0, 8, size=(25, sum(counts), 2))
    starts = np.cumsum([0] + counts)
    want = [repeat_counts([x[starts[i]:starts[i + 1]] for i in range(4)], DEFAULT_RADII) for x in xy]
    got_c = association.repeat_counts_batch(xy, counts, DEFAULT_RADII)
    monkeypatch.setattr(association, "KERNEL", "python")
    got_py = association.repeat_counts_batch(xy, counts, DEFAULT_RADII)
    for got in (got_c, got_py):
        assert np.array_equal(got[0], np.array([w[0] for w in want]))
        assert np.array_equal(got[1], np.array([w[1] for w in want]))
    # A draw the compiled path declines (None) is answered by the Python path.
    monkeypatch.setattr(association, "KERNEL", "c")
    real = assoc_dispatch._assoc

    class GivesUpOnDraw3:
        def repeat_counts_batch(self, *args):
            rows = real.repeat_counts_batch(*args)
            rows[3] = None
            return rows

        def repeat_counts(self, *args):  # the same compiled search must not run twice
            raise AssertionError("the compiled search ran again for a draw it gave up on")

    monkeypatch.setattr(assoc_dispatch, "_assoc", GivesUpOnDraw3())
    monkeypatch.setenv("GRADEDGE_THREADS", "1")  # one compiled call, so one draw 3
    calls = []
    real_py = association._py_counts
    monkeypatch.setattr(association, "_py_counts", lambda p, r: calls.append(len(p)) or real_py(p, r))
    got = association.repeat_counts_batch(xy, counts, DEFAULT_RADII)
    assert calls == [4]
    assert np.array_equal(got[0], got_c[0]) and np.array_equal(got[1], got_c[1])


def test_batch_split_over_threads_gives_the_same_counts(monkeypatch):
    # The compiled search releases the GIL and a batch is cut into one slice of draws
    # per thread; no split may change a draw's counts (the qsort comparator's
    # coordinates are per thread).
    rng = np.random.default_rng(8)
    counts = [9, 12, 7, 10, 11]
    # x on a half-metre lattice: runs of equal x, so the canonical order's comparator
    # (which reads the per-thread coordinates) runs in every draw.  With shared
    # globals instead, 10 of 15 threaded runs of such draws came out wrong.
    xy = np.stack([rng.integers(0, 7, size=(400, sum(counts))) / 2.0,
                   rng.uniform(0, 6, size=(400, sum(counts)))], axis=2)
    monkeypatch.setenv("GRADEDGE_THREADS", "1")
    one = association.repeat_counts_batch(xy, counts, DEFAULT_RADII)
    for threads in ("2", "3", "7"):
        monkeypatch.setenv("GRADEDGE_THREADS", threads)
        assert association.batch_threads() == int(threads)
        got = association.repeat_counts_batch(xy, counts, DEFAULT_RADII)
        assert np.array_equal(got[0], one[0]) and np.array_equal(got[1], one[1])
    starts = np.cumsum([0] + counts)
    want = repeat_counts([xy[5, starts[i]:starts[i + 1]] for i in range(5)], DEFAULT_RADII)
    assert np.array_equal(one[0][5], want[0]) and np.array_equal(one[1][5], want[1])


@pytest.mark.parametrize("bad", ["0", "-2", "two", "1.5"])
def test_bad_thread_count_is_named(monkeypatch, bad):
    monkeypatch.setenv("GRADEDGE_THREADS", bad)
    with pytest.raises(ValueError, match="GRADEDGE_THREADS must be an integer >= 1"):
        association.batch_threads()


def test_batch_raises_past_the_budget_on_both_paths(monkeypatch):
    # A draw whose search passes MAX_CANDIDATES raises in the batch as in one call.
    monkeypatch.setattr(association, "ENUMERATION_LIMIT", 0)
    monkeypatch.setattr(association, "MAX_CANDIDATES", 3)
    one = np.concatenate([np.zeros((3, 2)) + 0.01 * np.arange(3)[:, None] for _ in range(4)])
    xy = np.stack([one + 5.0, one])  # each draw needs 4 nodes
    for kern in ("c", "python"):
        monkeypatch.setattr(association, "KERNEL", kern)
        with pytest.raises(ValueError, match="groups of up to 4 features"):
            association.repeat_counts_batch(xy, [3] * 4, (1.0,))


@pytest.mark.parametrize("bad, match", [
    (np.zeros((2, 5)), "shape"),
    (np.zeros((2, 5, 4)), "shape"),
    (np.full((1, 4, 2), np.nan), "finite"),
])
def test_batch_rejects_bad_input(bad, match):
    with pytest.raises(ValueError, match=match):
        association.repeat_counts_batch(bad, [2, 2], DEFAULT_RADII)


def test_batch_rejects_counts_that_do_not_sum_to_n():
    with pytest.raises(ValueError, match="counts"):
        association.repeat_counts_batch(np.zeros((1, 5, 2)), [2, 2], DEFAULT_RADII)


@pytest.mark.slow
def test_one_distance_shared_by_millions_of_pairs():
    # 3000 poses seeing one point: 4.5 million pairs at distance 0, one complete
    # cluster (no search).  The candidate buffer was sized for the longest run of
    # equal distances times the poses over the whole input (54 GB asked for); it is
    # now sized per cluster that is searched.
    pts = [np.zeros((1, 2)) for _ in range(3000)]
    assert outcome(pts, (1.0,), "c") == ([1], [1])


def test_usable_cpus_follows_the_affinity_mask_else_the_machine(monkeypatch):
    # One count for the association's threads and the figure and compare workers.
    from gradedge.experiments import cpus
    from gradedge.experiments.viz import figure_jobs

    monkeypatch.delenv("GRADEDGE_THREADS", raising=False)
    monkeypatch.setattr(cpus.os, "sched_getaffinity", lambda pid: {0, 3, 5}, raising=False)
    assert cpus.usable_cpus() == 3 and association.batch_threads() == 3

    def no_affinity(pid):
        raise AttributeError("not on Linux")

    monkeypatch.setattr(cpus.os, "sched_getaffinity", no_affinity, raising=False)
    monkeypatch.setattr(cpus.os, "cpu_count", lambda: 12)
    assert cpus.usable_cpus() == 12 and association.batch_threads() == 8  # at most 8 threads
    monkeypatch.setattr(cpus.os, "cpu_count", lambda: None)
    assert cpus.usable_cpus() == 1 and figure_jobs.usable_cpus is cpus.usable_cpus
