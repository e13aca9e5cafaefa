"""Behaviour of the stream detectors on exact and noisy synthetic scans."""

import math

import numpy as np
import pytest

import gradedge as ge
from gradedge import geometry
from tests.helpers import plane_ranges, ray_polygon

GAMMA = np.radians(0.25)
NAMES = ["gradient", "planar", "unscented"]  # the filters of the paper; baselines: test_baselines.py


def _var(r, sigma=1e-4):
    return np.full(np.shape(r), sigma**2)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("gamma_deg", [0.1, 0.25, 1.0])
def test_noise_free_plane_at_any_orientation_gives_no_feature(name, gamma_deg):
    gamma = np.radians(gamma_deg)
    rng = np.random.default_rng(20)
    for _ in range(10):
        normal = rng.uniform(-np.pi, np.pi)
        dist = rng.uniform(2.0, 40.0)
        # bearings within ±70° of the normal: incidence up to 70°
        b = normal + np.arange(-70.0, 70.0, gamma_deg) * np.pi / 180
        r = plane_ranges(dist, normal, b)
        res = ge.detect(r, _var(r), gamma, detector=name)
        assert res.indices.size == 0
        assert np.all(res.phase[3:] == 2)


@pytest.mark.parametrize("name", NAMES)
def test_polygon_room_seen_from_inside_gives_a_feature_at_each_corner(name):
    bearings = np.arange(1440) * GAMMA
    vertices = np.array([[-8.0, -6.0], [12.0, -5.0], [10.0, 9.0], [-7.0, 7.0], [-9.0, 1.0]])
    origin = np.array([1.0, 0.5])
    r = ray_polygon(vertices, origin, bearings)
    res = ge.detect(r, _var(r), GAMMA, detector=name)
    corners = np.mod(np.arctan2(*(vertices - origin).T[::-1]), 2 * np.pi) / GAMMA
    assert res.indices.size == len(vertices)
    for c in corners:
        assert np.min(np.abs(res.indices - c)) <= 1.0


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("near,far", [(10.0, 20.0), (20.0, 10.0), (5.0, 5.5)])
def test_jump_between_surfaces_is_noted_at_the_first_sample_after_it(name, near, far):
    b = np.arange(-100, 100) * GAMMA
    r = np.where(b < 0, plane_ranges(near, 0.0, b), plane_ranges(far, 0.2, b))
    res = ge.detect(r, _var(r), GAMMA, detector=name)
    jump = int(np.argmax(b >= 0))
    assert res.indices.tolist() == [jump]
    (event,) = res.events
    assert event.last_index == jump - 1 and event.next_index == jump
    assert event.last_range == r[jump - 1] and event.next_range == r[jump]
    assert event.near_index == (jump - 1 if near < far else jump)
    assert event.D > event.gate == ge.make_detector(name, GAMMA).gate


@pytest.mark.parametrize("name", ["gradient", "unscented"])
@pytest.mark.parametrize("width", [2, 3, 4, 5])
def test_both_sides_of_a_narrow_trunk_are_found(name, width):
    b = np.arange(-100, 100) * GAMMA
    wall = plane_ranges(20.0, 0.0, b)
    # A faceted trunk at 10 m whose silhouette spans `width` samples (a trunk of
    # radius 0.2 m at 10 m spans 4–5 samples at 0.25°).
    radius = 10.0 * np.sin(width * GAMMA / 2)
    theta = np.linspace(0, 2 * np.pi, 256, endpoint=False)
    trunk = ray_polygon(np.column_stack([10.0 + radius * np.cos(theta), radius * np.sin(theta)]), [0.0, 0.0],
                        b - GAMMA / 2 if width % 2 == 0 else b)
    r = np.minimum(wall, trunk)
    hit = np.flatnonzero(np.isfinite(trunk))
    assert hit.size == width and np.all(np.diff(hit) == 1)
    # exact ranges, but the variance of a real sensor (1 cm): the roundness of the
    # trunk is then no feature, its two sides are
    res = ge.detect(r, _var(r, 0.01), GAMMA, detector=name)
    assert res.indices.tolist() == [hit[0], hit[-1] + 1]


