"""The compiled kernel (gradedge._kernel) against the Python reference, bit for bit.

Every comparison is exact: events field by field with floats compared by their bits
(so NaN ranges and the sign of zero count), traces by the bits of each float64 and
the int8 phase.  The C-side tests skip when the extension is not built; the tests of
the Python path run either way.
"""

import math
import os
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import gradedge as ge
import gradedge.stream as gdet
import gradedge.io as gio
from tests.helpers import plane_ranges, ray_polygon, examples

ROOT = Path(__file__).resolve().parents[3]
GAMMA = np.radians(0.25)
TRACES = ("D", "lower", "upper", "d_minus", "d_plus", "s_minus", "s_plus")
FIELDS = ("index", "kind", "D", "gate", "range", "last_index", "last_range", "next_index", "next_range")
# (class, keyword arguments) of every detector the kernel ports
KINDS = [(ge.GradientEdgeDetector, {"update": "both"}), (ge.GradientEdgeDetector, {"update": "nearer"}),
         (ge.PlanarEdgeDetector, {})]
KIND_IDS = ["gradient-both", "gradient-nearer", "planar"]

needs_c = pytest.mark.skipif(gdet._kernel is None, reason="gradedge._kernel is not built (no C compiler at install)")


def _bits(x):
    if isinstance(x, float):
        return ("f", struct.pack("<d", x).hex())
    return (type(x).__name__, x)


def event_key(event):
    """Every field of an Event, floats by their bits, with the field types."""
    assert type(event) is ge.Event
    return tuple(_bits(getattr(event, f)) for f in FIELDS)


def assert_same_events(a, b):
    assert [event_key(e) for e in a] == [event_key(e) for e in b]


def assert_same_result(a, b):
    assert_same_events(a.events, b.events)
    assert a.indices.dtype == b.indices.dtype and np.array_equal(a.indices, b.indices)
    for name in TRACES:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype == np.float64 and x.shape == y.shape, name
        assert np.array_equal(x.view(np.int64), y.view(np.int64)), name
    assert a.phase.dtype == b.phase.dtype == np.int8 and np.array_equal(a.phase, b.phase)


def pair(cls, kw, gamma=GAMMA, **config):
    return cls(gamma, kernel="python", **kw, **config), cls(gamma, kernel="c", **kw, **config)


def compare_run(cls, kw, ranges, variances, gamma=GAMMA, **config):
    py, c = pair(cls, kw, gamma, **config)
    assert py.kernel == "python" and c.kernel == "c"
    a, b = py.run(ranges, variances), c.run(ranges, variances)
    assert_same_result(a, b)
    return a


