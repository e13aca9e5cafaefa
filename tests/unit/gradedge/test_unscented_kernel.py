"""The compiled unscented kernel (kind "unscented" of gradedge._kernel) against the
Python UnscentedGradientDetector, bit for bit: events field by field and every trace
float by its bits, as tests/unit/gradedge/test_kernel.py does for the gradient and planar kinds.
The C-side tests skip when the extension is not built."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import gradedge as ge
import gradedge.stream as gdet
import gradedge.unscented as gun
from tests.helpers import ray_polygon, examples
from tests.unit.gradedge.test_kernel import (GAMMA, _spliced, assert_same_events, assert_same_result, limits,
                               noisy_wall, ranges, variances)

U = ge.UnscentedGradientDetector
RULES = ["both", "nearer"]
needs_c = pytest.mark.skipif(gdet._kernel is None, reason="gradedge._kernel is not built (no C compiler at install)")


def compare_run(rule, r, v, gamma=GAMMA, **config):
    py, c = U(gamma, update=rule, kernel="python", **config), U(gamma, update=rule, kernel="c", **config)
    assert py.kernel == "python" and c.kernel == "c"
    a, b = py.run(r, v), c.run(r, v)
    assert_same_result(a, b)
    return a


def test_kernel_choice():
    assert U(GAMMA).kernel == ge.KERNEL
    assert U(GAMMA, kernel="python").kernel == "python"

    class Weighted(U):  # a weighted centre point: Python only
        kappa = 1.0

    assert Weighted(GAMMA).kernel == "python"

    class Tweaked(U):
        def _principal_axes(self, P):
            return super()._principal_axes(P)

    assert Tweaked(GAMMA).kernel == "python"
    if gdet._kernel is not None:
        with pytest.raises(ValueError, match="kappa"):
            Weighted(GAMMA, kernel="c")
        with pytest.raises(ValueError, match="_principal_axes"):
            Tweaked(GAMMA, kernel="c")


@needs_c
@pytest.mark.parametrize("rule", RULES)
@pytest.mark.parametrize("sigma", [0.002, 0.01, 0.03])
def test_noisy_wall_stream(rule, sigma, monkeypatch):
    calls = []
    original = U._predict
    monkeypatch.setattr(U, "_predict", lambda self, *a: calls.append(1) or original(self, *a))
    z, v = noisy_wall(12_000, sigma, 1)
    c = U(GAMMA, update=rule, kernel="c", gate=9.0)
    monkeypatch.undo()
    res = compare_run(rule, z, v, gate=9.0)
    assert len(res.of_kind("gap")) > 20
    b = c.run(z, v)
    assert_same_result(res, b)
    # the C side hands a few bounds (the first of a track) back to Python, not most
    assert 0 < len(calls) < z.size // 4


@needs_c
@pytest.mark.parametrize("rule", RULES)
def test_noisy_rooms_with_limits(rule):
    rng = np.random.default_rng(7)
    bearings = np.arange(1440) * GAMMA
    verts = np.array([[-8.0, -6.0], [12.0, -5.0], [10.0, 9.0], [-7.0, 7.0], [-9.0, 1.0]])
    for seed in range(6):
        origin = rng.uniform(-2, 2, 2)
        sigma = 0.01 * (1 + seed % 3)
        r = ray_polygon(verts, origin, bearings) + rng.normal(0, sigma, bearings.size)
        compare_run(rule, r, np.full(r.size, sigma**2), range_min=0.5, range_max=9.0 + seed)


@needs_c
@pytest.mark.parametrize("rule", RULES)
def test_fr079(rule, fr079):
    import gradedge.io as gio

    scans = list(gio.open_scans(fr079))[::40]
    s0 = scans[0]
    py = U(s0.angle_increment, update=rule, kernel="python", range_min=s0.range_min, range_max=s0.range_max)
    c = U(s0.angle_increment, update=rule, kernel="c", range_min=s0.range_min, range_max=s0.range_max)
    features = 0
    for scan in scans:
        a, b = py.run(scan.ranges, scan.variances), c.run(scan.ranges, scan.variances)
        assert_same_result(a, b)
        features += a.indices.size
    assert features > 50
    py.reset(), c.reset()
    for scan in scans[::3]:
        assert_same_events(py.feed(scan.ranges, scan.variances), c.feed(scan.ranges, scan.variances))


@pytest.fixture(scope="module")
def simulated_scans():
    import gradedge.scenes as scenes
    import gradedge.sim as sim

    scene = scenes.load("paper_outdoor")
    ladar = sim.Ladar(noise="amcw")
    rng = np.random.default_rng(11)
    with sim.World(scene) as world:
        return [ladar.scan(world, pose, rng=rng) for pose in scene.poses[:4]]


@needs_c
@pytest.mark.parametrize("rule", RULES)
def test_simulated_scans(simulated_scans, rule):
    for scan in simulated_scans:
        compare_run(rule, scan.ranges, scan.variances, scan.angle_increment, range_min=scan.range_min,
                    range_max=scan.range_max)


@needs_c
@pytest.mark.parametrize("rule", RULES)
@settings(max_examples=examples(40), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_fuzzed_runs_are_identical(rule, data):
    r, v = _spliced(data)
    lo, hi = data.draw(limits)
    gate = data.draw(st.sampled_from([16.0, 1e-6, 4.0, 1e6]))
    compare_run(rule, r, v, range_min=lo, range_max=hi, gate=gate)


@needs_c
@pytest.mark.parametrize("rule", RULES)
@settings(max_examples=examples(40), deadline=None)
@given(stream=st.lists(st.tuples(ranges, variances), max_size=80), lim=limits)
def test_fuzzed_updates_are_identical(rule, stream, lim):
    py = U(GAMMA, update=rule, kernel="python", range_min=lim[0], range_max=lim[1])
    c = U(GAMMA, update=rule, kernel="c", range_min=lim[0], range_max=lim[1])
    a = [py.update(z, var) for z, var in stream]
    b = [c.update(z, var) for z, var in stream]
    assert [x is None for x in a] == [x is None for x in b]
    assert_same_events([x for x in a if x is not None], [x for x in b if x is not None])


@needs_c
def test_an_error_in_the_python_step_propagates(monkeypatch):
    def broken(self, which, x, P):
        raise RuntimeError("boom")

    monkeypatch.setattr(U, "_predict", broken)
    det = U(GAMMA, kernel="c")
    z, v = noisy_wall(400, 0.01, 4)
    with pytest.raises(RuntimeError, match="boom"):
        det.run(z, v)
    with pytest.raises(RuntimeError, match="boom"):
        det.feed(z, v)


def test_eigh_fallback_is_reached_from_c():
    """The closed form declines (returns None) for a diagonal-like P with repeated
    eigenvalues: the case the kernel hands back to Python."""
    assert gun._eigh3(1.0, 1e-20, 0.0, 1.0, 0.0, 2.0) is None
    assert not math.isnan(gun._eigh3(3.0, 1.0, 0.5, 2.0, 0.2, 1.0)[0][0])
