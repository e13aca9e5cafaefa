"""The fast split-and-merge (gradedge.baselines) against the version it replaced,
pinned: tests/fixtures/baselines.json.gz holds the old version's lines and the events
and D of SplitMergeDetector run on it (see tests/fixtures/README.md), on many random
scans (rooms, corridors, far sparse walls, noise, invalid samples) and fuzzed ones.
Today's code must give the same lines, bit for bit, and the same events."""

import struct
from functools import lru_cache

import numpy as np
import pytest

import gradedge.baselines.split_merge as gb
from gradedge.baselines import SplitMergeDetector, split_and_merge
from tests import pinned


@lru_cache(maxsize=None)
def fixture():
    data = pinned.load("baselines")
    return data["line_dtypes"], {c["name"]: c for c in data["cases"]}


def names(prefix):
    return [n for n in fixture()[1] if n.startswith(prefix)]


def _bits(a):
    a = np.asarray(a)
    return a.dtype.str, a.shape, a.tobytes()


def pinned_lines(case):
    """The old version's lines as (indices, radius, angle, covariance, start, end)."""
    dtypes = fixture()[0]
    out = []
    for line in case["lines"]:
        idx = np.concatenate([np.arange(a, a + n) for a, n in line["runs"]]).astype(dtypes["indices"])
        out.append((idx, line["radius"], line["angle"],
                    *(np.array(line[k], dtype=dtypes[k]) for k in ("covariance", "start", "end"))))
    return out


def assert_same_lines(got, want):
    assert len(got) == len(want)
    for p, (idx, radius, angle, cov, start, end) in zip(got, want):
        assert _bits(p.indices) == _bits(idx)
        assert struct.pack("<dd", p.radius, p.angle) == struct.pack("<dd", radius, angle)
        for name, q in (("covariance", cov), ("start", start), ("end", end)):
            assert _bits(getattr(p, name)) == _bits(q), name


def event_key(e):
    return (e.index, e.kind, None if e.D is None else struct.pack("<d", e.D), e.last_index, e.next_index)


def compare(name):
    """Lines of today's split_and_merge and the events and D of the detector on one
    pinned scan, against the old version's; returns (lines, ranges, variances)."""
    case = fixture()[1][name]
    r = np.array(case["ranges"], dtype=np.float64)
    v = np.full(r.size, case["variance"])
    gamma, params = case["angle_increment"], dict(case["params"])
    valid = np.isfinite(r) & (r >= 0.0) & np.isfinite(v) & (v > 0.0)
    with np.errstate(all="ignore"):
        lines = split_and_merge(r, v, gamma, valid, **params)
    assert_same_lines(lines, pinned_lines(case))
    gate = params.pop("merge_chi2", 3.0)
    res = SplitMergeDetector(gamma, gate=gate, **params).run(r, v)
    want = [(i, kind, None if D is None else struct.pack("<d", D), last, nxt)
            for i, kind, D, last, nxt in case["events"]]
    assert [event_key(e) for e in res.events] == want
    assert np.array_equal(res.D.view(np.int64), np.array(case["D"], dtype=np.float64).view(np.int64))
    return lines, r, v


@pytest.mark.slow
@pytest.mark.parametrize("name", names("random/"))
def test_random_scans_give_identical_lines_and_events(name):
    compare(name)


def test_a_grazing_corridor_exercises_the_bound():
    """A corridor at fine resolution: long walls whose far ends are peeled one sparse
    point at a time (the case the distance bound skips)."""
    calls = []
    original = gb._distance_to_chord
    try:
        gb._distance_to_chord = lambda P, a, b: calls.append(len(P)) or original(P, a, b)
        lines, r, _ = compare("grazing_corridor")
    finally:
        gb._distance_to_chord = original
    n = r.size
    assert n == 16000
    assert any(len(line.indices) > 2000 for line in lines)
    # the old version computed ~50 distances per sample here; the fast split ~7 (compare
    # splits twice: directly and in the detector's run)
    assert sum(calls) < 10 * n


@pytest.mark.parametrize("name", names("fuzzed/"))
def test_fuzzed_scans(name):
    # 400-sample room scans with NaN, inf, -1, 0, 1e-300, 1e300, 1.7e308 and random
    # ranges in place of some samples, noise, and the split and gap thresholds varied.
    compare(name)
