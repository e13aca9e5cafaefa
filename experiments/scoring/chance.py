"""Chance level of the repeatability counts (issue 4, step 5).

Random valid beams at a detector's density already "repeat" within 1 m across five
scans (reading-the-paper.md, "Chance level"), so a repeatability count means
something only beside the count that random points of the same density score.
The baseline here places, for every pose, as many points as that pose has features
on randomly chosen *valid* samples of the same scan, associates them with the same
rule (:func:`gradedge.experiments.scoring.association.associate`), and averages over seeded draws.
With ``fixed`` points (the free edges of :mod:`gradedge.experiments.scoring.features`) each draw adds
the random points to them: the chance level of a detector's *gain* over the free
features (:mod:`gradedge.experiments.scoring`).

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

from gradedge.experiments.scoring.association import DEFAULT_RADII, check_point_sets, check_radii, repeat_counts_batch

__all__ = ["ChanceBaseline", "chance_baseline", "ratio_to_chance", "DEFAULT_DRAWS", "block_draws", "random_subsets"]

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

    Each draw picks, for every pose ``i``, ``k_i`` distinct samples uniformly without
    replacement — the ``k_i`` smallest of ``m_i`` uniform keys, so a whole block of
    draws is one ``rng.random((b, m_i))`` and one ``argpartition`` per pose
    (:func:`random_subsets`) — then associates the same points at every radius (common
    random numbers: the counts at different radii are compared on the same draw).
    The draws of a block go to the association in one call
    (:func:`gradedge.experiments.scoring.association.repeat_counts_batch`).  The block size depends
    only on the largest ``m_i`` (:func:`block_draws`), so the same seed gives the
    same counts.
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
    sizes = [len(f) + k for f, k in zip(fixed, ks)]
    dim = cand[0].shape[1]
    block = block_draws(max(len(c) for c in cand))
    for d0 in range(0, draws, block):
        b = min(block, draws - d0)
        # (b, n, d): every draw's points, pose by pose, fixed points first
        xy = np.concatenate([np.concatenate([np.broadcast_to(f, (b,) + f.shape),
                                             c[random_subsets(rng, b, len(c), k)]], axis=1)
                             for f, c, k in zip(fixed, cand, ks)], axis=1)
        all_counts[d0:d0 + b], two_counts[d0:d0 + b] = repeat_counts_batch(xy.reshape(b, sum(sizes), dim), sizes,
                                                                          radii_t)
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


#: Uniform keys drawn per block of draws, at most: bounds the block's memory
#: (32 MiB of keys) however large the scans.
_BLOCK_KEYS = 1 << 22


def block_draws(m_max: int) -> int:
    """Draws per block: up to 256, fewer when the scans are so long that the keys
    would pass :data:`_BLOCK_KEYS`."""
    return max(1, min(256, _BLOCK_KEYS // max(m_max, 1)))


def random_subsets(rng: np.random.Generator, b: int, m: int, k: int) -> np.ndarray:
    """(b, k) int: in each row, ``k`` distinct indices of ``range(m)``, uniformly.

    The indices of the ``k`` smallest of ``m`` iid uniform keys form a uniformly
    random ``k``-subset (every subset is equally likely to hold the ``k`` smallest;
    ties among doubles have probability ~m²/2⁵³).  The order within a row is that of
    ``argpartition``; the association does not depend on input order.
    """
    if k == 0:
        return np.zeros((b, 0), dtype=np.intp)
    keys = rng.random((b, m))
    if k == m:
        return np.broadcast_to(np.arange(m), (b, m))
    return np.argpartition(keys, k - 1, axis=1)[:, :k]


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
