"""The twin's map: an occupancy grid of one half of a posed log, its walls as quads, a mesh scene file.

1. **Grid.**  Every return of the build half counts a *hit* in its cell (``resolution``
   m squares); every beam counts a *pass* in the cells it crosses on its way, up to
   :data:`CARVE_MARGIN` cells short of its return (pass-through carving).  A cell is
   occupied when it has at least :data:`MIN_HITS` hits and hits make at least
   :data:`MIN_HIT_RATIO` of its hits and passes: a person walking by is hit a few times
   and passed through many more, a wall is hit every time it is seen.
2. **Walls.**  Each occupied cell's surface is the local line of the returns in it and
   its occupied neighbours (3 x 3 cells; principal axis of their scatter); its wall is a
   segment of that line through the cell's own mean, :data:`SEGMENT_OVERLAP` cells long
   so that neighbouring segments overlap and no beam slips between them.
3. **Scene.**  Each segment becomes a vertical quad (two triangles) ``wall_height`` m
   tall centred on the scan height; the quads are one ``kind = "mesh"`` object of a
   scene file (:mod:`gradedge.scenes.loader`), a PLY beside it, within the limits of
   :mod:`gradedge.scenes.limits` (at most :data:`~gradedge.scenes.limits.MAX_POSES` of
   the held-out poses as the scene's poses, evenly spread; the full list in ``poses.csv``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gradedge.scenes import limits

__all__ = ["WallMap", "build_map", "check_resolution", "register", "write_scene", "ladar_preset", "MIN_HITS", "MIN_HIT_RATIO", "CARVE_MARGIN",
           "SEGMENT_OVERLAP", "SCAN_HEIGHT", "WALL_HEIGHT"]

#: Least hits of an occupied cell.
MIN_HITS = 1
#: Least returns in an occupied cell's 3 x 3 neighbourhood for it to become a wall.
MIN_SUPPORT = 3
#: Least share of hits among a cell's hits and passes for it to be occupied.
MIN_HIT_RATIO = 0.3
#: Longest run of free cells bridged between two occupied ones (:func:`_bridged`), and
#: the most beams that may have passed through a bridged cell (a doorway is carved).
FILL_GAP = 2
FILL_MAX_PASSES = 3
#: Cells short of a return where its beam stops carving: the range noise and the
#: cell's own extent must not carve the wall the beam hit.
CARVE_MARGIN = 2.0
#: A wall segment's length in cells: the diagonal of a cell (a wall at 45° crosses a
#: cell over sqrt(2) of its side) with 10 % overlap.
SEGMENT_OVERLAP = math.sqrt(2.0) * 1.1
#: The scene's scan height (m) and its quads' height (m): a 2-D log has no third
#: dimension, so the walls are short vertical strips around the scan plane.
SCAN_HEIGHT = 0.5
WALL_HEIGHT = 0.4


@dataclass(frozen=True, eq=False)
class WallMap:
    """The walls of the map.

    Attributes
    ----------
    segments : (m, 2, 2) float
        Each wall's two end points in the world plane (m).
    normals : (m, 2) float
        Unit normal of each (sign arbitrary).
    cells : (m, 2) int
        The grid cell each wall came from (column, row).
    hits, passes : (m,) int
        That cell's returns and beams through it.
    line_rms : (m,) float
        RMS distance of the neighbourhood's returns from the wall's line (m): the
        map's own thickness where it is flat, larger at corners and clutter.
    resolution : float
        Cell size (m).
    origin : (2,) float
        World position of cell (0, 0)'s lower-left corner (m).
    occupied_cells, free_cells, bridged_cells : int
        Cells occupied, cells hit at least once but carved away, and cells bridged
        between two occupied ones (:func:`_bridged`).
    grid_hits, grid_passes : (nx, ny) int or None
        Every cell's returns and beams through it (the grid of step 1; None for a map
        made otherwise): what :meth:`seen_through` reads.
    """

    segments: np.ndarray
    normals: np.ndarray
    cells: np.ndarray
    hits: np.ndarray
    passes: np.ndarray
    line_rms: np.ndarray
    resolution: float
    origin: np.ndarray
    occupied_cells: int
    free_cells: int
    bridged_cells: int = 0
    grid_hits: np.ndarray | None = None
    grid_passes: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.segments.shape[0])

    def seen_through(self, points: np.ndarray) -> np.ndarray:
        """(k,) bool: for each of ``points`` ((k, 2) m, world plane), whether the mapped
        half's beams passed through its place more often than they returned from it: in
        the 3 x 3 cells about it, hits < :data:`MIN_HIT_RATIO` of hits and passes, with at
        least one pass (a point outside the grid, or never seen, is False).  A return from
        such a place came from something that is not there at most other times: a person,
        a door, a moved chair.  Needs the grid (``grid_hits``)."""
        if self.grid_hits is None or self.grid_passes is None:
            raise ValueError("this map keeps no grid counts (grid_hits): build it with build_map")
        points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        nx, ny = self.grid_hits.shape
        ij = np.floor((points - self.origin) / self.resolution).astype(np.int64)
        inside = (ij[:, 0] >= 0) & (ij[:, 0] < nx) & (ij[:, 1] >= 0) & (ij[:, 1] < ny)
        h = np.zeros(len(points), dtype=np.int64)
        s = np.zeros(len(points), dtype=np.int64)
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                a = np.clip(ij[:, 0] + di, 0, nx - 1)
                b = np.clip(ij[:, 1] + dj, 0, ny - 1)
                h += self.grid_hits[a, b]
                s += self.grid_passes[a, b]
        return inside & (s > 0) & (h < MIN_HIT_RATIO * (h + s))

    def summary(self) -> dict:
        return {"walls": len(self), "resolution_m": self.resolution, "occupied_cells": self.occupied_cells,
                "carved_cells": self.free_cells, "bridged_cells": self.bridged_cells, "min_hits": MIN_HITS, "min_support": MIN_SUPPORT, "min_hit_ratio": MIN_HIT_RATIO,
                "carve_margin_cells": CARVE_MARGIN, "segment_length_m": SEGMENT_OVERLAP * self.resolution,
                "line_rms_median_m": float(np.median(self.line_rms)) if len(self) else None}


def _cell_counts(scans, resolution: float, origin: np.ndarray, shape: tuple) -> tuple[np.ndarray, np.ndarray]:
    """(hits, passes): (shape) int counts of returns in each cell and beams through it."""
    nx, ny = shape
    hits = np.zeros(nx * ny, dtype=np.int64)
    passes = np.zeros(nx * ny, dtype=np.int64)
    step = 0.7 * resolution  # below the cell size: a beam skips no cell it crosses (bar corners)
    angles = scans.world_angles()
    pts = scans.points()
    for k in range(len(scans)):
        r = scans.ranges[k]
        ok = np.isfinite(r) & (r > 0)
        if not ok.any():
            continue
        p = pts[k, ok]
        ij = np.floor((p - origin) / resolution).astype(np.int64)
        hits += np.bincount(ij[:, 0] * ny + ij[:, 1], minlength=nx * ny)
        # free space: samples along each beam up to CARVE_MARGIN cells short of its return
        rr, a = r[ok], angles[k, ok]
        reach = rr - CARVE_MARGIN * resolution
        n = np.maximum(0, np.floor(reach / step).astype(np.int64))
        if n.sum() == 0:
            continue
        beam = np.repeat(np.arange(rr.size), n)
        t = (np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)) * step
        x = scans.origins[k, 0] + t * np.cos(a[beam])
        y = scans.origins[k, 1] + t * np.sin(a[beam])
        ci = np.floor((x - origin[0]) / resolution).astype(np.int64)
        cj = np.floor((y - origin[1]) / resolution).astype(np.int64)
        inside = (ci >= 0) & (ci < nx) & (cj >= 0) & (cj < ny)
        cell, beam = ci[inside] * ny + cj[inside], beam[inside]
        # once per beam and cell: along a beam ci and cj are monotone in t (x = x0 + t cos a
        # rounds monotonically), so a beam never comes back to a cell it left, and its
        # repeats of a cell are neighbours in this order (no sort needed)
        first = np.ones(cell.size, dtype=bool)
        first[1:] = (cell[1:] != cell[:-1]) | (beam[1:] != beam[:-1])
        passes += np.bincount(cell[first], minlength=nx * ny)
    return hits.reshape(nx, ny), passes.reshape(nx, ny)


def _bridged(occ: np.ndarray) -> np.ndarray:
    """(nx, ny) bool: free cells between two occupied ones on a line through them, at most
    :data:`FILL_GAP` cells apart along a row, column or diagonal.  A sparse log (1° beams,
    scans 0.5 m apart) hits a wall every few cells; without the bridge the held-out beams
    pass through the holes between its segments."""
    nx, ny = occ.shape
    p = np.pad(occ, FILL_GAP)
    out = np.zeros_like(occ)

    def at(di, dj):
        return p[FILL_GAP + di:FILL_GAP + di + nx, FILL_GAP + dj:FILL_GAP + dj + ny]

    for vi, vj in ((1, 0), (0, 1), (1, 1), (1, -1)):
        for a in range(1, FILL_GAP + 1):
            for b in range(1, FILL_GAP + 2 - a):
                out |= at(-a * vi, -a * vj) & at(b * vi, b * vj)
    return out & ~occ


def _box_sum(a: np.ndarray) -> np.ndarray:
    """(nx, ny): the sum of ``a`` over each cell's 3 x 3 neighbourhood (zero outside)."""
    p = np.pad(a, 1)
    return sum(p[1 + di:p.shape[0] - 1 + di, 1 + dj:p.shape[1] - 1 + dj] for di in (-1, 0, 1) for dj in (-1, 0, 1))


