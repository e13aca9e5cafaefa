"""Object kinds: their parameters (typed, with defaults and bounds) and mesh builders.

Every builder works in the object's local frame (x along the object, y to its
front, z up, metres) and returns the mesh, the object's view-independent
discontinuities in the scan plane (local x, y), and free-form ``info`` (exact
polygons, trunk centres, ...) that tests and the per-scan truth can use.

Kinds and their class labels
----------------------------
``brick_wall`` ("wall")
    A wall along a polyline ``path`` (or a straight ``length`` along +x), with
    optional V-shaped mortar grooves (``relief`` deep, ``joint`` wide) on its front
    (left-of-path) face, in staggered ``courses`` or as continuous vertical grooves
    (``courses = false``).  A groove turns the surface normal by
    ``atan(2 relief / joint)`` (26.6° by default when ``relief`` > 0).  Truth: its
    end corners ("end") and the plan corners at path vertices where the wall turns by
    more than :data:`gradedge.scenes.meshes.CREASE_DEG` ("corner").
``rock_face`` ("rock")
    A strip ``length`` × ``height`` whose front (+y) is displaced by seeded fractal
    value noise of ``amplitude`` (m); back flat at y = -``thickness``.  Truth: the
    four plan corners of its ends at the scan height ("end").
``tree_cluster`` ("tree")
    ``count`` seeded trunks in a disc of radius ``spread``, each a vertical prism
    over an irregular polygon whose radius varies by ±``irregularity`` (a fraction,
    harmonics 2–5) around a seeded mean radius, all of it within
    [radius_min, radius_max] (default 0.1–0.5 m).
    No view-independent truth: a trunk's silhouette moves with the sensor.
``trunk`` ("tree")
    One such trunk centred at the origin (``irregularity`` 0 gives a regular
    polygon inscribed in a circle of ``radius``).
``enclosure`` ("enclosure")
    A ring wall of centre-line ``radius``, with an ``opening`` (m of arc, 0 =
    closed) centred on bearing ``opening_deg`` of the local frame.  Truth: the four
    plan corners of the opening ("opening").
``block`` ("building")
    A box ``length`` (x) × ``width`` (y) × ``height`` centred on the origin.  Truth:
    its four plan corners ("corner").
``car`` ("car")
    A box with chamfered plan corners (``chamfer`` m).  Truth: its plan vertices
    ("corner").
``post`` ("post")
    A thin faceted pole.  Truth: its centre ("post", with its radius as extra
    matching tolerance).
``mesh`` ("mesh")
    A triangle mesh read from ``file`` (OBJ, STL, PLY, OFF, glTF/GLB; a path
    relative to the scene file), multiplied by ``scale`` (a number or [sx, sy, sz])
    in its own frame, z up, then placed by the object's pose like every kind.  It is
    tessellated to ``max_edge`` like the built-in kinds.  Truth: derived from its
    triangles (:func:`gradedge.scenes.meshes.mesh_truth`): "corner" where a crease crosses
    the scan plane, "end" where the cross-section of an open surface ends.

Every kind also has an ``estimate(params, ctx)``: an upper bound (within about 2x)
of the triangles its builder makes, checked against the scene's limits before
anything is built (``gradedge.scenes.loader``).
"""

from __future__ import annotations

import math

import numpy as np

from gradedge.scenes import limits, meshes
from gradedge.scenes import mesh_blocks as g
from gradedge.scenes.kind_spec import REQUIRED, BuildContext, BuildError, Built, Kind, Param

__all__ = ["KINDS"]


def _pos(default, doc=""):
    return Param("float", default, lo=0.0, lo_open=True, doc=doc)


def _nonneg(default, doc=""):
    return Param("float", default, lo=0.0, doc=doc)


def _groove_samples(length: float, period: float, joint: float, offsets: list[float]) -> np.ndarray:
    """Groove vertices (centre and both shoulders) along [0, length] for each row offset."""
    out = []
    for off in offsets:
        c = np.arange(off, length + period, period)
        out.extend([c - joint / 2, c, c + joint / 2])
    return np.concatenate(out) if out else np.empty(0)


