"""The filter's comparisons pinned at their boundaries, where a ``>`` becomes ``>=``.

A mutant of one comparison changes the detector only on inputs that sit exactly on
the boundary, which random streams almost never do, so each case here is built to
sit on it:

* the gate (Eq. 11: a feature where ``D > gate``, strictly), in the track's
  prediction step and in the check of a track's third sample against Eq. 1: the
  gate is set to a D the detector itself computed, so that sample's D equals the
  gate exactly — no feature — and to the next float below it — a feature;
* the sensor limits (``range_min <= z <= range_max``: a sample at a limit is valid);
* the nearer-bound tie inside the interval (Eqs. 8–9 with ``update="nearer"``: a
  sample exactly midway between the bounds updates the lower bound's hypothesis, as
  :func:`gradedge.model.innovation` says).

Every case runs on the Python reference and on the compiled kernel where it is built.
"""

import math

import numpy as np
import pytest

import gradedge as ge
from gradedge import model
from tests.helpers import plane_ranges

GAMMA = np.radians(0.25)
KERNELS = ["python", "auto"]  # "auto": the compiled kernel when it is built
DETECTORS = [(ge.GradientEdgeDetector, {"update": "both"}), (ge.GradientEdgeDetector, {"update": "nearer"}),
             (ge.PlanarEdgeDetector, {})]
DETECTOR_IDS = ["gradient-both", "gradient-nearer", "planar"]
TRACK, START = 2, 1  # trace phases


def _kinked_plane(n=30, kink=20, offset=0.03):
    """A noisy wall, one sample pushed off it: the largest D of the stream is there."""
    rng = np.random.default_rng(5)
    z = plane_ranges(10.0, 0.4, np.arange(n) * GAMMA) + rng.normal(0.0, 0.002, n)
    z[kink] += offset
    return z, np.full(n, 0.002**2)


@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("cls,kw", DETECTORS, ids=DETECTOR_IDS)
def test_a_sample_whose_D_equals_the_gate_is_not_a_feature(cls, kw, kernel):
    z, var = _kinked_plane()
    probe = cls(GAMMA, gate=1e6, kernel=kernel, **kw).run(z, var)
    k = int(np.nanargmax(probe.D))
    assert k == 20 and probe.phase[k] == TRACK and probe.indices.size == 0
    D = float(probe.D[k])
    others = np.delete(probe.D, k)
    assert np.nanmax(others) < D  # no other sample fires at a gate of D or just below it
    at = cls(GAMMA, gate=D, kernel=kernel, **kw).run(z, var)
    assert at.indices.tolist() == [] and float(at.D[k]) == D
    below = cls(GAMMA, gate=math.nextafter(D, 0.0), kernel=kernel, **kw).run(z, var)
    assert below.indices.tolist() == [k]
    assert below.events[0].kind == "gradient" and below.events[0].D == D


@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("cls,kw", DETECTORS[:2], ids=DETECTOR_IDS[:2])
def test_a_third_sample_whose_D_equals_the_gate_starts_no_feature(cls, kw, kernel):
    """The start of a track: the third sample against Eq. 1 through the first two (the
    gradient filter's start; the planar filter tracks from its third sample on)."""
    z = plane_ranges(10.0, 0.4, np.arange(3) * GAMMA)
    z[2] += 0.05
    var = np.full(3, 0.002**2)
    probe = cls(GAMMA, gate=1e6, kernel=kernel, **kw).run(z, var)
    assert probe.phase[2] == START and probe.indices.size == 0
    D = float(probe.D[2])
    assert D > 1.0
    assert cls(GAMMA, gate=D, kernel=kernel, **kw).run(z, var).indices.tolist() == []
    fired = cls(GAMMA, gate=math.nextafter(D, 0.0), kernel=kernel, **kw).run(z, var)
    assert fired.indices.tolist() == [2]
    event = fired.events[0]  # the feature carries the sample's range and its D
    assert (event.kind, event.range, event.D, event.last_index) == ("gradient", float(z[2]), D, 1)


