"""Triangle meshes from files (``kind = "mesh"``): reading, tessellation, and truth from the geometry.

A mesh object's view-independent truth is derived from its triangles alone, so
any mesh gets the same kind of truth the built-in kinds list by construction
(:func:`mesh_truth`): where the plane z = ``scan_height`` crosses

* a **crease**, an edge between two faces whose normals turn by more than
  :data:`CREASE_DEG` — "corner" (a building's or wall's plan corner, the end face
  of a wall meeting its front);
* a **boundary** edge, used by one face only — "end": an open surface's
  cross-section ends there (a sheet wall without thickness, an open box's rim).

Applied to the meshes the built-in kinds build (blocks, cars, walls, the
enclosure), it finds their listed truth points (``tests/unit/scenes/test_mesh_scenes.py``).

Conventions: vertices (n, 3) float in metres, z up; faces (m, 3) int.

trimesh is imported inside the functions that use it, not with this module: the
built-in kinds import this module and need none of them (nor trimesh's 0.7 s import).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from gradedge.errors import GradedgeError

__all__ = ["CREASE_DEG", "MESH_FORMATS", "MAX_FILE_BYTES", "MAX_FILE_TRIANGLES", "MeshError", "read_mesh",
           "mesh_truth", "tessellated_count", "tessellate"]

#: Crease threshold (deg) between two faces' normals: the default of
#: :func:`gradedge.sim.scan_truth` too.  It separates the built-in kinds' listed corners
#: (90° blocks and wall ends, 45° car chamfers) from facets approximating a smooth
#: surface, which are not truth: a 16-facet post turns by 22.5°, a 64-facet trunk
#: by 5.6°, a mortar groove's shoulder by 26.6° (its V bottom, 53°, is a crease).
CREASE_DEG = 30.0

#: File endings read as meshes (trimesh's mesh loaders; ``xyz`` point clouds have no faces).
MESH_FORMATS = ("obj", "stl", "ply", "off", "glb", "gltf")

#: Largest mesh file read (bytes).  A 200,000-triangle binary STL is 10 MB, an OBJ
#: with normals and texture coordinates about 3x that; a larger file would be
#: refused for its triangle count anyway, after a long parse.
MAX_FILE_BYTES = 64 * 1024 * 1024

#: Most triangles a mesh file may hold, before tessellation: the whole
#: ``paper_outdoor`` scene has 116,000; truth and tessellation are linear in it,
#: but the tessellated object must still fit ``gradedge.scenes.loader.MAX_OBJECT_TRIANGLES``.
MAX_FILE_TRIANGLES = 200_000


class MeshError(GradedgeError):
    """A mesh file that cannot be used; the message names the file."""


def _check_text(path: Path, name: str, what: str) -> None:
    """Refuse a text mesh format (OBJ, OFF, glTF, ASCII STL) that is not UTF-8 text:
    trimesh would guess its encoding with a module that is not installed and fail
    with an unrelated message."""
    data = path.read_bytes()
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise MeshError(f"{name}: not a valid {what} file: not UTF-8 text (undecodable byte at offset {exc.start})") \
            from None
    if what == "OBJ":
        _check_obj_faces(text, name)


def _check_obj_faces(text: str, name: str) -> None:
    """Refuse, naming the line, an OBJ face whose vertex index the file does not have
    (1 to the file's number of vertices, or negative: counted back from the last vertex
    defined before the face): trimesh's parser fails on one with numpy's IndexError,
    naming no line."""
    lines = [line.strip().partition(" ") for line in text.splitlines()]
    total, before = sum(word == "v" for word, _, _ in lines), 0
    for number, (word, _, rest) in enumerate(lines, 1):
        if word == "v":
            before += 1
        elif word == "f":
            for item in rest.split():
                try:
                    index = int(item.split("/")[0])
                except ValueError:
                    continue  # not a number: trimesh's parser says what it makes of it
                if index == 0 or index > total or -index > before:
                    raise MeshError(f"{name}: line {number}: face refers to vertex {index}; the file has {total} "
                                    f"vertices, {before} of them before this line (OBJ counts from 1, or back "
                                    f"from -1)")


def _reads_as_text(head: bytes) -> bool:
    """Whether the first bytes of a file are UTF-8 text (a name after ``solid`` may be any
    text, "solid Würfel"); a character cut by the end of ``head`` still counts."""
    try:
        head.decode("utf-8")
    except UnicodeDecodeError as exc:
        return exc.reason == "unexpected end of data"
    return True


def _check_stl(path: Path, name: str, size: int) -> None:
    """Refuse, naming what is wrong, an STL that is neither a whole binary STL nor ASCII.

    A binary STL is an 80-byte header, a uint32 triangle count and 50 bytes a
    triangle, so its size is known from its count.  trimesh reads a file whose size
    does not match as ASCII STL, and on binary bytes that fails with an unrelated
    error (a missing text-encoding module), so the check is made here first.
    """
    with open(path, "rb") as fh:
        head = fh.read(max(84, min(size, 4096)))
    if head.lstrip()[:5].lower() == b"solid" and _reads_as_text(head):
        # ASCII STL starts with "solid"; some binary headers do too, so the text decides
        _check_text(path, name, "ASCII STL")
        return
    if size < 84:
        raise MeshError(f"{name}: not an STL mesh: {size} bytes, shorter than a binary STL's 84-byte header, "
                        "and not ASCII STL")
    count = int.from_bytes(head[80:84], "little")
    if count > MAX_FILE_TRIANGLES:
        raise MeshError(f"{name}: binary STL header claims {count} triangles, more than the limit "
                        f"{MAX_FILE_TRIANGLES}")
    expected = 84 + 50 * count
    if size != expected:
        raise MeshError(f"{name}: truncated or malformed binary STL: its header claims {count} triangles "
                        f"({expected} bytes), the file has {size} bytes")


def read_mesh(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a mesh file: ``(V (n, 3) float64, F (m, 3) int64)``, duplicate vertices merged.

    Every part of a multi-part file (a glTF scene) is placed by its transform and
    concatenated.  :class:`MeshError` naming the file for a missing, over-large,
    unreadable or empty file, a format trimesh cannot read as a mesh, more than
    :data:`MAX_FILE_TRIANGLES` triangles, or non-finite vertices.
    """
    path = Path(path)
    name = str(path)
    ext = path.suffix.lower().lstrip(".")
    if ext not in MESH_FORMATS:
        raise MeshError(f"{name}: not a mesh file format; expected a file ending in "
                        f"{', '.join('.' + e for e in MESH_FORMATS)}")
    try:
        size = os.stat(path).st_size
    except OSError as exc:
        raise MeshError(f"{name}: cannot read mesh file: {exc.strerror}") from None
    if not path.is_file():
        raise MeshError(f"{name}: not a file")
    if size > MAX_FILE_BYTES:
        raise MeshError(f"{name}: mesh file of {size} bytes is larger than the limit {MAX_FILE_BYTES}")
    if ext == "stl":
        _check_stl(path, name, size)
    elif ext in ("obj", "off", "gltf"):
        _check_text(path, name, ext.upper())
    import trimesh

    try:
        # process=False: trimesh's processing would silently drop faces with NaN vertices
        loaded = trimesh.load(str(path), force="mesh", process=False)
    except Exception as exc:  # noqa: BLE001 - a third-party parser: any failure means an unreadable file
        raise MeshError(f"{name}: cannot read as a .{ext} mesh: {type(exc).__name__}: {exc}") from None
    if not isinstance(loaded, trimesh.Trimesh):
        raise MeshError(f"{name}: holds no triangle mesh (got {type(loaded).__name__})")
    V = np.asarray(loaded.vertices, dtype=np.float64)
    F = np.asarray(loaded.faces, dtype=np.int64)
    if F.ndim != 2 or F.shape[0] == 0:
        raise MeshError(f"{name}: empty mesh: no triangles")
    if F.shape[0] > MAX_FILE_TRIANGLES:
        raise MeshError(f"{name}: {F.shape[0]} triangles, more than the limit {MAX_FILE_TRIANGLES}")
    if V.ndim != 2 or V.shape[1] != 3 or not np.all(np.isfinite(V)):
        raise MeshError(f"{name}: non-finite vertex coordinates (NaN or inf)")
    if F.min() < 0 or F.max() >= V.shape[0]:
        raise MeshError(f"{name}: a face refers to a vertex the file does not have")
    merged = trimesh.Trimesh(vertices=V, faces=F, process=True)
    if len(merged.faces) == 0:
        raise MeshError(f"{name}: empty mesh: no triangles")
    return np.array(merged.vertices, dtype=np.float64), np.array(merged.faces, dtype=np.int64)


