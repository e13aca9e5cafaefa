"""The metrics of a run: its windows' scores summarised, printed and tabulated.

:func:`score_metrics` gives the counts of ``metrics.json`` from the
:class:`~gradedge.experiments.scoring.window.WindowScore` of every window (the counts
themselves are defined in :mod:`gradedge.experiments.scoring.window`),
:func:`summary_table` prints them and :func:`write_features_csv` writes the features
of every window.

Many windows
------------
Counts are means over windows.  A chance level is the mean over windows of each
draw (the draws of different windows are independent), so its interval is that of
a random detector's mean over the same windows; ``*_std`` is the standard
deviation of the same per-draw means (ddof 1).  ``spread`` gives, per count, the
mean, std, min, max and number of windows.  With one window every count is that
window's.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

__all__ = ["score_metrics", "summary_table", "write_features_csv", "HEADLINE_KEYS", "COUNT_KEYS", "format_ratio", "format_p",
           "spread_stats", "FEATURE_COLUMNS"]


#: The per-window counts whose means, spread and rows every run reports, gain first.
COUNT_KEYS = ("gain_all", "chance_gain_all", "ratio_gain_all",
              "repeated_all", "null_repeated_all", "chance_repeated_all", "ratio_all")


#: What ``metrics.json`` lists at its top level (at the configured radius).
HEADLINE_KEYS = COUNT_KEYS + ("ratio_gain_all_gt", "ratio_all_gt", "chance_gain_all_ci95", "chance_repeated_all_ci95")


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
        chance = lambda w: w.chance.all_counts  # noqa: E731
    else:
        assoc = [w.variants[variant][0][r] for w in windows]
        chance = lambda w: w.variants[variant][1].all_counts  # noqa: E731
    trials = sum(w.chance.draws for w in windows)
    per_window = {}
    # Only the groups found from every pose: a "found from at least two" count measures
    # fragmentation (features repeating from many poses make fewer groups than scattered
    # pairs), so it is not reported; the per-feature protocol is the score.
    for which, attr, ch in (("all", "repeated_all", chance),):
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
        row = 0
        null = [int(w.null_counts[row, j]) for w in windows]
        gain = [c - n for c, n in zip(counts, null)]
        out[f"null_{attr}"] = mean(null)
        out[f"gain_{which}"] = mean(gain)
        gain_chance = (lambda w, row=row: w.chance_gain.all_counts - w.null_counts[row][None, :])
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


def format_p(p) -> str:
    """A p-value as text: three decimals, ``< 0.001`` below them (the paired test's p is a
    t tail and may be far smaller, which three decimals would print as 0), ``—`` for None."""
    if p is None:
        return "—"
    return "< 0.001" if p < 0.001 else f"{p:.3f}"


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
            f"| {'count':>6} {'null':>6} {'chance':>20} {'ratio':>7}")
    lines.append(head)
    for row in metrics["by_radius"]:
        lines.append(f"{row['radius_m']:>6g}m | {_num(row['gain_all']):>18} {_band(row, 'chance_gain_all'):>20} "
                     f"{format_ratio(row, 'ratio_gain_all'):>7} | {_num(row['repeated_all']):>6} "
                     f"{_num(row['null_repeated_all']):>6} {_band(row, 'chance_repeated_all'):>20} "
                     f"{format_ratio(row, 'ratio_all'):>7}")
    for name, v in metrics["variants"].items():
        top = next(r for r in v["by_radius"] if r["radius_m"] == metrics["radius_m"])
        lines.append(f"variant {name:14s}: all {unit} {_num(top['repeated_all'])} "
                     f"(chance {top['chance_repeated_all']:.2f}, ratio {format_ratio(top, 'ratio_all')})")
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
