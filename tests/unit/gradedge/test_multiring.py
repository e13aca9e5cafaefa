"""Per-ring detection (gradedge.multiring): each ring's stream gives exactly the events
of the 2-D detector run on that ring alone, whatever the blocks, serial or parallel."""

from __future__ import annotations

import numpy as np
import pytest

import gradedge as ge
from gradedge.multiring import ParallelRingStreams, RingStreams


def _key(events):
    return sorted((repr(e) for e in events))


def _alone(sweep, name):
    return [_key(ge.detect_scan(s, detector=name).events) for s in sweep.rings]


def _stream(streams, sweep, cuts):
    r = np.array([s.ranges for s in sweep.rings])
    v = np.array([s.variances for s in sweep.rings])
    got = [[] for _ in sweep.rings]
    for a, b in zip(cuts[:-1], cuts[1:]):
        for k, ev in enumerate(streams.feed(r[:, a:b], v[:, a:b])):
            got[k].extend(ev)
    for k, ev in enumerate(streams.end_sweep()):
        got[k].extend(ev)
    return [_key(g) for g in got]


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(ge.DETECTORS))
def test_ring_streams_equal_each_ring_alone(outdoor_sweeps, name):
    _, sweeps = outdoor_sweeps
    sweep = sweeps[0]
    n = len(sweep.rings[0])
    rng = np.random.default_rng(4)
    cuts = [0] + sorted(rng.choice(np.arange(1, n), 12, replace=False).tolist()) + [n]
    kw = dict(range_min=sweep.rings[0].range_min, range_max=sweep.rings[0].range_max)
    streams = RingStreams(name, [s.angle_increment for s in sweep.rings], **kw)
    want = _alone(sweep, name)
    assert _stream(streams, sweep, cuts) == want
    assert _stream(streams, sweeps[1], [0, n]) == _alone(sweeps[1], name)  # the next sweep starts afresh
    if name != "null":
        assert sum(len(w) for w in want) > 20


@pytest.mark.parametrize("mode", ["process", "thread"])
@pytest.mark.parametrize("name", ["gradient", "curvature"])
def test_parallel_ring_streams_equal_serial(outdoor_sweeps, mode, name):
    _, sweeps = outdoor_sweeps
    sweep = sweeps[2]
    n = len(sweep.rings[0])
    kw = dict(range_min=sweep.rings[0].range_min, range_max=sweep.rings[0].range_max)
    with ParallelRingStreams(name, [s.angle_increment for s in sweep.rings], workers=2, mode=mode, **kw) as par:
        assert _stream(par, sweep, [0, 100, 450, n]) == _alone(sweep, name)


@pytest.mark.parametrize("mode", [None, "process", "thread"])
def test_random_control_draws_per_ring(outdoor_sweeps, mode):
    """A seed is extended by the ring's index: the rings do not fire at the same samples,
    and each ring's events are the random detector's on that ring alone with that seed."""
    _, sweeps = outdoor_sweeps
    sweep = sweeps[0]
    n = len(sweep.rings[0])
    incs = [s.angle_increment for s in sweep.rings]
    if mode is None:
        got = _stream(RingStreams("random", incs, seed=[7, 3]), sweep, [0, 300, n])
    else:
        with ParallelRingStreams("random", incs, workers=2, mode=mode, seed=[7, 3]) as par:
            got = _stream(par, sweep, [0, 300, n])
    want = [_key(ge.detect_scan(s, detector="random", seed=[7, 3, k]).events) for k, s in enumerate(sweep.rings)]
    assert got == want
    idx = [{e.index for e in ge.detect_scan(s, detector="random", seed=[7, 3, k]).events if e.kind == "random"}
           for k, s in enumerate(sweep.rings[8:10], start=8)]
    assert idx[0] and idx[0] != idx[1]


