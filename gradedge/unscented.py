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
floats (f± written out, the moments summed in the order of the array version that
used ``numpy.linalg.eigh``), because numpy on 3×3 arrays costs far more in call
overhead than in arithmetic.  The eigen-decomposition (:mod:`gradedge.eigen3`) is a
closed form where P's eigenvalues are well apart, and elsewhere — two (nearly)
coincide, as on the first samples of every track and on whole scans at one range,
or P's entries overflow the closed form — LAPACK's ``dsyevd`` as numpy runs it,
ported operation for operation (Householder tridiagonalisation, implicit QL/QR):
where eigenvalues coincide the axes within their plane are arbitrary, the transform of
the strongly nonlinear f± depends on that choice at first order, and only eigh's own
algorithm picks eigh's axes (gradedge/eigen3.py says more).  Each prediction agrees
with the array version (pinned by its results: tests/fixtures/unscented*) to
rounding: mostly 1e-16–1e-13 relative, at worst ~1e-10 of P's largest entry, where
both are ~3e-11 from a 50-digit evaluation.

Compiled kernel: when :mod:`gradedge._kernel` is built, ``kernel="auto"`` runs this
detector on its kind "unscented", a port of ``_predict`` and of both eigensolvers
operation for operation (bit-identical events and traces,
tests/unit/gradedge/test_unscented_kernel.py), with no call back into Python on any stream
(``run``, ``feed``, ``update``, ring streams; rejected samples, gaps, overflowing
tracks): the cost of a sample does not depend on the scan.  It predicts both bounds
of a sample in one step: two different P (the "both" rule) are decomposed with their
two closed forms interleaved stage by stage, and one x̂ and P (the "nearer" rule, a
new track) gives both bounds from the same sigma points; each bound's floating-point
operations stay those of ``_predict``.  The closed form is one chain of dependent
operations (a division or square root every few steps, then acos, cos, atan2, sin and
cos from the C library that Python's :mod:`math` calls), about 0.15 µs per P on its
own, which bounds the "nearer" rule (one P per sample, each from the last) to about a
quarter of the EKF's rate (benchmarks/unscented.py).  A weighted centre point (κ ≠ 0, a
subclass) runs the array version with ``numpy.linalg.eigh``, in Python.
"""

from __future__ import annotations

import math

import numpy as np

from gradedge.detector import GradientEdgeDetector
from gradedge.eigen3 import closed_form as _eigh3
from gradedge.eigen3 import tridiagonal_ql as _eigh3_ql
from gradedge.model import bound_parts

__all__ = ["UnscentedGradientDetector"]

_INF = math.inf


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
    "unscented": this ``_predict`` and :mod:`gradedge.eigen3` ported operation for
    operation, bit-identical events and traces, no Python step).  A subclass that
    overrides a step method or sets ``kappa`` ≠ 0 runs in Python.
    """

    name = "unscented"
    kappa = 0.0
    # (_predict_numpy runs only for κ ≠ 0, which the kernel refuses anyway)
    _KERNEL_METHODS = GradientEdgeDetector._KERNEL_METHODS + ("_principal_axes",)

    def __init__(self, angle_increment, gate=16.0, range_min=0.0, range_max=math.inf, update="both",
                 kernel="auto"):
        use_c = self._select_kernel(kernel, UnscentedGradientDetector)
        if use_c and type(self).kappa != 0.0:
            if kernel == "c":
                raise ValueError(f"kernel='c' cannot run {type(self).__name__}: kappa = {self.kappa!r} ≠ 0")
            use_c = False
        super().__init__(angle_increment, gate, range_min, range_max, update, kernel="python")
        if use_c:
            self._attach_kernel("unscented", self._c1, self._c2, self.gate, self._sqrt_gate, self.range_min,
                                self.range_max, update)

    def _predict(self, which, x, P):
        if P is self._axes_of:  # the "nearer" rule predicts both bounds from one P
            axes = self._axes
        else:
            axes = self._principal_axes(P)
            self._axes_of, self._axes = P, axes
        if axes is None:  # κ ≠ 0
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
        """The three columns of sqrt((n + κ) P) along P's principal axes (3-tuples, m);
        False where P is not finite (no finite bound), None for κ ≠ 0 (the array version
        decides)."""
        (p00, p01, p02), (p10, p11, p12), (p20, p21, p22) = P
        if not all(map(math.isfinite, (p00, p01, p02, p10, p11, p12, p20, p21, p22))):
            return False
        if self.kappa:
            return None  # a weighted centre point
        # The symmetric part 0.5 (P + Pᵀ), as the array version takes it.
        a00, a11, a22 = 0.5 * (p00 + p00), 0.5 * (p11 + p11), 0.5 * (p22 + p22)
        a01, a02, a12 = 0.5 * (p01 + p10), 0.5 * (p02 + p20), 0.5 * (p12 + p21)
        eig = None
        if abs(a00) + abs(a11) + abs(a22) + abs(a01) + abs(a02) + abs(a12) < _INF:  # else it overflows
            eig = _eigh3(a00, a01, a02, a11, a12, a22)
        if eig is None:  # (nearly) repeated eigenvalues: eigh's own axes
            eig = _eigh3_ql(a00, a01, a02, a11, a12, a22)
            if eig is None:
                return False  # no convergence (where eigh raises): treated as no finite bound
        axes = []
        for w, (v0, v1, v2) in eig:
            s = math.sqrt((w if w > 0.0 else 0.0) * 3.0)  # negative w clipped, as np.clip does
            axes.append((v0 * s, v1 * s, v2 * s))
        return axes

    def _predict_numpy(self, which, x, P):
        """The array version: ``numpy.linalg.eigh`` square root, vectorised moments (what
        the float step replaced; still the step of a weighted centre point, κ ≠ 0)."""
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
