"""The discrete-time system model of Section 4.1 and its Jacobians.

State ``x(k) = (x1, x2, x3) = (d_i, d_{i+1}, d_{i+2})`` (m).  Eqs. 4–5:

    x±(k+1) = F±(x(k)) = (x2, x3, f±(x1, x2, x3, γ))

with f⁻ the corrected Eq. 2 and f⁺ the closed form of Eq. 3 (see
:mod:`gradedge.geometry` for the derivation).  The observation is the newest range,
``z(k) = C x(k) + w(k)`` with ``C = [0 0 1]`` (the printed ``[0 1 0]`` is applied to
the shifted vector of Eq. 4, i.e. it picks the same component).

The Jacobian of F± has the shift structure

    ∇F = [[0, 1, 0],
          [0, 0, 1],
          [∂f/∂x1, ∂f/∂x2, ∂f/∂x3]].

The functions here are the smooth rational maps, without the footnote-4 handling of
singular bounds (that belongs to :func:`gradedge.geometry.range_bounds` and the
detector): at a zero denominator they return ±inf or NaN.

``bound_parts`` is the one place the derivatives are written; it is plain arithmetic
so that the per-sample filter can call it on Python floats and the vectorised
functions on arrays.

The filter cycle as pure functions on arrays: :func:`predict` (Eqs. 6–7),
:func:`innovation_variance` (Eq. 10), :func:`innovation` (Eqs. 8–11),
:func:`ekf_update` (the EKF update the paper leaves implicit) and :func:`carry`
(footnote 4).  They are the independent reference the detector classes are tested
against (``tests/unit/gradedge/test_filter_pinned.py``); the classes write the same algebra out on
Python floats for speed, and the compiled kernel is bit-identical to the classes, not
to these.
"""

from __future__ import annotations

import numpy as np

__all__ = ["C", "F_minus", "F_plus", "jacobian_minus", "jacobian_plus", "f_and_gradient", "bound_parts",
           "plane_and_gradient", "predict", "innovation_variance", "innovation", "ekf_update", "carry"]

#: Observation matrix: the newest range is the third state.
C = np.array([0.0, 0.0, 1.0])


def plane_and_gradient(d0: float, d1: float, c1: float):
    """Eq. 1 on floats: the next range on the plane through two samples, and its gradient.

    Returns ``(f, ∂f/∂d0, ∂f/∂d1)`` with ``f = d0 d1 / (2 d0 c1 − d1)``, or None where
    the plane is parallel to the next ray, meets it behind the sensor, or is so close
    to that pole that the gradient under- or overflows.  Used by the planar filter
    (its model) and by the gradient filter (the check of a new track's third sample).
    """
    den = 2.0 * d0 * c1 - d1
    den2 = den * den
    if not 0.0 < den2 < float("inf"):
        return None
    f = d0 * d1 / den
    if not 0.0 < f < float("inf"):
        return None
    return f, -d1 * d1 / den2, 2.0 * c1 * d0 * d0 / den2


def bound_parts(which: str, d0, d1, d2, c1, c2):
    """Numerator, denominator and their partial derivatives for f⁻ or f⁺.

    Parameters
    ----------
    which : {"minus", "plus"}
    d0, d1, d2 : float or array
        The state (m).
    c1, c2 : float or array
        cos γ and cos 2γ.

    Returns
    -------
    (num, den, (num_0, num_1, num_2), (den_0, den_1, den_2)) where ``num_j`` is
    ∂num/∂d_j.  Then f = num/den and ∂f/∂d_j = (num_j den − num den_j) / den².
    """
    # N⁻' = 2 d0 c1 − d1 and D⁻ = d0 (1 + 2 c2) − 2 d1 c1 appear in both bounds.
    n_m = 2.0 * d0 * c1 - d1
    k = 1.0 + 2.0 * c2
    D_m = d0 * k - 2.0 * d1 * c1
    if which == "minus":
        # Eq. 2 (corrected): f⁻ = d2 N⁻' / D⁻.
        num = d2 * n_m
        return num, D_m, (2.0 * c1 * d2, -d2, n_m), (k, -2.0 * c1, 0.0 * d2)
    if which != "plus":
        raise ValueError(f"which must be 'minus' or 'plus', got {which!r}")
    # Eq. 3 closed form: f⁺ = d2 M / G, M = 2 L d1 − Q N⁻', G = 2 L (2 d1 c1 − d2) − Q D⁻.
    L = d0 * d0 + d1 * d1 - 2.0 * d0 * d1 * c1
    L0, L1 = 2.0 * d0 - 2.0 * d1 * c1, 2.0 * d1 - 2.0 * d0 * c1
    Q = c1 * d0 * d1 + c1 * d1 * d2 - d1 * d1 - c2 * d0 * d2
    Q0, Q1, Q2 = c1 * d1 - c2 * d2, c1 * d0 + c1 * d2 - 2.0 * d1, c1 * d1 - c2 * d0
    M = 2.0 * L * d1 - Q * n_m
    M0 = 2.0 * L0 * d1 - Q0 * n_m - Q * 2.0 * c1
    M1 = 2.0 * L1 * d1 + 2.0 * L - Q1 * n_m + Q
    M2 = -Q2 * n_m
    e = 2.0 * d1 * c1 - d2
    G = 2.0 * L * e - Q * D_m
    G0 = 2.0 * L0 * e - Q0 * D_m - Q * k
    G1 = 2.0 * L1 * e + 4.0 * L * c1 - Q1 * D_m + 2.0 * Q * c1
    G2 = -2.0 * L - Q2 * D_m
    return d2 * M, G, (d2 * M0, d2 * M1, M + d2 * M2), (G0, G1, G2)


