"""Eqs. 1–3 and the gradient change: closed forms against construction and sympy."""

import numpy as np
import pytest

from gradedge import geometry
from tests.helpers import plane_ranges


def _points(d, gamma):
    """Points A, B, E (and the next ray's direction) of three ranges at 0, γ, 2γ."""
    th = np.arange(3) * gamma
    pts = np.asarray(d)[:, None] * np.column_stack([np.cos(th), np.sin(th)])
    return pts, np.array([np.cos(3 * gamma), np.sin(3 * gamma)])


def _intersect_by_construction(d, gamma, gradient_factor):
    """Build the local frame along AB, the line through E with gradient
    ``gradient_factor * Δ`` in that frame, and intersect it with the next ray by
    solving the 2×2 system E + s w = t r̂."""
    (A, B, E), ray = _points(d, gamma)
    u = (B - A) / np.linalg.norm(B - A)
    n = np.array([-u[1], u[0]])
    b = E - B
    delta = (b @ n) / (b @ u)
    w = u + gradient_factor * delta * n
    t, s = np.linalg.solve(np.column_stack([ray, -w]), E)
    return t if t > 0 else np.inf


def _near_smooth_triples(rng, count):
    """Ranges to random gently curved surfaces: points on circles of large radius."""
    out = []
    while len(out) < count:
        gamma = np.radians(rng.uniform(0.05, 3.0))
        dist = rng.uniform(2.0, 60.0)
        normal = rng.uniform(-1.2, 1.2)  # incidence up to ~69°
        th = np.arange(3) * gamma
        d = plane_ranges(dist, normal, th)
        # bend the surface: a relative perturbation of the order of the sample spacing
        d = d * (1.0 + rng.normal(0.0, 0.3 * gamma, 3))
        if np.all(np.isfinite(d)):
            out.append((d, gamma))
    return out


def test_bounds_equal_construction_on_random_near_smooth_triples():
    rng = np.random.default_rng(1)
    worst = 0.0
    checked = 0
    for d, gamma in _near_smooth_triples(rng, 3000):
        dm, dp = geometry.range_bounds(*d, gamma)
        for closed, factor in ((dm, 0.0), (dp, 2.0)):
            direct = _intersect_by_construction(d, gamma, factor)
            if np.isfinite(direct) and direct < 1e3:
                worst = max(worst, abs(closed - direct) / direct)
                checked += 1
            else:
                assert not np.isfinite(closed) or closed > 1e3 * 0.5
    assert checked > 5000
    assert worst < 1e-9, worst


@pytest.mark.parametrize("gamma_deg", [0.05, 0.25, 1.0, 3.0])
def test_both_bounds_equal_eq1_on_planes_at_any_orientation(gamma_deg):
    gamma = np.radians(gamma_deg)
    rng = np.random.default_rng(2)
    for _ in range(300):
        dist = rng.uniform(1.0, 50.0)
        normal = rng.uniform(-1.3, 1.3)
        th0 = rng.uniform(-0.2, 0.2)
        d = plane_ranges(dist, normal, th0 + np.arange(4) * gamma)
        eq1 = geometry.plane_prediction(d[1], d[2], gamma)
        dm, dp = geometry.range_bounds(d[0], d[1], d[2], gamma)
        np.testing.assert_allclose(eq1, d[3], rtol=1e-9)
        np.testing.assert_allclose(dm, d[3], rtol=1e-8)
        np.testing.assert_allclose(dp, d[3], rtol=1e-8)
        assert abs(geometry.gradient_change(*d[:3], gamma)) < 1e-6


def test_printed_eq2_fails_the_plane_check_and_the_corrected_one_passes():
    gamma = np.radians(0.5)
    d = plane_ranges(10.0, 0.4, np.arange(4) * gamma)
    c1, c2 = np.cos(gamma), np.cos(2 * gamma)
    printed = (2 * d[0] - d[1]) * d[2] / (d[0] - 2 * d[1] * c1 + 2 * d[0] * c2)
    corrected, _ = geometry.range_bounds(d[0], d[1], d[2], gamma)
    # The lost cos γ costs about d γ², small per sample but systematic.
    assert abs(printed - d[3]) > 5e-4
    assert abs(corrected - d[3]) < 1e-11