def test_bad_ring_stream_input():
    with pytest.raises(ge.GradedgeError, match=r"ranges must be a \(rings, k\) block with 2 rows"):
        RingStreams("gradient", [0.01, 0.01]).feed(np.zeros(5), np.ones(5))
    with pytest.raises(ValueError, match="unknown detector 'nope'"):
        RingStreams("nope", [0.01])
    with pytest.raises(ValueError, match="unknown detector 'nope'"):
        ParallelRingStreams("nope", [0.01, 0.01], workers=2)
    with pytest.raises(ge.GradedgeError, match="workers must be an integer from 1 to the number of rings"):
        ParallelRingStreams("gradient", [0.01, 0.01], workers=3)
    with pytest.raises(ge.GradedgeError, match="mode must be one of process, thread"):
        ParallelRingStreams("gradient", [0.01], workers=1, mode="gpu")


class _RaisesAtSample5(ge.Detector):
    """A plugin whose step fails: the error must reach the caller as itself."""

    name = "raises_at_5"
    kinds = ("jump",)

    def reset_track(self):
        pass

    def step(self, k, r, variance):
        if k == 5:
            raise ValueError("boom at sample 5")
        return None


@pytest.mark.parametrize("mode", ["process", "thread"])
def test_a_failing_ring_stream_raises_in_the_caller(mode, monkeypatch):
    # A plugin's step raising inside a worker: a PluginError (a GradedgeError, one line
    # in the CLI) in the caller, from a thread or a process alike, not a TypeError or a
    # bare RuntimeError; the pool still closes.
    monkeypatch.setitem(ge.DETECTORS, "raises_at_5", _RaisesAtSample5)
    r = np.full((4, 20), 5.0)
    v = np.full((4, 20), 1e-4)
    with ParallelRingStreams("raises_at_5", [0.01] * 4, workers=2, mode=mode) as par:
        with pytest.raises(ge.GradedgeError, match="boom at sample 5"):
            par.feed(r, v)


# -- the compiled block call (_kernel.feed_block) ---------------------------------------

from gradedge.stream import KERNEL  # noqa: E402

#: The kinds the compiled kernel runs: each goes through the block call.
COMPILED = ("gradient", "planar", "unscented")
needs_c = pytest.mark.skipif(KERNEL != "c", reason="the compiled kernel is not built or GRADEDGE_KERNEL=python")


def _order(events):
    return [repr(e) for e in events]  # repr: a NaN range is equal to itself, the order counts


def _hard_block(rings=6, n=400, seed=1):
    """(ranges, variances, range_min, range_max): planes with breaks, and every kind of
    sample the stream must reject (NaN, ±inf, 0, negative, out of [range_min, range_max],
    variances NaN, inf, 0, negative), at places that differ between the rings."""
    rng = np.random.default_rng(seed)
    i = np.arange(n)
    r = np.empty((rings, n))
    for k in range(rings):
        # segments of a slowly bending range, with jumps between them
        cuts = np.sort(rng.choice(np.arange(20, n - 20), 5, replace=False))
        base = 4.0 + k + np.cumsum(np.isin(i, cuts) * rng.choice([-1.5, 1.5], n))
        r[k] = base + 0.004 * i + rng.normal(0.0, 0.01, n)
    v = np.full((rings, n), 1e-4)
    bad_r = [np.nan, np.inf, -np.inf, 0.0, -1.0, 0.05, 90.0]  # 0.05 < range_min, 90 > range_max
    bad_v = [np.nan, np.inf, 0.0, -1e-4]
    for k in range(rings):
        at = rng.choice(n, 40, replace=False)
        r[k, at[:28]] = rng.choice(bad_r, 28)
        v[k, at[28:]] = rng.choice(bad_v, 12)
        r[k, 100 + k: 110 + k] = np.nan  # a longer gap, then a resume
    return r, v, 0.1, 80.0


def _feed_in_blocks(streams, r, v, cuts):
    got = [[] for _ in range(r.shape[0])]
    for a, b in zip(cuts[:-1], cuts[1:]):
        for k, ev in enumerate(streams.feed(r[:, a:b], v[:, a:b])):
            got[k].extend(ev)
    return got


