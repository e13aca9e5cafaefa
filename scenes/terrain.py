"""Uneven ground: a seeded height field as a closed solid, so that a ring's elevation matters.

The top surface is ``z = offset + amplitude · f(x, y)`` over a ``length`` × ``width``
rectangle centred on the object's pose, with ``f`` the fractal value noise of
:func:`gradedge.scenes.mesh_blocks.fractal_field` (values in [0, 1]), sampled on a grid no
coarser than ``resolution`` (and ``max_edge`` is not applied: the field is smooth at
the grid's scale and a 2-D ladar's overshoot at a face's edge, the reason for
``max_edge``, is ~1e-4 of a 1 m face).  The solid is closed by four sides and a
flat bottom ``depth`` below the lowest point.  With the default ``offset`` 0 the
ground is nowhere below z = 0, where the other objects stand, so none of them floats
over a dip.  ``amplitude = 0`` is a flat ground at ``z = offset``.

The ground has no view-independent truth of its own (a height field with no
crease is no discontinuity); where it meets an object it hides that object's foot.
"""

from __future__ import annotations

import numpy as np

from gradedge.scenes import mesh_blocks as g

__all__ = ["terrain_heights", "terrain_mesh"]


def terrain_heights(rng: np.random.Generator, x: np.ndarray, y: np.ndarray, amplitude: float, offset: float,
                    wavelength: float, roughness: float, octaves: int) -> np.ndarray:
    """(len(x), len(y)) float: ground heights (m) on the grid ``x`` × ``y`` (m, local frame)."""
    if amplitude == 0.0:
        return np.full((x.shape[0], y.shape[0]), float(offset))
    return offset + amplitude * g.fractal_field(rng, x, y, wavelength, roughness, octaves)


def terrain_mesh(x: np.ndarray, y: np.ndarray, z: np.ndarray, depth: float) -> tuple[np.ndarray, np.ndarray]:
    """A closed solid (V (k, 3), F (f, 3), wound outward) under the height grid ``z`` ((nx, ny))."""
    nx, ny = z.shape
    X, Y = np.meshgrid(x, y, indexing="ij")
    top = np.stack([X, Y, z], axis=-1)
    V_top, F_top = g.grid_mesh(top, outward=np.array([0.0, 0.0, 1.0]))
    bottom_z = float(z.min()) - depth
    bottom = np.stack([X, Y, np.full_like(z, bottom_z)], axis=-1)
    V_bot, F_bot = g.grid_mesh(bottom, outward=np.array([0.0, 0.0, -1.0]))
    # boundary loop of grid indices, counter-clockwise seen from above
    loop = ([(i, 0) for i in range(nx)] + [(nx - 1, j) for j in range(1, ny)]
            + [(i, ny - 1) for i in range(nx - 2, -1, -1)] + [(0, j) for j in range(ny - 2, 0, -1)])
    ti = np.array([i * ny + j for i, j in loop])
    n_top = V_top.shape[0]
    bi = ti + n_top
    a, b = ti, np.roll(ti, -1)
    c, d = np.roll(bi, -1), bi
    # quad (top a, top b, bottom b, bottom a); counter-clockwise travel puts the solid on the left,
    # so (a, d, c), (a, c, b) face outward
    F_side = np.concatenate([np.stack([a, d, c], axis=1), np.stack([a, c, b], axis=1)])
    V = np.concatenate([V_top, V_bot])
    F = np.concatenate([F_top, F_bot + n_top, F_side])
    return V, F.astype(np.int64)
