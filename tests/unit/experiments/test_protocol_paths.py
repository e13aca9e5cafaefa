"""The protocol's two paths give the same numbers: the compiled one (``_protocol.c`` through
experiments/scoring/protocol_fast.py, the batched bootstrap of protocol_stats.py) and the
pure-Python reference (experiments/scoring/protocol.py with ``KERNEL = "python"``).

Exact equality, float for float: the rows of :func:`protocol.score` and every cell's
pairs, selections and chance rates, on windows of a simulated scene and on random
synthetic views with ties (strengths, distances), empty scans, single-sample scans and
NaN points; and the pieces one by one (neighbour lists, suppression, the row means the
batched bootstrap and the chance rates use)."""

import dataclasses
import math

import numpy as np
import pytest

from gradedge.experiments.scoring import protocol as P
from gradedge.experiments.scoring import protocol_draws, protocol_fast, protocol_stats

_compiled_built = pytest.mark.skipif(not protocol_fast.built(),
                                     reason=f"_protocol not built: {protocol_fast.PROTOCOL_UNAVAILABLE}")


def compiled(test):
    """A check of the compiled path against the Python reference: twin (make test runs it,
    make test-quick does not: pyproject.toml), skipped where the extension is not built."""
    return pytest.mark.twin(_compiled_built(test))


