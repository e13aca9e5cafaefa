"""The distribution approximation filter (DAF) of ref. [11] for the same bounds.

Julier, Uhlmann and Durrant-Whyte's unscented transform replaces the Jacobians of
Eq. 7: the 2n + 1 = 7 sigma points ``x̂ ± columns of sqrt((n + κ) P)`` (and x̂
itself) go through F± and the predicted mean and covariance are their weighted
moments, with n + κ = 3 as the paper recommends for Gaussians (so κ = 0 here and
the centre point has weight 0).  Everything else — the gate, footnote 4, the EKF-form
update of the nearer bound — is that of :class:`~gradedge.detector.GradientEdgeDetector`.

If any sigma point meets a singular bound the whole bound is singular: the spread of
the state straddles the pole, so no finite bound is supported.

The square root is ``V diag(√w)`` from the eigen-decomposition ``P = V diag(w) Vᵀ``
(negative w clipped to 0), which tolerates the rank-deficient P of long tracks: the
sigma points lie along P's principal axes.  The per-sample step works on Python
floats (a closed-form 3×3 eigen-decomposition, f± written out, the moments summed
in the order of the array version), because numpy on 3×3 arrays costs far more in
call overhead than in arithmetic.  Where two eigenvalues (nearly) coincide their
axes are arbitrary and the transform of a nonlinear f depends on the choice
slightly; there (the first samples of a track, whose P is still diagonal-like), for
overflowing P and for κ ≠ 0 the step uses the array version with
``numpy.linalg.eigh``.  Each prediction agrees with the array version
(pinned by its results: tests/fixtures/unscented*.) to rounding: mostly 1e-16–1e-13 relative, at worst
~1e-10 of P's largest entry, where both are ~3e-11 from a 50-digit evaluation.

Compiled kernel: when :mod:`gradedge._kernel` is built, ``kernel="auto"`` runs this
detector on its kind "unscented", a port of ``_predict`` operation for operation
(bit-identical events and traces, tests/unit/gradedge/test_unscented_kernel.py).  The cases this
class hands to ``numpy.linalg.eigh``, and the repeated-eigenvalue test when it is
within 1e-12 of its threshold (Python's ``math.hypot`` is not libm's), call back into
this ``_predict`` for that bound.
"""

from __future__ import annotations

import math

import numpy as np

from gradedge.detector import GradientEdgeDetector
from gradedge.model import bound_parts

__all__ = ["UnscentedGradientDetector"]

_INF = math.inf
_TURN3 = 2.0 * math.pi / 3.0
#: Two eigenvalues closer than this (relative to the largest |eigenvalue|) are treated
#: as repeated: their axes are then taken from numpy.linalg.eigh.
_REPEATED = 1e-6