@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("cls,kw", DETECTORS, ids=DETECTOR_IDS)
def test_a_sample_at_either_sensor_limit_is_valid_and_one_float_beyond_is_not(cls, kw, kernel):
    z, var = _kinked_plane(offset=0.0)
    lo, hi = float(np.min(z[5:10])), float(np.max(z[5:10]))
    for range_min, range_max in ((lo, 60.0), (0.5, hi)):
        det = cls(GAMMA, range_min=range_min, range_max=range_max, kernel=kernel, **kw)
        res = det.run(z[5:10], var[5:10])
        assert [e.kind for e in res.events] == [], (range_min, range_max)
        assert np.all(res.phase[2:] > 0)  # samples 2-4 gated: none was invalid
    # one float beyond a limit, in the middle of the stream: invalid, so a gap after sample 1
    for range_min, range_max, beyond in ((0.5, hi, math.nextafter(hi, math.inf)),
                                         (lo, 60.0, math.nextafter(lo, 0.0))):
        outside = z[5:10].copy()
        outside[2] = beyond
        res = cls(GAMMA, range_min=range_min, range_max=range_max, kernel=kernel, **kw).run(outside, var[5:10])
        assert [(e.kind, e.index) for e in res.events][:1] == [("gap", 2)], (range_min, range_max)
        assert res.phase[2] == 0


def _tie_stream():
    """A wall, and a sample k placed exactly midway between the two predicted bounds
    (checked in floats), with the index k."""
    rng = np.random.default_rng(8)
    n = 60
    z = plane_ranges(10.0, 0.4, np.arange(n) * GAMMA) + rng.normal(0.0, 0.002, n)
    var = np.full(n, 0.002**2)
    probe = ge.GradientEdgeDetector(GAMMA, update="nearer", kernel="python").run(z, var)
    for k in range(10, n - 5):
        lo, hi = sorted((float(probe.d_minus[k]), float(probe.d_plus[k])))
        if not (probe.phase[k] == TRACK and lo < hi):
            continue
        mid = lo + (hi - lo) / 2.0
        if lo < mid < hi and mid - lo == hi - mid:
            z = z.copy()
            z[k] = mid  # earlier samples are unchanged, so are the bounds at k
            return z, var, k
    raise AssertionError("no sample with an exactly representable midpoint")


def test_a_sample_midway_between_the_bounds_updates_the_lower_bounds_hypothesis():
    z, var, k = _tie_stream()
    det = ge.GradientEdgeDetector(GAMMA, update="nearer", kernel="python")
    for zk, vk in zip(z[:k].tolist(), var[:k].tolist()):
        det._step(zk, vk)
    x, P = (np.array(a) for a in det._minus)
    pred = {w: model.predict(w, x, P, GAMMA) for w in ("minus", "plus")}
    d_m, d_p = float(pred["minus"][0][2]), float(pred["plus"][0][2])
    s_m = float(model.innovation_variance(pred["minus"][1], var[k]))
    s_p = float(model.innovation_variance(pred["plus"][1], var[k]))
    v, s, D, nearer = model.innovation(z[k], d_m, d_p, s_m, s_p)
    lower = 0 if d_m <= d_p else 1
    assert float(v) == 0.0 and int(nearer) == lower  # a tie, and the documented rule: the lower bound
    expected = model.ekf_update(*pred["minus" if lower == 0 else "plus"], z[k], var[k])
    other = model.ekf_update(*pred["plus" if lower == 0 else "minus"], z[k], var[k])
    det._step(float(z[k]), float(var[k]))
    got = np.array(det._minus[0])
    np.testing.assert_allclose(got, expected[0], rtol=1e-12, atol=0)
    assert np.abs(got - other[0]).max() > 1e-9  # the two hypotheses are told apart
    assert det._minus == det._plus


def test_the_kernel_breaks_the_tie_as_the_reference_does():
    z, var, k = _tie_stream()
    py = ge.GradientEdgeDetector(GAMMA, update="nearer", kernel="python").run(z, var)
    auto = ge.GradientEdgeDetector(GAMMA, update="nearer", kernel="auto").run(z, var)
    for name in ("D", "lower", "upper", "d_minus", "d_plus", "s_minus", "s_plus"):
        np.testing.assert_array_equal(getattr(auto, name), getattr(py, name), err_msg=name)
    assert k < z.size - 1