def test_gradient_change_sign_and_frame_independence():
    gamma = np.radians(1.0)
    # A concave corner seen from inside (the surface turns towards the sensor): Δ < 0.
    room = plane_ranges(10.0, 0.0, np.arange(2) * gamma)
    towards = np.append(room, 0.99 * plane_ranges(10.0, 0.0, 2 * gamma))
    away = np.append(room, 1.01 * plane_ranges(10.0, 0.0, 2 * gamma))
    assert geometry.gradient_change(*towards, gamma) < 0
    assert geometry.gradient_change(*away, gamma) > 0
    # The printed expression equals the gradient of BE in the frame along AB, with
    # y_s pointing away from the sensor, whatever the bearing of the first sample.
    for offset in (0.0, 0.7, -2.0):
        (A, B, E), _ = _points(away, gamma)
        rot = np.array([[np.cos(offset), -np.sin(offset)], [np.sin(offset), np.cos(offset)]])
        A, B, E = A @ rot.T, B @ rot.T, E @ rot.T
        u = (B - A) / np.linalg.norm(B - A)
        y_s = np.array([u[1], -u[0]])  # clockwise normal: away from the sensor
        assert (-(A @ y_s)) < 0  # the sensor is on the negative side of the line AB
        b = E - B
        np.testing.assert_allclose(geometry.gradient_change(*away, gamma), (b @ y_s) / (b @ u), rtol=1e-9)


def test_singular_bounds_are_inf():
    gamma = np.radians(1.0)
    # A line parallel to the next ray: Eq. 1's denominator vanishes.
    d0 = 10.0
    d1 = 2 * d0 * np.cos(gamma)
    assert geometry.plane_prediction(d0, d1, gamma) == np.inf
    # Behind the sensor: a surface receding faster than the ray can follow.
    assert geometry.plane_prediction(10.0, 25.0, gamma) == np.inf
    # d⁻'s line (through E, parallel to AB) meets the next ray behind the sensor.
    dm, dp = geometry.range_bounds(10.0, 17.0, 12.0, gamma)
    assert dm == np.inf
    assert np.isfinite(geometry.range_bounds(10.0, 10.0, 10.0, gamma)[0])


def test_vectorised_matches_scalar():
    rng = np.random.default_rng(3)
    gamma = np.radians(0.25)
    d = 10 + rng.normal(0, 0.05, (50, 3))
    dm, dp = geometry.range_bounds(d[:, 0], d[:, 1], d[:, 2], gamma)
    assert dm.shape == dp.shape == (50,)
    for i in range(50):
        m, p = geometry.range_bounds(*d[i], gamma)
        assert m == dm[i] and p == dp[i]


def test_eq3_terms_sum_to_denominator_and_reproduce_printed_eq3():
    rng = np.random.default_rng(4)
    gamma = np.radians(0.7)
    c1, c2 = np.cos(gamma), np.cos(2 * gamma)
    for d0, d1, d2 in 10 + rng.normal(0, 0.1, (100, 3)):
        R, S, T, U = geometry.eq3_terms(d0, d1, d2, gamma)
        num, G = geometry.plus_terms(d0, d1, d2, c1, c2)
        np.testing.assert_allclose(R + S + T + U, G, rtol=1e-12)
        dm, dp = geometry.range_bounds(d0, d1, d2, gamma)
        printed_form = dm + (2 * d2 * (d0**2 + d1**2 - 2 * d0 * d1 * c1)
                             / (d0 - 2 * d1 * c1 + 2 * d0 * c2)
                             * (2 * d0 * d2 * c1 - d0 * d1 - d1 * d2) / (R + S + T + U))
        if np.isfinite(dp):
            np.testing.assert_allclose(printed_form, dp, rtol=1e-9)


def _is_zero_trig(sp, expr, g):
    """Exact zero test: expand multiple angles, write c = cos γ, s = sin γ, and reduce
    the numerator modulo s² + c² − 1 (much faster than sympy.simplify here)."""
    c, s = sp.symbols("c s")
    expr = sp.expand_trig(expr).subs({sp.sin(g): s, sp.cos(g): c})
    num, _ = sp.fraction(sp.together(expr))
    return sp.rem(sp.expand(num), s**2 + c**2 - 1, s) == 0