@pytest.mark.parametrize("name", NAMES)
def test_any_chunking_gives_the_same_events_on_line(name):
    rng = np.random.default_rng(21)
    bearings = np.arange(1440) * GAMMA
    r = ray_polygon([[-8, -6], [12, -5], [10, 9], [-7, 7]], [1.0, 0.5], bearings)
    sigma = 0.01
    z = r + rng.normal(0, sigma, r.size)
    z[[50, 51, 400, 900]] = [np.nan, np.inf, -np.inf, 1e9]
    var = _var(z, sigma)
    whole = ge.detect(z, var, GAMMA, detector=name).events
    assert len(whole) > 4
    det = ge.make_detector(name, GAMMA, range_max=80.0)
    one = []
    for i, (zi, vi) in enumerate(zip(z, var)):
        event = det.update(zi, vi)
        if event is not None:
            assert event.index == i  # returned by the call that delivered the sample
            one.append(event)
    det.reset()
    chunked = []
    cuts = np.sort(rng.choice(np.arange(1, z.size), 40, replace=False))
    for a, b in zip(np.r_[0, cuts], np.r_[cuts, z.size]):
        chunked.extend(det.feed(z[a:b], var[a:b]))
    det2 = ge.make_detector(name, GAMMA, range_max=80.0)
    # repr: events of NaN samples carry range=nan, which is never == itself
    assert repr(one) == repr(chunked) == repr(det2.feed(z, var))
    # detect() with the same limits gives the same events as the stream
    assert repr(ge.detect(z, var, GAMMA, detector=name, range_max=80.0).events) == repr(one)
    # 1e9 m is valid without a range_max: only the events it touches differ
    assert repr([e for e in whole if e.index < 900]) == repr([e for e in one if e.index < 900])


def test_gaps_and_resumes_carry_both_sides():
    r = np.full(20, 10.0)
    r[8:11] = np.inf
    res = ge.detect(r, _var(r), GAMMA)
    gap, resume = res.of_kind("gap"), res.of_kind("resume")
    assert [(e.index, e.last_index, e.next_index) for e in gap] == [(8, 7, None)]
    assert [(e.index, e.last_index, e.next_index) for e in resume] == [(11, None, 11)]
    assert gap[0].near_index == 7 and resume[0].near_index == 11
    assert res.indices.size == 0


def _long_noisy_plane(sigma, seed=22):
    rng = np.random.default_rng(seed)
    b = np.arange(-200, 200) * GAMMA
    one_pass = np.append(plane_ranges(10.0, 0.0, b), np.nan)  # 401 samples a pass
    truth = np.tile(one_pass, 250)  # 10⁵ samples
    return truth + rng.normal(0.0, sigma, truth.size)


def _nis(z, d, s, mask):
    return np.mean(((z - d) ** 2 / s)[mask])


def test_filter_is_consistent_on_a_long_noisy_plane():
    """(z − nearer predicted bound)² / s averages 1 within 5 % while tracks run.

    This holds for the notes' "nearer" rule at 2 mm; at 1 cm it measures 1.11 and
    at 3 cm 1.18 (the selection bias explained in GradientEdgeDetector), which the
    benchmark reports and the next test shows the default "both" rule removes.
    """
    sigma = 0.002
    z = _long_noisy_plane(sigma)
    res = ge.detect(z, _var(z, sigma), GAMMA, update="nearer", gate=9.0)  # the paper's 3σ gate
    running = res.phase == 2
    nearer_minus = np.abs(z - res.d_minus) <= np.abs(z - res.d_plus)
    d = np.where(nearer_minus, res.d_minus, res.d_plus)
    s = np.where(nearer_minus, res.s_minus, res.s_plus)
    assert running.sum() > 95_000
    assert abs(_nis(z, d, s, running) - 1.0) < 0.05
    # Every gated sample has a finite D; the false-alarm rate is of the order of
    # the 0.27 % Gaussian tail (measured 0.44 %, see the benchmark).
    assert np.all(np.isfinite(res.D[res.phase > 0]))
    rate = res.indices.size / running.sum()
    assert 0.002 < rate < 0.006, rate


