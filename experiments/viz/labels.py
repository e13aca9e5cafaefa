"""Letter labels placed beside points without colliding, deterministically.

:func:`place_labels` puts each label at the first of a fixed list of offsets around its
point (in points, so the same at any dpi) where the text's box, as the renderer
measures it, lies inside the axes and overlaps no label already placed, no marker of
the labelled points and no other obstacle (the legend, markers of unlabelled points).
When no near offset is free it tries farther ones and draws a thin leader line to
the point.  The same figure gives the same placement.

Labels carry ``gid = "letter:<text>"`` and the labelled markers' boxes come from
:func:`marker_boxes`, so a test can measure every label against every marker.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["PlacedLabel", "place_labels", "marker_boxes", "drawn_marker_boxes", "text_box", "overlap", "LETTER_GID"]

LETTER_GID = "letter:"

#: Directions tried around a point, in order: above first (the paper's habit), then the sides and below.
_DIRECTIONS_DEG = (90, 45, 135, 0, 180, -45, -135, -90)
_NEAR = (1.5, 4.0, 8.0)  # gaps (points) between marker and text box that need no leader line
_FAR = (14.0, 22.0, 34.0, 50.0)  # farther ones, drawn with a leader line


@dataclass(frozen=True)
class PlacedLabel:
    """One placed label: its Text artist, its point (data coords), offset (points) and
    whether a leader line joins them; ``overlaps`` > 0 only when no free place existed
    (the least-overlapping one was taken)."""

    text: object
    anchor: tuple
    offset: tuple
    leader: bool
    overlaps: int


def overlap(a, b, tol: float = 0.0) -> bool:
    """Whether two display boxes (matplotlib Bbox) share more than ``tol`` pixels each way."""
    return (min(a.x1, b.x1) - max(a.x0, b.x0) > tol) and (min(a.y1, b.y1) - max(a.y0, b.y0) > tol)


def text_box(text, renderer):
    """The display box of a Text or Annotation's text alone (no arrow), from the renderer."""
    from matplotlib.text import Annotation, Text

    if isinstance(text, Annotation):
        text.update_positions(renderer)
    return Text.get_window_extent(text, renderer)


def marker_boxes(ax, xy, size_pt: float):
    """(n,) display boxes of square markers ``size_pt`` points across at data points ``xy`` ((n, 2))."""
    from matplotlib.transforms import Bbox

    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    half = 0.5 * size_pt * ax.figure.dpi / 72.0
    disp = ax.transData.transform(xy) if xy.size else np.zeros((0, 2))
    return [Bbox.from_extents(x - half, y - half, x + half, y + half) for x, y in disp]


def drawn_marker_boxes(ax, pad: float = 0.0):
    """Display boxes of every marker of the lines on ``ax`` whose gid starts with
    ``"markers:"`` (the plots tag the features, stars and circles so), each its
    marker size plus ``pad`` points each side."""
    out = []
    for line in ax.get_lines():
        if not str(line.get_gid() or "").startswith("markers:"):
            continue
        xy = np.asarray(line.get_xydata(), dtype=float).reshape(-1, 2)
        xy = xy[np.all(np.isfinite(xy), axis=1)]
        out += marker_boxes(ax, xy, float(line.get_markersize()) + 2 * pad)
    return out