def f_and_gradient(which: str, x, gamma):
    """f± and its gradient (∂f/∂x1, ∂f/∂x2, ∂f/∂x3), vectorised.

    Parameters
    ----------
    which : {"minus", "plus"}
    x : (..., 3) float
        States (m).
    gamma : float
        Angular increment (rad).

    Returns
    -------
    f : (...,) float, grad : (..., 3) float
    """
    x = np.asarray(x, dtype=np.float64)
    if x.shape[-1:] != (3,):
        raise ValueError(f"x must have a last axis of length 3, got shape {x.shape}")
    c1, c2 = np.cos(gamma), np.cos(2.0 * gamma)
    num, den, dn, dd = bound_parts(which, x[..., 0], x[..., 1], x[..., 2], c1, c2)
    with np.errstate(divide="ignore", invalid="ignore"):
        f = num / den
        grad = np.stack([(dn[j] * den - num * dd[j]) / (den * den) for j in range(3)], axis=-1)
    return f, grad


def _shifted(x, f):
    """Eqs. 4–5: the state shifted by one sample, ``f`` its newest range."""
    return np.concatenate([x[..., 1:], f[..., None]], axis=-1)


def _jacobian_of(grad):
    """Eq. 7: the Jacobian of the shift whose last row is ``grad``."""
    J = np.zeros(grad.shape[:-1] + (3, 3))
    J[..., 0, 1] = 1.0
    J[..., 1, 2] = 1.0
    J[..., 2, :] = grad
    return J


def _F(which, x, gamma):
    x = np.asarray(x, dtype=np.float64)
    f, _ = f_and_gradient(which, x, gamma)
    return _shifted(x, f)


def _jacobian(which, x, gamma):
    _, grad = f_and_gradient(which, x, gamma)
    return _jacobian_of(grad)


def F_minus(x, gamma):
    """Eqs. 4–5 with f⁻: (..., 3) states → (..., 3) predicted states."""
    return _F("minus", x, gamma)


def F_plus(x, gamma):
    """Eqs. 4–5 with f⁺: (..., 3) states → (..., 3) predicted states."""
    return _F("plus", x, gamma)


def jacobian_minus(x, gamma):
    """∇F⁻ (Eq. 7): (..., 3) states → (..., 3, 3) Jacobians."""
    return _jacobian("minus", x, gamma)


def jacobian_plus(x, gamma):
    """∇F⁺ (Eq. 7): (..., 3) states → (..., 3, 3) Jacobians."""
    return _jacobian("plus", x, gamma)


# -- the filter cycle as pure functions on arrays (the reference for the detectors) ----

def _observation(n, C_obs):
    """The observation row: ``C_obs`` if given, else the newest component of an n-state."""
    if C_obs is None:
        C_obs = np.zeros(n)
        C_obs[-1] = 1.0
    C_obs = np.asarray(C_obs, dtype=np.float64)
    if C_obs.shape != (n,):
        raise ValueError(f"C must have shape ({n},), got {C_obs.shape}")
    return C_obs


