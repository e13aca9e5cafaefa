"""Bad input: invalid samples never crash a detector nor leak NaN; bad construction raises."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import gradedge as ge
from tests.helpers import examples

GAMMA = np.radians(0.25)
NAMES = sorted(ge.DETECTORS)

special = st.sampled_from([math.nan, math.inf, -math.inf, -1.0, 0.0, 1e-300, 1e300, 200.0])
ranges = st.one_of(st.floats(0.5, 60.0), special, st.floats(allow_nan=True, allow_infinity=True))
variances = st.one_of(st.floats(1e-8, 1e-2), st.sampled_from([0.0, -1e-4, math.nan, math.inf]),
                      st.floats(allow_nan=True, allow_infinity=True))


def _smooth_with_bad(draw_idx, bad):
    """A smooth wall with bad samples spliced in at random places."""
    b = np.arange(300) * GAMMA
    r = 10.0 / np.cos(b - 0.3)
    v = np.full(r.size, 1e-4)
    for i, (z, var) in zip(draw_idx, bad):
        r[i], v[i] = z, var
    return r, v


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
@settings(max_examples=examples(60), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_random_streams_never_raise_nor_leak_nan(name, data):
    n_bad = data.draw(st.integers(0, 30))
    idx = data.draw(st.lists(st.integers(0, 299), min_size=n_bad, max_size=n_bad))
    bad = data.draw(st.lists(st.tuples(ranges, variances), min_size=n_bad, max_size=n_bad))
    r, v = _smooth_with_bad(idx, bad)
    range_max = data.draw(st.sampled_from([math.inf, 80.0]))
    res = ge.detect(r, v, GAMMA, detector=name, range_max=range_max)
    valid = np.isfinite(r) & (r >= 0.0) & (r <= range_max) & np.isfinite(v) & (v > 0)
    gated = res.phase > 0
    # a gate exists only on valid samples, and where it exists it holds no NaN
    assert not np.any(gated & ~valid)
    for arr in (res.D, res.lower, res.upper, res.d_minus, res.d_plus):
        assert not np.any(np.isnan(arr[gated]))
    assert np.all(res.D[gated] >= 0.0)
    # every invalid sample that follows a valid one ends a track with a gap event
    gaps = {e.index for e in res.of_kind("gap")}
    expected = {i for i in range(1, r.size) if not valid[i] and valid[i - 1]}
    assert gaps == expected
    resumes = {e.index for e in res.of_kind("resume")}
    assert resumes == {i for i in range(1, r.size) if valid[i] and not valid[i - 1]}
    assert all(valid[i] for i in res.indices)


@pytest.mark.parametrize("name", NAMES)
@settings(max_examples=examples(40), deadline=None)
@given(stream=st.lists(st.tuples(ranges, variances), min_size=0, max_size=60))
def test_fully_random_streams_never_raise(name, stream):
    det = ge.make_detector(name, GAMMA)
    for z, var in stream:
        event = det.update(z, var)
        assert event is None or event.kind in ge.EVENT_KINDS
        if event is not None and event.D is not None:
            assert math.isfinite(event.D)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("kwargs,param", [
    ({"angle_increment": 0.0}, "angle_increment"),
    ({"angle_increment": -0.01}, "angle_increment"),
    ({"angle_increment": math.pi / 6}, "angle_increment"),
    ({"angle_increment": math.nan}, "angle_increment"),
    ({"angle_increment": "fast"}, "angle_increment"),
    ({"gate": 0.0}, "gate"),
    ({"gate": -9.0}, "gate"),
    ({"gate": math.inf}, "gate"),
    ({"range_min": 5.0, "range_max": 5.0}, "range_max"),
    ({"range_min": 10.0, "range_max": 5.0}, "range_max"),
    ({"range_min": -1.0}, "range_min"),
    ({"range_max": math.nan}, "range_max"),
])
def test_bad_construction_names_the_parameter(name, kwargs, param):
    args = {"angle_increment": GAMMA, **kwargs}
    gamma = args.pop("angle_increment")
    with pytest.raises(ValueError, match=param):
        ge.make_detector(name, gamma, **args)


@pytest.mark.parametrize("name", NAMES)
def test_bad_arrays_raise_value_error(name):
    det = ge.make_detector(name, GAMMA)
    with pytest.raises(ValueError, match="same length"):
        det.feed(np.ones(5), np.ones(4))
    with pytest.raises(ValueError, match="1-D"):
        det.feed(np.ones((5, 2)), np.ones((5, 2)))
    with pytest.raises(ValueError, match="1-D"):
        ge.detect(np.ones((3, 3)), np.ones(9), GAMMA, detector=name)
    with pytest.raises(ValueError, match="same length"):
        ge.detect(np.ones(3), np.ones(9), GAMMA, detector=name)
    with pytest.raises(ValueError, match="must be numbers"):
        det.update("far", 1.0)
    assert det.samples_seen == 0  # nothing was consumed by the rejected calls


def test_unknown_detector_lists_the_known_ones():
    with pytest.raises(ValueError, match="known detectors: breakpoint, curvature, gradient, null, planar, random, range_jump"):
        ge.make_detector("canny", GAMMA)
    with pytest.raises(ValueError, match="bad parameters"):
        ge.make_detector("planar", GAMMA, update="both")


def test_scan_validation():
    with pytest.raises(ValueError, match="variances"):
        ge.Scan(np.ones(4), np.ones(3), 0.0, GAMMA)
    with pytest.raises(ValueError, match="angle_increment"):
        ge.Scan(np.ones(4), np.ones(4), 0.0, 0.0)
    with pytest.raises(ValueError, match="ranges"):
        ge.Scan(np.ones((2, 2)), np.ones(4), 0.0, GAMMA)
    scan = ge.Scan([1.0, np.inf, np.nan, -np.inf, 2.0], [1e-4, 1e-4, 1e-4, 1e-4, 0.0], 0.0, GAMMA, range_max=30.0)
    assert scan.valid.tolist() == [True, False, False, False, False]


def test_a_huge_variance_never_leaks_nan_into_the_gate():
    """Found by hypothesis: a valid sample (range 0 at range_min 0) with variance 2.9e151
    overflowed the predicted covariance and left NaN in the gate a few samples on."""
    b = np.arange(300) * GAMMA
    r = 10.0 / np.cos(b - 0.3)
    v = np.full(r.size, 1e-4)
    r[0], v[0] = 1.0, 0.0078125
    r[112:115] = [1.0, 0.0, 1.0]
    v[112:115] = [0.0078125, 2.8738422666299077e151, 0.0078125]
    for kernel in ("python", "auto"):
        res = ge.detect(r, v, GAMMA, detector="gradient", kernel=kernel)
        gated = res.phase > 0
        for arr in (res.D, res.lower, res.upper, res.d_minus, res.d_plus):
            assert not np.any(np.isnan(arr[gated]))


@pytest.mark.parametrize("kernel", ["python", "auto"])
def test_integers_beyond_the_float_range_are_invalid_samples_not_errors(kernel):
    det = ge.GradientEdgeDetector(0.01, kernel=kernel)
    assert det.update(5.0, 1e-4) is None
    gap = det.update(10**400, 1e-4)
    assert gap.kind == "gap" and gap.range == math.inf
    assert det.update(-10**400, 1e-4) is None and det.update(5.0, 10**400) is None
    assert det.update(5.0, 1e-4).kind == "resume"
    with pytest.raises(ValueError, match="must be numbers"):
        det.update("far", 1e-4)


@pytest.mark.parametrize("detector", ["gradient", "unscented", "planar"])
@pytest.mark.parametrize("var", [1e300, 1e308, 1e-300])
@pytest.mark.parametrize("kernel", ["c", "python"])
def test_extreme_valid_variance_leaves_no_nan_in_the_trace(detector, var, kernel):
    # A straight wall with one sample of huge (or tiny) but valid variance: no event,
    # and the trace is NaN only at the two samples before a first prediction -- no NaN
    # from inf - inf or 0 * inf after the extreme sample.
    if kernel == "c" and ge.KERNEL != "c":
        pytest.skip("compiled kernel not built")
    theta = np.arange(-0.3, 0.3, 0.01)
    r = 10.0 / np.cos(theta)
    v = np.full(r.size, 1e-4)
    v[30] = var
    got = ge.detect(r, v, 0.01, detector=detector, kernel=kernel)
    assert [e.kind for e in got.events if e.kind != "resume"] == []
    for name in ("upper", "lower", "s_minus", "s_plus", "d_minus", "d_plus", "D"):
        assert np.flatnonzero(np.isnan(getattr(got, name))).tolist() == [0, 1], name


@pytest.mark.parametrize("elevation", [math.nan, math.inf, math.pi / 2, -2.0])
def test_a_scan_refuses_an_elevation_no_plane_has(elevation):
    # a NaN elevation made every point NaN, silently; every other field was checked
    with pytest.raises(ValueError, match=r"elevation must be an angle in \(-π/2, π/2\) rad"):
        ge.Scan(np.full(5, 3.0), np.full(5, 1e-4), 0.0, 0.01, elevation=elevation)
    assert np.isfinite(ge.Scan(np.full(5, 3.0), np.full(5, 1e-4), 0.0, 0.01, elevation=1.5).points()).all()


@pytest.mark.parametrize("name", ["null", "random"])
def test_the_controls_keep_the_checked_gate_as_every_detector_does(name):
    # they stored the argument itself ('9' stayed a string)
    assert ge.make_detector(name, 0.01, gate="9").config()["gate"] == 9.0
    assert ge.make_detector(name, 0.01).config()["gate"] is None
    assert type(ge.make_detector(name, 0.01, gate=4).gate) is float