def noisy_wall(n, sigma, seed, nan_every=401):
    b = np.arange(-(nan_every // 2), nan_every - nan_every // 2 - 1) * GAMMA
    one = np.append(plane_ranges(10.0, 0.0, b), np.nan)
    rng = np.random.default_rng(seed)
    return np.resize(one, n) + rng.normal(0.0, sigma, n), np.full(n, sigma**2)


# ---- the Python path: always tested ---------------------------------------------------

def test_kernel_is_reported_and_python_is_always_reachable():
    assert ge.KERNEL in ("c", "python") and ge.KERNEL == gdet.KERNEL
    assert ge.KERNEL == ("c" if gdet._kernel is not None and os.environ.get("GRADEDGE_KERNEL") != "python"
                         else "python")
    for cls, kw in KINDS:
        det = cls(GAMMA, kernel="python", **kw)
        assert det.kernel == "python" and det._c is None
        assert cls(GAMMA, **kw).kernel == ge.KERNEL
    with pytest.raises(ValueError, match="kernel"):
        ge.GradientEdgeDetector(GAMMA, kernel="fortran")
    assert ge.make_detector("gradient", GAMMA, kernel="python").kernel == "python"


def test_without_the_extension_auto_is_python_and_c_is_refused(monkeypatch):
    monkeypatch.setattr(gdet, "_kernel", None)
    monkeypatch.setattr(gdet, "KERNEL", "python")
    z, v = noisy_wall(3000, 0.01, 5)
    for cls, kw in KINDS:
        det = cls(GAMMA, **kw)
        assert det.kernel == "python" and det._c is None
        assert cls(GAMMA, gate=9.0, **kw).run(z, v).indices.size > 0  # the noisy wall breaks a 3σ gate
        with pytest.raises(ValueError, match="not built"):
            cls(GAMMA, kernel="c", **kw)


def test_environment_switch_forces_python():
    env = {**os.environ, "GRADEDGE_KERNEL": "python"}
    code = "import gradedge as ge; print(ge.KERNEL, ge.GradientEdgeDetector(0.01).kernel)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=ROOT, check=True)
    assert out.stdout.split() == ["python", "python"]


def test_subclasses_that_override_a_step_stay_on_python():
    class Predicted(ge.GradientEdgeDetector):
        def _predict(self, which, x, P):
            return super()._predict(which, x, P)

    det = Predicted(GAMMA)
    assert det.kernel == "python" and det._c is None
    if gdet._kernel is not None:
        with pytest.raises(ValueError, match="_predict"):
            Predicted(GAMMA, kernel="c")

    class Tweaked(ge.PlanarEdgeDetector):
        def _track(self, k, z, var):
            return super()._track(k, z, var)

    assert Tweaked(GAMMA).kernel == "python"

    class Named(ge.GradientEdgeDetector):  # overrides nothing of the step: may use C
        name = "named"

    assert Named(GAMMA).kernel == ge.KERNEL


# ---- C against Python --------------------------------------------------------------

@pytest.mark.slow
@needs_c
@pytest.mark.parametrize("cls,kw", KINDS, ids=KIND_IDS)
@pytest.mark.parametrize("sigma", [0.002, 0.01, 0.03])
def test_noisy_wall_stream(cls, kw, sigma):
    z, v = noisy_wall(60_000, sigma, 1)
    res = compare_run(cls, kw, z, v)
    assert res.indices.size > 0 and len(res.of_kind("gap")) > 100


@pytest.mark.twin
@needs_c
@pytest.mark.parametrize("cls,kw", KINDS, ids=KIND_IDS)
def test_noisy_rooms_with_limits(cls, kw):
    rng = np.random.default_rng(7)
    bearings = np.arange(1440) * GAMMA
    verts = np.array([[-8.0, -6.0], [12.0, -5.0], [10.0, 9.0], [-7.0, 7.0], [-9.0, 1.0]])
    for seed in range(10):
        origin = rng.uniform(-2, 2, 2)
        r = ray_polygon(verts, origin, bearings) + rng.normal(0, 0.01 * (1 + seed % 3), bearings.size)
        var = np.full(r.size, (0.01 * (1 + seed % 3)) ** 2)
        compare_run(cls, kw, r, var, range_min=0.5, range_max=9.0 + seed)  # gates hit range_max


@pytest.fixture(scope="module")
def fr079_scans(fr079):
    # every sixth scan: scans 0.1 s apart see nearly the same room, and the Python
    # reference runs at ~0.2 M samples/s; 244 scans of 360 samples still give > 10,000 events
    return list(gio.open_scans(fr079))[::6]


@pytest.mark.slow
@needs_c
@pytest.mark.parametrize("cls,kw", KINDS, ids=KIND_IDS)
def test_fr079(fr079_scans, cls, kw):
    scan = fr079_scans[0]
    py, c = pair(cls, kw, scan.angle_increment, range_min=scan.range_min, range_max=scan.range_max)
    features = 0
    for scan in fr079_scans:  # one run per scan, as detect_scan does
        a, b = py.run(scan.ranges, scan.variances), c.run(scan.ranges, scan.variances)
        assert_same_result(a, b)
        features += a.indices.size
    assert features > 1000
    # and the whole log as one stream, in chunks of a scan
    py.reset(), c.reset()
    for scan in fr079_scans[::3]:
        assert_same_events(py.feed(scan.ranges, scan.variances), c.feed(scan.ranges, scan.variances))
    assert py.samples_seen == c.samples_seen


@pytest.fixture(scope="module")
def simulated_scans(paper_scans):
    return list(paper_scans)  # every pose of paper_outdoor (tests/conftest.py)


@pytest.mark.twin
@needs_c
@pytest.mark.parametrize("cls,kw", KINDS, ids=KIND_IDS)
def test_simulated_scans(simulated_scans, cls, kw):
    found = 0
    for scan in simulated_scans:
        res = compare_run(cls, kw, scan.ranges, scan.variances, scan.angle_increment,
                          range_min=scan.range_min, range_max=scan.range_max)
        found += res.indices.size
    assert found > 0


@needs_c
def test_detect_and_registry_use_the_kernel():
    z, v = noisy_wall(5000, 0.01, 2)
    for name, kw in (("gradient", {}), ("gradient", {"update": "nearer"}), ("planar", {})):
        assert ge.make_detector(name, GAMMA, **kw).kernel == ge.KERNEL  # "c" unless GRADEDGE_KERNEL=python
        assert ge.make_detector(name, GAMMA, kernel="c", **kw).kernel == "c"
        assert_same_result(ge.detect(z, v, GAMMA, detector=name, **kw),
                           ge.detect(z, v, GAMMA, detector=name, kernel="python", **kw))
        assert_same_result(ge.detect(z, v, GAMMA, detector=name, kernel="c", **kw),
                           ge.detect(z, v, GAMMA, detector=name, kernel="python", **kw))


# ---- fuzzed streams ------------------------------------------------------------------

BAD_RANGES = [math.nan, -math.nan, math.inf, -math.inf, 0.0, -0.0, -1.0, 1e-300, 1e300, -1e300, 1e308,
              float(10**300) * 1e10, 5e-324, 0.5, 60.0, 80.0, 200.0]
BAD_VARIANCES = [0.0, -0.0, -1e-4, math.nan, math.inf, -math.inf, 1e-300, 1e300, 5e-324, 1e-30]
ranges = st.one_of(st.floats(0.5, 60.0), st.sampled_from(BAD_RANGES),
                   st.floats(allow_nan=True, allow_infinity=True))
variances = st.one_of(st.floats(1e-8, 1e-2), st.sampled_from(BAD_VARIANCES),
                      st.floats(allow_nan=True, allow_infinity=True))
limits = st.sampled_from([(0.0, math.inf), (0.5, 80.0), (0.0, 60.0), (1e-300, 1e300)])


def _spliced(data, n=240):
    """A smooth wall (or a jumpy one) with random bad samples spliced in."""
    b = np.arange(n) * GAMMA
    base = data.draw(st.sampled_from(["wall", "steps", "flat"]))
    if base == "wall":
        r = 10.0 / np.cos(b - 0.3)
    elif base == "steps":
        r = np.where((np.arange(n) // 17) % 2 == 0, 5.0, 40.0) / np.cos(b - 0.5)
    else:
        r = np.full(n, 60.0)  # at range_max of one limit choice
    v = np.full(n, 1e-4)
    k = data.draw(st.integers(0, 40))
    idx = data.draw(st.lists(st.integers(0, n - 1), min_size=k, max_size=k))
    bad = data.draw(st.lists(st.tuples(ranges, variances), min_size=k, max_size=k))
    for i, (z, var) in zip(idx, bad):
        r[i], v[i] = z, var
    return r, v


@pytest.mark.slow
@needs_c
@pytest.mark.parametrize("cls,kw", KINDS, ids=KIND_IDS)
@settings(max_examples=examples(80), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_fuzzed_runs_are_identical(cls, kw, data):
    r, v = _spliced(data)
    lo, hi = data.draw(limits)
    gate = data.draw(st.sampled_from([9.0, 1e-6, 4.0, 1e6]))
    compare_run(cls, kw, r, v, range_min=lo, range_max=hi, gate=gate)


@pytest.mark.twin
@needs_c
@pytest.mark.parametrize("cls,kw", KINDS, ids=KIND_IDS)
@settings(max_examples=examples(80), deadline=None)
@given(stream=st.lists(st.tuples(ranges, variances), max_size=80), lim=limits)
def test_fuzzed_updates_are_identical(cls, kw, stream, lim):
    py, c = pair(cls, kw, range_min=lim[0], range_max=lim[1])
    a = [py.update(z, var) for z, var in stream]
    b = [c.update(z, var) for z, var in stream]
    assert [x is None for x in a] == [x is None for x in b]
    assert_same_events([x for x in a if x is not None], [x for x in b if x is not None])
    assert py.samples_seen == c.samples_seen == len(stream)


@pytest.mark.slow
@needs_c
@pytest.mark.parametrize("cls,kw", KINDS, ids=KIND_IDS)
@settings(max_examples=examples(40), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_chunks_give_the_events_of_one_run(cls, kw, data):
    r, v = _spliced(data)
    cuts = sorted(data.draw(st.lists(st.integers(0, r.size), max_size=12)))
    whole = cls(GAMMA, kernel="c", **kw).run(r, v)
    for kernel in ("c", "python"):
        det = cls(GAMMA, kernel=kernel, **kw)
        events = []
        for lo, hi in zip([0, *cuts], [*cuts, r.size]):
            events += det.feed(r[lo:hi], v[lo:hi])
        assert_same_events(events, whole.events)
    det = cls(GAMMA, kernel="c", **kw)
    one_by_one = [e for e in (det.update(z, var) for z, var in zip(r.tolist(), v.tolist())) if e is not None]
    assert_same_events(one_by_one, whole.events)


@pytest.mark.twin
@needs_c
@pytest.mark.parametrize("cls,kw", KINDS, ids=KIND_IDS)
def test_update_per_sample_equals_feed_on_a_long_stream(cls, kw):
    z, v = noisy_wall(20_000, 0.01, 3)
    det = cls(GAMMA, kernel="c", **kw)
    one = [e for e in map(det.update, z.tolist(), v.tolist()) if e is not None]
    assert det.samples_seen == z.size
    det.reset()
    assert det.samples_seen == 0
    assert_same_events(one, det.feed(z, v))
    assert_same_events(one, cls(GAMMA, kernel="python", **kw).feed(z, v))


@needs_c
@pytest.mark.parametrize("cls,kw", KINDS, ids=KIND_IDS)
def test_inputs_are_taken_like_the_python_path(cls, kw):
    py, c = pair(cls, kw)
    for z, var in [(np.float32(10.0), 1e-4), (10, np.float64(1e-4)), (np.int64(10), 1)]:
        assert (py.update(z, var) is None) == (c.update(z, var) is None)
    # what is no real number is refused alike (float() would read "10.01" as 10.01 m and
    # True as 1 m: gradedge.arrays), and counts as no sample
    for z, var in [("ten", 1e-4), (None, 1e-4), (10.0, [1e-4]), ("10.01", "1e-4"), (True, 1e-4),
                   (10.0, np.True_), (10.0 + 0j, 1e-4)]:
        errors = []
        for det in (py, c):
            with pytest.raises(ValueError) as info:
                det.update(z, var)
            errors.append((type(info.value), str(info.value)))
        assert errors[0] == errors[1]
    # an integer beyond the float range is an invalid sample (+inf) on both paths
    assert repr(py.update(10**400, 1e-4)) == repr(c.update(10**400, 1e-4))
    assert py.samples_seen == c.samples_seen == 4
    # strided and non-float64 arrays are taken as float64 copies
    z, v = noisy_wall(4000, 0.01, 4)
    assert_same_events(py.feed(z[::2], v[::2].astype(np.float32)), c.feed(z[::2], v[::2].astype(np.float32)))
    with pytest.raises(ValueError, match="1-D"):
        c.feed(z.reshape(2, -1), v.reshape(2, -1))
    with pytest.raises(ValueError, match="same length"):
        c.run(z, v[:-1])


@needs_c
def test_events_built_in_c_are_ordinary_events():
    import dataclasses

    py, c = pair(ge.GradientEdgeDetector, {})
    z, v = noisy_wall(2000, 0.01, 6)
    a, b = py.feed(z, v), c.feed(z, v)
    assert b and all(type(e) is ge.Event for e in b)
    for x, y in zip(a, b):
        assert list(vars(y)) == list(FIELDS) and list(vars(x)) == list(FIELDS)
        if math.isfinite(x.range):
            assert x == y and hash(x) == hash(y) and repr(x) == repr(y)
            assert dataclasses.asdict(x) == dataclasses.asdict(y)
        with pytest.raises(dataclasses.FrozenInstanceError):
            y.index = 0


@needs_c
def test_an_uninitialised_kernel_refuses_samples():
    state = gdet._kernel.Kernel.__new__(gdet._kernel.Kernel)
    with pytest.raises(RuntimeError, match="__init__"):
        state.update(10.0, 1e-4)
    with pytest.raises(ValueError, match="kind"):
        gdet._kernel.Kernel(kind="sonar", c1=1.0, c2=1.0, gate=9.0, sqrt_gate=3.0, range_min=0.0, range_max=math.inf)


@needs_c
def test_update_takes_the_python_signature():
    py, c = pair(ge.GradientEdgeDetector, {})
    for det in (py, c):
        assert det.update(10.0, variance=1e-4) is None
        assert det.update(range=10.0, variance=1e-4) is None
        assert det.update(variance=1e-4, range=10.0) is None
        for bad in ((10.0,), (10.0, 1e-4, 1.0)):
            with pytest.raises(TypeError):
                det.update(*bad)
        with pytest.raises(TypeError):
            det.update(10.0, var=1e-4)
    assert py.samples_seen == c.samples_seen == 3
