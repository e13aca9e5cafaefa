"""The table scored window by window (experiments/scoring/protocol_stream.py) is
:func:`protocol.score`'s, float for float, on both paths: on random synthetic windows
(ties, empty and single-sample scans, NaN points, counts that select what ``None`` does
in some windows, in all of them, or in none), on a simulated scene's windows, and as a
run scores them (:class:`ProtocolRun`, which keeps no view)."""

import dataclasses

import numpy as np
import pytest

from gradedge.experiments.scoring import protocol as P
from gradedge.experiments.scoring import protocol_fast, protocol_stream
from gradedge.experiments.scoring.protocol_stream import TableStream
from tests.unit.experiments.test_protocol_paths import _assert_same, _fresh, _synthetic_view, _synthetic_windows


def _streamed(windows, seed, **kw):
    table = TableStream(seed, **kw)
    for views in _fresh(windows):
        table.add(views)
    return table.finish()


def _both(monkeypatch, windows, kernel, **kw):
    monkeypatch.setattr(P, "KERNEL", kernel)
    return P.score(_fresh(windows), [7], **kw), _streamed(windows, [7], **kw)


KERNELS = ["python", pytest.param("c", marks=pytest.mark.skipif(not protocol_fast.built(), reason="not built"))]


#: Views held until a count is decided: none (every cell scored as its window comes, the
#: undecided ones too) or all of them (none scored that the table does not keep).
HOLDS = [0, protocol_stream.HOLD_BYTES]


@pytest.mark.parametrize("hold", HOLDS)
@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("seed", range(4))
def test_random_windows_streamed_are_the_table_scored_at_once(monkeypatch, kernel, seed, hold):
    monkeypatch.setattr(protocol_stream, "HOLD_BYTES", hold)
    windows = _synthetic_windows(seed, dim=2 if seed % 3 else 3)
    ref, streamed = _both(monkeypatch, windows, kernel, eps=(0.05, 0.2, 1.0), counts=(0, 3, 20, None), draws=12,
                          bootstrap=30)
    _assert_same(ref, streamed)
    assert [r["eps_m"] for r in ref.rows] == [r["eps_m"] for r in streamed.rows] and ref.poses == streamed.poses


@pytest.mark.parametrize("hold", HOLDS)
@pytest.mark.parametrize("kernel", KERNELS)
def test_a_count_that_selects_all_in_some_windows_only_keeps_its_own_cells(monkeypatch, kernel, hold):
    # window 0's views have at most 3 features, window 1's up to 40: count 5 selects what
    # None does in window 0 only (its own cells everywhere: window 0's held, then scored
    # when window 1 decides), count 50 in both (None's cells)
    monkeypatch.setattr(protocol_stream, "HOLD_BYTES", hold)
    rng = np.random.default_rng(11)
    sparse = [dataclasses.replace(v, feature_index=v.feature_index[:3], strength=v.strength[:3], free=v.free[:3],
                                  feature_points=None) for v in (_synthetic_view(rng, 3, 2, 80) for _ in range(3))]
    dense = [_synthetic_view(rng, 3, 2, 200) for _ in range(3)]
    windows = [sparse, dense]
    ref, streamed = _both(monkeypatch, windows, kernel, eps=(0.2,), counts=(5, 50, None), draws=10, bootstrap=20)
    _assert_same(ref, streamed)
    assert streamed.cells[(0.2, 50)] == streamed.cells[(0.2, None)]  # 50 selects all everywhere: None's cells
    assert streamed.cells[(0.2, 5)] != streamed.cells[(0.2, None)]
    assert not np.array_equal(streamed.cells[(0.2, 5)][0].uniform, streamed.cells[(0.2, None)][0].uniform)


def test_held_windows_are_let_go_past_the_budget_and_scored_when_decided(monkeypatch):
    rng = np.random.default_rng(5)
    sparse = [[dataclasses.replace(v, feature_index=v.feature_index[:2], strength=v.strength[:2], free=v.free[:2] & False,
                                   feature_points=None) for v in (_synthetic_view(rng, 2, 2, 50) for _ in range(2))]
              for _ in range(3)]
    one = protocol_stream._nbytes(sparse[0])
    monkeypatch.setattr(protocol_stream, "HOLD_BYTES", 2 * one)  # two windows held at most
    table = TableStream([3], eps=(0.3,), counts=(4, None), draws=5, bootstrap=10)
    for views in _fresh(sparse[:2]):
        table.add(views)
    assert list(table._held) == [0, 1] and table._held_bytes == 2 * one  # count 4 undecided: both held
    table.add(_fresh(sparse[2:])[0])
    assert list(table._held) == [1, 2]  # the oldest scored (its cell at 4 made, maybe for nothing)
    assert (0.3, 4, 0) in table._queue.done or (0.3, 4, 0) in [t for t, _, _ in table._queue._running]
    dense = [_synthetic_view(rng, 2, 2, 200) for _ in range(2)]
    assert any(len(v.own) > 4 for v in dense)
    table.add(_fresh([dense])[0])  # count 4 selects other than None here: the held windows' cells are made
    assert not table._held and table._held_bytes == 0
    got = table.finish()
    monkeypatch.setattr(protocol_stream, "HOLD_BYTES", 0)
    _assert_same(P.score(_fresh(sparse + [dense]), [3], eps=(0.3,), counts=(4, None), draws=5, bootstrap=10), got)