@pytest.mark.parametrize("sigma", [0.002, 0.01, 0.03])
def test_two_state_reading_keeps_the_minus_filter_consistent(sigma):
    z = _long_noisy_plane(sigma, seed=25)
    res = ge.detect(z, _var(z, sigma), GAMMA)  # the default rule is "both"
    running = (res.phase == 2) & np.isfinite(res.s_minus)
    assert abs(_nis(z, res.d_minus, res.s_minus, running) - 1.0) < 0.05
    rate = res.indices.size / running.sum()
    assert rate < 0.0027, rate  # below the single-prediction Gaussian tail: the gate is an interval


def test_update_rule_is_validated_and_reported():
    with pytest.raises(ValueError, match="update"):
        ge.GradientEdgeDetector(GAMMA, update="mean")
    assert ge.GradientEdgeDetector(GAMMA, update="both").config()["update"] == "both"


def test_unscented_and_ekf_predict_the_same_bounds_when_p_is_small():
    det_e = ge.GradientEdgeDetector(GAMMA)
    det_u = ge.UnscentedGradientDetector(GAMMA)
    x = tuple(plane_ranges(10.0, 0.3, np.arange(3) * GAMMA) * (1 + np.array([0, 1e-4, -1e-4])))
    P = tuple(tuple(1e-10 * (i == j) for j in range(3)) for i in range(3))
    for which in ("minus", "plus"):
        (xe, Pe), (xu, Pu) = det_e._predict(which, x, P), det_u._predict(which, x, P)
        np.testing.assert_allclose(xe, xu, rtol=1e-9)
        np.testing.assert_allclose(Pe, Pu, rtol=1e-3, atol=1e-16)
    d = geometry.range_bounds(*x, GAMMA)
    assert det_e._predict("minus", x, P)[0][2] == pytest.approx(float(d[0]), rel=1e-12)
    assert det_e._predict("plus", x, P)[0][2] == pytest.approx(float(d[1]), rel=1e-12)


def test_class_prediction_matches_the_vectorised_model():
    from gradedge import model
    det = ge.GradientEdgeDetector(GAMMA)
    rng = np.random.default_rng(23)
    for _ in range(50):
        x = 10 + rng.normal(0, 0.02, 3)
        A = rng.normal(0, 1e-3, (3, 3))
        P = A @ A.T
        for which, J in (("minus", model.jacobian_minus), ("plus", model.jacobian_plus)):
            xp, Pp = det._predict(which, tuple(x), tuple(map(tuple, P)))
            Jx = J(x, GAMMA)
            np.testing.assert_allclose(Pp, Jx @ P @ Jx.T, rtol=1e-9, atol=1e-18)  # Eq. 7
            np.testing.assert_allclose(xp, (model.F_minus if which == "minus" else model.F_plus)(x, GAMMA), rtol=1e-13)


def test_gate_trace_is_the_applied_gate():
    rng = np.random.default_rng(24)
    b = np.arange(-200, 200) * GAMMA
    z = plane_ranges(10.0, 0.3, b) + rng.normal(0, 0.01, b.size)
    res = ge.detect(z, _var(z, 0.01), GAMMA, gate=9.0)
    running = res.phase == 2
    low = np.minimum(res.d_minus, res.d_plus)
    s_low = np.where(res.d_minus <= res.d_plus, res.s_minus, res.s_plus)
    np.testing.assert_allclose(res.lower[running], (low - 3 * np.sqrt(s_low))[running])
    outside = (z < res.lower) | (z > res.upper)
    # a sample outside the drawn envelope is exactly a sample whose D broke the gate
    np.testing.assert_array_equal(np.flatnonzero(outside & (res.phase > 0)), res.indices)
    assert math.isnan(res.D[0]) and res.phase[0] == 0