def check_resolution(resolution) -> float:
    """``resolution`` (m), or a ``ValueError``: a map cell of 0.005 to 1 m."""
    if not (isinstance(resolution, (int, float)) and 0.005 <= resolution <= 1.0):
        raise ValueError(f"map resolution must be between 0.005 and 1 m, got {resolution!r}")
    return resolution


def build_map(scans, resolution: float = 0.03) -> WallMap:
    """The walls of ``scans`` (a :class:`~gradedge.experiments.twin.logscans.LogScans`, the build half); module docstring."""
    check_resolution(resolution)
    pts = scans.points()
    ok = np.isfinite(scans.ranges) & (scans.ranges > 0)
    p = pts[ok]
    if p.shape[0] < 10:
        raise ValueError(f"{scans.path}: {p.shape[0]} returns in the build half, too few to map")
    lo = np.minimum(p.min(axis=0), scans.origins.min(axis=0)) - 2 * resolution
    hi = np.maximum(p.max(axis=0), scans.origins.max(axis=0)) + 2 * resolution
    shape = tuple(int(v) for v in np.ceil((hi - lo) / resolution).astype(np.int64) + 1)
    if shape[0] * shape[1] > 50_000_000:
        raise ValueError(f"{scans.path}: the map would have {shape[0]} x {shape[1]} cells of {resolution:g} m; "
                         f"raise the resolution")
    hits, passes = _cell_counts(scans, resolution, lo, shape)
    occ = (hits >= MIN_HITS) & (hits >= MIN_HIT_RATIO * (hits + passes))
    filled = _bridged(occ) & (passes < FILL_MAX_PASSES)
    # the returns of occupied cells: per-cell sums of 1, x, y, xx, xy, yy (x, y relative to the cell's corner)
    ij = np.floor((p - lo) / resolution).astype(np.int64)
    keep = occ[ij[:, 0], ij[:, 1]]
    ij, q = ij[keep], p[keep] - lo
    flat = ij[:, 0] * shape[1] + ij[:, 1]
    size = shape[0] * shape[1]
    m = [np.bincount(flat, weights=w, minlength=size).reshape(shape)
         for w in (np.ones(len(q)), q[:, 0], q[:, 1], q[:, 0] ** 2, q[:, 0] * q[:, 1], q[:, 1] ** 2)]
    nb = [_box_sum(a) for a in m]
    # a wall needs a line: MIN_SUPPORT returns in its 3 x 3 cells (one grazing return alone
    # has no direction and sits wherever its noise put it)
    ci, cj = np.nonzero((occ | filled) & (nb[0] >= MIN_SUPPORT))
    n0 = m[0][ci, cj]
    # a bridged cell has no return of its own: its centre stands for it
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_own = np.column_stack([m[1][ci, cj], m[2][ci, cj]]) / n0[:, None]
    empty = n0 == 0
    mean_own[empty] = (np.column_stack([ci[empty], cj[empty]]) + 0.5) * resolution
    N = nb[0][ci, cj]
    mx, my = nb[1][ci, cj] / N, nb[2][ci, cj] / N
    sxx = nb[3][ci, cj] / N - mx * mx
    sxy = nb[4][ci, cj] / N - mx * my
    syy = nb[5][ci, cj] / N - my * my
    # principal axis of the 2 x 2 scatter: the line's direction; the smaller eigenvalue its thickness²
    theta = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)
    d = np.column_stack([np.cos(theta), np.sin(theta)])
    normal = np.column_stack([-d[:, 1], d[:, 0]])
    tr, det = sxx + syy, sxx * syy - sxy * sxy
    lam_min = np.maximum(0.0, 0.5 * tr - np.sqrt(np.maximum(0.0, 0.25 * tr * tr - det)))
    # the cell's own mean moved onto the neighbourhood's line, along the normal (the line's
    # offset averages 9 cells' returns: 2 mm less spread of the map against the scans on fr079)
    centre = np.column_stack([mx, my])
    c = mean_own - normal * np.sum((mean_own - centre) * normal, axis=1)[:, None]
    half = 0.5 * SEGMENT_OVERLAP * resolution
    seg = np.stack([c - half * d, c + half * d], axis=1) + lo
    order = np.lexsort((cj, ci))
    return WallMap(seg[order], normal[order], np.column_stack([ci, cj])[order], hits[ci, cj][order],
                   passes[ci, cj][order], np.sqrt(lam_min)[order], float(resolution), lo,
                   int(occ.sum()), int(((hits > 0) & ~occ).sum()), int(filled.sum()), hits, passes)


