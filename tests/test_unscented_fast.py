"""The float rewrite of the unscented detector against the array version it replaced
(tests/unscented_reference.py): every prediction within ~1e-11 relative (the array
version's own distance from the exact transform), and the same events on whole runs."""

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import gradedge as ge
import gradedge.io as gio
from gradedge.unscented import _eigh3
from tests.helpers import plane_ranges, ray_polygon
from tests.unscented_reference import ReferenceUnscentedDetector

GAMMA = np.radians(0.25)
#: Per prediction, new against old, relative to the largest |entry| of the predicted P.
#: Both are that far from a 50-digit evaluation of the same transform (measured up to
#: 2.7e-11 for the array version): the moments of f over sigma points a few mm apart
#: at 10 m cancel four or five digits, whichever square root is used.
P_RTOL = 2e-10
X_RTOL = 1e-12


def compare(ranges, variances, gamma=GAMMA, events=True, **config):
    """Run the reference detector; at each of its predictions compare the new one's
    (within X_RTOL and P_RTOL); then, if ``events``, a whole run of the new detector
    must give the same events.  Returns the number of predictions compared and the
    worst P difference.

    Whole runs are not compared trace for trace: the filter recursion amplifies
    rounding — the array version run on the other triangle of P (eigh UPLO='U')
    differs from itself by up to 1e-2 in s⁺ after a few hundred samples — so the
    per-prediction check is the exactness test."""
    stats = {"n": 0, "worst": 0.0}
    for rule in ("both", "nearer"):
        old = ReferenceUnscentedDetector(gamma, update=rule, **config)
        new = ge.UnscentedGradientDetector(gamma, update=rule, **config)
        reference = old._predict

        def spy(which, x, P):
            a, b = reference(which, x, P), new._predict(which, x, P)
            assert (a is None) == (b is None), (which, x, P)
            if a is not None:
                # the mean is a sum over points x̂ ± r: relative to the spread of the points
                spread = max(map(abs, x)) + math.sqrt(3.0 * np.abs(np.array(P)).max())
                np.testing.assert_allclose(b[0], a[0], rtol=X_RTOL, atol=X_RTOL * 1e-3 * spread)
                Pa, Pb = np.array(a[1]), np.array(b[1])
                err = np.abs(Pa - Pb).max() / np.abs(Pa).max()
                assert err <= P_RTOL, (which, x, P, err)
                stats["n"] += 1
                stats["worst"] = max(stats["worst"], err)
            return a

        old._predict = spy
        res_old = old.run(ranges, variances)
        if events:
            res_new = ge.UnscentedGradientDetector(gamma, update=rule, **config).run(ranges, variances)
            key = lambda e: (e.index, e.kind, e.last_index, e.next_index)  # noqa: E731
            assert [key(e) for e in res_old.events] == [key(e) for e in res_new.events]
            assert np.array_equal(res_old.phase, res_new.phase)
    return stats


@pytest.mark.parametrize("sigma", [0.002, 0.01, 0.03])
def test_noisy_wall_sweeps(sigma):
    b = np.arange(-200, 200) * GAMMA
    one = np.append(plane_ranges(10.0, 0.0, b), np.nan)
    rng = np.random.default_rng(1)
    r = np.resize(one, 2000) + rng.normal(0, sigma, 2000)
    stats = compare(r, np.full(r.size, sigma**2))
    assert stats["n"] > 6000


def test_noisy_room_with_limits():
    rng = np.random.default_rng(2)
    bearings = np.arange(1440) * GAMMA
    verts = np.array([[-8.0, -6.0], [12.0, -5.0], [10.0, 9.0], [-7.0, 7.0], [-9.0, 1.0]])
    r = ray_polygon(verts, np.array([1.0, 0.5]), bearings) + rng.normal(0, 0.01, bearings.size)
    compare(r, np.full(r.size, 1e-4), range_min=0.5, range_max=10.0)


def test_fr079_scans(fr079):
    scans = list(gio.open_scans(fr079))[::500]
    for scan in scans:
        compare(scan.ranges, scan.variances, scan.angle_increment, range_min=scan.range_min,
                range_max=scan.range_max)


special = st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -1.0, 1e-300, 1e300, 60.0, 200.0])


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_fuzzed_streams(data):
    b = np.arange(200) * GAMMA
    r = 10.0 / np.cos(b - 0.3)
    v = np.full(r.size, 1e-4)
    k = data.draw(st.integers(0, 20))
    for i in data.draw(st.lists(st.integers(0, r.size - 1), min_size=k, max_size=k)):
        r[i] = data.draw(st.one_of(special, st.floats(0.5, 60.0)))
        v[i] = data.draw(st.sampled_from([1e-4, 0.0, math.nan, math.inf, 1e-300, 1e300, 1e-8]))
    compare(r, v, events=False, range_max=data.draw(st.sampled_from([math.inf, 60.0])))