def _turns(V: np.ndarray, F: np.ndarray, pairs: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """(k,) float: angle (rad) between the normals of each adjacent face pair.

    A pair wound inconsistently (the shared edge runs the same way in both faces,
    as in a file that mixes windings) has one normal negated first, so a flat
    surface turns by 0 whatever its winding.
    """
    tri = V[F]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(n, axis=1)
    n = n / np.where(norm > 0.0, norm, 1.0)[:, None]

    def forward(f):  # does edge (a -> b) run forward in face f's cyclic order?
        rows = F[f]
        pa = np.argmax(rows == edges[:, :1], axis=1)
        pb = np.argmax(rows == edges[:, 1:], axis=1)
        return (pb - pa) % 3 == 1

    same_way = forward(pairs[:, 0]) == forward(pairs[:, 1])
    n1, n2 = n[pairs[:, 0]], n[pairs[:, 1]] * np.where(same_way, -1.0, 1.0)[:, None]
    return np.arccos(np.clip(np.einsum("ij,ij->i", n1, n2), -1.0, 1.0))


def _crossings(V: np.ndarray, edges: np.ndarray, height: float) -> np.ndarray:
    """(k, 2) float: plan points where edges (m, 2) int cross the plane z = height.

    An end exactly on the plane is taken as is (two edges meeting there then give
    the identical point); an edge lying in the plane is skipped: the section runs
    along it and has no single point there.
    """
    a, b = V[edges[:, 0]], V[edges[:, 1]]
    za, zb = a[:, 2] - height, b[:, 2] - height
    hit = (za * zb <= 0.0) & (za != zb)
    a, b, za, zb = a[hit], b[hit], za[hit], zb[hit]
    t = za / (za - zb)
    p = a + (b - a) * t[:, None]
    p = np.where((za == 0.0)[:, None], a, np.where((zb == 0.0)[:, None], b, p))
    return p[:, :2]


def mesh_truth(V: np.ndarray, F: np.ndarray, height: float, crease_deg: float = CREASE_DEG) -> list:
    """The view-independent discontinuities of a triangle mesh in the plane z = ``height``.

    Parameters
    ----------
    V : (n, 3) float
        Vertices (m); coincident vertices are merged before edges are matched.
    F : (m, 3) int
        Triangles.
    height : float
        Height of the plane (m).
    crease_deg : float
        An edge is a crease when its two faces' normals turn by more than this.

    Returns
    -------
    list of (x, y, kind, radius)
        The format of ``gradedge.scenes.kind_spec.Built.truth``: "corner" where a crease
        crosses the plane, "end" where a boundary edge does; radius 0.  Points are
        distinct (an "end" wins over a "corner" at the same point) and sorted by
        (x, y), so the result does not depend on the order of faces.  Edges shared
        by more than two faces (non-manifold) are treated as creases between each
        adjacent pair.
    """
    import trimesh

    mesh = trimesh.Trimesh(vertices=np.asarray(V, dtype=np.float64), faces=np.asarray(F, dtype=np.int64),
                           process=True)
    Vm, Fm = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    pairs = np.asarray(mesh.face_adjacency, dtype=np.int64).reshape(-1, 2)
    shared = np.asarray(mesh.face_adjacency_edges, dtype=np.int64).reshape(-1, 2)
    crease = shared[_turns(Vm, Fm, pairs, shared) > math.radians(crease_deg)] if len(pairs) else shared
    # boundary edges: used by exactly one face
    e = np.sort(np.asarray(mesh.edges, dtype=np.int64), axis=1)
    uniq, counts = np.unique(e, axis=0, return_counts=True)
    boundary = uniq[counts == 1]
    rows = {}
    for kind, edges in (("corner", crease), ("end", boundary)):
        for x, y in _crossings(Vm, edges, height):
            rows[(float(x), float(y))] = kind  # "end" is written last: it wins
    return [(x, y, kind, 0.0) for (x, y), kind in sorted(rows.items())]


def _levels(V: np.ndarray, F: np.ndarray, max_edge: float) -> np.ndarray:
    """(m,) int: halvings each face needs until its longest edge is <= max_edge."""
    tri = V[F]
    longest = np.max(np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2), axis=1)
    with np.errstate(divide="ignore"):
        k = np.ceil(np.log2(np.maximum(longest / max_edge, 1.0)) - 1e-12)
    return np.maximum(k, 0.0)


