"""gradedge.planar: the planar-surface baseline's defaults, its compiled kernel's wiring
and its restart after a sample whose D overflows (its equations are pinned in
test_filter_pinned.py, its comparisons at their boundaries in test_filter_boundaries.py).
"""

import math

import numpy as np
import pytest

import gradedge as ge
from tests.helpers import plane_ranges

GAMMA = np.radians(0.25)
TRACK = 2  # the trace phase of the running gate


def _stream():
    """Two walls with a corner, a jump, a dropout and a plane parallel to the rays."""
    b = np.arange(200) * GAMMA
    r = np.where(b < 0.25, plane_ranges(8.0, 0.2, b), plane_ranges(6.0, -0.6, b))
    r[120:] += 1.5
    r[150:152] = np.nan
    r[170:175] = 10.0 + 2.0 * np.arange(5)  # receding much faster than a plane can
    return r, np.full(r.size, 1e-4)


def test_the_defaults_are_the_papers_gate_and_the_whole_range():
    assert ge.PlanarEdgeDetector(GAMMA).config() == {"detector": "planar", "angle_increment": GAMMA, "gate": 9.0,
                                                    "range_min": 0.0, "range_max": math.inf}


@pytest.mark.skipif(not ge.stream.KERNEL_BUILT, reason="the compiled kernel is not built")
@pytest.mark.parametrize("params", [{}, {"gate": 4.0, "range_min": 7.0, "range_max": 14.0}])
def test_the_compiled_kernel_gets_this_detectors_parameters(params):
    # kernel="c" explicitly: make mutate forces GRADEDGE_KERNEL=python, which only
    # changes what "auto" picks
    r, v = _stream()
    c, py = ge.PlanarEdgeDetector(GAMMA, kernel="c", **params), ge.PlanarEdgeDetector(GAMMA, kernel="python", **params)
    assert (c.kernel, py.kernel) == ("c", "python")
    got, want = c.run(r, v), py.run(r, v)
    assert [repr(e) for e in got.events] == [repr(e) for e in want.events] and got.indices.size > 0
    for field in ("D", "lower", "upper", "d_minus", "d_plus", "s_minus", "s_plus", "phase"):
        np.testing.assert_array_equal(getattr(got, field), getattr(want, field), err_msg=field)


@pytest.mark.parametrize("kernel", ["python", "auto"])
def test_a_sample_whose_D_overflows_is_no_feature_and_starts_the_next_track(kernel):
    # v² overflows at z = 1e200 m (valid: range_max is inf): D is not finite, so no
    # feature and no trace there; that sample is the first of the next track, the
    # following one its second, and the gate runs again from the sample after
    r = np.r_[np.full(6, 10.0), 1e200, np.full(4, 10.0)]
    res = ge.PlanarEdgeDetector(GAMMA, kernel=kernel).run(r, np.full(r.size, 1e-4))
    assert res.indices.size == 0 and [e.kind for e in res.events] == []
    assert res.phase.tolist() == [0, 0, 2, 2, 2, 2, 0, 0, 2, 2, 2]