@needs_c
@pytest.mark.parametrize("name", COMPILED)
def test_block_call_equals_each_ring_alone_whatever_the_blocks(name):
    r, v, lo, hi = _hard_block()
    rings, n = r.shape
    incs = [0.004 + 0.001 * k for k in range(rings)]
    want = [_order(ge.detect(r[k], v[k], incs[k], detector=name, range_min=lo, range_max=hi).events)
            for k in range(rings)]
    assert sum(len(w) for w in want) > 100 and any(e.startswith("Event(index=") for w in want for e in w)
    kinds = {e.kind for k in range(rings) for e in ge.detect(r[k], v[k], incs[k], detector=name,
                                                             range_min=lo, range_max=hi).events}
    assert kinds == {"gradient", "gap", "resume"}
    rng = np.random.default_rng(2)
    for cuts in ([0, n], list(range(0, n, 1)) + [n], list(range(0, n, 7)) + [n], list(range(0, n, 128)) + [n],
                 [0] + sorted(rng.choice(np.arange(1, n), 30, replace=False).tolist()) + [n]):
        streams = RingStreams(name, incs, range_min=lo, range_max=hi)
        assert streams.blockwise
        got = _feed_in_blocks(streams, r, v, cuts)
        assert [_order(g) for g in got] == want
        assert streams.end_sweep() == [[] for _ in range(rings)]
        # the next sweep starts afresh: sample 0 again, the same events
        again = _feed_in_blocks(streams, r, v, [0, n // 3, n])
        assert [_order(g) for g in again] == want


@needs_c
@pytest.mark.parametrize("name", COMPILED)
def test_block_call_equals_ring_by_ring_on_the_same_states(name):
    # Today's path (each ring's own feed) and the block call, interleaved on one set of
    # states: the same events and the same states after every block.
    r, v, lo, hi = _hard_block(rings=5, n=300, seed=3)
    incs = [0.006] * 5
    block = RingStreams(name, incs, range_min=lo, range_max=hi)
    ring = RingStreams(name, incs, range_min=lo, range_max=hi, blockwise=False)
    assert block.blockwise and not ring.blockwise
    for a, b in ((0, 50), (50, 51), (51, 51), (51, 200), (200, 290)):
        want = ring.feed(r[:, a:b], v[:, a:b])
        got = block.feed(r[:, a:b], v[:, a:b])
        assert [_order(g) for g in got] == [_order(w) for w in want]
        assert [d.samples_seen for d in block.detectors] == [b] * 5
    # the same states: sample by sample from here, each detector's own update agrees
    for j in range(290, 300):
        for x, y, z, var in zip(block.detectors, ring.detectors, r[:, j], v[:, j]):
            assert repr(x.update(z, var)) == repr(y.update(z, var))


@needs_c
def test_block_call_takes_any_layout_and_dtype():
    # a column slice of a sweep, a Fortran-ordered block, reversed columns, float32 and
    # integer samples: the events of each ring's own feed on the same values
    r, v, lo, hi = _hard_block(rings=4, n=200, seed=5)
    incs = [0.005] * 4
    layouts = {"column slice": (np.hstack([r, r])[:, 200:], np.hstack([v, v])[:, 200:]),
               "fortran": (np.asfortranarray(r), np.asfortranarray(v)),
               "reversed": (r[:, ::-1], v[:, ::-1]),
               "every other": (np.repeat(r, 2, axis=1)[:, ::2], np.repeat(v, 2, axis=1)[:, ::2]),
               "mixed": (np.asfortranarray(r), np.repeat(v, 3, axis=1)[:, ::3]),
               "mixed too": (r[::-1][::-1], np.asfortranarray(v)),
               "float32": (r.astype(np.float32), v.astype(np.float32)),
               "int": (np.nan_to_num(r * 10, posinf=900, neginf=-9).astype(int), np.ones((4, 200), int))}
    for label, (rr, vv) in layouts.items():
        want = [_order(ge.make_detector("gradient", g, range_min=lo, range_max=hi).feed(
            np.asarray(rr[k], dtype=np.float64), np.asarray(vv[k], dtype=np.float64))) for k, g in enumerate(incs)]
        streams = RingStreams("gradient", incs, range_min=lo, range_max=hi)
        assert [_order(g) for g in streams.feed(rr, vv)] == want, label


@pytest.mark.parametrize("name", COMPILED)
def test_python_reference_and_overriding_subclasses_go_ring_by_ring(name, monkeypatch):
    r, v, lo, hi = _hard_block(rings=3, n=250, seed=7)
    incs = [0.005] * 3
    ref = RingStreams(name, incs, range_min=lo, range_max=hi, kernel="python")
    assert not ref.blockwise and all(d.kernel == "python" for d in ref.detectors)
    want = [_order(ge.detect(r[k], v[k], g, detector=name, range_min=lo, range_max=hi).events)
            for k, g in enumerate(incs)]
    assert [_order(g) for g in _feed_in_blocks(ref, r, v, [0, 100, 250])] == want

    base = ge.DETECTORS[name]

    class Louder(base):  # a subclass that changes the stream: the kernel cannot stand in for it
        def _track(self, k, z, var):
            event, trace = super()._track(k, z, var)
            return event, trace

    monkeypatch.setitem(ge.DETECTORS, "louder", Louder)
    sub = RingStreams("louder", incs, range_min=lo, range_max=hi)
    assert not sub.blockwise
    assert [_order(g) for g in _feed_in_blocks(sub, r, v, [0, 100, 250])] == want


def test_other_detectors_go_ring_by_ring():
    for name in sorted(set(ge.DETECTORS) - set(COMPILED)):
        assert not RingStreams(name, [0.01, 0.01]).blockwise, name


@needs_c
@pytest.mark.parametrize("mode", ["thread", "process"])
@pytest.mark.parametrize("name", COMPILED)
def test_threads_and_processes_equal_serial_on_hard_samples(name, mode):
    r, v, lo, hi = _hard_block(rings=7, n=300, seed=9)
    incs = [0.004 + 0.0005 * k for k in range(7)]
    serial = RingStreams(name, incs, range_min=lo, range_max=hi)
    cuts = [0, 1, 64, 65, 192, 300]
    want = _feed_in_blocks(serial, r, v, cuts) + [serial.end_sweep()] + _feed_in_blocks(serial, r, v, [0, 300])
    for workers in (2, 3, 7):
        with ParallelRingStreams(name, incs, workers=workers, mode=mode, range_min=lo, range_max=hi) as par:
            got = _feed_in_blocks(par, r, v, cuts) + [par.end_sweep()] + _feed_in_blocks(par, r, v, [0, 300])
        assert [_order(g) for g in got] == [_order(w) for w in want], workers


def test_thread_pool_after_close_runs_in_the_caller():
    r, v, lo, hi = _hard_block(rings=4, n=120, seed=11)
    want = RingStreams("gradient", [0.005] * 4, range_min=lo, range_max=hi).feed(r, v)
    par = ParallelRingStreams("gradient", [0.005] * 4, workers=2, mode="thread", range_min=lo, range_max=hi)
    threads = [w.thread for w in par._threads]
    assert len(threads) == 1 and threads[0].is_alive()
    par.close()
    assert not threads[0].is_alive()
    assert [_order(g) for g in par.feed(r, v)] == [_order(w) for w in want]
    par.close()  # idempotent


@needs_c
def test_feed_block_refuses_bad_calls_and_leaves_the_states_alone():
    from gradedge.stream import feed_block

    d = [ge.make_detector("gradient", 0.005) for _ in range(2)]
    k = tuple(x.compiled_state for x in d)
    r, v = np.full((2, 10), 5.0), np.full((2, 10), 1e-4)
    with pytest.raises(TypeError, match="sequence of Kernel"):
        feed_block((k[0], "nope"), r, v)
    with pytest.raises(TypeError, match="sequence of Kernel"):
        feed_block(5, r, v)
    with pytest.raises(ValueError, match="2-D array of format 'd' with 2 rows"):
        feed_block(k, r[0], v[0])
    with pytest.raises(ValueError, match="2-D array of format 'd' with 2 rows"):
        feed_block(k, r.astype(np.float32), v)
    with pytest.raises(ValueError, match="with 2 rows"):
        feed_block(k, r[:1], v[:1])
    with pytest.raises(ValueError, match="same shape"):
        feed_block(k, r, v[:, :5])
    # a state listed twice would be stepped twice at once: refused, not run
    with pytest.raises(RuntimeError, match="in a running block"):
        feed_block((k[0], k[0]), r, v)
    assert [x.samples_seen for x in d] == [0, 0]
    fresh = [ge.make_detector("gradient", 0.005) for _ in range(2)]
    assert feed_block(k, r, v) == [f.feed(r[j], v[j]) for j, f in enumerate(fresh)]  # usable again, as new
    assert [x.samples_seen for x in d] == [10, 10]
    assert feed_block((), np.empty((0, 3)), np.empty((0, 3))) == []
    assert feed_block(k, r[:, :0], v[:, :0]) == [[], []]


@needs_c
def test_feed_block_releases_the_gil():
    # While one thread is inside a long block call, this thread keeps running Python:
    # with the GIL held it would stall for the whole call.
    import threading
    import time

    from gradedge.stream import feed_block

    n = 4_000_000
    r = 5.0 + 1e-3 * np.sin(np.arange(n) / 50.0)
    v = np.full(n, 1e-4)
    k = (ge.make_detector("gradient", 0.005).compiled_state,)
    took = []

    def job():
        t0 = time.perf_counter()
        feed_block(k, r[None, :], v[None, :])
        took.append(time.perf_counter() - t0)

    t = threading.Thread(target=job)
    last = time.perf_counter()
    gap = 0.0
    t.start()
    while t.is_alive():
        now = time.perf_counter()
        gap, last = max(gap, now - last), now
    t.join()
    assert took and took[0] > 0.02
    assert gap < took[0] / 2, (gap, took)


@needs_c
def test_a_block_shared_among_threads_gives_feed_blocks_events():
    import threading

    from gradedge._kernel import BLOCK_SHARED
    from gradedge.stream import KernelBlock as Block, feed_block

    r, v, lo, hi = _hard_block(rings=9, n=500, seed=13)

    def states():
        return tuple(ge.make_detector("gradient", 0.004 + 0.0003 * k, range_min=lo, range_max=hi).compiled_state
                     for k in range(9))

    want = feed_block(states(), r, v)
    # another thread does all the work (share), the caller only collects it (run)
    ks = states()
    block = Block(ks, r, v)
    t = threading.Thread(target=block.share)
    t.start()
    t.join()
    # the helper ran every ring (where built without atomics, run() does it all)
    assert [k.samples_seen for k in ks] == [500 if BLOCK_SHARED else 0] * 9
    assert [_order(e) for e in block.run()] == [_order(e) for e in want]
    assert block.share() is None and [k.samples_seen for k in ks] == [500] * 9  # nothing left to take
    with pytest.raises(RuntimeError, match="has run already"):
        block.run()
    # four threads at once, over blocks of a few columns: every ring's events in order
    ks = states()
    got = [[] for _ in range(9)]
    for a in range(0, 500, 25):
        block = Block(ks, r[:, a:a + 25], v[:, a:a + 25])
        helpers = [threading.Thread(target=block.share) for _ in range(3)]
        for h in helpers:
            h.start()
        for k, ev in enumerate(block.run()):
            got[k].extend(ev)
        for h in helpers:
            h.join()
    assert [_order(g) for g in got] == [_order(e) for e in want]


@needs_c
def test_the_states_of_an_open_block_are_refused_to_everything_else():
    from gradedge.stream import KernelBlock as Block, feed_block

    d = [ge.make_detector("gradient", 0.005) for _ in range(2)]
    ks = tuple(x.compiled_state for x in d)
    r, v = np.full((2, 10), 5.0), np.full((2, 10), 1e-4)
    block = Block(ks, r, v)
    for call in (lambda: ks[0].update(5.0, 1e-4), lambda: ks[0].feed(r[0], v[0]), lambda: ks[1].reset(),
                 lambda: d[1].feed(r[1], v[1]), lambda: feed_block(ks[1:], r[1:], v[1:]),
                 lambda: Block(ks[:1], r[:1], v[:1]), lambda: ks[0].__init__("planar", 1.0, 1.0, 9.0, 3.0, 0.0, 99.0),
                 lambda: ks[0].run(*(np.empty(10) for _ in range(9)), np.empty(10, np.int8))):
        with pytest.raises(RuntimeError, match="in a running block"):
            call()
    assert [k.samples_seen for k in ks] == [0, 0]
    block.run()
    assert [k.samples_seen for k in ks] == [10, 10]
    ks[0].update(5.0, 1e-4)  # idle again
    block = Block(ks, r, v)
    del block  # never run: the states are given back, unchanged
    assert [k.samples_seen for k in ks] == [11, 10]
    ks[1].reset()


def test_without_the_extension_every_path_goes_ring_by_ring():
    # An install without a C compiler: no gradedge._kernel at all; the same events,
    # ring by ring, serial and in threads.
    import subprocess
    import sys
    import textwrap

    code = textwrap.dedent("""
        import importlib.abc, sys
        class NoKernel(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path=None, target=None):
                if name == "gradedge._kernel":
                    raise ImportError("no C compiler at install (test)")
        sys.meta_path.insert(0, NoKernel())
        import numpy as np
        import gradedge as ge
        from gradedge.stream import feed_block, KernelBlock
        assert ge.KERNEL == "python" and feed_block is None and KernelBlock is None
        rng = np.random.default_rng(0)
        r = 5.0 + np.cumsum(rng.normal(0, 0.01, (4, 300)), axis=1)
        r[:, 50:60] = np.nan
        v = np.full((4, 300), 1e-4)
        want = [ge.detect(r[k], v[k], 0.005).events for k in range(4)]
        st = ge.RingStreams("gradient", [0.005] * 4)
        assert not st.blockwise
        got = [a + b for a, b in zip(st.feed(r[:, :100], v[:, :100]), st.feed(r[:, 100:], v[:, 100:]))]
        with ge.ParallelRingStreams("gradient", [0.005] * 4, workers=2, mode="thread") as par:
            assert par._shared is None
            thr = par.feed(r, v)
        assert repr(got) == repr(want) == repr(thr) and sum(map(len, want)) > 4
        print("ok")
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr


@pytest.mark.parametrize("shared_bytes", [0, 16 * 7 * 50])
def test_process_blocks_by_pipe_or_shared_memory_alike(shared_bytes, monkeypatch):
    # Blocks up to the shared memory's width go through it, wider ones (all, with none)
    # by pipe: the same events either way, mixed within one stream.
    import gradedge.multiring as multiring

    monkeypatch.setattr(multiring, "SHARED_BLOCK_BYTES", shared_bytes)
    r, v, lo, hi = _hard_block(rings=7, n=300, seed=15)
    incs = [0.005] * 7
    serial = RingStreams("gradient", incs, range_min=lo, range_max=hi)
    cuts = [0, 50, 51, 151, 200, 300]  # widths 50 (shared, when there is room), 1, 100 (pipe), 49, 100
    want = _feed_in_blocks(serial, r, v, cuts)
    with ParallelRingStreams("gradient", incs, workers=2, mode="process", range_min=lo, range_max=hi) as par:
        assert par._shm_cols == (50 if shared_bytes else 0)
        got = _feed_in_blocks(par, r, v, cuts)
    assert [_order(g) for g in got] == [_order(w) for w in want]
    assert par._shm is None  # unmapped at close


def test_feed_ring_refuses_a_ring_the_streams_do_not_have():
    # -1 fed the last ring and 9 was a bare IndexError
    rs = ge.RingStreams("gradient", [0.005] * 4)
    r, v = np.full(50, 5.0), np.full(50, 1e-4)
    for bad in (-1, 4, 9, 1.0, True):
        with pytest.raises(ValueError, match=r"ring must be an integer from 0 to 3 \(the streams have 4 rings\)"):
            rs.feed_ring(bad, r, v)
    rs.feed_ring(np.int64(3), r, v)  # a numpy integer is a ring too: ring 3, and only it, has been fed
    assert [d.samples_seen for d in rs.detectors] == [0, 0, 0, 50]