def _relief(u: np.ndarray, z: np.ndarray, length: float, height: float, p: dict) -> np.ndarray:
    """(len(u), len(z)) float: inward displacement (m) of a brick face's grid points.

    Vertical joints (centres every brick_length + joint, staggered by half a brick
    on odd rows) and horizontal joints (every brick_height + joint) are V grooves of
    depth ``relief`` and width ``joint``.  Zero on the face's border so that the caps
    meet the face exactly.
    """
    relief, joint = p["relief"], p["joint"]
    period = p["brick_length"] + joint
    pitch = p["brick_height"] + joint
    half = joint / 2.0
    U, Z = np.meshgrid(u, z, indexing="ij")
    if not p["courses"]:  # continuous vertical grooves only: no rows to resolve in z
        du = np.abs((U + period / 2.0) % period - period / 2.0)
        d = relief * np.clip(1.0 - du / half, 0.0, 1.0)
        d[0, :] = d[-1, :] = 0.0
        d[:, 0] = d[:, -1] = 0.0
        return d
    # a point exactly on a horizontal joint centre belongs to the joint itself;
    # otherwise its row is the one whose brick band contains it
    row = np.floor(Z / pitch + 0.5 - 1e-12).astype(int)  # nearest horizontal joint index
    dz = np.abs(Z - row * pitch)
    brick_row = np.floor(Z / pitch).astype(int)
    off = np.where(brick_row % 2 == 0, 0.0, period / 2.0)
    du = np.abs((U - off + period / 2.0) % period - period / 2.0)
    tri = lambda d: np.clip(1.0 - d / half, 0.0, 1.0)  # noqa: E731 - V profile
    d = relief * np.maximum(tri(du), tri(dz))
    d[0, :] = d[-1, :] = 0.0
    d[:, 0] = d[:, -1] = 0.0
    return d


