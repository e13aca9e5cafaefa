"""The figure of a 3-D repeatability run: plan and side views of features, groups and true edges."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gradedge.sim.edge_truth import scene_edges

__all__ = ["save_figure"]


def save_figure(result, path: Path, options=None) -> Path:
    """``result``'s figure (a :class:`~gradedge.experiments.pipeline.three_d_run.ThreeDResult`)
    to ``path``: plan (x-y) and side (x-z) views: pose 0's returns, every pose's features, the
    groups found from all poses at the headline radius, and the true edges."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure

    fig = Figure(figsize=(13, 9), dpi=100)
    FigureCanvasAgg(fig)
    ax_plan = fig.add_subplot(2, 1, 1)
    ax_side = fig.add_subplot(2, 1, 2)
    sw = result.sweeps[0]
    cloud = np.concatenate([sw.points(k)[s.valid] for k, s in enumerate(sw.rings)])
    edges = scene_edges(result.scene, result.config.crease_deg)
    for ax, (i, j), name in ((ax_plan, (0, 1), "plan (x-y)"), (ax_side, (0, 2), "side (x-z)")):
        ax.scatter(cloud[:, i], cloud[:, j], s=0.2, c="0.75", label="pose 0 returns", rasterized=True)
        segs = np.stack([edges.a[:, [i, j]], edges.b[:, [i, j]]], axis=1)
        ax.add_collection(LineCollection(segs, colors="k", linewidths=0.4, alpha=0.5, label="true edges"))
        for p, pf in enumerate(result.poses):
            pts = pf.points
            ax.scatter(pts[:, i], pts[:, j], s=3, label=f"features, pose {p}")
        assoc = result.window.associations[result.config.radius]
        centres = np.asarray(assoc.centres)[np.asarray(assoc.sizes) == len(result.poses)] \
            if len(assoc.sizes) else np.zeros((0, 3))
        if centres.shape[0]:
            ax.scatter(centres[:, i], centres[:, j], s=60, facecolors="none", edgecolors="r",
                       label=f"found from all poses ({result.config.radius:g} m)")
        for pf in result.poses:
            ax.plot(pf.origin[i], pf.origin[j], "k^", ms=6)
        ax.set_title(f"{result.scene.name}, {result.config.sensor}, {result.config.detector}: {name}")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)" if j == 1 else "z (m)")
        if j == 1:
            ax.set_aspect("equal")
    ax_plan.legend(fontsize=6, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, markerscale=3)
    fig.tight_layout()
    if options is None:
        fig.savefig(path)
        return path
    from gradedge.experiments.viz.figure_output import save_figure as save

    return save(fig, Path(path).with_suffix(""), options)  # its format and dpi