def test_the_gradient_detectors_defaults_are_a_4_sigma_gate_over_the_whole_range():
    assert ge.GradientEdgeDetector(GAMMA).config() == {"detector": "gradient", "angle_increment": GAMMA, "gate": 16.0,
                                                      "range_min": 0.0, "range_max": math.inf, "update": "both"}


@pytest.mark.skipif(not ge.stream.KERNEL_BUILT, reason="the compiled kernel is not built")
def test_the_compiled_kernel_gets_the_update_rule():
    # kernel="c" explicitly (make mutate forces GRADEDGE_KERNEL=python): a noisy room,
    # where the two rules' traces differ
    rng = np.random.default_rng(3)
    b = np.arange(720) * GAMMA
    r = ray_polygon([(-6.0, -4.0), (7.0, -5.0), (6.0, 6.0), (-5.0, 5.0)], (0.0, 0.0), b) + rng.normal(0, 0.01, b.size)
    v = _var(r, 0.01)
    runs = {(u, k): ge.GradientEdgeDetector(GAMMA, update=u, kernel=k).run(r, v)
            for u in ("both", "nearer") for k in ("c", "python")}
    assert not np.array_equal(runs["both", "python"].s_plus, runs["nearer", "python"].s_plus, equal_nan=True)
    for u in ("both", "nearer"):
        c, py = runs[u, "c"], runs[u, "python"]
        assert [repr(e) for e in c.events] == [repr(e) for e in py.events]
        np.testing.assert_array_equal(c.s_plus, py.s_plus)
        np.testing.assert_array_equal(c.D, py.D)


@pytest.mark.parametrize("update", ["both", "nearer"])
@pytest.mark.parametrize("kernel", ["python", "auto"])
def test_a_sample_whose_D_overflows_is_no_feature_and_starts_the_next_track(update, kernel):
    # v² overflows at z = 1e200 m (valid: range_max is inf): no feature and no trace
    # there, and the track starts afresh from that sample, as a stream starting there does
    r = np.r_[np.full(8, 10.0), 1e200, np.full(6, 10.0)]
    v = _var(r)
    res = ge.GradientEdgeDetector(GAMMA, update=update, kernel=kernel).run(r, v)
    fresh = ge.GradientEdgeDetector(GAMMA, update=update, kernel=kernel).run(r[8:], v[8:])
    assert res.indices.size == 0 and res.events == [] and res.phase[7] == 2 and res.phase[8] == 0
    assert res.phase[8:].tolist() == fresh.phase.tolist() and 2 in fresh.phase.tolist()
    np.testing.assert_array_equal(res.D[8:], fresh.D)


def test_a_bound_at_exact_and_extreme_denominators():
    # the one-bound prediction of the Python class (footnote 4: None where singular) on
    # constructed states: D⁻ = x1 (1 + 2 c2) − 2 x2 c1 exactly 1, f⁻ exactly 0, and D⁻²
    # under- and overflowing while f⁻ is an ordinary range
    det = ge.GradientEdgeDetector(GAMMA, kernel="python")
    c1, k = det._c1, 1.0 + 2.0 * det._c2
    P = ((1e-4, 0.0, 0.0), (0.0, 1e-4, 0.0), (0.0, 0.0, 1e-4))
    x0 = 1.0 / k
    assert x0 * k == 1.0  # so D⁻ = x0 k − 0 is exactly 1 and f⁻ = x3 N⁻' exactly
    (_, _, f), _ = det._predict("minus", (x0, 0.0, 10.0), P)
    assert f == 10.0 * (2.0 * x0 * c1)
    assert det._predict("minus", (10.0, 10.0, 0.0), P) is None  # f⁻ = 0: at the sensor
    assert det._predict("minus", (1e-165, 1e-165, 1.0), P) is None  # D⁻² underflows to 0
    x1 = math.nextafter(2.0 * 1e160 * c1, math.inf)  # N⁻' one ulp below 0, D⁻ ≈ −1e160
    assert det._predict("minus", (1e160, x1, 1e16), P) is None  # D⁻² overflows, f⁻ ≈ 3 m