def register(scans, walls: WallMap, iterations: int = 6, reach: tuple = (0.15, 0.1, 0.05)):
    """``scans`` with each laser pose moved onto the map: point-to-line ICP of every scan's
    returns against the walls (the nearest wall centre's line), a 3-dof Gauss-Newton step
    per iteration, returns farther than ``reach`` m (shrinking over the iterations) left
    out.  Returns (the scans with registered ``origins``/``headings``, (N, 3) corrections
    dx, dy (m), dθ (rad)).  A log's corrected poses are good to a few cm and tenths of a
    degree; the map made from them is as blurred, and one made from registered poses is sharper."""
    import dataclasses

    from scipy.spatial import cKDTree

    centres = walls.segments.mean(axis=1)
    tree = cKDTree(centres)
    origins, headings = scans.origins.copy(), scans.headings.copy()
    corr = np.zeros((len(scans), 3))
    b = scans.bearings
    for k in range(len(scans)):
        r = scans.ranges[k]
        ok = np.isfinite(r) & (r > 0)
        if ok.sum() < 10:
            continue
        o, h = origins[k].copy(), float(headings[k])
        for it in range(iterations):
            a = h + b[ok]
            x = o + np.column_stack([r[ok] * np.cos(a), r[ok] * np.sin(a)])
            dist, j = tree.query(x, distance_upper_bound=reach[min(it, len(reach) - 1)] + walls.resolution)
            keep = np.isfinite(dist)
            if keep.sum() < 10:
                break
            n = walls.normals[j[keep]]
            xk = x[keep]
            e = np.sum(n * (xk - centres[j[keep]]), axis=1)
            lim = reach[min(it, len(reach) - 1)]
            inl = np.abs(e) < lim
            if inl.sum() < 10:
                break
            # e + n·(t + dθ perp(x - o)) = 0, perp(v) = (-v_y, v_x)
            v = xk[inl] - o
            A = np.column_stack([n[inl, 0], n[inl, 1], n[inl, 0] * -v[:, 1] + n[inl, 1] * v[:, 0]])
            step, *_ = np.linalg.lstsq(A, -e[inl], rcond=None)
            o = o + step[:2]
            h = h + step[2]
        corr[k] = [o[0] - scans.origins[k, 0], o[1] - scans.origins[k, 1], h - scans.headings[k]]
        origins[k], headings[k] = o, h
    return dataclasses.replace(scans, origins=origins, headings=headings), corr