def test_a_stream_without_windows_is_refused_and_its_thread_ends():
    table = TableStream([0])
    with pytest.raises(ValueError, match="no windows"):
        table.finish()
    table.close()  # idempotent
    assert table._pool is None


def test_a_run_keeps_no_view_and_scores_the_table_of_its_views(monkeypatch):
    import gradedge.scenes as scenes
    from gradedge.experiments.config import DetectorConfig
    from gradedge.experiments.pipeline import run as pipeline_run
    from gradedge.experiments.sources.frames import SceneSource

    import gc
    import weakref

    source = SceneSource(scenes.load("small"), repeats=3)
    settings = pipeline_run.ProtocolSettings(eps_m=(0.1, 0.5), counts=(5, 20, None), draws=15, bootstrap=50)
    made = []  # a weak reference to every view the run makes
    real = pipeline_run.window_views

    def spy(*args, **kw):
        ffs, views = real(*args, **kw)
        made.extend(weakref.ref(v) for v in views)
        return ffs, views

    monkeypatch.setattr(pipeline_run, "window_views", spy)
    monkeypatch.setattr(protocol_stream, "HOLD_BYTES", 0)  # nothing held for undecided counts
    pr = pipeline_run.ProtocolRun(source, DetectorConfig("gradient"), settings)
    views = []
    for window in source.windows():
        pr.add(window)
        views.append(real(window, DetectorConfig("gradient"), 0)[1])
    gc.collect()
    assert len(made) == 6 and all(ref() is None for ref in made)  # no view of the run outlives its window
    result = pr.finish()
    ref = P.score(views, [0, pipeline_run.PROTOCOL_STREAM], settings.eps_m, settings.counts, settings.draws,
                  settings.bootstrap)
    _assert_same(ref, result.score)
    # a 2-D scene's frames stay (its truth is scored at the end); the features are the views'
    assert all(ff.frame is not None for w in result.features for ff in w)
    assert [[ff.index.tolist() for ff in w] for w in result.features] == [[v.feature_index.tolist() for v in w]
                                                                          for w in views]


@pytest.mark.skipif(not protocol_fast.built(), reason="not built")
def test_a_windows_cells_draw_view_by_view_holding_one_views_lists(monkeypatch):
    """``prepare_cells``: every cell of a window at one ε drawn from one view's neighbour
    lists at a time (a dense sweep's lists at 1 m are a GB a view), with the numbers of
    one cell prepared alone."""
    monkeypatch.setattr(P, "KERNEL", "c")
    views = _fresh(_synthetic_windows(4))[0]
    while len(views) < 3:
        views = _fresh(_synthetic_windows(len(views) + 20))[0]
    held = []
    real = P.ScanView.blocked_by

    def spy(self, eps):
        held.append(sum(bool(v._neighbours) for v in views if v is not self))
        return real(self, eps)

    monkeypatch.setattr(P.ScanView, "blocked_by", spy)
    sels = [[P.select(v, 0.2, c) for v in views] for c in (2, None)]
    for v in views:
        v.forget_neighbours(0.2)
    held.clear()
    placed = [[v.place(s) for v, s in zip(views, sel)] for sel in sels]
    rngs = [np.random.default_rng([1, k]) for k in range(2)]
    together = protocol_fast.prepare_cells(views, sels, placed, 0.2, 7, rngs)
    assert held and max(held) == 0  # no other view's lists held while one's are drawn from
    assert not any(v._neighbours for v in views)
    for cell, sel, where, k in zip(together, sels, placed, range(2)):
        alone = protocol_fast.prepare_cell(views, sel, where, 0.2, 7, np.random.default_rng([1, k]))
        cell.run(), alone.run()
        a, b = cell.result(), alone.result()
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[2], b[2], equal_nan=True)
        assert np.array_equal(a[3], b[3], equal_nan=True)


def test_a_run_that_fails_midway_ends_its_matching_thread(monkeypatch):
    import threading

    from gradedge.experiments.pipeline.experiment import run_experiment
    from gradedge.experiments.run_config import load_run_config
    from gradedge.experiments.sources import frames

    real = frames.SceneSource.windows

    def one_then_fail(self):
        it = real(self)
        yield next(it)
        raise RuntimeError("the scene broke")

    monkeypatch.setattr(frames.SceneSource, "windows", one_then_fail)
    before = {t.ident for t in threading.enumerate()}
    with pytest.raises(RuntimeError, match="the scene broke") as failed:
        run_experiment(load_run_config(None, ["experiment.scene=small", "experiment.chance_draws=5"]))
    # the traceback (kept, as a caller that logs it keeps it) holds the run: its thread ends only if it was shut down
    left = [t for t in threading.enumerate() if t.ident not in before and t.name.startswith("gradedge-protocol")]
    for t in left:
        t.join(timeout=5)
    assert not [t for t in left if t.is_alive()] and failed.traceback
