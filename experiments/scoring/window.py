"""The score of one window of the repeatability experiment, simulated or real.

A *window* is a set of scans of one place from different poses: a simulated run is
one window (the scene's poses), a real log many
(:mod:`gradedge.experiments.sources.log_windows`).  Every window is scored by
:func:`score_window`; a run's windows are summarised by
:func:`gradedge.experiments.scoring.metrics.score_metrics` (the counts of
``metrics.json``).

What a window is scored on
--------------------------
For each radius (footnote 5's 1 m and tighter ones):

``repeated_all`` / ``repeated_at_least_two``
    Groups of the detector's features found from every pose / from at least two
    (:func:`gradedge.experiments.scoring.association.associate`).
``null_repeated_*``
    The same counts of the *free* features alone: those the ``null`` detector
    places on the same scans (edges against open sky; :mod:`gradedge.experiments.scoring.features`).
    A detector that never fires scores exactly these.
``gain_* = repeated_* − null_repeated_*``
    What the detector adds to what the scans give away.
``chance_gain_*``
    The gain when the free features are kept and the detector's own features (those
    on no free sample) are replaced by as many random valid samples per pose (not
    on free samples), mean over draws, with ``chance_gain_*_ci95`` (2.5 / 97.5
    percentiles of the draws).
``ratio_gain_* = gain_* / chance_gain_*``
    The headline: how many times chance the detector's own repeatable features are.
``chance_repeated_*``, ``ratio_*``
    Today's plain chance level: *all* features replaced by random valid samples.

A ``null`` detector has no own features, so its gain is 0 by construction and its
chance gain 0 as well; a ``random`` detector's gain is a draw of the chance gain.

Ratios to a chance level that no draw reached (every draw 0) are undefined; the
row then holds ``None`` for the ratio and, under ``<ratio>_gt``, a 95 % lower bound
``count / (3 / trials)`` (the "rule of three": zero hits in ``trials`` draws put the
mean below ``3 / trials`` at 95 % confidence), printed as ``> X``.

Randomness: the draws of a window come from ``numpy.random.default_rng(seed + [k])``
for a caller-given ``seed`` list (``k`` = 0 plain chance, 1 chance gain, 2 + i the
i-th variant), so a run is reproducible draw for draw.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

import gradedge as ge
from gradedge.experiments.scoring.association import Association, associate_radii, repeat_counts
from gradedge.experiments.scoring.chance import ChanceBaseline, chance_baseline
from gradedge.experiments.scoring.features import Features, features_from_events, free_features, free_mask

__all__ = ["ScanFeatures", "WindowScore", "scan_features", "score_window", "detector_kwargs", "RANDOM_STREAM"]


#: Seeds of the random control, one stream per scan: ``[seed, RANDOM_STREAM, scan]``.
RANDOM_STREAM = 2000


def detector_kwargs(detector, seed: int, scan_id: int) -> dict:
    """Keyword arguments of ``detector`` (a :class:`~gradedge.experiments.config.DetectorConfig`)
    for one scan: a detector that takes a ``seed`` (the ``random`` control) and was
    given none gets ``[seed, RANDOM_STREAM, scan_id]``, so each scan of a run draws
    its own numbers and the run is reproducible."""
    kw = detector.kwargs()
    if detector.takes("seed") and "seed" not in detector.params:
        kw["seed"] = [int(seed), RANDOM_STREAM, int(scan_id)]
    return kw


@dataclass(eq=False)
class ScanFeatures:
    """One scan as the scorer sees it.

    Attributes
    ----------
    scan_id : int
        The scan's index (pose index of a simulated run, log index of a real one).
    pose : (3,) float
        Vehicle pose (x m, y m, heading rad).
    features : Features
        The detector's features, placed as configured.
    free : (m,) bool
        Which of them are free (on a sample the ``null`` detector places one on).
    free_points : (f, d) float
        The ``null`` detector's features (m).
    candidates : (v, d) float
        World points of the scan's valid samples: where a chance point may fall (m).
    own_candidates : (v', d) float
        The candidates not on a free sample: where a replaced own feature may fall.
    variants : dict of str to (m_v, d) float
        The other placements scored beside (``far_side`` / ``near_side``,
        ``gradient_only``); empty when not asked for.
    truth_labels : (m,) str or None
        Per feature, the true discontinuity it matched (simulated runs).
    """

    scan_id: int
    pose: tuple
    features: Features
    free: np.ndarray
    free_points: np.ndarray
    candidates: np.ndarray
    own_candidates: np.ndarray
    variants: dict = field(default_factory=dict)
    truth_labels: np.ndarray | None = None

    @property
    def points(self) -> np.ndarray:
        return self.features.xy

    @property
    def n_own(self) -> int:
        return int(np.count_nonzero(~self.free))


def scan_features(scan: ge.Scan, detection: ge.DetectionResult, side: str = "near", gaps: bool = True,
                  variants: bool = True, scan_id: int = 0) -> ScanFeatures:
    """Place a detector's events (:func:`~gradedge.experiments.scoring.features.features_from_events`),
    find the free features of the same scan and the candidates of its chance draws."""
    feats = features_from_events(scan, detection, side, gaps)
    free = free_features(scan, side, gaps)
    pts = scan.points()
    valid = np.flatnonzero(scan.valid)
    own_valid = valid[~np.isin(valid, free.index)]
    other = {}
    if variants:
        other_side = "far" if side == "near" else "near"
        other[f"{other_side}_side"] = features_from_events(scan, detection, other_side, gaps).xy
        other["gradient_only"] = feats.select(~np.isin(feats.kind, ge.STREAM_KINDS)).xy
    return ScanFeatures(scan_id, tuple(float(v) for v in scan.pose) if scan.pose is not None else None, feats,
                        free_mask(feats, free), free.xy, pts[valid], pts[own_valid], other)


@dataclass(eq=False)
class WindowScore:
    """The association, free features and chance draws of one window.

    ``associations[r]``: the detector's features at radius ``r``; ``null_counts``:
    (2, r) int, the free features' all-pose and at-least-two counts; ``chance``:
    plain chance; ``chance_gain``: the free features plus random own ones (its
    counts minus ``null_counts`` are the chance gains); ``variants[name]``:
    ``(associations, chance)`` of each other placement.
    """

    index: int
    radii: tuple
    scans: list
    associations: dict
    null_counts: np.ndarray
    chance: ChanceBaseline
    chance_gain: ChanceBaseline
    variants: dict = field(default_factory=dict)

    @property
    def n_poses(self) -> int:
        return len(self.scans)

    def association(self, radius) -> Association:
        return self.associations[radius]


def score_window(scans, radii, seed: list, draws: int, index: int = 0) -> WindowScore:
    """Score one window of :class:`ScanFeatures` (module docstring); ``seed`` a list of ints."""
    radii = tuple(radii)
    points = [s.points for s in scans]
    assocs = associate_radii(points, radii)
    null = np.array(repeat_counts([s.free_points for s in scans], radii))
    chance = chance_baseline([s.candidates for s in scans], [len(p) for p in points], radii,
                             rng=np.random.default_rng(list(seed) + [0]), draws=draws)
    chance_gain = chance_baseline([s.own_candidates for s in scans], [s.n_own for s in scans], radii,
                                  rng=np.random.default_rng(list(seed) + [1]), draws=draws,
                                  fixed=[s.free_points for s in scans])
    variants = {}
    for k, name in enumerate(scans[0].variants):
        vp = [s.variants[name] for s in scans]
        variants[name] = (associate_radii(vp, radii),
                          chance_baseline([s.candidates for s in scans], [len(p) for p in vp], radii,
                                          rng=np.random.default_rng(list(seed) + [2 + k]), draws=draws))
    return WindowScore(index, radii, list(scans), assocs, null, chance, chance_gain, variants)