def _canon(x):
    """A value with every float as its exact hex (NaN as "nan"), to compare bit for bit."""
    if isinstance(x, dict):
        return {k: _canon(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_canon(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return "nan" if math.isnan(x) else float(x).hex()
    if isinstance(x, np.ndarray):
        return _canon(x.tolist())
    return x


def _fresh(windows):
    """The same views with empty neighbour caches (each path computes its own)."""
    return [[dataclasses.replace(v, _neighbours={}) for v in win] for win in windows]


def _score_both(monkeypatch, windows, **kw):
    out = {}
    for kernel in ("python", "c"):
        monkeypatch.setattr(P, "KERNEL", kernel)
        out[kernel] = P.score(_fresh(windows), [7], **kw)
    return out["python"], out["c"]


def _assert_same(ref, fast):
    assert _canon(ref.rows) == _canon(fast.rows)
    assert ref.cells.keys() == fast.cells.keys()
    for key in ref.cells:
        for a, b in zip(ref.cells[key], fast.cells[key], strict=True):
            assert _canon(a.pairs) == _canon(b.pairs), key
            assert _canon([s.tolist() for s in a.selected]) == _canon([s.tolist() for s in b.selected]), key
            assert _canon(a.uniform) == _canon(b.uniform) and _canon(a.rotated) == _canon(b.rotated), key


def _synthetic_view(rng, n_poses, dim, n):
    """A random view of ``n`` samples on a 0.1 m grid (many equal distances), a tenth of
    them NaN, random candidates (some on NaN points) and visibility, features with tied
    and missing strengths, some free, their places sometimes off their samples (NaN too)."""
    pts = np.round(rng.uniform(0.0, 3.0, (n, dim)) * 10.0) / 10.0
    pts[rng.random(n) < 0.1] = np.nan
    m = int(rng.integers(0, min(n, 40) + 1))
    idx = rng.choice(n, size=m, replace=False).astype(np.int64) if m else np.zeros(0, np.int64)
    strength = np.round(rng.random(m) * 3.0)
    strength[rng.random(m) < 0.15] = np.nan
    places = None
    if m and rng.random() < 0.4:
        places = pts[idx] + np.round(rng.normal(0.0, 0.1, (m, dim)), 1)
        places[rng.random(m) < 0.1] = np.nan
    return P.ScanView(pts, rng.random(n) < 0.8, rng.random((n_poses, n)) < 0.7, idx, strength, rng.random(m) < 0.2,
                      (0.0, 0.0, 0.0), places)


def _synthetic_windows(seed, dim=2):
    rng = np.random.default_rng(seed)
    windows = []
    for _ in range(int(rng.integers(1, 4))):
        n_poses = int(rng.choice([1, 2, 3, 5]))
        windows.append([_synthetic_view(rng, n_poses, dim, int(rng.choice([0, 1, 2, 7, 60, 200])))
                        for _ in range(n_poses)])
    return windows


@compiled
@pytest.mark.parametrize("seed", range(12))
def test_random_synthetic_windows_score_the_same_on_both_paths(monkeypatch, seed):
    windows = _synthetic_windows(seed, dim=2 if seed % 4 else 3)
    ref, fast = _score_both(monkeypatch, windows, eps=(0.05, 0.2, 1.0), counts=(0, 3, 20, None), draws=15,
                            bootstrap=40)
    _assert_same(ref, fast)


@compiled
def test_scans_without_features_candidates_or_samples_score_the_same(monkeypatch):
    rng = np.random.default_rng(3)
    full = _synthetic_view(rng, 4, 2, 60)
    one = P.ScanView(np.zeros((1, 2)), np.ones(1, bool), np.ones((4, 1), bool), np.array([0]), np.ones(1),
                     np.zeros(1, bool))  # one sample: its rotated draw keeps it, unshifted
    empty = P.ScanView(np.zeros((0, 2)), np.zeros(0, bool), np.zeros((4, 0), bool), np.zeros(0, np.int64),
                       np.zeros(0), np.zeros(0, bool))
    blind = dataclasses.replace(full, candidate=np.zeros(60, bool))  # features but no candidate sample
    windows = [[full, one, empty, blind], [blind, full, full, one]]
    _assert_same(*_score_both(monkeypatch, windows, eps=(0.2, 1.0), counts=(1, None), draws=10, bootstrap=30))


@compiled
def test_windows_of_a_simulated_scene_score_the_same_on_both_paths(monkeypatch):
    import gradedge.scenes as scenes
    from gradedge.experiments.config import DetectorConfig
    from gradedge.experiments.pipeline import run as pipeline_run
    from gradedge.experiments.sources.frames import SceneSource

    source = SceneSource(scenes.load("small"), repeats=2)
    for name in ("gradient", "random"):
        windows = [pipeline_run.window_views(window, DetectorConfig(name), 0)[1]  # the views a run scores
                   for window in source.windows()]
        _assert_same(*_score_both(monkeypatch, windows, draws=20, bootstrap=100))
        _assert_same(*_score_both(monkeypatch, windows[1:], eps=(0.2,), counts=(20,), draws=20, bootstrap=100))


@compiled
def test_points_the_extension_does_not_take_fall_back_to_the_same_numbers(monkeypatch):
    # float32 points (the reference computes their distances in float32), 4-D points
    # (neighbour lists on the Python path, matching compiled) and 8-D ones (numpy sums 8
    # coordinates pairwise: all on the Python path): the numbers agree
    windows = _synthetic_windows(5)
    as32 = [[dataclasses.replace(v, points=v.points.astype(np.float32)) for v in win] for win in windows]
    _assert_same(*_score_both(monkeypatch, as32, eps=(0.2,), counts=(5, None), draws=5, bootstrap=10))
    _assert_same(*_score_both(monkeypatch, _synthetic_windows(6, dim=4), eps=(0.5,), counts=(None,), draws=5,
                              bootstrap=10))
    rng = np.random.default_rng(8)
    tiny = [[_synthetic_view(rng, 2, 8, 6) for _ in range(2)] for _ in range(2)]
    _assert_same(*_score_both(monkeypatch, tiny, eps=(2.0,), counts=(None,), draws=5, bootstrap=10))


@compiled
def test_equal_distances_are_matched_in_index_order_not_in_the_order_of_the_points(monkeypatch):
    # A's features lie right to left, B's left to right, every neighbour 0.25 m apart:
    # edges (a0, b0), (a0, b1), (a1, b0) tie; by index (a0, b0) comes first and blocks both
    # others (1 match), by place (a1, b0) would, leaving (a0, b1) (2 matches)
    def view(points):
        return P.ScanView(np.array(points), np.ones(2, bool), np.ones((2, 2), bool), np.array([0, 1]),
                          np.array([2.0, 1.0]), np.zeros(2, bool))

    windows = [[view([[0.5, 0.0], [0.0, 0.0]]), view([[0.25, 0.0], [0.75, 0.0]])]]
    ref, fast = _score_both(monkeypatch, windows, eps=(0.25,), counts=(None,), draws=3, bootstrap=5)
    assert ref.cells[(0.25, None)][0].pairs.tolist() == [[1.0, 2.0, 2.0]]
    _assert_same(ref, fast)

@compiled
@pytest.mark.parametrize("threads", ["1", "2"])
def test_the_matching_thread_changes_no_number(monkeypatch, threads):
    # GRADEDGE_THREADS=1: every window matched in turn; 2: one window matched in a thread
    # while the next one's draws are made (several windows, so the pool is used)
    monkeypatch.setenv("GRADEDGE_THREADS", threads)
    assert (protocol_fast.overlap_pool() is None) == (threads == "1")
    rng = np.random.default_rng(11)
    windows = [[_synthetic_view(rng, 3, 2, 80) for _ in range(3)] for _ in range(5)]
    _assert_same(*_score_both(monkeypatch, windows, eps=(0.2, 1.0), counts=(5, None), draws=12, bootstrap=30))

def test_without_the_extension_the_python_path_runs(monkeypatch):
    windows = _synthetic_windows(2)
    monkeypatch.setattr(P, "KERNEL", "python")
    ref = P.score(_fresh(windows), [1], eps=(0.2,), counts=(5,), draws=5, bootstrap=10)
    monkeypatch.setattr(P, "KERNEL", "c")
    monkeypatch.setattr(protocol_fast, "_protocol", None)
    assert not P.compiled()  # the dispatch under test
    _assert_same(ref, P.score(_fresh(windows), [1], eps=(0.2,), counts=(5,), draws=5, bootstrap=10))


@compiled
def test_compiled_neighbour_lists_are_the_reference_arrays():
    rng = np.random.default_rng(0)
    for dim in (1, 2, 3):
        pts = np.round(rng.normal(0.0, 2.0, (400, dim)) * 20.0) / 20.0  # on a grid: distances exactly eps
        pts[::13] = np.nan
        pts[5, 0] = np.inf
        for eps in (0.05, 0.3, 1.0):
            ref = P._neighbour_lists(pts, eps)  # noqa: SLF001 - the reference
            got = protocol_fast.neighbour_lists(pts, eps)
            assert np.array_equal(got[0], ref[0]) and np.array_equal(got[1], ref[1]), (dim, eps)
    assert protocol_fast.neighbour_lists(np.zeros((0, 2)), 0.2)[0].tolist() == [0]
    # dense clusters (hundreds of samples a cell, long rows), negative coordinates
    pts = np.concatenate([rng.normal(-3.0, 0.3, (1500, 3)), rng.normal(4.0, 0.05, (500, 3))])
    for eps in (0.05, 1.0):
        ref = P._neighbour_lists(pts, eps)  # noqa: SLF001 - the reference
        got = protocol_fast.neighbour_lists(pts, eps)
        assert np.array_equal(got[0], ref[0]) and np.array_equal(got[1], ref[1]), eps  # of every length


def _dense_neighbours(pts, eps):
    """The lists by their definition: every pair whose cells floor(p / eps) differ by at
    most one in every coordinate and whose squared distance is <= eps * eps."""
    cells = np.floor(pts / eps)
    ok = np.all(np.isfinite(pts), axis=1)
    rows = []
    for i in range(len(pts)):
        adjacent = np.all(np.abs(cells - cells[i]) <= 1, axis=1)
        near = ok & ok[i] & adjacent & (np.sum((pts - pts[i]) ** 2, axis=1) <= eps * eps)
        rows.append(np.flatnonzero(near).tolist())
    return rows


@compiled
def test_a_grid_too_large_for_one_key_compares_cells_one_by_one():
    # cells 4e16 apart in each of 3 coordinates: no 62-bit key holds the grid, so the
    # extension takes its other path; both give the lists of the definition
    rng = np.random.default_rng(4)
    pts = np.concatenate([rng.normal(0.0, 0.04, (60, 3)) + c for c in (-1e15, 0.0, 1e15)])
    pts[7] = np.nan
    for eps in (0.05, 0.1):
        starts, members = protocol_fast.neighbour_lists(pts, eps)
        got = [members[starts[i]:starts[i + 1]].tolist() for i in range(len(pts))]
        assert got == _dense_neighbours(pts, eps), eps
        assert sum(map(len, got)) > len(pts) - 1  # some rows hold more than the sample itself


@compiled
def test_compiled_suppression_keeps_what_the_reference_keeps(monkeypatch):
    rng = np.random.default_rng(1)
    for trial in range(30):
        view = _synthetic_view(rng, 1, 2, int(rng.integers(1, 300)))
        n = len(view.candidate)
        order = rng.permutation(n) if trial % 3 else rng.integers(0, n, size=2 * n)  # repeats too
        for eps in (0.1, 0.5):
            for limit in (None, 0, 1, 7, n):
                monkeypatch.setattr(P, "KERNEL", "python")
                ref = P.suppress(view, order, eps, limit)
                monkeypatch.setattr(P, "KERNEL", "c")
                got = P.suppress(view, order, eps, limit)
                assert got.dtype == np.int64 and got.tolist() == ref.tolist(), (trial, eps, limit)


def test_row_means_are_the_mean_of_each_rows_finite_entries_bit_for_bit():
    rng = np.random.default_rng(2)
    for cols in (0, 1, 5, 7, 8, 9, 16, 17, 45, 130, 300):
        m = rng.random((60, cols)) * 10.0 ** rng.integers(-3, 4, (60, 1))
        m = np.where(rng.random((60, cols)) < 0.3, np.nan, np.round(m * 7.0) / 3.0)
        got = protocol_stats.finite_row_means(m)
        want = [protocol_stats.finite_mean(row) for row in m]
        assert _canon(got.tolist()) == _canon(want), cols


def test_batched_bootstrap_is_the_reference_loop():
    S = protocol_stats
    rng = np.random.default_rng(4)
    for trial in range(20):
        w = int(rng.integers(2, 9))
        rates = rng.random(w)
        wu, wr = rng.random(w) * 0.5, rng.random(w) * 0.5
        wu[rng.random(w) < 0.3] = np.nan
        wr[rng.random(w) < 0.2] = np.nan
        if trial % 5 == 0:
            wr[:] = 1.0  # chance 1: no κ
        idx = np.arange(w)
        ref = S._boot_windows(np.random.default_rng(trial), 200, idx, rates, wu, wr)  # noqa: SLF001
        got = S._boot_windows_batched(np.random.default_rng(trial), 200, idx, rates, wu, wr)  # noqa: SLF001
        assert _canon(list(got)) == _canon(ref)
        pr = rng.random(w)
        for chance in (0.3, math.nan, 1.0):
            ref = S._boot_pairs(np.random.default_rng(trial), 50, idx, pr, chance)  # noqa: SLF001
            got = S._boot_pairs_batched(np.random.default_rng(trial), 50, idx, pr, chance)  # noqa: SLF001
            assert _canon(list(got)) == _canon(ref)


def _uniform_both(view, k, eps, draws, seed):
    """One view's uniform draws on each path, and each generator's state after them."""
    g_ref, g_fast = np.random.default_rng(seed), np.random.default_rng(seed)
    ref = P._uniform_draws(view, k, eps, draws, g_ref)  # noqa: SLF001 - the reference
    cand = np.flatnonzero(view.candidate)
    kept, count = protocol_fast.uniform_draws(cand, k, view.blocked_by(eps), len(view.candidate), draws, g_fast)
    return ref, [kept[d, :count[d]] for d in range(draws)], g_ref.bit_generator.state, g_fast.bit_generator.state


@compiled
@pytest.mark.parametrize("width", [None, 1, 4])
def test_uniform_draws_and_their_continuations_are_the_same_on_both_paths(monkeypatch, width):
    # rows of 1 or 4 entries run out nearly always (and at eps 1 m with k near what fits, the
    # default ones too): the continuations' one call and shuffle must agree, and leave
    # both generators in the same state
    if width is not None:
        monkeypatch.setattr(protocol_draws, "batch_width", lambda k: width)
        monkeypatch.setattr(protocol_fast, "batch_width", lambda k: width)
    monkeypatch.setattr(P, "KERNEL", "python")
    rng = np.random.default_rng(21)
    continued = 0
    for trial in range(25):
        view = _synthetic_view(rng, 1, 2, int(rng.choice([1, 2, 7, 60, 200])))
        cand = np.flatnonzero(view.candidate)
        for eps in (0.05, 0.3, 1.0):
            for k in (1, 3, 12, 40):
                if cand.size == 0:
                    continue
                ref, fast, s_ref, s_fast = _uniform_both(view, k, eps, 30, trial)
                assert _canon([s.tolist() for s in ref]) == _canon([s.tolist() for s in fast]), (trial, eps, k)
                assert s_ref == s_fast, (trial, eps, k)
                starts, members = view.blocked_by(eps)
                batch = np.random.default_rng(trial).integers(0, cand.size, size=(30, protocol_fast.batch_width(k)))
                opened = np.empty(30, dtype=np.int64)
                protocol_fast._protocol.uniform(cand, batch, starts, members, len(view.candidate), k,  # noqa: SLF001
                                                np.empty((30, k), np.int64), np.empty(30, np.int64), opened)
                continued += int((opened > 0).sum())
    assert continued > 100  # the continuation path ran, and agreed


@compiled
def test_windows_whose_rows_run_out_score_the_same_on_both_paths(monkeypatch):
    monkeypatch.setattr(protocol_draws, "batch_width", lambda k: 2)
    monkeypatch.setattr(protocol_fast, "batch_width", lambda k: 2)
    for seed in (1, 3):
        _assert_same(*_score_both(monkeypatch, _synthetic_windows(seed), eps=(0.2, 1.0), counts=(3, None), draws=12,
                                  bootstrap=30))


@compiled
def test_the_uniform_entry_points_refuse_draws_that_name_no_candidate():
    view = _synthetic_view(np.random.default_rng(0), 1, 2, 30)
    cand = np.flatnonzero(view.candidate)
    starts, members = (np.asarray(a, dtype=np.int64) for a in view.blocked_by(0.2))
    out = (np.empty((2, 3), np.int64), np.empty(2, np.int64), np.empty(2, np.int64))
    ext = protocol_fast._protocol  # noqa: SLF001 - the entry points' own checks
    with pytest.raises(ValueError, match="positions"):
        ext.uniform(cand, np.full(8, cand.size, np.int64), starts, members, 30, 3, *out)
    with pytest.raises(ValueError, match="ascending"):
        ext.uniform(cand[::-1].copy(), np.zeros(8, np.int64), starts, members, 30, 3, *out)
    batch = np.zeros(2, np.int64)  # rows of one entry: the first candidate twice, so both run out
    ext.uniform(cand, batch, starts, members, 30, 3, *out)
    opened = out[2]
    assert (opened > 0).all()
    bounds = protocol_draws.shuffle_bounds(opened)
    with pytest.raises(ValueError, match="do not fit"):
        ext.uniform_more(cand, batch, starts, members, 30, 3, out[0], out[1], opened, bounds)  # pick i + 1: too far
    with pytest.raises(ValueError, match="do not fit"):
        ext.uniform_more(cand, batch, starts, members, 30, 3, out[0], out[1], opened, np.zeros(1, np.int64))


def test_the_score_keeps_no_neighbour_list_once_done():
    # each ε's lists are dropped once its cells are scored (a dense 3-D sweep's run to
    # millions of members): after the table, no view holds any, on either path
    rng = np.random.default_rng(9)
    windows = [[_synthetic_view(rng, 3, 2, 120) for _ in range(3)] for _ in range(2)]
    P.score(windows, [1], eps=(0.2, 0.5), counts=(5, None), draws=4, bootstrap=10)
    assert all(v._neighbours == {} for win in windows for v in win)  # noqa: SLF001 - the cache under test


@compiled
def test_suppression_among_the_features_alone_keeps_what_the_full_lists_keep():
    # the compiled table selects from the lists of the features' own samples: the same
    # kept samples as suppression on every sample's lists, at every ε and count
    rng = np.random.default_rng(11)
    for trial in range(40):
        view = _synthetic_view(rng, 1, int(rng.integers(1, 4)), int(rng.integers(1, 300)))
        order = P.strength_order(view)  # the order both take
        for eps in (0.05, 0.2, 1.0):
            for limit in (None, 0, 1, 5, 50):
                want = P.suppress(view, order, eps, limit)
                got = P._suppress_among(view, order, eps, limit)  # noqa: SLF001 - the path under test
                assert got.tolist() == want.tolist(), (trial, eps, limit)
