"""Test-only: the unscented detector as it was before the float rewrite (numpy ``eigh``
on each 3×3 P), kept verbatim as the reference that ``gradedge.unscented`` is checked
against (tests/test_unscented_fast.py)."""

from __future__ import annotations

import math

import numpy as np

from gradedge.detector import GradientEdgeDetector
from gradedge.model import bound_parts

__all__ = ["ReferenceUnscentedDetector"]


class ReferenceUnscentedDetector(GradientEdgeDetector):
    """Gradient-bound detector with unscented (sigma-point) prediction."""

    name = "unscented"
    kappa = 0.0

    def _predict(self, which, x, P):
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
