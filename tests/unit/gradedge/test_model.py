"""Eqs. 4–5 and the Jacobians of Eq. 7 against central finite differences."""

import numpy as np
import pytest

from gradedge import geometry, model


def _states(rng, n, gamma):
    base = rng.uniform(3.0, 40.0, n)
    return base[:, None] * (1.0 + rng.normal(0.0, 0.5 * gamma, (n, 3)))


@pytest.mark.parametrize("which", ["minus", "plus"])
@pytest.mark.parametrize("gamma_deg", [0.1, 0.25, 1.0, 3.0])
def test_jacobian_matches_central_differences(which, gamma_deg):
    gamma = np.radians(gamma_deg)
    rng = np.random.default_rng(10)
    F = model.F_minus if which == "minus" else model.F_plus
    J = model.jacobian_minus if which == "minus" else model.jacobian_plus
    x = _states(rng, 200, gamma)  # (200, 3): F and J are vectorised, each state on its own
    analytic = J(x, gamma)
    # Central differences with one Richardson step: error O(h⁴), so the
    # comparison is limited by the Jacobian, not by the difference quotient.
    def central(step):  # step (200, 3): each state's step in each coordinate
        e = np.eye(3)
        return np.stack([(F(x + step[:, j:j + 1] * e[j], gamma) - F(x - step[:, j:j + 1] * e[j], gamma))
                         / (2 * step[:, j:j + 1]) for j in range(3)], axis=-1)
    h = 1e-5 * np.abs(x)
    numeric = (4.0 * central(h / 2) - central(h)) / 3.0
    scale = np.abs(analytic).max(axis=(1, 2))
    use = np.isfinite(scale) & (scale <= 1e6)  # next to a pole the difference quotient is meaningless
    assert use.sum() > 150
    worst = (np.abs(analytic - numeric).max(axis=(1, 2))[use] / scale[use]).max()
    assert worst < 1e-6, worst


def test_F_shifts_state_and_matches_bounds():
    gamma = np.radians(0.5)
    rng = np.random.default_rng(11)
    x = _states(rng, 100, gamma)
    dm, dp = geometry.range_bounds(x[:, 0], x[:, 1], x[:, 2], gamma)
    Fm, Fp = model.F_minus(x, gamma), model.F_plus(x, gamma)
    np.testing.assert_array_equal(Fm[:, :2], x[:, 1:])
    ok = np.isfinite(dm)
    np.testing.assert_allclose(Fm[ok, 2], dm[ok], rtol=1e-14)
    ok = np.isfinite(dp)
    np.testing.assert_allclose(Fp[ok, 2], dp[ok], rtol=1e-14)


def test_jacobian_shift_structure_and_shapes():
    gamma = np.radians(0.25)
    x = np.array([[10.0, 10.01, 10.03], [5.0, 5.0, 5.0]])
    J = model.jacobian_plus(x, gamma)
    assert J.shape == (2, 3, 3)
    np.testing.assert_array_equal(J[:, :2], np.broadcast_to([[0, 1, 0], [0, 0, 1]], (2, 2, 3)))
    with pytest.raises(ValueError, match="last axis of length 3"):
        model.F_minus(np.ones(4), gamma)
    with pytest.raises(ValueError, match="which"):
        model.bound_parts("middle", 1.0, 1.0, 1.0, 1.0, 1.0)


def test_plane_and_gradient_matches_eq1_and_differences():
    rng = np.random.default_rng(12)
    gamma = np.radians(0.25)
    c1 = np.cos(gamma)
    for d0, d1 in 10 + rng.normal(0, 0.05, (100, 2)):
        f, g0, g1 = model.plane_and_gradient(float(d0), float(d1), float(c1))
        assert f == pytest.approx(float(geometry.plane_prediction(d0, d1, gamma)), rel=1e-14)
        h = 1e-5
        num0 = (geometry.plane_prediction(d0 + h, d1, gamma) - geometry.plane_prediction(d0 - h, d1, gamma)) / (2 * h)
        num1 = (geometry.plane_prediction(d0, d1 + h, gamma) - geometry.plane_prediction(d0, d1 - h, gamma)) / (2 * h)
        assert g0 == pytest.approx(float(num0), rel=1e-5) and g1 == pytest.approx(float(num1), rel=1e-5)
    assert model.plane_and_gradient(10.0, 2 * 10.0 * float(c1), float(c1)) is None  # parallel to the next ray
    assert model.plane_and_gradient(10.0, 25.0, float(c1)) is None  # behind the sensor


def test_plane_and_gradient_at_short_zero_and_overflowing_ranges():
    c1 = float(np.cos(np.radians(0.25)))
    # below a metre: a range like any other
    f, g0, g1 = model.plane_and_gradient(0.5, 0.5, c1)
    assert f == 0.25 / (2.0 * 0.5 * c1 - 0.5) and 0.0 < f < 1.0
    # a zero range: the plane through the sensor meets the next ray at 0, no range
    assert model.plane_and_gradient(0.0, 5.0, c1) is None
    assert model.plane_and_gradient(5.0, 0.0, c1) is None
    # the denominator's square overflows (the gradient would be inf/inf)
    assert model.plane_and_gradient(1e160, 1e-10, c1) is None
    # the denominator is fine (~1e150) but d0 d1 overflows: f would be +inf
    d0 = 1e155
    d1 = 2.0 * d0 * c1 - 1e150
    assert 0.0 < (2.0 * d0 * c1 - d1) ** 2 < np.inf and d0 * d1 == np.inf
    assert model.plane_and_gradient(d0, d1, c1) is None