def _build_wall(p: dict, rng: np.random.Generator, ctx: BuildContext) -> Built:
    if (p["path"] is None) == (p["length"] is None):
        raise BuildError("path", "give exactly one of 'path' and 'length'")
    if p["path"] is not None:
        path = np.asarray(p["path"], dtype=np.float64)
    else:
        path = np.array([[0.0, 0.0], [p["length"], 0.0]])
    closed = p["closed"]
    if closed and len(path) < 3:
        raise BuildError("path", "a closed wall needs at least 3 points")
    seg = np.diff(np.vstack((path, path[:1])) if closed else path, axis=0)
    seglen = np.linalg.norm(seg, axis=1)
    if np.any(seglen <= p["thickness"]):
        raise BuildError("path", f"every segment must be longer than the thickness {p['thickness']} m")
    tdir = seg / seglen[:, None]
    nxt = np.roll(tdir, -1, axis=0)
    turn = np.einsum("ij,ij->i", tdir, nxt)[: len(tdir) if closed else len(tdir) - 1]
    if len(turn):
        if np.any(turn < -0.9):  # a mitre this sharp would reach far beyond the wall
            raise BuildError("path", "path turns back on itself (turn > ~155°)")
    left, right = g.mitre_offsets(path, p["thickness"] / 2.0, closed)
    H, e = p["height"], ctx.max_edge
    nseg = len(seg)
    parts = []
    for s in range(nseg):
        a, b = s, (s + 1) % len(path)
        La, Lb, Ra, Rb = left[a], left[b], right[a], right[b]
        len_L = float(np.linalg.norm(Lb - La))
        extra_u = extra_z = None
        if p["relief"] > 0.0:
            period = p["brick_length"] + p["joint"]
            extra_u = _groove_samples(len_L, period, p["joint"], [0.0, period / 2.0] if p["courses"] else [0.0])
            if p["courses"]:
                pitch = p["brick_height"] + p["joint"]
                rows = np.arange(0.0, H + pitch, pitch)
                extra_z = np.concatenate((rows - p["joint"] / 2, rows, rows + p["joint"] / 2))
        len_R = float(np.linalg.norm(Rb - Ra))
        # u is measured along the front; a mitred back face is longer, so step finer
        u = g.even_samples(0.0, len_L, e * min(1.0, len_L / len_R), extra_u)
        z = g.even_samples(0.0, H, e, extra_z)
        frac = u / len_L
        Lxy = La + (Lb - La) * frac[:, None]
        Rxy = Ra + (Rb - Ra) * frac[:, None]
        Lg = np.empty((len(u), len(z), 3))
        Rg = np.empty_like(Lg)
        Lg[..., :2], Rg[..., :2] = Lxy[:, None, :], Rxy[:, None, :]
        Lg[..., 2] = Rg[..., 2] = z[None, :]
        if p["relief"] > 0.0:
            inward = -np.array([-tdir[s, 1], tdir[s, 0]])  # towards the back face
            Lg[..., :2] += _relief(u, z, len_L, H, p)[..., None] * inward
        # no caps inside a corner: the next segment continues from the mitre
        caps = (not closed and s == 0, not closed and s == nseg - 1)
        parts.append(g.ribbon_mesh(Lg, Rg, e, closed=False, caps=caps))
    V, F = g.concat(parts)
    truth = []
    if not closed:
        for i in (0, len(path) - 1):
            truth.append((*left[i], "end", 0.0))
            truth.append((*right[i], "end", 0.0))
    inner = range(len(path)) if closed else range(1, len(path) - 1)
    n = len(path)
    for i in inner:
        # a corner where the wall turns as a crease does (meshes.CREASE_DEG, the truth of
        # every mesh): a vertex on a straight run, or a gentle bend, is none (one had been
        # listed as two corners no detector could find)
        a, b, c = (np.asarray(path[j % n], dtype=np.float64) for j in (i - 1, i, i + 1))
        u, v = b - a, c - b
        turn = abs(math.atan2(u[0] * v[1] - u[1] * v[0], u[0] * v[0] + u[1] * v[1]))
        if turn > math.radians(meshes.CREASE_DEG):
            truth.append((*left[i], "corner", 0.0))
            truth.append((*right[i], "corner", 0.0))
    return Built(V, F, truth, {"left": left, "right": right, "path": path, "closed": closed})


def _build_rock(p: dict, rng: np.random.Generator, ctx: BuildContext) -> Built:
    Lx, H, T, e = p["length"], p["height"], p["thickness"], ctx.max_edge
    res = min(p["resolution"], e)
    u = g.even_samples(0.0, Lx, res)
    # Rows straddle the scan height instead of passing through it: a horizontal ray
    # along a row would run on the edge between two non-coplanar triangles, where
    # the hit normal is ambiguous (PyBullet returns either).
    h = ctx.scan_height
    rows = h + res * (np.arange(-math.ceil(h / res) - 1, math.ceil((H - h) / res) + 2) + 0.5)
    rows = rows[(rows > 1e-6) & (rows < H - 1e-6)]
    z = np.concatenate(([0.0], rows, [H]))
    d = p["amplitude"] * g.fractal_field(rng, u, z, p["wavelength"], p["roughness"], p["octaves"])
    Lg = np.empty((len(u), len(z), 3))
    Lg[..., 0] = u[:, None]
    Lg[..., 1] = d
    Lg[..., 2] = z[None, :]
    Rg = Lg.copy()
    Rg[..., 1] = -T
    V, F = g.ribbon_mesh(Lg, Rg, e, closed=False)
    h = ctx.scan_height
    truth = []
    if 0.0 <= h <= H:
        for col, x in ((0, 0.0), (-1, Lx)):
            yf = float(np.interp(h, z, d[col]))  # the end cap's front edge is linear in z
            truth.append((x, yf, "end", 0.0))
            truth.append((x, -T, "end", 0.0))
    return Built(V, F, truth, {"u": u, "z": z, "displacement": d})


