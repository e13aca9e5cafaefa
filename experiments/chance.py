"""Chance level of the repeatability counts (issue 4, step 5).

Random valid beams at a detector's density already "repeat" within 1 m across five
scans (reading-the-paper.md, "Chance level"), so a repeatability count means
something only beside the count that random points of the same density score.
The baseline here places, for every pose, as many points as that pose has features
on randomly chosen *valid* samples of the same scan, associates them with the same
rule (:func:`experiments.association.associate`), and averages over seeded draws.
With ``fixed`` points (the free edges of :mod:`experiments.features`) each draw adds
the random points to them: the chance level of a detector's *gain* over the free
features (:mod:`experiments.scoring`).

Every chance count comes with its 95 % interval: the 2.5 and 97.5 percentiles of
the per-draw counts (``numpy.percentile``, linear interpolation), i.e. the band a
detector that fires at random lands in 95 % of the time.  With the default 200
draws an interval end is an interpolation between the 5th and 6th most extreme
draws.

Randomness is explicit: a ``numpy.random.Generator`` is passed in.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from experiments.association import DEFAULT_RADII, check_point_sets, check_radii, repeat_counts

__all__ = ["ChanceBaseline", "chance_baseline", "ratio_to_chance", "DEFAULT_DRAWS"]

#: At least 200 draws (issue 10): blocks of 20 draws put the 0.5 m chance level of
#: ``paper_outdoor`` anywhere from 0.00 to 0.50, which no ratio can rest on.
DEFAULT_DRAWS = 200


@dataclass(frozen=True, eq=False)
class ChanceBaseline:
    """Repeatability counts of random valid samples, per radius, over ``draws`` draws.

    Attributes
    ----------
    radii : (r,) float
        Radii (m), in the order given.
    draws : int
        Number of draws.
    features_per_pose : tuple of int
        Points placed in each pose's scan per draw (the detector's counts).
    all_counts, two_counts : (draws, r) int
        Per draw and radius: groups found from all poses / from at least two.
    """

    radii: np.ndarray
    draws: int
    features_per_pose: tuple
    all_counts: np.ndarray
    two_counts: np.ndarray

    @property
    def all_mean(self) -> np.ndarray:
        """(r,) mean all-poses count per radius."""
        return self.all_counts.mean(axis=0)

    @property
    def all_std(self) -> np.ndarray:
        """(r,) sample standard deviation (ddof=1) of the all-poses count per radius."""
        return self.all_counts.std(axis=0, ddof=1)

    @property
    def two_mean(self) -> np.ndarray:
        """(r,) mean at-least-two count per radius."""
        return self.two_counts.mean(axis=0)

    @property
    def two_std(self) -> np.ndarray:
        """(r,) sample standard deviation (ddof=1) of the at-least-two count per radius."""
        return self.two_counts.std(axis=0, ddof=1)

    @property
    def all_ci95(self) -> np.ndarray:
        """(2, r) 2.5 and 97.5 percentiles of the all-poses count per radius."""
        return np.percentile(self.all_counts, [2.5, 97.5], axis=0)

    @property
    def two_ci95(self) -> np.ndarray:
        """(2, r) 2.5 and 97.5 percentiles of the at-least-two count per radius."""
        return np.percentile(self.two_counts, [2.5, 97.5], axis=0)

    def by_radius(self) -> list[dict]:
        """One plain dict per radius, ready for ``metrics.json``."""
        return [
            {
                "radius_m": float(r),
                "chance_repeated_all": float(self.all_mean[i]),
                "chance_repeated_all_std": float(self.all_std[i]),
                "chance_repeated_all_ci95": [float(v) for v in self.all_ci95[:, i]],
                "chance_repeated_at_least_two": float(self.two_mean[i]),
                "chance_repeated_at_least_two_std": float(self.two_std[i]),
                "chance_repeated_at_least_two_ci95": [float(v) for v in self.two_ci95[:, i]],
            }
            for i, r in enumerate(self.radii)
        ]

    def to_dict(self) -> dict:
        """Plain-value summary: draws, features per pose and :meth:`by_radius`."""
        return {
            "draws": self.draws,
            "features_per_pose": list(self.features_per_pose),
            "by_radius": self.by_radius(),
        }


def chance_baseline(
    candidates,
    features_per_pose: Sequence[int],
    radii: float | Sequence[float] = DEFAULT_RADII,
    *,
    rng: np.random.Generator,
    draws: int = DEFAULT_DRAWS,
    fixed=None,
) -> ChanceBaseline:
    """Repeatability of random valid samples at the detector's density.

    Parameters
    ----------
    candidates : sequence of (m_i, 2) float arrays
        For each pose, the world-plane points (m) of that scan's *valid* samples, the
        places a feature could have been reported.  At least 2 poses.
    features_per_pose : sequence of int
        ``k_i``, the number of features the detector reported from pose ``i``;
        ``0 <= k_i <= m_i``.
    radii : float or sequence of float
        Association radius or radii (m), each finite and > 0.
    rng : numpy.random.Generator
        The only source of randomness; the same seed gives identical results.
    draws : int
        Number of draws, >= 2 (the standard deviation needs two); default
        :data:`DEFAULT_DRAWS`.
    fixed : sequence of (f_i, 2) float arrays, optional
        Points present in every draw, one array per pose (the free features): each
        draw associates ``fixed[i]`` plus the ``k_i`` random points of pose ``i``.
        The candidates should then exclude the samples the fixed points lie on.

    Returns
    -------
    ChanceBaseline

    Each draw picks, for pose 0, 1, … in turn, ``k_i`` distinct samples uniformly
    without replacement (``rng.choice(m_i, k_i, replace=False)``), then associates
    the same points at every radius — common random numbers, so the counts at
    different radii are compared on the same draw.
    """
    if not isinstance(rng, np.random.Generator):
        raise TypeError(
            f"rng must be a numpy.random.Generator (e.g. numpy.random.default_rng(seed)), "
            f"got {type(rng).__name__}"
        )
    cand = check_point_sets(candidates, "candidates")
    radii_t = check_radii(radii)
    ks = _check_counts(features_per_pose, cand)
    if fixed is None:
        fixed = [c[:0] for c in cand]
    else:
        fixed = check_point_sets(fixed, "fixed")
        if len(fixed) != len(cand):
            raise ValueError(f"fixed must have one array per pose: got {len(fixed)} for {len(cand)} poses")
    if isinstance(draws, bool) or not isinstance(draws, (int, np.integer)) or draws < 2:
        raise ValueError(f"draws must be an integer >= 2, got {draws!r}")
    draws = int(draws)

    all_counts = np.zeros((draws, len(radii_t)), dtype=np.int64)
    two_counts = np.zeros((draws, len(radii_t)), dtype=np.int64)
    for d in range(draws):
        pts = [np.concatenate([f, c[rng.choice(len(c), size=k, replace=False)]]) for f, c, k in zip(fixed, cand, ks)]
        all_counts[d], two_counts[d] = repeat_counts(pts, radii_t)
    return ChanceBaseline(
        radii=np.array(radii_t),
        draws=draws,
        features_per_pose=tuple(ks),
        all_counts=all_counts,
        two_counts=two_counts,
    )


def ratio_to_chance(count: float, chance: float) -> float | None:
    """``count / chance``, or ``None`` when the chance level is 0 (ratio undefined).

    ``None`` rather than ``inf``/``NaN`` so the value can go into JSON as ``null``.
    """
    count = float(count)
    chance = float(chance)
    if not (np.isfinite(count) and np.isfinite(chance)) or count < 0 or chance < 0:
        raise ValueError(
            f"count and chance must be finite numbers >= 0, got count={count!r}, chance={chance!r}"
        )
    if chance == 0.0:
        return None
    return count / chance


def _check_counts(features_per_pose, cand) -> list[int]:
    try:
        ks = list(features_per_pose)
    except TypeError:
        raise ValueError(
            f"features_per_pose must be a sequence of int, one per pose, got {features_per_pose!r}"
        ) from None
    if len(ks) != len(cand):
        raise ValueError(
            f"features_per_pose must have one count per pose: got {len(ks)} counts "
            f"for {len(cand)} poses in candidates"
        )
    out = []
    for i, k in enumerate(ks):
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 0:
            raise ValueError(f"features_per_pose[{i}] must be an integer >= 0, got {k!r}")
        if k > len(cand[i]):
            raise ValueError(
                f"features_per_pose[{i}] = {k} exceeds the {len(cand[i])} valid samples "
                f"in candidates[{i}]: cannot place more features than valid samples"
            )
        out.append(int(k))
    return out