def test_the_minus_bound_at_a_zero_newest_range():
    # f⁻ = x3 N⁻'/D⁻ is linear in x3: at x3 = 0, f⁻ = 0 and ∂f⁻/∂x3 = N⁻'/D⁻ (no 0/0)
    gamma = np.radians(0.25)
    c1, c2 = np.cos(gamma), np.cos(2.0 * gamma)
    x = np.array([10.0, 10.05, 0.0])
    f, grad = model.f_and_gradient("minus", x, gamma)
    n_m, D_m = 2.0 * 10.0 * c1 - 10.05, 10.0 * (1.0 + 2.0 * c2) - 2.0 * 10.05 * c1
    assert f == 0.0 and grad[0] == 0.0 and grad[1] == 0.0
    assert grad[2] == pytest.approx(n_m / D_m, rel=1e-15)
    assert model.bound_parts("minus", 10.0, 10.05, 0.0, float(c1), float(c2))[3][2] == 0.0


def test_a_singular_state_gives_inf_and_nan_without_a_warning():
    # D⁻ = x1 (1 + 2 c2) − 2 x2 c1 is exactly 0 at x1 = c1, x2 = (1 + 2 c2)/2: f⁻ = ±inf,
    # its gradient inf/NaN, and the predicted covariance NaN where it meets them; the
    # filterwarnings setting makes any RuntimeWarning from gradedge a failure
    gamma = 0.01
    c1, k = np.cos(gamma), 1.0 + 2.0 * np.cos(2.0 * gamma)
    x = np.array([c1, k / 2.0, 1.0])
    f, grad = model.f_and_gradient("minus", x, gamma)
    assert f == np.inf and np.isinf(grad[:2]).all() and np.isnan(grad[2])
    x_pred, P_pred = model.predict("minus", x, np.eye(3), gamma)
    assert x_pred[2] == np.inf and np.isnan(P_pred[2]).all() and P_pred[0, 0] == 1.0
    # a covariance at the float limit overflows to inf, also without a warning
    _, P_big = model.predict("minus", np.array([10.0, 10.0, 10.0]), np.eye(3) * 1e308, gamma)
    assert not np.isfinite(P_big[2, 2])


def test_predict_of_a_stack_of_states_is_the_predict_of_each():
    rng = np.random.default_rng(4)
    gamma = np.radians(0.25)
    x = _states(rng, 4, gamma)
    A = rng.normal(0.0, 0.01, (4, 3, 3))
    P = A @ np.swapaxes(A, -1, -2) + 1e-4 * np.eye(3)
    for which in ("minus", "plus"):
        xs, Ps = model.predict(which, x, P, gamma)
        for i in range(4):
            xi, Pi = model.predict(which, x[i], P[i], gamma)
            np.testing.assert_array_equal(xs[i], xi)
            np.testing.assert_allclose(Ps[i], Pi, rtol=1e-14, atol=0.0)


def test_float32_states_are_computed_in_float64():
    rng = np.random.default_rng(6)
    gamma = np.radians(0.25)
    x = _states(rng, 20, gamma).astype(np.float32)
    for which in ("minus", "plus"):
        f32, g32 = model.f_and_gradient(which, x, gamma)
        f64, g64 = model.f_and_gradient(which, x.astype(np.float64), gamma)
        np.testing.assert_array_equal(f32, f64)
        np.testing.assert_array_equal(g32, g64)
    args = [rng.uniform(9.0, 11.0, 20).astype(np.float32) for _ in range(3)] + \
           [rng.uniform(1e-4, 1e-3, 20).astype(np.float32) for _ in range(2)]
    for got, want in zip(model.innovation(*args), model.innovation(*(a.astype(np.float64) for a in args))):
        np.testing.assert_array_equal(got, want)
        assert got.dtype == want.dtype


def test_innovation_at_a_tie_of_both_bounds_and_when_both_are_singular():
    # d⁻ = d⁺ = z: inside the interval, the tie goes to the lower bound, which is d⁻
    v, s, D, nearer = model.innovation(10.0, 10.0, 10.0, 1e-3, 2e-3)
    assert (v, s, D, nearer) == (0.0, 1e-3, 0.0, 0)
    # both singular: the gate is the sensor's whole range, s does not exist
    v, s, D, nearer = model.innovation(10.0, np.inf, np.inf, 1e-3, 2e-3)
    assert v == 0.0 and D == 0.0 and nearer == -1 and np.isnan(s)
    # a zero variance: D = v²/0 is +inf outside the interval, 0/0 = NaN inside, silently
    D = model.innovation([9.0, 10.5], 10.0, 11.0, 0.0, 0.0)[2]
    assert D[0] == np.inf and np.isnan(D[1])
