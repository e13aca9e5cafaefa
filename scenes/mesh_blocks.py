"""Mesh-building blocks shared by the scene builders: grids, ribbons, prisms, noise.

Every surface is built as a *grid* of points whose quads are split into two
triangles.  Grids are tessellated so that no quad side exceeds ``max_edge``
(m): PyBullet accepts ray hits up to about 1e-4 of a triangle's size outside its
edge (see ``shared/notes/engine-facts.md``), so a 20 m face made of two triangles
returns hits ~1 mm beyond the end of a wall -- a false range jump.  With
``max_edge = 0.25`` m the overshoot is at most ~25 µm.

Conventions: local object frame, x along the object, y to its "front" (left of the
path), z up; lengths in metres; triangles wound counter-clockwise seen from
outside (normals point out of the solid).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "grid_faces",
    "grid_mesh",
    "ribbon_mesh",
    "prism_mesh",
    "subdivide_polyline",
    "even_samples",
    "mitre_offsets",
    "fractal_field",
    "concat",
]


def even_samples(a: float, b: float, max_step: float, extra: np.ndarray | None = None) -> np.ndarray:
    """(k,) float: sorted samples of [a, b] no further apart than ``max_step``.

    ``extra`` points inside (a, b) are merged in (for grooves, rows, ...);
    duplicates closer than 1e-9 m are dropped.
    """
    n = max(1, int(math.ceil((b - a) / max_step - 1e-9)))
    s = np.linspace(a, b, n + 1)
    if extra is not None and len(extra):
        extra = np.asarray(extra, dtype=np.float64)
        s = np.concatenate((s, extra[(extra > a) & (extra < b)]))
        s.sort()
        keep = np.concatenate(([True], np.diff(s) > 1e-9))
        s = s[keep]
        s[-1] = b
    return s


def grid_faces(nu: int, nv: int) -> np.ndarray:
    """(2 (nu-1) (nv-1), 3) int: triangles of an ``nu`` × ``nv`` point grid.

    Point ``(i, j)`` has index ``i * nv + j``; the normal of every triangle is
    ``dP/du × dP/dv``.
    """
    idx = np.arange(nu * nv).reshape(nu, nv)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    return np.concatenate(
        (np.stack((a, b, c), axis=-1).reshape(-1, 3), np.stack((a, c, d), axis=-1).reshape(-1, 3))
    )


def grid_mesh(P: np.ndarray, outward: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Triangulate a (nu, nv, 3) point grid.

    If ``outward`` (3,) is given, the winding is flipped where needed so that the
    mean face normal points along it.  Returns (V (nu nv, 3), F (m, 3)).
    """
    nu, nv = P.shape[:2]
    V = P.reshape(-1, 3)
    F = grid_faces(nu, nv)
    if outward is not None:
        n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]).sum(axis=0)
        if float(n @ outward) < 0.0:
            F = F[:, ::-1]
    return V, F