def _trunk_polygon(rng: np.random.Generator, r0: float, irregularity: float, facets: int) -> np.ndarray:
    """(facets, 2) float: CCW polygon of a trunk centred on the origin."""
    theta = np.arange(facets) * (2.0 * math.pi / facets)
    if irregularity > 0.0:
        f = np.zeros(facets)
        for h in range(2, 6):
            a, ph = rng.normal() / h, rng.uniform(0.0, 2.0 * math.pi)
            f += a * np.cos(h * theta + ph)
        f /= max(np.max(np.abs(f)), 1e-12)
        r = r0 * (1.0 + irregularity * f)
    else:
        r = np.full(facets, r0)
    return np.column_stack((r * np.cos(theta), r * np.sin(theta)))


def _trunk_mesh(poly: np.ndarray, centre, height: float, e: float):
    V, F = g.prism_mesh(poly, height, e, subdivide=False)
    V = V.copy()
    V[:, 0] += centre[0]
    V[:, 1] += centre[1]
    return V, F


def _build_trunk(p: dict, rng: np.random.Generator, ctx: BuildContext) -> Built:
    poly = _trunk_polygon(rng, p["radius"], p["irregularity"], p["facets"])
    V, F = _trunk_mesh(poly, (0.0, 0.0), p["height"], ctx.max_edge)
    return Built(V, F, [], {"centres": np.zeros((1, 2)), "radii": np.array([p["radius"]]), "polygons": [poly]})


def _build_trees(p: dict, rng: np.random.Generator, ctx: BuildContext) -> Built:
    if p["radius_max"] < p["radius_min"]:
        raise BuildError("radius_max", f"must be >= radius_min ({p['radius_min']})")
    # mean radii such that the irregular outline stays within [radius_min, radius_max]
    lo_r, hi_r = p["radius_min"] / (1.0 - p["irregularity"]), p["radius_max"] / (1.0 + p["irregularity"])
    if lo_r > hi_r:
        raise BuildError("irregularity", f"too large for radii in [{p['radius_min']}, {p['radius_max']}] m")
    # Placed centres are more than 2 radius_min + min_gap apart, all within the
    # spread: discs of half that around them are disjoint inside a disc of radius
    # spread + half.  Where their area cannot fit, refuse at once instead of
    # running 2000 x count placement attempts.
    half = p["radius_min"] + p["min_gap"] / 2.0
    if p["count"] * half**2 > (p["spread"] + half) ** 2:
        raise BuildError("count", f"cannot place {p['count']} trunks {p['min_gap']} m apart within spread "
                                  f"{p['spread']} m: their discs alone need more area")
    centres, radii, polys, parts = [], [], [], []
    attempts = 0
    while len(centres) < p["count"]:
        attempts += 1
        if attempts > 2000 * p["count"]:
            raise BuildError("count", f"cannot place {p['count']} trunks {p['min_gap']} m apart within spread {p['spread']} m")
        r0 = rng.uniform(lo_r, hi_r)
        rho, phi = p["spread"] * math.sqrt(rng.random()), rng.uniform(0.0, 2.0 * math.pi)
        c = np.array([rho * math.cos(phi), rho * math.sin(phi)])
        rmax = r0 * (1.0 + p["irregularity"])
        if all(np.linalg.norm(c - c2) > rmax + r2 * (1.0 + p["irregularity"]) + p["min_gap"] for c2, r2 in zip(centres, radii)):
            centres.append(c)
            radii.append(r0)
    for c, r0 in zip(centres, radii):
        poly = _trunk_polygon(rng, r0, p["irregularity"], p["facets"])
        polys.append(poly + c)  # in the object frame, like the centres
        parts.append(_trunk_mesh(poly, c, p["height"], ctx.max_edge))
    V, F = g.concat(parts)
    return Built(V, F, [], {"centres": np.array(centres), "radii": np.array(radii), "polygons": polys})


