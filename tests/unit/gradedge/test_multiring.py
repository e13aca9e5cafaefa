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