def concat(parts: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """Concatenate (V, F) pairs into one (V, F) with offset indices."""
    Vs, Fs, off = [], [], 0
    for V, F in parts:
        Vs.append(V)
        Fs.append(F + off)
        off += V.shape[0]
    return np.concatenate(Vs), np.concatenate(Fs)


def _lerp_grid(A: np.ndarray, B: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(len(A), len(w), 3): points A + (B - A) w along a new second axis."""
    return A[:, None, :] + (B - A)[:, None, :] * w[None, :, None]


def ribbon_mesh(L: np.ndarray, R: np.ndarray, max_edge: float, closed: bool = False,
                caps: tuple[bool, bool] = (True, True)):
    """A closed solid between a front grid ``L`` and a back grid ``R``.

    Parameters
    ----------
    L, R : (nu, nz, 3) float
        Front and back surface points, column ``u`` along the object, row ``z``
        bottom to top; ``L[:, 0]``/``R[:, 0]`` at the bottom.
    max_edge : float
        Tessellation size (m) of the top, bottom and end caps across the thickness.
    closed : bool
        The ribbon wraps around (``L[-1] == L[0]``): no end caps.
    caps : (bool, bool)
        Close the start / end (off where another ribbon continues: a mitred
        wall corner, so the union stays watertight with no internal faces).

    Returns (V, F); faces wound outward.  Coincident border points are shared
    coordinates, so after ``merge_vertices`` the solid is watertight.
    """
    thick = float(np.max(np.linalg.norm(L - R, axis=-1)))
    w = np.linspace(0.0, 1.0, max(2, int(math.ceil(thick / max_edge - 1e-9)) + 1))
    parts = []
    # Front and back are oriented by the local back-to-front offset, not by a mean
    # normal: the mean normal of a closed ring is zero.
    for G, sign in ((L, 1.0), (R, -1.0)):
        V, F = grid_mesh(G)
        off = (L - R).reshape(-1, 3) * sign
        n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
        if float(np.einsum("ij,ij->", n, off[F[:, 0]])) < 0.0:
            F = F[:, ::-1]
        parts.append((V, F))
    up = np.array([0.0, 0.0, 1.0])
    parts.append(grid_mesh(_lerp_grid(L[:, -1], R[:, -1], w), outward=up))
    parts.append(grid_mesh(_lerp_grid(L[:, 0], R[:, 0], w), outward=-up))
    if not closed:
        along0 = (L[1, 0] - L[0, 0]) + (R[1, 0] - R[0, 0])
        along1 = (L[-1, 0] - L[-2, 0]) + (R[-1, 0] - R[-2, 0])
        if caps[0]:
            parts.append(grid_mesh(_lerp_grid(L[0], R[0], w), outward=-along0))
        if caps[1]:
            parts.append(grid_mesh(_lerp_grid(L[-1], R[-1], w), outward=along1))
    return concat(parts)


def subdivide_polyline(points: np.ndarray, max_edge: float, closed: bool) -> tuple[np.ndarray, np.ndarray]:
    """Split each segment of a 2-D polyline into pieces no longer than ``max_edge``.

    Returns (P (k, 2), corner (k,) bool) where ``corner`` marks the original
    vertices.  A closed polyline is returned with its first point repeated last.
    """
    pts = np.asarray(points, dtype=np.float64)
    if closed:
        pts = np.vstack((pts, pts[:1]))
    out, corner = [pts[:1]], [True]
    for a, b in zip(pts[:-1], pts[1:]):
        n = max(1, int(math.ceil(np.linalg.norm(b - a) / max_edge - 1e-9)))
        t = np.arange(1, n + 1) / n
        out.append(a + (b - a) * t[:, None])
        corner.extend([False] * (n - 1) + [True])
    return np.concatenate(out), np.array(corner)


def prism_mesh(polygon: np.ndarray, height: float, max_edge: float, subdivide: bool = True):
    """A vertical prism over a star-shaped counter-clockwise plan polygon.

    Parameters
    ----------
    polygon : (k, 2) float
        Plan outline, counter-clockwise, not repeated at the end, star-shaped
        about its vertex centroid (convex shapes, trunks).
    height : float
        The prism spans z in [0, height] (m).
    subdivide : bool
        Split long plan edges to ``max_edge`` (off for many-faceted trunks whose
        facets are already short: keeps their polygon exact).

    Returns (V, F), wound outward; the sides are tessellated to ``max_edge`` in z,
    the caps are fans from the centroid over the same boundary points, so the
    solid is watertight.
    """
    poly = np.asarray(polygon, dtype=np.float64)
    loop = subdivide_polyline(poly, max_edge, closed=True)[0] if subdivide else np.vstack((poly, poly[:1]))
    z = even_samples(0.0, height, max_edge)
    P = np.empty((loop.shape[0], z.shape[0], 3))
    P[..., 0] = loop[:, None, 0]
    P[..., 1] = loop[:, None, 1]
    P[..., 2] = z[None, :]
    # CCW loop × +z gives outward normals: dP/du × dP/dv = t × ẑ = (t_y, -t_x, 0).
    Vs, Fs = P.reshape(-1, 3), grid_faces(P.shape[0], P.shape[1])
    ring = loop[:-1]
    k = ring.shape[0]
    c = ring.mean(axis=0)
    caps = []
    for zc, up in ((height, True), (0.0, False)):
        V = np.vstack((np.column_stack((ring, np.full(k, zc))), [[c[0], c[1], zc]]))
        i = np.arange(k)
        F = np.column_stack((np.full(k, k), i, (i + 1) % k))
        caps.append((V, F if up else F[:, ::-1]))
    return concat([(Vs, Fs)] + caps)


def mitre_offsets(path: np.ndarray, half_width: float, closed: bool) -> tuple[np.ndarray, np.ndarray]:
    """Left and right boundary points of a thick polyline, mitred at its vertices.

    Parameters
    ----------
    path : (k, 2) float
        Centre line.
    half_width : float
        Half the thickness (m).

    Returns (left (k, 2), right (k, 2)); "left" is the side of the left normal
    (-t_y, t_x) of the path direction t.
    """
    P = np.asarray(path, dtype=np.float64)
    k = P.shape[0]
    seg = np.diff(np.vstack((P, P[:1])) if closed else P, axis=0)
    t = seg / np.linalg.norm(seg, axis=1)[:, None]
    nrm = np.column_stack((-t[:, 1], t[:, 0]))
    left, right = np.empty_like(P), np.empty_like(P)
    for i in range(k):
        if closed:
            n_prev, n_next = nrm[i - 1], nrm[i % len(nrm)]
        else:
            n_prev = nrm[max(i - 1, 0)]
            n_next = nrm[min(i, len(nrm) - 1)]
        m = n_prev + n_next
        m /= np.linalg.norm(m)
        scale = half_width / float(m @ n_next)  # mitre length: keeps both faces at half_width
        left[i] = P[i] + m * scale
        right[i] = P[i] - m * scale
    return left, right


def fractal_field(rng: np.random.Generator, u: np.ndarray, v: np.ndarray, wavelength: float, roughness: float,
                  octaves: int) -> np.ndarray:
    """(len(u), len(v)) float in [0, 1]: seeded fractal value noise sampled on a grid.

    Octave ``k`` is bilinear interpolation of uniform random lattice values with
    lattice spacing ``wavelength / 2**k`` and weight ``roughness**k``; the sum is
    rescaled to [0, 1].  Bilinear (not smooth) interpolation keeps the surface
    jagged, like the rock face of Fig. 5.
    """
    total = np.zeros((u.shape[0], v.shape[0]))
    u0, v0 = u - u.min(), v - v.min()
    for k in range(octaves):
        step = wavelength / 2.0**k
        nu = int(math.ceil(u0.max() / step)) + 2
        nv = int(math.ceil(v0.max() / step)) + 2
        lattice = rng.random((nu, nv))
        fu, fv = u0 / step, v0 / step
        iu, iv = np.floor(fu).astype(int), np.floor(fv).astype(int)
        au, av = (fu - iu)[:, None], (fv - iv)[None, :]
        g = lattice
        val = (
            g[iu][:, iv] * (1 - au) * (1 - av)
            + g[iu + 1][:, iv] * au * (1 - av)
            + g[iu][:, iv + 1] * (1 - au) * av
            + g[iu + 1][:, iv + 1] * au * av
        )
        total += roughness**k * val
    lo, hi = total.min(), total.max()
    return (total - lo) / (hi - lo) if hi > lo else np.zeros_like(total)
