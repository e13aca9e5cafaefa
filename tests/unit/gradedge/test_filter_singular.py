"""The filter's singular branches (footnote 4) pinned where a mutant changes them.

* One singular bound: the gate runs from the finite bound out to ``range_max``; a
  sample exactly at ``range_max`` (valid) lies inside it, D = 0, and is tested against
  the finite bound, the hypothesis it updates.
* Both singular: each hypothesis carries z in from its *own* state under the
  ``"both"`` rule; under ``"nearer"`` the two names keep one pair.
* A prediction whose covariance overflows while its cross terms stay finite
  (``q = gᵀ P g`` past the float range, ``h = P g`` not) is singular too.

States are set directly where a stream would need thousands of samples to reach them
(the branches are rare by design); the stream cases run on the compiled kernel too.
"""

import math

import numpy as np
import pytest

import gradedge as ge

GAMMA = np.radians(0.25)
TRACK = 2  # trace phase of a running track
#: 1e-4 m² on the diagonal: the variance every sample of these cases has.
P0 = ((1e-4, 0.0, 0.0), (0.0, 1e-4, 0.0), (0.0, 0.0, 1e-4))


@pytest.mark.parametrize("kernel", ["python", "auto"])
@pytest.mark.parametrize("update", ["nearer", "both"])
def test_a_sample_at_range_max_beside_one_singular_bound_is_inside_the_gate(update, kernel):
    # 5.0, 9.4, 6.7 start a track whose d⁻ is singular (its line meets the next ray
    # behind the sensor) and whose d⁺ is 5.87 m; the fourth sample sits on range_max,
    # the far end of the gate: inside it (D = 0, tested against d⁺), not past it
    z = np.array([5.0, 9.4, 6.7, 9.4])
    var = np.full(4, 1e-4)
    res = ge.GradientEdgeDetector(GAMMA, gate=1e12, range_max=9.4, update=update, kernel=kernel).run(z, var)
    assert res.phase[3] == TRACK and res.D[3] == 0.0
    assert math.isnan(res.s_minus[3]) and res.d_minus[3] == 9.4 and res.upper[3] == 9.4
    assert 5.8 < res.d_plus[3] < 5.9 and res.s_plus[3] > 1e-4
    assert res.events == []
    # a float past range_max is invalid: a gap, and the track ends
    past = ge.GradientEdgeDetector(GAMMA, gate=1e12, range_max=9.4, update=update, kernel=kernel).run(
        np.append(z[:3], math.nextafter(9.4, math.inf)), var)
    assert past.phase[3] == 0 and [e.kind for e in past.events] == ["gap"]


#: Two states both of whose bounds are singular (found by search; checked below).
SINGULAR_MINUS = ((3.0, 5.6, 17.5), P0)
SINGULAR_PLUS = ((2.8, 4.7, 18.3), ((2e-4, 0.0, 0.0), (0.0, 3e-4, 1e-5), (0.0, 1e-5, 4e-4)))


def test_both_singular_carries_each_hypothesis_from_its_own_state_under_both():
    det = ge.GradientEdgeDetector(GAMMA, update="both", kernel="python")
    for state in (SINGULAR_MINUS, SINGULAR_PLUS):
        assert det._predict("minus", *state) is None and det._predict("plus", *state) is None
    det._minus, det._plus = SINGULAR_MINUS, SINGULAR_PLUS
    event, trace = det._track(10, 7.25, 2e-4)
    assert event is None and trace[7] == TRACK and trace[1:3] == (det.range_min, det.range_max)
    assert det._minus == ((5.6, 17.5, 7.25), ((1e-4, 0.0, 0.0), (0.0, 1e-4, 0.0), (0.0, 0.0, 2e-4)))
    assert det._plus == ((4.7, 18.3, 7.25), ((3e-4, 1e-5, 0.0), (1e-5, 4e-4, 0.0), (0.0, 0.0, 2e-4)))


def test_both_singular_keeps_one_pair_under_nearer():
    det = ge.GradientEdgeDetector(GAMMA, update="nearer", kernel="python")
    det._minus = det._plus = SINGULAR_PLUS
    det._track(10, 7.25, 2e-4)
    assert det._plus is det._minus  # the rule's one state, under both names
    assert det._minus == ((4.7, 18.3, 7.25), ((3e-4, 1e-5, 0.0), (1e-5, 4e-4, 0.0), (0.0, 0.0, 2e-4)))


def test_a_prediction_whose_covariance_overflows_is_singular():
    # d⁺ of (10, 12, 15) has a gradient g ≈ (5.0, -9.7, 5.8): with P = p I, h = P g = p g
    # and q = gᵀ P g = p |g|² ≈ 153 p.  At p = 1e307 every h is finite (<= 9.7e307) but q
    # overflows: singular.  At p = 1e305 q is finite: a prediction, whose q is p |g|².
    det = ge.GradientEdgeDetector(GAMMA, kernel="python")
    x = (10.0, 12.0, 15.0)
    for p, singular in ((1e307, True), (1e305, False)):
        P = ((p, 0.0, 0.0), (0.0, p, 0.0), (0.0, 0.0, p))
        got = det._predict("plus", x, P)
        if singular:
            assert got is None
        else:
            (x0, x1, f), Pp = got
            assert (x0, x1) == (12.0, 15.0) and abs(f - 20.0) < 1e-3
            h = (Pp[0][2], Pp[1][2])  # P's shifted block times g: p g1, p g2
            assert all(math.isfinite(v) for v in h) and 1.4e307 < Pp[2][2] < 1.6e307
