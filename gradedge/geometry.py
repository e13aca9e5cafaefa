"""Range geometry of three consecutive samples (Adams, Sections 2 and 4).

Frame and notation
------------------
The sensor sits at the origin.  Samples ``d0, d1, d2`` (the paper's d_i, d_{i+1},
d_{i+2}) are at bearings 0, γ, 2γ; the points are A, B, E; the next ray is at 3γ.
Write ``c1 = cos γ`` and ``c2 = cos 2γ``; 2-D cross and dot products of the points
reduce to products of ranges and sines (``A × B = d0 d1 sin γ`` and so on), and a
common factor ``sin γ`` cancels from every ratio below.

Derivation of Eqs. 2 and 3
--------------------------
A line through E with direction w meets the ray ``t r̂₃`` where
``t = (E × w) / (r̂₃ × w)``.  With ``a = B − A`` and ``b = E − B``:

* **d⁻** uses the next segment parallel to AB (gradient Δ − Δ = 0 in the frame along
  AB), w = a:

      d⁻ = d2 (2 d0 c1 − d1) / (d0 (1 + 2 c2) − 2 d1 c1)                  (Eq. 2)

  The printed Eq. 2 has ``(2 d_i − d_{i+1})`` in its numerator: the factor ``cos γ``
  on ``2 d_i`` was lost in typesetting.  With it, d⁻ equals the Eq. 1 prediction of
  d_{i+3} from d_{i+1}, d_{i+2} whenever A, B, E are collinear (tested).

* **d⁺** uses gradient Δ + Δ = 2Δ in that frame.  The direction
  ``(b·u) u + 2 (b·n) n`` (u along AB, n normal to it) equals, scaled by |a|²,
  ``w = 2 L b − Q a`` with ``L = |a|² = d0² + d1² − 2 d0 d1 c1`` and
  ``Q = a·b = c1 d0 d1 + c1 d1 d2 − d1² − c2 d0 d2``:

      d⁺ = d2 (2 L d1 − Q (2 d0 c1 − d1)) / G,
      G  = 2 L (2 d1 c1 − d2) − Q (d0 (1 + 2 c2) − 2 d1 c1).

  Subtracting Eq. 2 gives the printed form of Eq. 3,

      d⁺ = d⁻ + [2 d2 L / (d0 − 2 d1 c1 + 2 d0 c2)]
                × (2 d0 d2 c1 − d0 d1 − d1 d2) / (R + S + T + U)

  with the four unprinted terms ``R = 4 L d1 c1``, ``S = −2 L d2``,
  ``T = −Q d0 (1 + 2 c2)``, ``U = 2 Q d1 c1`` (so R + S + T + U = G).  The middle
  factor uses ``1 + 2 c2 − 4 c1² = −1``.

Singular bounds (footnote 4)
----------------------------
Where a line is parallel to the next ray (zero denominator) or meets it behind the
sensor (t ≤ 0), :func:`range_bounds` returns ``+inf``; the detector then puts that
bound at a sensor limit.

Every function here is pure and vectorised: scalars or broadcastable arrays in,
arrays of the broadcast shape out (floats for scalar input via numpy).  Ranges in
metres, γ in radians.
"""

from __future__ import annotations

import numpy as np

from gradedge.model import bound_parts

__all__ = [
    "plane_prediction",
    "gradient_change",
    "range_bounds",
    "minus_terms",
    "plus_terms",
    "eq3_terms",
]


def _trig(gamma):
    gamma = np.asarray(gamma, dtype=np.float64)
    return np.cos(gamma), np.cos(2.0 * gamma)