def _build_enclosure(p: dict, rng: np.random.Generator, ctx: BuildContext) -> Built:
    R, T, H, e = p["radius"], p["thickness"], p["height"], ctx.max_edge
    if T >= R:
        raise BuildError("thickness", f"must be smaller than the radius {R} m")
    gap = p["opening"] / R  # opening as an angle on the centre line
    if gap >= 2.0 * math.pi - 0.1:
        raise BuildError("opening", f"must be shorter than the circumference {2 * math.pi * R:.3f} m")
    closed = gap == 0.0
    c0 = math.radians(p["opening_deg"])
    start, span = c0 + gap / 2.0, 2.0 * math.pi - gap
    Ro, Ri = R + T / 2.0, R - T / 2.0
    n = max(8, int(math.ceil(Ro * span / e - 1e-9)))
    ang = start + span * np.arange(n + 1) / n
    if closed:
        ang[-1] = ang[0] + 2.0 * math.pi
    z = g.even_samples(0.0, H, e)
    # front = the inner face (the side the ring's centre is on): left of a CCW path
    Lg = np.empty((n + 1, len(z), 3))
    Rg = np.empty_like(Lg)
    for G, rad in ((Lg, Ri), (Rg, Ro)):
        G[..., 0] = (rad * np.cos(ang))[:, None]
        G[..., 1] = (rad * np.sin(ang))[:, None]
        G[..., 2] = z[None, :]
    if closed:  # identical seam coordinates so the ring is watertight
        Lg[-1], Rg[-1] = Lg[0], Rg[0]
    V, F = g.ribbon_mesh(Lg, Rg, e, closed=closed)
    truth = []
    if not closed:
        for a in (ang[0], ang[-1]):
            truth.append((Ri * math.cos(a), Ri * math.sin(a), "opening", 0.0))
            truth.append((Ro * math.cos(a), Ro * math.sin(a), "opening", 0.0))
    return Built(V, F, truth, {"inner_radius": Ri, "outer_radius": Ro, "facets": n})


def _build_block(p: dict, rng: np.random.Generator, ctx: BuildContext) -> Built:
    a, b = p["length"] / 2.0, p["width"] / 2.0
    poly = np.array([[-a, -b], [a, -b], [a, b], [-a, b]])
    V, F = g.prism_mesh(poly, p["height"], ctx.max_edge)
    return Built(V, F, [(x, y, "corner", 0.0) for x, y in poly], {"polygon": poly})


def _build_car(p: dict, rng: np.random.Generator, ctx: BuildContext) -> Built:
    a, b, c = p["length"] / 2.0, p["width"] / 2.0, p["chamfer"]
    if c >= min(a, b):
        raise BuildError("chamfer", f"must be smaller than half the width and length ({min(a, b)} m)")
    if c > 0.0:
        poly = np.array([[-a + c, -b], [a - c, -b], [a, -b + c], [a, b - c], [a - c, b], [-a + c, b], [-a, b - c], [-a, -b + c]])
    else:
        poly = np.array([[-a, -b], [a, -b], [a, b], [-a, b]])
    V, F = g.prism_mesh(poly, p["height"], ctx.max_edge)
    return Built(V, F, [(x, y, "corner", 0.0) for x, y in poly], {"polygon": poly})


def _build_post(p: dict, rng: np.random.Generator, ctx: BuildContext) -> Built:
    poly = _trunk_polygon(rng, p["radius"], 0.0, p["facets"])
    V, F = g.prism_mesh(poly, p["height"], ctx.max_edge, subdivide=False)
    return Built(V, F, [(0.0, 0.0, "post", p["radius"])], {"polygon": poly})


