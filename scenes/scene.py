"""The loaded scene: objects as world-frame meshes, vehicle poses and scene truth."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from gradedge.errors import GradedgeError

__all__ = ["SceneError", "SceneObject", "SceneTruth", "Scene"]


class SceneError(GradedgeError):
    """A scene file (or dict) that cannot be loaded.

    The message names the file, the table and the key; the same are available as
    attributes ``file``, ``table`` and ``key`` (``None`` where not applicable).
    """

    def __init__(self, message: str, file: str | None = None, table: str | None = None, key: str | None = None):
        parts = [x for x in (file, table, key) if x]
        super().__init__(": ".join(parts + [message]))
        self.file, self.table, self.key = file, table, key


@dataclass(frozen=True, eq=False)
class SceneObject:
    """One object of a scene.

    Attributes
    ----------
    name : str
        Unique within the scene.
    kind : str
        Builder kind (see :mod:`gradedge.scenes.builders`).
    label : str
        Object class: "wall", "rock", "tree", "enclosure", "building", "car", "post".
    vertices : (n, 3) float64
        The mesh's vertices in world coordinates (m), read-only, as
        ``trimesh.Trimesh(..., process=True)`` leaves them
        (:func:`gradedge.scenes.processing.process_mesh`): finite, no two the same when
        rounded to 1e-8 m, every one used by a face (when there are faces).
    faces : (m, 3) int64
        Its triangles, indices into ``vertices``, wound outward; read-only.
    reflectance : float
        Diffuse reflectance ρ in (0, 1] used by the ladar's amplitude model.
    pose : (3,) float
        ``(x, y, yaw)`` of the local frame in the world (m, m, rad).
    seed : int
        Seed of the builder's random generator.
    params : dict
        The builder parameters, defaults filled in.
    info : dict
        Builder extras; arrays of plan points (``centres``, ``polygons``, ``polygon``,
        ``left``, ``right``, ``path``) are in world coordinates.

    The closed triangle mesh is ``vertices`` and ``faces``; :attr:`mesh` gives it as a
    ``trimesh.Trimesh`` for trimesh's functions (adjacency, export, ...).
    """

    name: str
    kind: str
    label: str
    vertices: np.ndarray
    faces: np.ndarray
    reflectance: float
    pose: tuple[float, float, float]
    seed: int
    params: dict
    info: dict = field(default_factory=dict)

    @cached_property
    def mesh(self):
        """trimesh.Trimesh: ``vertices`` and ``faces`` as a trimesh mesh, made on first use.

        Equal to the mesh trimesh's ``process=True`` made from the builder's arrays
        (the same vertices, faces and ``metadata``).  It holds copies: changing it
        changes neither the arrays nor what the simulator casts against.  trimesh is
        imported here, not with the package: loading and simulating a built-in scene
        needs none of it.
        """
        import trimesh

        # process=False: the arrays are processed already (process_mesh), and marked so
        # as trimesh marks a mesh it processed itself
        return trimesh.Trimesh(vertices=self.vertices.copy(), faces=self.faces.copy(), process=False,
                               metadata={"processed": True})

    @property
    def triangles(self) -> np.ndarray:
        """(m, 3, 3) float64: each face's three vertices (m), a new array."""
        return self.vertices[self.faces]

    @property
    def bounds(self) -> np.ndarray | None:
        """(2, 3) float64: ``[min, max]`` corners of the vertices some face uses (m),
        as ``trimesh.Trimesh.bounds``; None when no face uses any."""
        used = np.zeros(self.vertices.shape[0], dtype=bool)
        used[self.faces] = True
        if not used.any():
            return None
        V = self.vertices[used]
        return np.array([V.min(axis=0), V.max(axis=0)])


@dataclass(frozen=True, eq=False)
class SceneTruth:
    """View-independent true discontinuities of a scene, in the scan plane.

    Attributes
    ----------
    points : (N, 2) float
        World-plane positions (m) at the scene's ``scan_height``.
    object_index : (N,) int
        Index into ``Scene.objects``.
    object_name, label, kind : (N,) str
        Object name, object class, and what the point is: "end" (a wall or rock
        face ends), "corner" (plan corner of a wall path, building, car),
        "opening" (a corner of the enclosure's opening), "post" (a thin pole's centre).
    radius : (N,) float
        Extra matching tolerance (m): the post's radius, else 0.
    """

    points: np.ndarray
    object_index: np.ndarray
    object_name: np.ndarray
    label: np.ndarray
    kind: np.ndarray
    radius: np.ndarray

    def __len__(self) -> int:
        return int(self.points.shape[0])


@dataclass(frozen=True, eq=False)
class Scene:
    """A world to scan.

    Attributes
    ----------
    name, description : str
    source : str
        File it was loaded from ("<dict>" if built from a dict).
    scan_height : float
        Height (m) of the horizontal plane ``truth`` is given in.  It is also the
        height a simulated ladar scans at unless its ``sensor_height`` is set
        (``gradedge.sim.LadarConfig.sensor_height=None``, the default): the scan, its
        truth and truth visibility then all use this one value.
    max_edge : float
        Tessellation size (m): no triangle edge is longer.
    objects : tuple of SceneObject
    poses : tuple of (x, y, heading)
        Vehicle poses (m, m, rad), heading counter-clockwise from +x.
    truth : SceneTruth
    """

    name: str
    description: str
    source: str
    scan_height: float
    max_edge: float
    objects: tuple
    poses: tuple
    truth: SceneTruth

    @property
    def labels(self) -> list[str]:
        """Object class of each object, by object index."""
        return [o.label for o in self.objects]

    @property
    def reflectances(self) -> np.ndarray:
        """(n_objects,) float: reflectance of each object."""
        return np.array([o.reflectance for o in self.objects], dtype=np.float64)

    def index(self, name: str) -> int:
        """Object index of the object called ``name``."""
        for i, o in enumerate(self.objects):
            if o.name == name:
                return i
        raise KeyError(f"scene {self.name!r} has no object {name!r}")

    def triangle_count(self) -> int:
        return int(sum(o.faces.shape[0] for o in self.objects))

    def bounds(self) -> np.ndarray:
        """(2, 3) float: axis-aligned bounds of all meshes (m)."""
        b = np.array([o.bounds for o in self.objects])
        return np.array([b[:, 0].min(axis=0), b[:, 1].max(axis=0)])