def wall_mesh(walls: WallMap, scan_height: float = SCAN_HEIGHT, height: float = WALL_HEIGHT):
    """(V, F): the walls as vertical quads, (4 m, 3) float vertices (m) and (2 m, 3) int faces."""
    a, b = walls.segments[:, 0], walls.segments[:, 1]
    z0, z1 = scan_height - height / 2, scan_height + height / 2
    m = len(walls)
    V = np.empty((m, 4, 3))
    V[:, 0, :2], V[:, 1, :2], V[:, 2, :2], V[:, 3, :2] = a, b, b, a
    V[:, :2, 2], V[:, 2:, 2] = z0, z1
    base = 4 * np.arange(m)[:, None]
    F = np.concatenate([base + [0, 1, 2], base + [0, 2, 3]], axis=1).reshape(-1, 3)
    return V.reshape(-1, 3), F.astype(np.int64)


def ladar_preset(scans) -> dict:
    """The log's scanner as a :class:`gradedge.sim.LadarConfig` table: its beams (fov
    spans the first to the last beam, so the preset has the log's beam count), limits,
    line of sight (no footprint: the fitted noise and dropouts are applied after the cast)."""
    n = scans.n_beams
    return {"angle_increment": scans.angle_increment, "fov": (n - 1) * scans.angle_increment,
            "angle_min": scans.angle_min, "range_min": scans.range_min, "range_max": scans.range_max,
            "noise": {"model": "ideal"}, "beam_divergence": 0.0, "sub_rays": 1}