def _build_terrain(p: dict, rng: np.random.Generator, ctx: BuildContext) -> Built:
    from gradedge.scenes.terrain import terrain_heights, terrain_mesh

    x = g.even_samples(-p["length"] / 2.0, p["length"] / 2.0, p["resolution"])
    y = g.even_samples(-p["width"] / 2.0, p["width"] / 2.0, p["resolution"])
    z = terrain_heights(rng, x, y, p["amplitude"], p["offset"], p["wavelength"], p["roughness"], p["octaves"])
    V, F = terrain_mesh(x, y, z, p["depth"])
    return Built(V, F, [], {"heights": z, "grid_x": x, "grid_y": y})


def _mesh_data(p: dict, ctx: BuildContext) -> tuple[np.ndarray, np.ndarray]:
    """The file's (V, F) with ``scale`` applied, read once per scene load."""
    scale = tuple(np.broadcast_to(np.asarray(p["scale"], dtype=np.float64), (3,)).tolist())
    key = ("mesh", p["file"], scale)
    if key not in ctx.cache:
        try:
            V, F = meshes.read_mesh(p["file"])
        except meshes.MeshError as exc:
            raise BuildError("file", str(exc)) from None
        V = V * np.asarray(scale)
        reach = float(np.max(np.abs(V)))
        if reach > limits.MAX_EXTENT:
            raise BuildError("scale", f"{p['file']}: scaled vertices reach {reach:g} m from the object's origin, "
                                      f"beyond the limit {limits.MAX_EXTENT:g} m")
        ctx.cache[key] = (V, F)
    return ctx.cache[key]


def _build_mesh(p: dict, rng: np.random.Generator, ctx: BuildContext) -> Built:
    V, F = _mesh_data(p, ctx)
    # truth from the file's own faces: tessellation adds only coplanar edges
    truth = meshes.mesh_truth(V, F, ctx.scan_height)
    try:
        Vt, Ft = meshes.tessellate(V, F, ctx.max_edge)
    except ValueError as exc:  # trimesh gave up splitting (max_iter): a degenerate sliver
        raise BuildError("file", f"{p['file']}: cannot tessellate to max_edge {ctx.max_edge:g} m: {exc}") from None
    return Built(Vt, Ft, truth, {"file": p["file"], "file_triangles": int(F.shape[0])})


def _n(length: float, step: float) -> int:
    return max(1, math.ceil(length / step - 1e-9))


def _ribbon(nu: int, nz: int, nw: int, caps: bool = True) -> int:
    """Triangles of ``geometry.ribbon_mesh`` with nu, nz, nw intervals along, up, across."""
    return 4 * nu * nz + 4 * nu * nw + (4 * nz * nw if caps else 0)


def _prism(plan_intervals: int, height: float, e: float) -> int:
    return 2 * plan_intervals * _n(height, e) + 2 * plan_intervals


def _estimate_wall(p: dict, ctx: BuildContext) -> int:
    e, T, H = ctx.max_edge, p["thickness"], p["height"]
    if (p["path"] is None) == (p["length"] is None):
        raise BuildError("path", "give exactly one of 'path' and 'length'")
    path = np.asarray(p["path"] if p["path"] is not None else [[0.0, 0.0], [p["length"], 0.0]], dtype=np.float64)
    seg = np.diff(np.vstack((path, path[:1])) if p["closed"] else path, axis=0)
    nz, grooves_u = _n(H, e), 0.0
    period, pitch = p["brick_length"] + p["joint"], p["brick_height"] + p["joint"]
    if p["relief"] > 0.0 and p["courses"]:  # the candidates _build_wall merges in: np.arange(0, H + pitch, pitch)
        nz += 3 * math.ceil((H + pitch) / pitch)
    seglen = np.linalg.norm(seg, axis=1)
    with np.errstate(all="ignore"):
        left, right = g.mitre_offsets(path, T / 2.0, p["closed"])
    idx = np.arange(len(seg))
    nxt = (idx + 1) % len(path)
    # the builder steps along the longer of a segment's mitred faces
    faces = np.maximum(np.linalg.norm(left[nxt] - left[idx], axis=1), np.linalg.norm(right[nxt] - right[idx], axis=1))
    # ... and across the widest point of its ends (a mitre is wider than the wall)
    width = np.linalg.norm(left - right, axis=1)
    across = np.maximum(width[idx], width[nxt])
    if not (np.all(np.isfinite(faces)) and np.all(np.isfinite(across))):  # a path the builder refuses
        faces, across = seglen + 5.0 * T, np.full(len(seg), 5.0 * T)
    total = 0
    for long, wide in zip(faces, across):
        long = float(long)
        if p["relief"] > 0.0:  # as _groove_samples: np.arange(off, length + period, period) per row offset
            grooves_u = sum(3 * math.ceil((long + period - off) / period)
                            for off in ((0.0, period / 2.0) if p["courses"] else (0.0,)))
        total += _ribbon(_n(long, e) + int(grooves_u), nz, _n(float(wide), e))
    return total