@pytest.mark.slow
def test_closed_forms_symbolically():
    sp = pytest.importorskip("sympy")
    d0, d1, d2, g = sp.symbols("d0 d1 d2 gamma", positive=True)
    e = lambda a: sp.Matrix([sp.cos(a), sp.sin(a)])  # noqa: E731
    A, B, E, ray = d0 * e(0), d1 * e(g), d2 * e(2 * g), e(3 * g)
    cross = lambda p, q: p[0] * q[1] - p[1] * q[0]  # noqa: E731
    a, b = B - A, E - B
    u_dir, n_dir = a, sp.Matrix([-a[1], a[0]])  # unnormalised frame along AB
    delta = (b.dot(n_dir)) / (b.dot(u_dir))
    c1, c2 = sp.cos(g), sp.cos(2 * g)
    for factor, terms in ((0, geometry.minus_terms), (2, geometry.plus_terms)):
        w = u_dir + factor * delta * n_dir
        t = cross(E, w) / cross(ray, w)
        num, den = terms(d0, d1, d2, c1, c2)
        assert _is_zero_trig(sp, t - num / den, g)
    # A deliberately wrong form (the printed Eq. 2) must fail the same check.
    printed = (2 * d0 - d1) * d2 / (d0 - 2 * d1 * c1 + 2 * d0 * c2)
    assert not _is_zero_trig(sp, cross(E, a) / cross(ray, a) - printed, g)
    # Eq. 1: the line AB meets the ray at 2γ at d0 d1 / (2 d0 cos γ − d1).
    eq1 = cross(B, B - A) / cross(e(2 * g), B - A)
    assert _is_zero_trig(sp, eq1 - d0 * d1 / (2 * d0 * c1 - d1), g)
    # The printed Δ, with its sign convention: (a × b) / (−a · b).
    printed_delta = ((d0 * d1 + d1 * d2 - 2 * d0 * d2 * c1) * sp.sin(g)
                     / (d1**2 - d0 * d1 * c1 - d1 * d2 * c1 + d0 * d2 * sp.cos(2 * g)))
    assert _is_zero_trig(sp, printed_delta - cross(a, b) / (-a.dot(b)), g)


def test_a_wall_nearer_than_a_metre_is_predicted_like_any_other():
    # every range below 1 m: a prediction in (0, 1] m is a range like any other
    gamma = np.radians(0.5)
    d = plane_ranges(0.4, 0.3, np.arange(3) * gamma)
    assert np.all(d < 1.0)
    assert geometry.plane_prediction(d[0], d[1], gamma) == pytest.approx(d[2], rel=1e-12)


def test_a_prediction_at_the_sensor_or_of_a_unit_denominator():
    gamma = np.radians(0.25)
    c1 = np.cos(gamma)
    # a zero first range: the "plane" runs through the sensor and meets the next ray at
    # t = 0, which is no range (footnote 4: +inf); so do two zero ranges (0/0)
    assert geometry.plane_prediction(0.0, 5.0, gamma) == np.inf
    assert geometry.plane_prediction(0.0, 0.0, gamma) == np.inf
    # d⁻ = d2 (2 d0 c1 − d1) / D⁻ is 0 at d2 = 0: again no range
    assert geometry.range_bounds(10.0, 10.0, 0.0, gamma)[0] == np.inf
    # 2 d0 c1 − d1 is exactly 1 for d0 = 1, d1 = 2 c1 − 1 (Sterbenz: no rounding), so
    # Eq. 1 is d0 d1 / 1 = d1 exactly
    d1 = 2.0 * c1 - 1.0
    assert 2.0 * 1.0 * c1 - d1 == 1.0
    assert geometry.plane_prediction(1.0, d1, gamma) == d1


def test_the_gradient_change_of_a_right_angle_and_of_coincident_points():
    # Δ's denominator is −a·b: zero where AB ⊥ BE.  A = 0, B = cos γ at γ, E = 1 at 2γ
    # is a right angle at B (Thales), and the products cancel exactly: Δ = +inf
    gamma = np.radians(1.0)
    c1 = float(np.cos(gamma))
    assert geometry.gradient_change(0.0, c1, 1.0, gamma) == np.inf
    assert np.isnan(geometry.gradient_change(0.0, 0.0, 0.0, gamma))  # coincident: 0/0


def test_ranges_and_gamma_of_any_float_dtype_are_computed_in_float64():
    # float32 input (a sensor driver's dtype) gives exactly the float64 result of the
    # same values: products of two float32 arrays would round in float32
    rng = np.random.default_rng(8)
    d = (10.0 + rng.normal(0.0, 0.3, (3, 50))).astype(np.float32)
    gamma = np.float32(np.radians(0.25))
    d64, gamma64 = d.astype(np.float64), np.float64(gamma)
    np.testing.assert_array_equal(geometry.plane_prediction(d[0], d[1], gamma64),
                                  geometry.plane_prediction(d64[0], d64[1], gamma64))
    np.testing.assert_array_equal(geometry.plane_prediction(d64[0], d64[1], gamma),
                                  geometry.plane_prediction(d64[0], d64[1], gamma64))
    for f in (geometry.gradient_change, geometry.range_bounds, geometry.eq3_terms):
        for args in ((*d, gamma64), (*d64, gamma)):
            got, want = f(*args), f(*d64, gamma64)
            np.testing.assert_array_equal(np.asarray(got), np.asarray(want), err_msg=f.__name__)
            assert np.asarray(got).dtype == np.float64