def place_labels(ax, xy, texts, *, marker_size: float = 8.0, obstacles=(), avoid_legend: bool = True,
                 directions=_DIRECTIONS_DEG, pad: float = 1.0, leader_color="0.35", **text_kw) -> list[PlacedLabel]:
    """Place ``texts[k]`` beside data point ``xy[k]`` on ``ax``; returns one :class:`PlacedLabel` each.

    Parameters
    ----------
    xy : (n, 2) float
        The labelled points, data coordinates.  Call after the axes' limits and the
        figure's layout are final: the placement is measured in display space.
    texts : sequence of n str
    marker_size : float
        Size (points) of the labelled points' markers; every label keeps off all of them.
    obstacles : sequence of Bbox
        Further display boxes to keep off (markers of unlabelled points, other text).
    avoid_legend : bool
        Keep off the axes' legend, if it has one.
    directions : sequence of float
        Directions (degrees, counter-clockwise from +x) tried at each radius, in order.
    pad : float
        Points of clearance required around each box.
    text_kw
        Passed to ``ax.annotate`` (fontsize, color, weight, ...).
    """
    from matplotlib import patheffects

    fig = ax.figure
    fig.canvas.draw()  # final limits, ticks and legend position
    renderer = fig.canvas.get_renderer()
    # leader lines are data; frozen limits keep them from moving the axes the labels were measured in
    ax.set_xlim(ax.get_xlim())
    ax.set_ylim(ax.get_ylim())
    px = fig.dpi / 72.0
    padpx = pad * px
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    if len(texts) != len(xy):
        raise ValueError(f"place_labels: {len(texts)} texts for {len(xy)} points")
    frame = ax.get_window_extent(renderer)
    markers = marker_boxes(ax, xy, marker_size + 2 * pad)
    blocked = list(obstacles) + drawn_marker_boxes(ax, pad)
    if avoid_legend and ax.get_legend() is not None:
        blocked.append(ax.get_legend().get_window_extent(renderer))
    placed_boxes = []
    out = []
    kw = {"fontsize": 8, "weight": "bold", "color": "k", **text_kw}
    kw.setdefault("path_effects", [patheffects.withStroke(linewidth=2.0, foreground="white")])
    # The text box's edge (not its centre) is put a gap beyond the marker in each direction,
    # aligned away from the point, so a wide label is as close as a narrow one.
    candidates = []
    for gap in _NEAR + _FAR:
        r = 0.5 * marker_size + gap
        for d in directions:
            c, sn = math.cos(math.radians(d)), math.sin(math.radians(d))
            ha = "left" if c > 0.3 else "right" if c < -0.3 else "center"
            va = "bottom" if sn > 0.3 else "top" if sn < -0.3 else "center"
            candidates.append((gap, (r * c, r * sn), ha, va))
    for k, (p, s) in enumerate(zip(xy, texts)):
        ann = ax.annotate(s, tuple(p), textcoords="offset points", xytext=(0, 0), ha="center", va="center",
                          annotation_clip=False, gid=LETTER_GID + s, zorder=6, **kw)
        ann.set_in_layout(False)
        others = [m for j, m in enumerate(markers) if j != k]
        crowded = any(overlap(markers[k], m) for m in others)  # a marker on another: say which is which
        best = None
        for r, off, ha, va in candidates:
            ann.xyann = off
            ann.set_ha(ha)
            ann.set_va(va)
            box = text_box(ann, renderer).padded(padpx)
            inside = frame.x0 <= box.x0 and box.x1 <= frame.x1 and frame.y0 <= box.y0 and box.y1 <= frame.y1
            hits = [b for b in placed_boxes + markers + blocked if overlap(box, b)]
            if inside and not hits:
                best = (off, r, 0, ha, va)
                break
            if inside and (best is None or len(hits) < best[2]):
                best = (off, r, len(hits), ha, va)
        if best is None:  # nothing inside the axes at all: the nearest place above
            best = candidates[0][1], candidates[0][0], 1, candidates[0][2], candidates[0][3]
        off, r, n_hits, ha, va = best
        ann.xyann = off
        ann.set_ha(ha)
        ann.set_va(va)
        box = text_box(ann, renderer)
        leader = r > _NEAR[-1] or crowded
        if leader:
            # from the point to the nearest edge of the text box, so the line does not cross the letter
            a = ax.transData.transform(p)
            c = (np.clip(a[0], box.x0, box.x1), np.clip(a[1], box.y0, box.y1))
            end = ax.transData.inverted().transform(c)
            ax.plot([p[0], end[0]], [p[1], end[1]], "-", lw=0.5, color=leader_color, zorder=5.5,
                    gid="leader:" + s)
        placed_boxes.append(box.padded(padpx))
        out.append(PlacedLabel(ann, (float(p[0]), float(p[1])), (float(off[0]), float(off[1])), leader, n_hits))
    return out