def _estimate_rock(p: dict, ctx: BuildContext) -> int:
    res = min(p["resolution"], ctx.max_edge)
    nz = math.ceil(p["height"] / res) + 4
    return _ribbon(_n(p["length"], res), nz, _n(p["thickness"] + p["amplitude"], ctx.max_edge))


def _estimate_trunk(p: dict, ctx: BuildContext) -> int:
    return _prism(p["facets"], p["height"], ctx.max_edge)


def _estimate_trees(p: dict, ctx: BuildContext) -> int:
    return p["count"] * _prism(p["facets"], p["height"], ctx.max_edge)


def _estimate_enclosure(p: dict, ctx: BuildContext) -> int:
    e, R, T = ctx.max_edge, p["radius"], p["thickness"]
    n = max(8, _n((R + T / 2.0) * 2.0 * math.pi, e))
    return _ribbon(n, _n(p["height"], e), _n(T, e))


def _estimate_block(p: dict, ctx: BuildContext) -> int:
    e = ctx.max_edge
    # a car's chamfers only shorten the sides but may add one interval each
    return _prism(2 * _n(p["length"], e) + 2 * _n(p["width"], e) + 4, p["height"], e)


def _estimate_post(p: dict, ctx: BuildContext) -> int:
    return _prism(p["facets"], p["height"], ctx.max_edge)


def _estimate_terrain(p: dict, ctx: BuildContext) -> int:
    # the height grid's own resolution, not max_edge: top and bottom grids and the
    # four sides (terrain.terrain_mesh); no tessellation after
    ux, uy = _n(p["length"], p["resolution"]), _n(p["width"], p["resolution"])
    return 4 * ux * uy + 4 * (ux + uy)


def _estimate_mesh(p: dict, ctx: BuildContext) -> int:
    V, F = _mesh_data(p, ctx)
    return meshes.tessellated_count(V, F, ctx.max_edge)