def tessellated_count(V: np.ndarray, F: np.ndarray, max_edge: float) -> int:
    """Upper bound of the triangles :func:`tessellate` gives: 4 per face per halving
    its longest edge needs (trimesh splits only the long edges, so it makes fewer,
    half as many on a box's faces).  Capped at 2**62 for absurd inputs."""
    k = _levels(V, F, max_edge)
    return int(min(np.sum(np.power(4.0, k)), 2.0**62))


def tessellate(V: np.ndarray, F: np.ndarray, max_edge: float) -> tuple[np.ndarray, np.ndarray]:
    """Split triangles (midpoint subdivision) until no edge is longer than ``max_edge`` (m).

    Why: PyBullet accepts hits up to ~1e-4 of a triangle's size beyond its edge
    (``gradedge.scenes.mesh_blocks``), so a file's two-triangle 10 m wall face would return hits
    1 mm past the wall's end.  Subdivision adds only coplanar edges: creases and
    boundaries, hence :func:`mesh_truth`, are unchanged.  Check
    :func:`tessellated_count` against a limit first.  Returns (V (n, 3), F (m, 3)).
    """
    k = _levels(V, F, max_edge)
    if not np.any(k > 0):
        return V, F
    import trimesh.remesh

    V2, F2 = trimesh.remesh.subdivide_to_size(V, F, max_edge=max_edge, max_iter=2 * int(k.max()) + 8)
    return np.asarray(V2, dtype=np.float64), np.asarray(F2, dtype=np.int64)