def predict(which: str, x, P, gamma):
    """Eqs. 6–7: ``x̂±(k+1|k) = F±(x̂(k|k))``, ``P±(k+1|k) = ∇F± P(k|k) ∇F±ᵀ``.

    No process noise (footnote 3).  ``x`` (..., 3) and ``P`` (..., 3, 3); returns the
    predicted pair of the same shapes.  No footnote-4 handling: a singular bound gives
    ±inf or NaN in the last component.
    """
    x = np.asarray(x, dtype=np.float64)
    P = np.asarray(P, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        f, grad = f_and_gradient(which, x, gamma)  # once for both (the detectors' reference: on every sample)
        J = _jacobian_of(grad)  # ∇F± (Eq. 7)
        return _shifted(x, f), J @ P @ np.swapaxes(J, -1, -2)  # Eq. 6, Eq. 7


def innovation_variance(P, var, C_obs=None):
    """Eq. 10: ``s = σ_r²(k+1) + C P(k+1|k) Cᵀ``.

    ``P`` (..., n, n), ``var`` (...,) the sample's range variance; ``C`` defaults to
    the newest-range row ``[0, …, 0, 1]`` (:data:`C` for the 3-state filter).
    """
    P = np.asarray(P, dtype=np.float64)
    C_obs = _observation(P.shape[-1], C_obs)
    return np.asarray(var, dtype=np.float64) + np.einsum("i,...ij,j->...", C_obs, P, C_obs)  # Eq. 10


def innovation(z, d_minus, d_plus, s_minus, s_plus):
    """Eqs. 8–11: the gate's innovation v, its variance s, D = v²/s and the nearer bound.

    Parameters
    ----------
    z : float or array
        The sample z(k+1) (m).
    d_minus, d_plus : float or array
        The predicted bounds ``C x̂±(k+1|k)`` (m); ``+inf`` for a singular bound
        (footnote 4: its side of the gate lies at the sensor's maximum range).
    s_minus, s_plus : float or array
        Their innovation variances (Eq. 10, m²); ignored where the bound is singular.

    Returns
    -------
    v, s, D, nearer : arrays of the broadcast shape
        ``v = 0`` where ``lower ≤ z ≤ upper`` (``lower, upper`` = min, max of the two
        bounds), else the distance from z to the nearer bound (Eqs. 8–9, the
        distance outside the interval); ``s`` is the variance of that nearer bound
        (Eq. 10); ``D = v²/s`` (Eq. 11).  ``nearer`` is 0 where the minus bound is the
        nearer one, 1 where the plus bound is (inside the interval: the bound z is
        closer to, ties to the lower bound), −1 where both are singular (then the gate
        is the sensor's whole range: ``v = D = 0`` and ``s = NaN``).
    """
    z, d_minus, d_plus, s_minus, s_plus = np.broadcast_arrays(
        *(np.asarray(a, dtype=np.float64) for a in (z, d_minus, d_plus, s_minus, s_plus)))
    minus_low = d_minus <= d_plus
    low, high = np.where(minus_low, d_minus, d_plus), np.where(minus_low, d_plus, d_minus)
    s_low, s_high = np.where(minus_low, s_minus, s_plus), np.where(minus_low, s_plus, s_minus)
    below, above = z < low, z > high
    # Eqs. 8–9: the distance outside [low, high], zero inside.
    v = np.where(below, low - z, np.where(above, z - high, 0.0))
    # The nearer bound: the one z lies beyond, or inside the interval the closer one.
    low_nearer = below | (~above & ((z - low) <= (high - z)))
    nearer = np.where(low_nearer == minus_low, 0, 1)
    s = np.where(low_nearer, s_low, s_high)  # Eq. 10 of the nearer bound
    both_singular = np.isinf(d_minus) & np.isinf(d_plus)
    v = np.where(both_singular, 0.0, v)
    s = np.where(both_singular, np.nan, s)
    nearer = np.where(both_singular, -1, nearer)
    with np.errstate(divide="ignore", invalid="ignore"):
        D = np.where(both_singular, 0.0, v * v / s)  # Eq. 11
    return v, s, D, nearer


def ekf_update(x, P, z, var, C_obs=None):
    """The EKF update of a predicted state with the sample z (Section 4.3, step 4).

    ``s = σ_r² + C P Cᵀ`` (Eq. 10), ``K = P Cᵀ s⁻¹``, ``x ← x + K (z − C x)``,
    ``P ← (I − K C) P``.  ``x`` (..., n), ``P`` (..., n, n), ``z`` and ``var`` (...,);
    ``C`` defaults to the newest-range row (the planar filter's ``[0, 1]`` for n = 2).
    Returns ``(x(k+1|k+1), P(k+1|k+1))``.
    """
    x = np.asarray(x, dtype=np.float64)
    P = np.asarray(P, dtype=np.float64)
    n = x.shape[-1]
    C_obs = _observation(n, C_obs)
    s = innovation_variance(P, var, C_obs)  # Eq. 10
    K = (P @ C_obs) / s[..., None]  # K = P Cᵀ s⁻¹
    residual = np.asarray(z, dtype=np.float64) - x @ C_obs  # z − C x̂(k+1|k)
    x_new = x + K * residual[..., None]
    IKC = np.eye(n) - K[..., :, None] * C_obs  # I − K C
    return x_new, IKC @ P


def carry(x, P, z, var):
    """Footnote 4, a bound with no finite prediction: shift z into its state unfiltered.

    The state shifts as in Eq. 4, ``(x1, x2, x3) → (x2, x3, z)``, and the new range is
    known only through its own variance: ``P ← S P Sᵀ + σ_r² e₃ e₃ᵀ`` with S the shift.
    ``x`` (..., n), ``P`` (..., n, n), ``z`` and ``var`` (...,).
    """
    x = np.asarray(x, dtype=np.float64)
    P = np.asarray(P, dtype=np.float64)
    n = x.shape[-1]
    S = np.eye(n, k=1)  # the shift: new x_j = old x_{j+1}, new last = 0
    e = np.zeros(n)
    e[-1] = 1.0
    x_new = x @ S.T + np.asarray(z, dtype=np.float64)[..., None] * e
    P_new = S @ P @ S.T + np.asarray(var, dtype=np.float64)[..., None, None] * np.outer(e, e)
    return x_new, P_new