KINDS: dict[str, Kind] = {
    "brick_wall": Kind("brick_wall", "wall", {
        "path": Param("points", None, doc="centre line [[x, y], ...] (m), local frame"),
        "length": Param("float", None, lo=0.0, lo_open=True, doc="straight wall along +x (m), instead of path"),
        "closed": Param("bool", False, doc="join the path's last point to its first"),
        "thickness": _pos(0.3, "m"),
        "height": _pos(2.5, "m"),
        "relief": _nonneg(0.0, "depth of the mortar grooves on the front face (m)"),
        "joint": _pos(0.02, "width of a mortar groove (m)"),
        "brick_length": _pos(0.215, "m"),
        "brick_height": _pos(0.065, "m"),
        "courses": Param("bool", True, doc="staggered courses with horizontal joints; false: continuous vertical "
                         "grooves (the same profile in a horizontal scan, ~10x fewer triangles)"),
    }, _build_wall, _estimate_wall),
    "rock_face": Kind("rock_face", "rock", {
        "length": _pos(20.0, "m"),
        "height": _pos(4.0, "m"),
        "thickness": _pos(1.0, "base thickness behind the front (m)"),
        "amplitude": _nonneg(0.6, "peak-to-peak front displacement (m)"),
        "wavelength": _pos(4.0, "largest bump size (m)"),
        "roughness": Param("float", 0.55, lo=0.0, lo_open=True, hi=1.0, doc="weight ratio between octaves"),
        "octaves": Param("int", 5, lo=1, hi=12),
        "resolution": _pos(0.1, "grid spacing of the front (m)"),
    }, _build_rock, _estimate_rock),
    "tree_cluster": Kind("tree_cluster", "tree", {
        "count": Param("int", 10, lo=1, hi=limits.MAX_TREES),
        "spread": _nonneg(4.0, "radius of the disc the trunk centres lie in (m)"),
        "radius_min": _pos(0.1, "m"),
        "radius_max": _pos(0.5, "m"),
        "irregularity": Param("float", 0.15, lo=0.0, hi=0.5, hi_open=True, doc="fraction of the mean radius"),
        "facets": Param("int", 64, lo=8, hi=limits.MAX_FACETS),
        "height": _pos(5.0, "m"),
        "min_gap": _nonneg(0.4, "clear space between trunks (m)"),
    }, _build_trees, _estimate_trees),
    "trunk": Kind("trunk", "tree", {
        "radius": _pos(0.3, "m"),
        "irregularity": Param("float", 0.0, lo=0.0, hi=0.5, hi_open=True),
        "facets": Param("int", 64, lo=8, hi=limits.MAX_FACETS),
        "height": _pos(5.0, "m"),
    }, _build_trunk, _estimate_trunk),
    "enclosure": Kind("enclosure", "enclosure", {
        "radius": _pos(10.0, "centre-line radius (m)"),
        "thickness": _pos(0.3, "m"),
        "height": _pos(3.0, "m"),
        "opening": _nonneg(3.0, "arc length of the opening on the centre line (m); 0 closed"),
        "opening_deg": Param("float", 0.0, doc="bearing of the opening's middle, local frame (deg)"),
    }, _build_enclosure, _estimate_enclosure),
    "block": Kind("block", "building", {
        "length": _pos(10.0, "m, along local x"),
        "width": _pos(6.0, "m, along local y"),
        "height": _pos(6.0, "m"),
    }, _build_block, _estimate_block),
    "car": Kind("car", "car", {
        "length": _pos(4.3, "m"),
        "width": _pos(1.8, "m"),
        "height": _pos(1.5, "m"),
        "chamfer": _nonneg(0.3, "corner cut (m)"),
    }, _build_car, _estimate_block),
    "terrain": Kind("terrain", "ground", {
        "length": _pos(60.0, "extent along local x (m), centred on the pose"),
        "width": _pos(40.0, "extent along local y (m)"),
        "amplitude": _nonneg(0.3, "peak-to-peak height of the relief (m); 0 flat"),
        "offset": Param("float", 0.0, doc="lowest height of the top surface (m)"),
        "wavelength": _pos(16.0, "largest bump size (m)"),
        "roughness": Param("float", 0.5, lo=0.0, lo_open=True, hi=1.0, doc="weight ratio between octaves"),
        "octaves": Param("int", 4, lo=1, hi=12),
        "resolution": _pos(1.0, "grid spacing (m)"),
        "depth": _pos(1.0, "thickness of the solid below its lowest point (m)"),
    }, _build_terrain, _estimate_terrain),
    "post": Kind("post", "post", {
        "radius": _pos(0.08, "m"),
        "height": _pos(2.5, "m"),
        "facets": Param("int", 16, lo=6, hi=limits.MAX_FACETS),
    }, _build_post, _estimate_post),
    "mesh": Kind("mesh", "mesh", {
        "file": Param("file", REQUIRED, doc="mesh file (OBJ, STL, PLY, OFF, glTF/GLB), relative to the scene file"),
        "scale": Param("scale", 1.0, doc="a factor, or [sx, sy, sz], applied in the object's frame before the pose"),
    }, _build_mesh, _estimate_mesh),
}
