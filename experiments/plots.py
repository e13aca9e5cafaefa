"""Figures in the style of the paper.  Each function draws on a given ``ax``.

* :func:`plan_view` — Fig. 11: one scan in Cartesian coordinates with its 3σ bounds
  and the features (circles), the vehicle as a triangle.
* :func:`repeat_view` — Fig. 12: every pose's features; stars for groups found from
  every pose, circles for groups found from at least two.
* :func:`range_bearing` — Figs. 7–10: range against bearing with the applied gate
  (dashed) and the features (stars).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["plan_view", "repeat_view", "range_bearing", "save_repeatability_figures", "new_figure"]


def new_figure(*args, **kwargs):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt.subplots(*args, **kwargs)


def _vehicle(ax, pose, color="k", size=0.8):
    x, y, h = pose
    tri = np.array([[1.2, 0.0], [-0.6, 0.5], [-0.6, -0.5]]) * size
    rot = np.array([[np.cos(h), -np.sin(h)], [np.sin(h), np.cos(h)]])
    ax.fill(*(tri @ rot.T + [x, y]).T, color=color, zorder=5)


def _envelope_points(scan, ranges, limit):
    r = np.where(np.isfinite(ranges) & (ranges > 0) & (ranges < limit), ranges, np.nan)
    return scan.points(r)


def plan_view(ax, run, limit=None):
    """Fig. 11 for one :class:`~experiments.repeatability.PoseRun`."""
    scan, det = run.scan, run.detection
    limit = limit or scan.range_max
    pts = scan.points(np.where(scan.valid, scan.ranges, np.nan))
    ax.plot(*pts.T, ".", ms=1.5, color="0.2", label="range data")
    for arr, lab in ((det.lower, "3σ bounds"), (det.upper, None)):
        e = _envelope_points(scan, arr, limit)
        ax.plot(*e.T, "--", lw=0.5, color="tab:blue", label=lab)
    f = run.features
    ax.plot(*f.xy.T, "o", mfc="none", mec="tab:red", ms=6, label="features")
    _vehicle(ax, scan.pose)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="upper right", fontsize=7)


def repeat_view(ax, result, radius=None):
    """Fig. 12: all poses' features, stars (all poses) and circles (at least two)."""
    assoc = result.association(radius)
    n = len(result.runs)
    for p, run in enumerate(result.runs):
        ax.plot(*run.features.xy.T, ".", ms=2, color="0.6")
        ax.plot(*run.scan.points(np.where(run.scan.valid, run.scan.ranges, np.nan)).T, ",", color="0.85")
        _vehicle(ax, run.scan.pose, color="tab:green")
    if len(assoc.sizes):
        all_ = assoc.sizes == n
        two = (assoc.sizes >= 2) & ~all_
        ax.plot(*assoc.centres[two].T, "o", mfc="none", mec="tab:blue", ms=7,
                label=f"found from ≥ 2 poses ({int(two.sum())})")
        ax.plot(*assoc.centres[all_].T, "*", color="tab:red", ms=11,
                label=f"found from all {n} poses ({int(all_.sum())})")
    truth = result.scene.truth.points
    if len(truth):
        ax.plot(*np.asarray(truth).T, "x", color="k", ms=5, label="true view-independent edges")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{result.scene.name}: radius {assoc.radius:g} m")
    ax.legend(loc="upper right", fontsize=7)


def range_bearing(ax, scan, detection, features_index=None, window=None, limit=None):
    """Figs. 7–10: range vs bearing, the applied gate (dashed) and the features."""
    b = scan.bearings
    sel = np.ones(b.size, bool) if window is None else (b >= window[0]) & (b <= window[1])
    limit = limit or min(scan.range_max, np.nanmax(np.where(scan.valid, scan.ranges, np.nan)) * 1.5)
    r = np.where(scan.valid, scan.ranges, np.nan)
    ax.plot(b[sel], r[sel], "-", lw=0.8, color="k", label="range")
    for arr, lab in ((detection.lower, "gate (lower − 3√s, upper + 3√s)"), (detection.upper, None)):
        v = np.where(np.isfinite(arr) & (arr > 0) & (arr < limit), arr, np.nan)
        ax.plot(b[sel], v[sel], "--", lw=0.6, color="tab:blue", label=lab)
    idx = detection.indices if features_index is None else np.asarray(features_index)
    idx = idx[sel[idx]] if idx.size else idx
    ax.plot(b[idx], scan.ranges[idx], "*", color="tab:red", ms=8, label="features")
    ax.set_xlabel("bearing (rad)")
    ax.set_ylabel("range (m)")
    ax.set_ylim(0, limit)
    ax.legend(loc="upper right", fontsize=7)


def save_repeatability_figures(result, run_dir: Path) -> list[Path]:
    run_dir = Path(run_dir)
    paths = []
    fig, ax = new_figure(figsize=(8, 7))
    plan_view(ax, result.runs[0])
    ax.set_title(f"Fig. 11 style: {result.scene.name}, pose {tuple(round(v, 2) for v in result.runs[0].pose)}")
    paths.append(run_dir / "fig11_plan_view.png")
    fig.savefig(paths[-1], dpi=130, bbox_inches="tight")
    fig, ax = new_figure(figsize=(8, 7))
    repeat_view(ax, result)
    paths.append(run_dir / "fig12_repeatability.png")
    fig.savefig(paths[-1], dpi=130, bbox_inches="tight")
    fig, ax = new_figure(figsize=(11, 4))
    run = result.runs[0]
    range_bearing(ax, run.scan, run.detection, run.features.event_index)
    ax.set_title("Figs. 7–8 style: range vs bearing, pose 0")
    paths.append(run_dir / "fig7_range_bearing.png")
    fig.savefig(paths[-1], dpi=130, bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close("all")
    return paths