def _divide_positive(num, den):
    """num / den where that is a finite positive range, else +inf (footnote 4)."""
    num = np.asarray(num, dtype=np.float64)
    den = np.asarray(den, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = num / den
    return np.where((den != 0.0) & np.isfinite(t) & (t > 0.0), t, np.inf)


def plane_prediction(d0, d1, gamma):
    """Eq. 1: the next range on the plane through two samples.

    ``d2 = d0 d1 / (2 d0 cos γ − d1)``; ``+inf`` where the plane is parallel to the
    next ray or meets it behind the sensor.  Independent of the elevation angle α.

    Parameters
    ----------
    d0, d1 : float or array
        Ranges at bearings 0 and γ (m).
    gamma : float
        Angular increment γ (rad).
    """
    c1, _ = _trig(gamma)
    d0 = np.asarray(d0, dtype=np.float64)
    d1 = np.asarray(d1, dtype=np.float64)
    return _divide_positive(d0 * d1, 2.0 * d0 * c1 - d1)


def gradient_change(d0, d1, d2, gamma):
    """Section 2: Δ dy_s/dx_s, the gradient of BE in the local frame whose x_s runs along AB.

    ``Δ = (d0 d1 + d1 d2 − 2 d0 d2 cos γ) sin γ /
          (d1² − d0 d1 cos γ − d1 d2 cos γ + d0 d2 cos 2γ)``, as printed.

    Sign: this is ``(a × b) / (−a · b)`` with a = B − A, b = E − B, i.e. y_s points
    *away* from the sensor for a counter-clockwise sweep.  Δ > 0 where the surface
    turns away from the sensor at B (a convex corner, the start of a far surface);
    Δ < 0 where it turns towards it (a concave corner, e.g. a room corner seen from
    inside); 0 on a plane.  It is the same in every world frame.  ``±inf`` where AB
    and BE are perpendicular; NaN only for degenerate input (coincident points).
    """
    c1, c2 = _trig(gamma)
    s1 = np.sin(np.asarray(gamma, dtype=np.float64))
    d0, d1, d2 = (np.asarray(v, dtype=np.float64) for v in (d0, d1, d2))
    num = (d0 * d1 + d1 * d2 - 2.0 * d0 * d2 * c1) * s1
    den = d1 * d1 - d0 * d1 * c1 - d1 * d2 * c1 + d0 * d2 * c2
    with np.errstate(divide="ignore", invalid="ignore"):
        return num / den


def minus_terms(d0, d1, d2, c1, c2):
    """Numerator and denominator of Eq. 2 (corrected): d⁻ = num / den.

    Plain arithmetic on floats, arrays or sympy symbols; ``c1 = cos γ``,
    ``c2 = cos 2γ``.  The algebra is written once, in
    :func:`gradedge.model.bound_parts`, which the per-sample filter also calls.
    """
    return bound_parts("minus", d0, d1, d2, c1, c2)[:2]


def plus_terms(d0, d1, d2, c1, c2):
    """Numerator and denominator G of the closed form of Eq. 3: d⁺ = num / G."""
    return bound_parts("plus", d0, d1, d2, c1, c2)[:2]


def eq3_terms(d0, d1, d2, gamma):
    """The terms R, S, T, U of Eq. 3 (not printed in the paper), as derived above.

    Returns ``(R, S, T, U)``; their sum is the denominator G of :func:`plus_terms`.
    """
    c1, c2 = _trig(gamma)
    d0, d1, d2 = (np.asarray(v, dtype=np.float64) for v in (d0, d1, d2))
    L = d0 * d0 + d1 * d1 - 2.0 * d0 * d1 * c1
    Q = c1 * d0 * d1 + c1 * d1 * d2 - d1 * d1 - c2 * d0 * d2
    return 4.0 * L * d1 * c1, -2.0 * L * d2, -Q * d0 * (1.0 + 2.0 * c2), 2.0 * Q * d1 * c1


def range_bounds(d0, d1, d2, gamma):
    """Eqs. 2–3: the two predicted bounds (d⁻, d⁺) for the next range d_{i+3}.

    d⁻ continues E parallel to AB (gradient change −Δ), d⁺ with gradient 2Δ in the
    frame along AB (change +Δ).  d⁻ is not always the smaller: which bound is lower
    depends on the sign of Δ.  Either is ``+inf`` where singular (footnote 4).

    Parameters
    ----------
    d0, d1, d2 : float or array
        Three consecutive ranges (m), broadcastable.
    gamma : float or array
        Angular increment γ (rad).

    Returns
    -------
    d_minus, d_plus : arrays of the broadcast shape (m)
    """
    c1, c2 = _trig(gamma)
    d0, d1, d2 = (np.asarray(v, dtype=np.float64) for v in (d0, d1, d2))
    return _divide_positive(*minus_terms(d0, d1, d2, c1, c2)), _divide_positive(*plus_terms(d0, d1, d2, c1, c2))