def _eigh3(a00, a01, a02, a11, a12, a22):
    """Eigenvalues and unit eigenvectors of the symmetric 3×3 [[a00, a01, a02], …].

    Returns ``((w0, v0), (w1, v1), (w2, v2))`` with ``vj`` 3-tuples, or None where
    the closed form is not to be trusted (repeated eigenvalues, non-finite values):
    the caller then uses ``numpy.linalg.eigh``.  A diagonal matrix returns its
    diagonal and the unit axes, as LAPACK does.
    """
    p1 = a01 * a01 + a02 * a02 + a12 * a12
    if p1 == 0.0:
        return (a00, (1.0, 0.0, 0.0)), (a11, (0.0, 1.0, 0.0)), (a22, (0.0, 0.0, 1.0))
    # Smith's trigonometric solution of the characteristic cubic.
    q = (a00 + a11 + a22) / 3.0
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    p = math.sqrt((b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * p1) / 6.0)
    if not 0.0 < p < _INF:
        return None
    c00, c11, c22, c01, c02, c12 = b00 / p, b11 / p, b22 / p, a01 / p, a02 / p, a12 / p
    r = 0.5 * (c00 * (c11 * c22 - c12 * c12) - c01 * (c01 * c22 - c12 * c02) + c02 * (c01 * c12 - c11 * c02))
    if not -1.0 < r < 1.0:  # NaN too; |r| = 1 is a repeated eigenvalue
        return None
    phi = math.acos(r) / 3.0
    hi = q + 2.0 * p * math.cos(phi)
    lo = q + 2.0 * p * math.cos(phi + _TURN3)
    mid = 3.0 * q - hi - lo
    # The trigonometric values lose digits near a double root (acos near ±1); only the
    # eigenvalue farther from the other two is well separated.  Its axis from the null
    # space of A − w I, refined once through its Rayleigh quotient; the other two axes
    # from the 2×2 problem on the plane normal to it (a Jacobi rotation), which stays
    # accurate however close their eigenvalues are.
    top = hi - mid > mid - lo
    w = hi if top else lo
    v = _null_vector(a00, a01, a02, a11, a12, a22, w)
    if v is None:
        return None
    v = _null_vector(a00, a01, a02, a11, a12, a22, _rayleigh(a00, a01, a02, a11, a12, a22, v))
    if v is None:
        return None
    v0, v1, v2 = v
    w = _rayleigh(a00, a01, a02, a11, a12, a22, v)
    # An orthonormal pair (u, t) normal to v: u = v × (the unit axis least along v).
    if abs(v0) <= abs(v1) and abs(v0) <= abs(v2):
        u0, u1, u2 = 0.0, v2, -v1
    elif abs(v1) <= abs(v2):
        u0, u1, u2 = -v2, 0.0, v0
    else:
        u0, u1, u2 = v1, -v0, 0.0
    norm = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
    u0, u1, u2 = u0 / norm, u1 / norm, u2 / norm
    t0, t1, t2 = v1 * u2 - v2 * u1, v2 * u0 - v0 * u2, v0 * u1 - v1 * u0
    Au0, Au1, Au2 = a00 * u0 + a01 * u1 + a02 * u2, a01 * u0 + a11 * u1 + a12 * u2, a02 * u0 + a12 * u1 + a22 * u2
    At0, At1, At2 = a00 * t0 + a01 * t1 + a02 * t2, a01 * t0 + a11 * t1 + a12 * t2, a02 * t0 + a12 * t1 + a22 * t2
    b00 = u0 * Au0 + u1 * Au1 + u2 * Au2
    b01 = u0 * At0 + u1 * At1 + u2 * At2
    b11 = t0 * At0 + t1 * At1 + t2 * At2
    scale = max(abs(hi), abs(lo))
    if not math.hypot(b00 - b11, 2.0 * b01) > _REPEATED * scale:
        return None  # a (nearly) repeated eigenvalue: its axes are arbitrary
    theta = 0.5 * math.atan2(2.0 * b01, b00 - b11)
    c, s = math.cos(theta), math.sin(theta)
    e = (c * u0 + s * t0, c * u1 + s * t1, c * u2 + s * t2)  # the larger of the pair
    f = (c * t0 - s * u0, c * t1 - s * u1, c * t2 - s * u2)
    we = _rayleigh(a00, a01, a02, a11, a12, a22, e)
    wf = _rayleigh(a00, a01, a02, a11, a12, a22, f)
    if abs(w - we) <= _REPEATED * scale or abs(w - wf) <= _REPEATED * scale:
        return None
    pairs = sorted(((w, v), (we, e), (wf, f)), key=lambda pair: pair[0])
    return tuple(pairs)


def _rayleigh(a00, a01, a02, a11, a12, a22, v):
    """vᵀ A v."""
    v0, v1, v2 = v
    return (v0 * (a00 * v0 + a01 * v1 + a02 * v2) + v1 * (a01 * v0 + a11 * v1 + a12 * v2)
            + v2 * (a02 * v0 + a12 * v1 + a22 * v2))


def _null_vector(a00, a01, a02, a11, a12, a22, w):
    """The unit vector normal to the rows of A − w I (the longest of their three cross
    products), or None if they all vanish."""
    b00, b11, b22 = a00 - w, a11 - w, a22 - w
    # rows r0 = (b00, a01, a02), r1 = (a01, b11, a12), r2 = (a02, a12, b22)
    x0, x1, x2 = a01 * a12 - a02 * b11, a02 * a01 - b00 * a12, b00 * b11 - a01 * a01  # r0 × r1
    y0, y1, y2 = a01 * b22 - a02 * a12, a02 * a02 - b00 * b22, b00 * a12 - a01 * a02  # r0 × r2
    z0, z1, z2 = b11 * b22 - a12 * a12, a12 * a02 - a01 * b22, a01 * a12 - b11 * a02  # r1 × r2
    nx, ny, nz = x0 * x0 + x1 * x1 + x2 * x2, y0 * y0 + y1 * y1 + y2 * y2, z0 * z0 + z1 * z1 + z2 * z2
    if ny > nx:
        x0, x1, x2, nx = y0, y1, y2, ny
    if nz > nx:
        x0, x1, x2, nx = z0, z1, z2, nz
    if not 0.0 < nx < _INF:
        return None
    norm = math.sqrt(nx)
    return x0 / norm, x1 / norm, x2 / norm