def _scene_poses(poses: np.ndarray) -> list:
    """At most MAX_POSES of ``poses`` ((N, 3)), evenly spread, none within MIN_POSE_SPACING of another."""
    take = np.unique(np.linspace(0, len(poses) - 1, min(len(poses), limits.MAX_POSES)).round().astype(int))
    out = []
    for k in take:
        x, y, h = poses[k]
        if all(math.hypot(x - u, y - v) >= 2 * limits.MIN_POSE_SPACING for u, v, _ in out):
            out.append((float(x), float(y), float(h)))
    return out


def write_scene(walls: WallMap, test_poses: np.ndarray, folder: Path, name: str) -> Path:
    """Write ``folder/twin_scene.toml`` and ``folder/twin_walls.ply`` (the walls' mesh);
    returns the scene file's path.  ``test_poses``: (N, 3) the held-out scans' vehicle poses."""
    import trimesh

    from gradedge.experiments.config import dump_toml

    V, F = wall_mesh(walls)
    if F.shape[0] > min(limits.MAX_OBJECT_TRIANGLES, 200_000):
        raise ValueError(f"the map has {F.shape[0]} wall triangles, more than a mesh file may hold (200000): "
                         f"raise the map resolution")
    ply = folder / "twin_walls.ply"
    ply.write_bytes(trimesh.Trimesh(vertices=V, faces=F, process=False).export(file_type="ply"))
    poses = _scene_poses(test_poses)
    scene = {"scene": {"name": name, "description": f"twin of {name}: walls mapped from the log's even scans",
                       "scan_height": SCAN_HEIGHT, "max_edge": 1.0,
                       "poses_deg": [[x, y, math.degrees(h)] for x, y, h in poses]}}
    # dump_toml writes tables, not arrays of tables: the one [[objects]] entry by hand
    text = dump_toml(scene) + ('\n[[objects]]\nname = "walls"\nkind = "mesh"\n'
                               'pose = { x = 0.0, y = 0.0, yaw_deg = 0.0 }\nreflectance = 0.5\n'
                               f'[objects.params]\nfile = "{ply.name}"\n')
    path = folder / "twin_scene.toml"
    path.write_text(text, encoding="utf-8")
    return path
