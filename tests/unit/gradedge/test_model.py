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
    worst = 0.0
    for x in _states(rng, 200, gamma):
        analytic = J(x, gamma)
        # Central differences with one Richardson step: error O(h⁴), so the
        # comparison is limited by the Jacobian, not by the difference quotient.
        def central(step):
            return np.column_stack([(F(x + step[j] * np.eye(3)[j], gamma) - F(x - step[j] * np.eye(3)[j], gamma))
                                    / (2 * step[j]) for j in range(3)])
        h = 1e-5 * np.abs(x)
        numeric = (4.0 * central(h / 2) - central(h)) / 3.0
        scale = np.abs(analytic).max()
        if not np.isfinite(scale) or scale > 1e6:
            continue  # next to a pole the difference quotient is meaningless
        worst = max(worst, np.abs(analytic - numeric).max() / scale)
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