def _f_minus(d0, d1, d2, c1, c2):
    """num and den of f⁻, as :func:`gradedge.model.bound_parts` computes them."""
    n_m = 2.0 * d0 * c1 - d1
    k = 1.0 + 2.0 * c2
    return d2 * n_m, d0 * k - 2.0 * d1 * c1


def _f_plus(d0, d1, d2, c1, c2):
    """num and den of f⁺, as :func:`gradedge.model.bound_parts` computes them."""
    n_m = 2.0 * d0 * c1 - d1
    k = 1.0 + 2.0 * c2
    D_m = d0 * k - 2.0 * d1 * c1
    L = d0 * d0 + d1 * d1 - 2.0 * d0 * d1 * c1
    Q = c1 * d0 * d1 + c1 * d1 * d2 - d1 * d1 - c2 * d0 * d2
    M = 2.0 * L * d1 - Q * n_m
    e = 2.0 * d1 * c1 - d2
    return d2 * M, 2.0 * L * e - Q * D_m


class UnscentedGradientDetector(GradientEdgeDetector):
    """Gradient-bound detector with unscented (sigma-point) prediction.

    Parameters as :class:`~gradedge.detector.GradientEdgeDetector`.  With
    ``kernel="auto"`` (default) or ``"c"`` it runs on the compiled kernel (kind
    "unscented": this ``_predict`` ported operation for operation, bit-identical
    events and traces; the cases this class hands to ``numpy.linalg.eigh`` call back
    into this ``_predict`` for that bound).  A subclass that overrides a step method or
    sets ``kappa`` ≠ 0 runs in Python.
    """

    name = "unscented"
    kappa = 0.0
    _KERNEL_METHODS = GradientEdgeDetector._KERNEL_METHODS + (
        "_principal_axes", "_predict_numpy", "_sigma_point_prediction")

    def __init__(self, angle_increment, gate=16.0, range_min=0.0, range_max=math.inf, update="both",
                 kernel="auto"):
        use_c = self._select_kernel(kernel, UnscentedGradientDetector)
        if use_c and type(self).kappa != 0.0:
            if kernel == "c":
                raise ValueError(f"kernel='c' cannot run {type(self).__name__}: kappa = {self.kappa!r} ≠ 0")
            use_c = False
        super().__init__(angle_increment, gate, range_min, range_max, update, kernel="python")
        if use_c:
            # The Python step the kernel calls back: a bare instance holding c1, c2 only,
            # so that the kernel does not hold (a cycle through) this detector.
            helper = object.__new__(UnscentedGradientDetector)
            helper._c1, helper._c2 = self._c1, self._c2
            self._attach_kernel("unscented", self._c1, self._c2, self.gate, self._sqrt_gate, self.range_min,
                                self.range_max, update, helper._predict)

    def _predict(self, which, x, P):
        if P is self._axes_of:  # the "nearer" rule predicts both bounds from one P
            axes = self._axes
        else:
            axes = self._principal_axes(P)
            self._axes_of, self._axes = P, axes
        if axes is None:
            return self._predict_numpy(which, x, P)
        if axes is False:
            return None
        x0, x1, x2 = x
        f_parts = _f_minus if which == "minus" else _f_plus
        c1, c2 = self._c1, self._c2
        # The centre point: weight κ/(n + κ) = 0, but it must not be singular either.
        num, den = f_parts(x0, x1, x2, c1, c2)
        if den == 0.0:
            return None
        f = num / den
        if not 0.0 < f < _INF:
            return None
        # The six points x̂ + r_0, x̂ + r_1, x̂ + r_2, x̂ − r_0, … (the array version's
        # order), r_i = √((n + κ) w_i) v_i, each of weight 1/(2(n + κ)); their moments
        # are summed as the array version does, so that the two agree to rounding.
        Y = []  # (x1, x2, f) of each point
        for sign in (1.0, -1.0):
            for r0, r1, r2 in axes:
                y0, y1, y2 = x0 + sign * r0, x1 + sign * r1, x2 + sign * r2
                num, den = f_parts(y0, y1, y2, c1, c2)
                if den == 0.0:
                    return None
                f = num / den
                if not 0.0 < f < _INF:
                    return None
                Y.append((y1, y2, f))
        wt = 0.5 / 3.0
        m0 = m1 = m2 = 0.0
        for y0, y1, y2 in Y:
            m0 += wt * y0
            m1 += wt * y1
            m2 += wt * y2
        s00 = s01 = s02 = s11 = s12 = s22 = 0.0
        for y0, y1, y2 in Y:
            e0, e1, e2 = y0 - m0, y1 - m1, y2 - m2
            w0, w1, w2 = e0 * wt, e1 * wt, e2 * wt
            s00 += w0 * e0
            s01 += w0 * e1
            s02 += w0 * e2
            s11 += w1 * e1
            s12 += w1 * e2
            s22 += w2 * e2
        if not _INF > abs(m0) + abs(m1) + abs(m2) + s00 + abs(s01) + abs(s02) + s11 + abs(s12) + s22:
            if not all(map(math.isfinite, (m0, m1, m2, s00, s01, s02, s11, s12, s22))):
                return None
        return (m0, m1, m2), ((s00, s01, s02), (s01, s11, s12), (s02, s12, s22))

    _axes_of = None  # the P whose axes are cached in _axes

    def _principal_axes(self, P):
        """The three columns of sqrt((n + κ) P) along P's principal axes; False where P is
        not finite (no finite bound), None where the array version must decide."""
        (p00, p01, p02), (p10, p11, p12), (p20, p21, p22) = P
        if not all(map(math.isfinite, (p00, p01, p02, p10, p11, p12, p20, p21, p22))):
            return False
        # The symmetric part 0.5 (P + Pᵀ), as the array version takes it.
        a00, a11, a22 = 0.5 * (p00 + p00), 0.5 * (p11 + p11), 0.5 * (p22 + p22)
        a01, a02, a12 = 0.5 * (p01 + p10), 0.5 * (p02 + p20), 0.5 * (p12 + p21)
        if self.kappa or not abs(a00) + abs(a11) + abs(a22) + abs(a01) + abs(a02) + abs(a12) < _INF:
            return None  # a weighted centre point, or overflow
        eig = _eigh3(a00, a01, a02, a11, a12, a22)
        if eig is None:
            return None
        axes = []
        for w, (v0, v1, v2) in eig:
            s = math.sqrt((w if w > 0.0 else 0.0) * 3.0)  # negative w clipped, as np.clip does
            axes.append((v0 * s, v1 * s, v2 * s))
        return axes

    def _predict_numpy(self, which, x, P):
        """The array version: ``numpy.linalg.eigh`` square root, vectorised moments."""
        # Absurd ranges (1e300 m) overflow here; the checks below catch the result.
        with np.errstate(all="ignore"):
            return self._sigma_point_prediction(which, x, P)

    def _sigma_point_prediction(self, which, x, P):
        n = 3
        P = np.array(P)
        if not np.all(np.isfinite(P)):
            return None
        # A symmetric square root that tolerates the rank-deficient P of long tracks.
        w, V = np.linalg.eigh(0.5 * (P + P.T))
        root = V * np.sqrt(np.clip(w, 0.0, None) * (n + self.kappa))
        chi = np.vstack([x, x + root.T, x - root.T])  # (7, 3)
        num, den, _, _ = bound_parts(which, chi[:, 0], chi[:, 1], chi[:, 2], self._c1, self._c2)
        if np.any(den == 0.0):
            return None
        f = num / den
        if not np.all((f > 0.0) & np.isfinite(f)):
            return None
        weights = np.full(2 * n + 1, 0.5 / (n + self.kappa))
        weights[0] = self.kappa / (n + self.kappa)
        Y = np.column_stack([chi[:, 1], chi[:, 2], f])
        mean = weights @ Y
        dev = Y - mean
        Pp = (dev * weights[:, None]).T @ dev
        if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(Pp))):
            return None
        return tuple(mean.tolist()), tuple(tuple(row) for row in Pp.tolist())
