"""The fast split-and-merge (gradedge.baselines) against the version it replaced
(tests/baselines_reference.py): the same lines, bit for bit, and the same events, on
many random scans (rooms, corridors, far sparse walls, noise, invalid samples)."""

import math
import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import gradedge.baselines.split_merge as gb
from gradedge.baselines import SplitMergeDetector, split_and_merge
from tests.baselines_reference import reference_split_and_merge
from tests.helpers import ray_polygon


def _bits(a):
    a = np.asarray(a)
    return a.dtype.str, a.shape, a.tobytes()


def assert_same_lines(a, b):
    assert len(a) == len(b)
    for p, q in zip(a, b):
        assert _bits(p.indices) == _bits(q.indices)
        assert struct.pack("<dd", p.radius, p.angle) == struct.pack("<dd", q.radius, q.angle)
        for name in ("covariance", "start", "end"):
            assert _bits(getattr(p, name)) == _bits(getattr(q, name)), name


def event_key(e):
    return (e.index, e.kind, None if e.D is None else struct.pack("<d", e.D), e.last_index, e.next_index)


def compare(r, v, gamma, **params):
    """Lines of both versions, and the events of the detector on each; returns the lines."""
    valid = np.isfinite(r) & (r >= 0.0) & np.isfinite(v) & (v > 0.0)
    with np.errstate(all="ignore"):
        fast = split_and_merge(r, v, gamma, valid, **params)
        ref = reference_split_and_merge(r, v, gamma, valid, **params)
    assert_same_lines(fast, ref)
    gate = params.pop("merge_chi2", 3.0)
    res_fast = SplitMergeDetector(gamma, gate=gate, **params).run(r, v)
    original = gb.split_and_merge
    try:
        gb.split_and_merge = reference_split_and_merge
        res_ref = SplitMergeDetector(gamma, gate=gate, **params).run(r, v)
    finally:
        gb.split_and_merge = original
    assert [event_key(e) for e in res_fast.events] == [event_key(e) for e in res_ref.events]
    assert np.array_equal(res_fast.D.view(np.int64), res_ref.D.view(np.int64))
    return fast


def random_polygon(rng, k):
    angles = np.sort(rng.uniform(0, 2 * np.pi, k))
    radii = rng.uniform(3.0, 25.0, k)
    return np.column_stack([radii * np.cos(angles), radii * np.sin(angles)])


def scan(rng, kind, n):
    gamma = 2 * np.pi / n
    bearings = np.arange(n) * gamma
    if kind == "room":
        r = ray_polygon(random_polygon(rng, int(rng.integers(3, 9))), rng.uniform(-1, 1, 2), bearings)
    elif kind == "corridor":
        half, length = rng.uniform(0.8, 3.0), rng.uniform(30.0, 200.0)
        verts = np.array([[-length, -half], [length, -half], [length, half], [-length, half]])
        r = ray_polygon(verts, np.array([rng.uniform(-10, 10), rng.uniform(-0.5, 0.5) * half]), bearings)
    else:  # far walls, sparse points (gaps over max_line_gap everywhere)
        gamma = np.radians(rng.uniform(0.25, 1.0))
        bearings = np.arange(n) * gamma
        r = ray_polygon(random_polygon(rng, 4) * rng.uniform(4.0, 10.0), np.zeros(2), bearings)
    sigma = rng.choice([0.0, 0.002, 0.01, 0.03, 0.08])
    r = r + rng.normal(0.0, sigma, n)
    bad = rng.random(n) < rng.choice([0.0, 0.01, 0.1])
    r[bad] = rng.choice([np.nan, np.inf, -1.0, 0.0], bad.sum())
    if rng.random() < 0.3:  # a block of invalid samples
        i = int(rng.integers(0, n))
        r[i:i + int(rng.integers(1, 50))] = np.nan
    return r, np.full(n, max(sigma, 1e-3) ** 2), gamma


@pytest.mark.parametrize("kind", ["room", "corridor", "far"])
@pytest.mark.parametrize("seed", range(12))
def test_random_scans_give_identical_lines_and_events(kind, seed):
    rng = np.random.default_rng(1000 * seed + len(kind))
    n = int(rng.choice([300, 1440, 4000]))
    r, v, gamma = scan(rng, kind, n)
    params = {}
    if seed % 3 == 1:
        params = {"min_split_dist": 0.02, "max_line_gap": 0.2, "min_line_points": 4}
    elif seed % 3 == 2:
        params = {"covariance": "package", "merge_chi2": 50.0, "outlier_dist": 0.0}
    compare(r, v, gamma, **params)


def test_a_grazing_corridor_exercises_the_bound():
    """A corridor at fine resolution: long walls whose far ends are peeled one sparse
    point at a time (the case the distance bound skips)."""
    rng = np.random.default_rng(7)
    n = 16000
    bearings = np.arange(n) * (2 * np.pi / n)
    verts = np.array([[-60.0, -1.5], [60.0, -1.5], [60.0, 1.5], [-60.0, 1.5]])
    r = ray_polygon(verts, np.array([3.0, 0.2]), bearings) + rng.normal(0.0, 0.01, n)
    calls = []
    original = gb._distance_to_chord
    try:
        gb._distance_to_chord = lambda P, a, b: calls.append(len(P)) or original(P, a, b)
        lines = compare(r, np.full(n, 1e-4), 2 * np.pi / n)
    finally:
        gb._distance_to_chord = original
    assert any(len(line.indices) > 2000 for line in lines)
    # the reference computes ~50 distances per sample here; the fast split ~7
    assert sum(calls) < 10 * n


special = st.sampled_from([math.nan, math.inf, -1.0, 0.0, 1e-300, 1e300, 1.7e308, 200.0])


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_fuzzed_scans(data):
    n = 400
    gamma = np.radians(0.5)
    b = np.arange(n) * gamma
    r = ray_polygon(np.array([[-8.0, -6.0], [12.0, -5.0], [10.0, 9.0], [-7.0, 7.0]]), np.zeros(2), b)
    k = data.draw(st.integers(0, 40))
    for i in data.draw(st.lists(st.integers(0, n - 1), min_size=k, max_size=k)):
        r[i] = data.draw(st.one_of(special, st.floats(0.1, 80.0)))
    seed = data.draw(st.integers(0, 2**32 - 1))
    r = r + np.random.default_rng(seed).normal(0.0, data.draw(st.sampled_from([0.0, 0.01, 0.05])), n)
    compare(r, np.full(n, 1e-4), gamma, min_split_dist=data.draw(st.sampled_from([0.01, 0.05, 0.2])),
            max_line_gap=data.draw(st.sampled_from([0.05, 0.4, 2.0])))
