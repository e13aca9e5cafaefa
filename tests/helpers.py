"""Exact geometry used by several tests (rays against line segments and polygons), and
the number of examples a property test draws."""

import os

import numpy as np

#: ``GRADEDGE_FUZZ_SCALE``: how many times its usual number of examples each property test
#: draws (1 in the suite; ``make fuzz`` sets more, with random examples).
FUZZ_SCALE = int(os.environ.get("GRADEDGE_FUZZ_SCALE", "1"))
if FUZZ_SCALE < 1:
    raise ValueError(f"GRADEDGE_FUZZ_SCALE={FUZZ_SCALE}: expected a whole number >= 1")


def examples(n: int) -> int:
    """``max_examples`` for a property test that draws ``n`` in the suite."""
    return n * FUZZ_SCALE


def ray_polygon(vertices, origin, bearings, closed=True):
    """Exact range from ``origin`` along each bearing to the nearest polygon edge.

    vertices : (m, 2) float; origin : (2,) float; bearings : (n,) float (rad).
    Returns (n,) float, +inf where no edge is hit.
    """
    vertices = np.asarray(vertices, float)
    origin = np.asarray(origin, float)
    d = np.column_stack([np.cos(bearings), np.sin(bearings)])
    out = np.full(bearings.shape, np.inf)
    ends = np.roll(vertices, -1, axis=0) if closed else vertices[1:]
    for a, b in zip(vertices if closed else vertices[:-1], ends):
        e = b - a
        w = a - origin
        den = -d[:, 0] * e[1] + d[:, 1] * e[0]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (-w[0] * e[1] + w[1] * e[0]) / den
            u = (d[:, 0] * w[1] - d[:, 1] * w[0]) / den
        hit = (t > 0) & (u >= 0) & (u <= 1) & (t < out)
        out = np.where(hit, t, out)
    return out


def plane_ranges(distance, normal_angle, bearings):
    """Ranges to the infinite line {p : p·n = distance}, n at ``normal_angle``; +inf if missed."""
    c = np.cos(bearings - normal_angle)
    with np.errstate(divide="ignore"):
        r = distance / c
    return np.where(c > 0, r, np.inf)
