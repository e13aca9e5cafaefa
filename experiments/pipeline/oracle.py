"""The oracle: a detector that fires on each scan's true discontinuities, and degrades.

It exists to prove the score (:mod:`gradedge.experiments.scoring.protocol`): an oracle must
score near the top, and its κ must fall steadily as it is made worse —

* ``jitter_m``: each feature moved off its true place by an isotropic Gaussian of this
  standard deviation (m), in the world (moving it along the scan instead does not
  lower κ monotonically: an edge feature can only move inward onto its own surface,
  and two views move it the same way);
* ``drop``: each true feature left out with this probability;
* ``false_rate``: this many false features per true one, on random surface samples,
  with strengths drawn from the true ones' (so that they compete for the N strongest).

It fires on the *view-independent* truth of a simulated 2-D scan (a wall end, a
corner, a crease of a surface turning by more than ``crease_deg``, the headline
truth's 30°; :attr:`sim.ScanTruth.view_independent`), jumps on their near side: the
discontinuities that stay put when the sensor moves, each at its sample's true hit.  Its strength is
the truth's own: a jump's relative step ``|r_far − r_near| / r_near``, a crease's turn
over π.  Only simulated 2-D scenes have this truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Oracle", "ORACLE_STREAM"]

#: The oracle's random stream: frame ``i`` draws from ``default_rng([seed, ORACLE_STREAM, i])``.
ORACLE_STREAM = 4000


@dataclass(frozen=True)
class Oracle:
    """The oracle's degradation (module docstring); every field >= 0, ``drop`` < 1."""

    jitter_m: float = 0.0
    drop: float = 0.0
    false_rate: float = 0.0
    crease_deg: float = 30.0
    name = "oracle"

    def __post_init__(self):
        for key in ("jitter_m", "drop", "false_rate", "crease_deg"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ValueError(f"oracle {key} must be a finite number >= 0, got {v!r}")
        if self.drop >= 1.0:
            raise ValueError(f"oracle drop must be below 1 (a probability), got {self.drop!r}")

    def kwargs(self) -> dict:
        return {"jitter_m": float(self.jitter_m), "drop": float(self.drop), "false_rate": float(self.false_rate),
                "crease_deg": float(self.crease_deg)}

    def features(self, frame, seed: int):
        """The frame's :class:`~gradedge.experiments.pipeline.run.FrameFeatures` (module docstring)."""
        from gradedge.experiments.pipeline.run import FrameFeatures
        from gradedge.experiments.sources.frames import sample_candidates

        if frame.truth is None or frame.dimension != 2:
            raise ValueError("the oracle needs a simulated 2-D scan's truth; this source has none")
        rng = np.random.default_rng([int(seed), ORACLE_STREAM, int(frame.index)])
        from gradedge.experiments.scoring.truth_curve import coarser_truth

        t = coarser_truth(frame.truth[0], self.crease_deg).view_independent
        t = t.select((t.side != "far") & (t.kind != "sky"))
        idx, first = np.unique(t.index, return_index=True)  # one feature per sample
        t = t.select(first)
        ranges = frame.rings[0].true_range
        with np.errstate(invalid="ignore", divide="ignore"):
            step = np.abs(ranges[t.other] - ranges[t.index]) / ranges[t.index]
        strength = np.where(t.kind == "crease", t.turn / math.pi, step)
        strength = np.where(np.isfinite(strength), strength, 1.0)
        keep = rng.random(len(idx)) >= self.drop
        places = t.point
        idx, strength, places = idx[keep], strength[keep], places[keep]
        places = places + rng.normal(0.0, self.jitter_m, places.shape) if self.jitter_m > 0 else places
        pool = np.setdiff1d(np.flatnonzero(sample_candidates(frame)), idx)
        n_false = min(int(round(self.false_rate * len(idx))), pool.size)
        if n_false:
            false_idx = rng.choice(pool, size=n_false, replace=False)
            false_strength = rng.choice(strength, size=n_false) if strength.size else rng.random(n_false)
            idx = np.concatenate([idx, false_idx])
            strength = np.concatenate([strength, false_strength])
            places = np.concatenate([places, frame.points[false_idx]])
        order = np.argsort(idx, kind="stable")
        idx, strength, places = idx[order], strength[order], places[order]
        return FrameFeatures(frame, idx.astype(np.int64), idx.astype(np.int64), np.full(len(idx), "oracle"),
                             strength.astype(np.float64), np.zeros(len(idx), dtype=bool), places)
