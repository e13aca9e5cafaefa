"""One scoring pipeline for the repeatability experiment, simulated or real.

A *window* is a set of scans of one place from different poses: a simulated run is
one window (the scene's poses), a real log many (:mod:`experiments.real.windows`).
Every window is scored by :func:`score_window`, every run summarised by
:func:`score_metrics` (the counts of ``metrics.json``), printed by
:func:`summary_table` and its features written by :func:`write_features_csv`.

What a window is scored on
--------------------------
For each radius (footnote 5's 1 m and tighter ones):

``repeated_all`` / ``repeated_at_least_two``
    Groups of the detector's features found from every pose / from at least two
    (:func:`experiments.association.associate`).
``null_repeated_*``
    The same counts of the *free* features alone: those the ``null`` detector
    places on the same scans (edges against open sky; :mod:`experiments.features`).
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

Many windows
------------
Counts are means over windows.  A chance level is the mean over windows of each
draw (the draws of different windows are independent), so its interval is that of
a random detector's mean over the same windows; ``*_std`` is the standard
deviation of the same per-draw means (ddof 1).  ``spread`` gives, per count, the
mean, std, min, max and number of windows.  With one window every count is that
window's.

Randomness: the draws of a window come from ``numpy.random.default_rng(seed + [k])``
for a caller-given ``seed`` list (``k`` = 0 plain chance, 1 chance gain, 2 + i the
i-th variant), so a run is reproducible draw for draw.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import gradedge as ge
from gradedge.experiments.scoring.association import Association, associate_radii, repeat_counts
from gradedge.experiments.scoring.chance import ChanceBaseline, chance_baseline
from gradedge.experiments.scoring.features import Features, features_from_events, free_features, free_mask

__all__ = ["ScanFeatures", "WindowScore", "scan_features", "score_window", "score_metrics", "summary_table",
           "write_features_csv", "HEADLINE_KEYS", "COUNT_KEYS", "format_ratio", "detector_kwargs", "spread_stats"]

#: The per-window counts whose means, spread and rows every run reports, gain first.
COUNT_KEYS = ("gain_all", "chance_gain_all", "ratio_gain_all",
              "gain_at_least_two", "chance_gain_at_least_two", "ratio_gain_at_least_two",
              "repeated_all", "null_repeated_all", "chance_repeated_all", "ratio_all",
              "repeated_at_least_two", "null_repeated_at_least_two", "chance_repeated_at_least_two",
              "ratio_at_least_two")

#: What ``metrics.json`` lists at its top level (at the configured radius).
HEADLINE_KEYS = COUNT_KEYS + ("ratio_gain_all_gt", "ratio_gain_at_least_two_gt", "ratio_all_gt",
                              "ratio_at_least_two_gt", "chance_gain_all_ci95", "chance_gain_at_least_two_ci95",
                              "chance_repeated_all_ci95", "chance_repeated_at_least_two_ci95")

#: Seeds of the random control, one stream per scan: ``[seed, RANDOM_STREAM, scan]``.
RANDOM_STREAM = 2000


def detector_kwargs(detector, seed: int, scan_id: int) -> dict:
    """Keyword arguments of ``detector`` (a :class:`~experiments.config.DetectorConfig`)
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
    """Place a detector's events (:func:`~experiments.features.features_from_events`),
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


# --------------------------------------------------------------------------- summaries
def _ratio(count: float, draws: np.ndarray, trials: int):
    """(ratio, lower bound): ``count / mean(draws)``; with no hit in any draw, the
    rule-of-three bound ``count · trials / 3`` instead; neither for 0 / 0 or a mean
    ≤ 0 otherwise (gains can be negative)."""
    mean = float(draws.mean())
    if mean > 0.0:
        return count / mean, None
    if np.all(draws == 0) and count > 0:
        return None, count * trials / 3.0
    return None, None


def _row(windows: list, j: int, variant: str | None) -> dict:
    """One ``by_radius`` row: radius index ``j``, means over windows (module docstring)."""
    w_count = len(windows)
    r = windows[0].radii[j]
    many = w_count > 1

    def mean(values):
        v = np.asarray(values, dtype=np.float64)
        return float(v.mean()) if many else (int(v[0]) if float(v[0]).is_integer() else float(v[0]))

    def draws(matrix_of):  # (draws,) per-draw means over windows
        return np.mean([matrix_of(w)[:, j] for w in windows], axis=0)

    out = {"radius_m": r}
    if variant is None:
        assoc = [w.associations[r] for w in windows]
        chance = (lambda w: w.chance.all_counts, lambda w: w.chance.two_counts)
    else:
        assoc = [w.variants[variant][0][r] for w in windows]
        chance = (lambda w: w.variants[variant][1].all_counts, lambda w: w.variants[variant][1].two_counts)
    trials = sum(w.chance.draws for w in windows)
    per_window = {}
    for which, attr, ch in (("all", "repeated_all", chance[0]), ("at_least_two", "repeated_at_least_two", chance[1])):
        counts = [getattr(a, attr) for a in assoc]
        per_window[attr] = counts
        out[attr] = mean(counts)
        d = draws(ch)
        out[f"chance_{attr}"] = float(d.mean())
        out[f"chance_{attr}_std"] = float(d.std(ddof=1)) if d.size > 1 else None
        out[f"chance_{attr}_ci95"] = [float(v) for v in np.percentile(d, [2.5, 97.5])]
        out[f"ratio_{which}"], out[f"ratio_{which}_gt"] = _ratio(float(np.mean(counts)), d, trials)
        per_window[f"chance_{attr}"] = [float(ch(w)[:, j].mean()) for w in windows]
        per_window[f"ratio_{which}"] = [_ratio(float(c), ch(w)[:, j], w.chance.draws)[0]
                                        for c, w in zip(counts, windows)]
        if variant is not None:
            continue
        row = 0 if which == "all" else 1
        null = [int(w.null_counts[row, j]) for w in windows]
        gain = [c - n for c, n in zip(counts, null)]
        out[f"null_{attr}"] = mean(null)
        out[f"gain_{which}"] = mean(gain)
        gain_chance = (lambda w, row=row: (w.chance_gain.all_counts if row == 0 else w.chance_gain.two_counts)
                       - w.null_counts[row][None, :])
        dg = draws(gain_chance)
        out[f"chance_gain_{which}"] = float(dg.mean())
        out[f"chance_gain_{which}_std"] = float(dg.std(ddof=1)) if dg.size > 1 else None
        out[f"chance_gain_{which}_ci95"] = [float(v) for v in np.percentile(dg, [2.5, 97.5])]
        out[f"ratio_gain_{which}"], out[f"ratio_gain_{which}_gt"] = _ratio(float(np.mean(gain)), dg, trials)
        per_window[f"null_{attr}"] = null
        per_window[f"gain_{which}"] = gain
        per_window[f"chance_gain_{which}"] = [float(gain_chance(w)[:, j].mean()) for w in windows]
        per_window[f"ratio_gain_{which}"] = [_ratio(float(g), gain_chance(w)[:, j], w.chance.draws)[0]
                                             for g, w in zip(gain, windows)]
    if many:
        out["spread"] = {k: spread_stats(v) for k, v in per_window.items()}
    return out


def spread_stats(values) -> dict:
    """Mean, std (ddof 1), min, max and n of the defined (non-None) values."""
    v = np.array([x for x in values if x is not None], dtype=np.float64)
    if v.size == 0:
        return {"mean": None, "std": None, "min": None, "max": None, "n": 0}
    return {"mean": float(v.mean()), "std": float(v.std(ddof=1)) if v.size >= 2 else None,
            "min": float(v.min()), "max": float(v.max()), "n": int(v.size)}


def score_metrics(windows: list, radius: float) -> dict:
    """The scoring part of ``metrics.json`` for one or many windows.

    ``{<HEADLINE_KEYS at radius>, "chance_draws", "n_windows", "by_radius": [row per
    radius], "variants": {name: {"by_radius": [...]}}, "spread"?}`` (module docstring).
    """
    if not windows:
        raise ValueError("no windows to score")
    radii = windows[0].radii
    rows = [_row(windows, j, None) for j in range(len(radii))]
    top = rows[radii.index(radius)]
    out = {k: top[k] for k in HEADLINE_KEYS}
    if "spread" in top:
        out["spread"] = top["spread"]
    out.update({"chance_draws": windows[0].chance.draws, "n_windows": len(windows), "by_radius": rows,
                "variants": {name: {"by_radius": [_row(windows, j, name) for j in range(len(radii))]}
                             for name in windows[0].variants}})
    return out


def format_ratio(row: dict, key: str, digits: int = 1) -> str:
    """A ratio of a row as text: the number, ``> X`` when chance never hit, else ``n/a``."""
    value, bound = row.get(key), row.get(f"{key}_gt")
    if value is not None:
        return f"{value:.{digits}f}"
    if bound is not None:
        return f"> {bound:.0f}" if bound >= 10 else f"> {bound:.{digits}f}"
    return "n/a"


def _num(v, digits=2):
    if v is None:
        return "—"
    return str(v) if isinstance(v, int) else f"{v:.{digits}f}"


def _band(row, key, digits=2):
    lo, hi = row[f"{key}_ci95"]
    return f"{row[key]:.{digits}f} [{lo:.{digits}g}, {hi:.{digits}g}]"


def summary_table(metrics: dict, unit: str = "poses") -> str:
    """The terminal table of a run: the gain over free edges and its ratio to chance
    first, the plain counts beside."""
    n = metrics["n_poses"]
    many = metrics["n_windows"] > 1
    lines = [f"gain = groups of the detector's features − groups of the free edges alone (null detector); "
             f"chance = {metrics['chance_draws']} draws, [95 % interval]"
             + ("; means over windows" if many else "")]
    head = (f"{'radius':>7} | {'all ' + str(n) + ' ' + unit + ': gain':>18} {'chance gain':>20} {'ratio':>7} "
            f"| {'count':>6} {'null':>6} {'chance':>20} {'ratio':>7} | {'≥ 2: gain':>9} {'chance gain':>20} "
            f"{'ratio':>6}")
    lines.append(head)
    for row in metrics["by_radius"]:
        lines.append(f"{row['radius_m']:>6g}m | {_num(row['gain_all']):>18} {_band(row, 'chance_gain_all'):>20} "
                     f"{format_ratio(row, 'ratio_gain_all'):>7} | {_num(row['repeated_all']):>6} "
                     f"{_num(row['null_repeated_all']):>6} {_band(row, 'chance_repeated_all'):>20} "
                     f"{format_ratio(row, 'ratio_all'):>7} | {_num(row['gain_at_least_two']):>9} "
                     f"{_band(row, 'chance_gain_at_least_two'):>20} {format_ratio(row, 'ratio_gain_at_least_two', 2):>6}")
    for name, v in metrics["variants"].items():
        top = next(r for r in v["by_radius"] if r["radius_m"] == metrics["radius_m"])
        lines.append(f"variant {name:14s}: all {unit} {_num(top['repeated_all'])} "
                     f"(chance {top['chance_repeated_all']:.2f}, ratio {format_ratio(top, 'ratio_all')}), "
                     f"≥ 2 {unit} {_num(top['repeated_at_least_two'])} "
                     f"(chance {top['chance_repeated_at_least_two']:.2f})")
    return "\n".join(lines)


FEATURE_COLUMNS = ("window", "pose", "scan", "sample_index", "event_index", "kind", "free", "bearing_rad", "range_m",
                   "x_m", "y_m", "D", "group", "group_size", "truth")


def write_features_csv(path, windows: list, radius: float) -> Path:
    """``features.csv``: one row per feature of every window (:data:`FEATURE_COLUMNS`);
    ``group`` is its group at ``radius`` (-1 none), ``truth`` the true discontinuity
    it matched ("" without truth)."""
    path = Path(path)
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(FEATURE_COLUMNS)
        for win in windows:
            assoc = win.associations[radius]
            for p, s in enumerate(win.scans):
                f = s.features
                for j in range(len(f)):
                    g = int(assoc.labels[p][j])
                    w.writerow([win.index, p, s.scan_id, int(f.index[j]), int(f.event_index[j]), f.kind[j],
                                int(s.free[j]), f"{f.bearing[j]:.6f}", f"{f.range[j]:.4f}", f"{f.xy[j, 0]:.4f}",
                                f"{f.xy[j, 1]:.4f}", "" if math.isnan(f.D[j]) else f"{f.D[j]:.3f}", g,
                                int(assoc.sizes[g]) if g >= 0 else 0,
                                "" if s.truth_labels is None else s.truth_labels[j]])
    return path
