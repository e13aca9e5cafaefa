"""The console tables of a run, one per source kind: what ``gradedge repeatability`` prints.

:func:`summary` picks the table of a result's kind; each reads only ``metrics.json``'s
dict, so a saved run prints the same table (``gradedge report``).
"""

from __future__ import annotations

import numpy as np

from gradedge.experiments.scoring.metrics import summary_table

__all__ = ["summary", "scene_summary", "three_d_summary", "log_summary"]


def _fmt(v, digits=2):
    if v is None:
        return "—"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def summary(metrics: dict, kind: str) -> str:
    """The table of a run of ``kind`` (``scene``, ``scene3d`` or ``log``)."""
    if kind == "log":
        return log_summary(metrics)
    return three_d_summary(metrics) if kind == "scene3d" else scene_summary(metrics)


def scene_summary(metrics: dict) -> str:
    """The 2-D scene run's table: features per pose, the counts per radius, the truth."""
    lines = [
        f"scene {metrics['scene']}, detector {metrics['detector']} {metrics['detector_config']}, "
        f"features on the {metrics['features_config']['side']} side, gaps {'counted' if metrics['features_config']['gaps'] else 'ignored'}",
        f"features per pose: {metrics['features_per_pose']} "
        f"(free edges {metrics['free_features_per_pose']}, detected {metrics['gradient_features_per_pose']})",
        "",
        summary_table(metrics),
        "",
    ]
    t = metrics["truth"]
    lines.append(f"truth (within {t['tolerance_m']} m): precision {_fmt(t['precision'])}, recall {_fmt(t['recall'])}, "
                 f"f1 {_fmt(t['f1'])}")
    for key, sub in t["by_label"].items():
        lines.append(f"  {key:17s} precision {_fmt(sub['precision'])} recall {_fmt(sub['recall'])}")
    g = metrics["repeated_groups_at_true_discontinuities"]["all_poses"]
    lines.append(f"all-pose groups at a true view-independent edge: {g['real']} of {g['groups']}")
    if metrics["scene"] == "paper_outdoor":  # the paper's Section 5 scene, and only it
        lines.append("(the paper reports 18 features found from all five positions within 1 m)")
    return "\n".join(lines)


def three_d_summary(metrics: dict) -> str:
    """The run's table: gain and chance per radius, then truth by class, kind and ring.

    Counts are whole numbers, so their chance intervals (percentiles interpolated
    between draws) are printed rounded to whole numbers; columns line up; classes
    without truth (the features that matched none) are left out of the class lines;
    the per-ring line is wrapped at about 100 characters, between rings."""
    import textwrap

    from gradedge.experiments.scoring.metrics import format_ratio

    head = (f"{'radius':>7} | {'all poses: gain':>15} {'chance gain [95 %]':>20} {'ratio':>7} | {'count':>6} "
            f"{'null':>5} | {'>= 2: gain':>10} {'chance':>8}")
    lines = [f"{metrics['sensor']['name']} ({metrics['sensor']['rings']} rings) on {metrics['config']['scene']}, "
             f"{metrics['n_poses']} poses, detector {metrics['config']['detector']}: "
             f"{np.mean(metrics['features_per_pose']):.0f} features a sweep", head]
    for row in metrics["by_radius"]:
        lo, hi = row["chance_gain_all_ci95"]
        band = f"{row['chance_gain_all']:.2f} [{round(lo):d}, {round(hi):d}]"
        lines.append(f"{row['radius_m']:>6g}m | {row['gain_all']:>15} {band:>20} {format_ratio(row, 'ratio_gain_all'):>7} | "
                     f"{row['repeated_all']:>6} {row['null_repeated_all']:>5} | {row['gain_at_least_two']:>10} "
                     f"{row['chance_gain_at_least_two']:>8.2f}")
    tr = metrics["truth"]

    def f(v):
        return "n/a" if v is None else f"{v:.2f}"

    lines.append(f"truth (ring crossings of creases, feet and silhouettes, within {tr['tolerance_m']} m): "
                 f"precision {f(tr['precision'])}, recall {f(tr['recall'])} ({tr['matched']} of {tr['n_truth']})")
    for split in ("by_class", "by_kind"):
        parts = [f"{k} {f(v['precision'])}/{f(v['recall'])} ({v['n_truth']})" for k, v in tr[split].items()
                 if v.get("n_truth")]
        lines.append("  " + ", ".join(parts))
    rings = [f"{r['elevation_deg']:+.1f}: {f(r['precision'])}/{f(r['recall'])}" for r in tr["by_ring"]]
    lines.extend(textwrap.wrap(", ".join(s.replace(" ", "\u00a0") for s in rings), width=100,
                               initial_indent="  by ring (elevation: precision/recall): ", subsequent_indent="    ",
                               break_on_hyphens=False))
    lines = [line.replace("\u00a0", " ") for line in lines]
    return "\n".join(lines)


def log_summary(metrics: dict) -> str:
    """The terminal table: header lines, then :func:`gradedge.experiments.scoring.metrics.summary_table`."""
    rd = metrics["read"]
    sp = metrics["features_per_scan"]
    noise = metrics["noise"]
    lines = [
        f"{metrics['source']} ({rd['format']}): {rd['scans']} scans read, {rd['no_return']} no-returns -> +inf, "
        f"{rd['skipped']} bad lines skipped" + (" (lenient)" if rd["skipped"] else "")
        + (f", poses from {rd['pose_topic']}" if rd.get("pose_topic") else "")
        + (f", {rd['dropped']} scans dropped (stamped outside the poses' time range)" if rd.get("dropped") else "")
        + (", file truncated: only the scans before the break are kept (lenient)" if rd.get("truncated") else ""),
        f"range noise: {noise['model']['description']} ({noise['source']})",
        f"detector {metrics['detector']} {metrics['detector_config']}, features on the "
        f"{metrics['features_config']['side']} side, gaps {'counted' if metrics['features_config']['gaps'] else 'ignored'}",
        f"{metrics['n_windows']} {metrics['windows_config']['rule']}"
        + (" (stopped early)" if metrics["stopped_early"] else ""),
        f"features per scan: mean {_fmt(sp['mean'], 1)}, std {_fmt(sp['std'], 1)}, min {_fmt(sp['min'], 0)}, "
        f"max {_fmt(sp['max'], 0)}; free edges per pose {[round(v, 1) for v in metrics['free_features_per_pose']]}",
        "",
        summary_table(metrics, unit="scans"),
    ]
    return "\n".join(lines)
