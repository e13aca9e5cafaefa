"""One scan with a detector's events and, in simulation, its truth: a plot for a notebook.

``plot_scan(scan, detection, truth=None, ax=None)`` draws, in the world plane (m):

* the scan's valid returns (grey dots) and the sensor (a triangle along its heading);
* the detector's features on their occluding side (red circles; their kinds in the
  legend), and its ``gap``/``resume`` events against no return (blue crosses, the free
  edges);
* with ``truth`` (a :class:`gradedge.sim.ScanTruth`), the true discontinuities: jumps
  and creases (green +), view-dependent ones hollow.

It returns the axes, so a caller adds to them; without ``ax`` it makes a figure of its
own (no GUI backend: :func:`gradedge.experiments.viz.plots.new_figure`), to save with
``ax.figure.savefig(...)``.
"""

from __future__ import annotations

import numpy as np

import gradedge as ge

__all__ = ["plot_scan"]


def plot_scan(scan: ge.Scan, detection: ge.DetectionResult | None = None, truth=None, ax=None, title: str | None = None):
    """Draw ``scan`` with ``detection``'s events and ``truth`` (module docstring); returns the axes."""
    from gradedge.experiments.scoring.features import features_from_events
    from gradedge.experiments.viz.plots import draw_vehicle, new_figure

    if ax is None:
        _, ax = new_figure(figsize=(6.0, 6.0))
    pts = scan.points()
    ok = scan.valid
    ax.plot(pts[ok, 0], pts[ok, 1], ".", ms=1.5, color="0.6", label="returns", zorder=1)
    pose = scan.pose if scan.pose is not None else (0.0, 0.0, 0.0)
    draw_vehicle(ax, pose)
    if truth is not None:
        t = truth.select(truth.side != "far")
        for dependent, face in ((False, "tab:green"), (True, "none")):
            sel = t.select((t.view_dependent == dependent) & (t.kind != "sky"))
            if len(sel):
                ax.scatter(sel.point[:, 0], sel.point[:, 1], marker="P", s=40, facecolors=face,
                           edgecolors="tab:green", zorder=2,
                           label="truth (view-dependent)" if dependent else "truth")
    if detection is not None:
        f = features_from_events(scan, detection, "near", True)
        own = np.isin(f.kind, ge.FEATURE_KINDS)
        if own.any():
            kinds = ", ".join(sorted(set(f.kind[own].tolist())))
            ax.scatter(f.xy[own, 0], f.xy[own, 1], s=30, facecolors="none", edgecolors="tab:red", zorder=3,
                       label=f"features ({kinds})")
        if (~own).any():
            ax.scatter(f.xy[~own, 0], f.xy[~own, 1], marker="x", s=20, color="tab:blue", zorder=3,
                       label="free edges (gap/resume)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if title:
        ax.set_title(title)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", frameon=False)
    return ax
