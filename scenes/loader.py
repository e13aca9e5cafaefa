"""Scene files: TOML → validated spec → built :class:`Scene`.

File format
-----------
::

    [scene]
    name = "paper_outdoor"          # required, str
    description = "..."             # optional, str
    scan_height = 0.5               # optional, m (> 0): height of the truth plane
    max_edge = 0.25                 # optional, m (> 0): tessellation size
    poses_deg = [[23.0, 15.0, 0.0], ...]   # required: [x (m), y (m), heading (deg)]

    [[objects]]
    name = "D"                      # required, unique
    kind = "brick_wall"             # required, one of gradedge.scenes.builders.KINDS
    pose = { x = 0.0, y = 0.0, yaw_deg = 0.0 }   # required x, y; yaw_deg optional (0)
    seed = 4                        # optional int >= 0 (0)
    reflectance = 0.5               # optional, in (0, 1] (0.5)
    [objects.params]                # optional; per-kind keys, see gradedge.scenes.builders
    path = [[0, 14], [0, 0], [22, 0]]

    [[objects]]                     # a triangle mesh from a file
    name = "house"
    kind = "mesh"
    pose = { x = 5.0, y = -3.0, yaw_deg = 30.0 }
    [objects.params]
    file = "meshes/house.obj"       # OBJ, STL, PLY, OFF, glTF/GLB; relative to this file
    scale = 1.0                     # optional: a factor or [sx, sy, sz] (1)

Angles in files carry a ``_deg`` suffix (``poses_deg``, ``yaw_deg``, ``opening_deg``)
and are radians in :class:`Scene`.  A mesh file's path is
relative to the folder the scene file really is in (a symlink to a scene file is
followed first), or to the current directory for a scene given as text or a dict.  All validation is done here, before any mesh is built: every key and type,
the limits of :mod:`gradedge.scenes.limits` (coordinates and sizes, poses and their spacing, objects, facets,
trunks, and the triangles each object and the scene would have, estimated from the
parameters and the mesh files); a bad file raises :class:`SceneError` naming the
file, the table and the key, and nothing is returned half-built.
"""

from __future__ import annotations

import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from gradedge.io.base import read_small_file, regular_file
from gradedge.scenes import limits
from gradedge.scenes.builders import KINDS
from gradedge.scenes.kind_spec import REQUIRED, BuildContext, BuildError, Param
from gradedge.scenes.processing import process_mesh
from gradedge.scenes.scene import Scene, SceneError, SceneObject, SceneTruth

__all__ = ["load", "loads", "from_dict", "available", "scene_path"]

_SCENE_KEYS = ("name", "description", "scan_height", "max_edge", "poses_deg")
_OBJECT_KEYS = {"name", "kind", "pose", "params", "seed", "reflectance"}
_POINT_INFO = ("centres", "polygons", "polygon", "left", "right", "path")


def _package_dir() -> Path:
    return Path(str(resources.files("gradedge.scenes")))


def available() -> list[str]:
    """Names of the scenes shipped in the package, sorted."""
    return sorted(p.stem for p in _package_dir().glob("*.toml"))


def scene_path(name_or_path: str | Path) -> Path:
    """The file a name or path refers to; :class:`SceneError` for an unknown name."""
    s = str(name_or_path)
    if isinstance(name_or_path, Path) or s.endswith(".toml") or "/" in s or "\\" in s:
        p = Path(s)
        why = regular_file(p)
        if why is not None:
            raise SceneError(f"cannot read scene file: {why}", file=s)
        if not p.is_file():
            raise SceneError("no such scene file", file=s)
        return p
    p = _package_dir() / f"{s}.toml"
    if not p.is_file():
        raise SceneError(f"unknown scene {s!r}; available: {', '.join(available())}")
    return p


def load(name_or_path: str | Path, scan_height: float | None = None) -> Scene:
    """Load a shipped scene by name (``gradedge.scenes.available()``) or a TOML file by path.

    ``scan_height`` (m, > 0) replaces the file's ``[scene] scan_height`` (see
    :func:`from_dict`).
    """
    p = scene_path(name_or_path)
    try:
        raw = read_small_file(p)
    except OSError as exc:
        raise SceneError(f"cannot read scene file: {exc.strerror}", file=str(p)) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SceneError(f"not a UTF-8 text (TOML) file: undecodable byte at offset {exc.start}", file=str(p)) from None
    return loads(text, source=str(p), scan_height=scan_height)


def loads(text: str, source: str = "<string>", scan_height: float | None = None) -> Scene:
    """Load a scene from TOML text (``scan_height`` as in :func:`from_dict`)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"invalid TOML: {exc}", file=source) from None
    return from_dict(data, source=source, scan_height=scan_height)


# --------------------------------------------------------------------------- checking


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _check_float(v: Any, err) -> float:
    if not _is_number(v):
        raise err(f"must be a number, got {type(v).__name__} {v!r}")
    f = float(v)
    if not math.isfinite(f):
        raise err(f"must be finite, got {v!r}")
    return f


def _check_extent(v: float, err) -> float:
    if abs(v) > limits.MAX_EXTENT:
        raise err(f"must be within ±{limits.MAX_EXTENT:g} (scenes.limits.MAX_EXTENT; m, or deg for an angle), "
                  f"got {v!r}")
    return v


def _check_param(spec: Param, v: Any, err, base: Path) -> Any:
    if spec.type == "float":
        v = _check_extent(_check_float(v, err), err)
    elif spec.type == "file":
        if not isinstance(v, str) or not v.strip():
            raise err(f"must be a file path (a non-empty string), got {v!r}")
        if "\0" in v:
            raise err(f"must be a file path, got {v!r}")
        return str(base / v)  # an absolute v replaces base
    elif spec.type == "scale":
        vals = v if isinstance(v, list) else [v]
        if len(vals) not in (1, 3) or (isinstance(v, list) and len(vals) != 3):
            raise err(f"must be a number or [sx, sy, sz], got {v!r}")
        out = [_check_extent(_check_float(c, err), err) for c in vals]
        if any(c <= 0.0 for c in out):
            raise err(f"must be > 0 (a negative factor would mirror the mesh), got {v!r}")
        return out if isinstance(v, list) else out[0]
    elif spec.type == "int":
        if not isinstance(v, int) or isinstance(v, bool):
            raise err(f"must be an integer, got {type(v).__name__} {v!r}")
    elif spec.type == "bool":
        if not isinstance(v, bool):
            raise err(f"must be true or false, got {type(v).__name__} {v!r}")
        return v
    elif spec.type == "points":
        if not isinstance(v, list) or len(v) < 2:
            raise err("must be a list of at least two [x, y] points")
        if len(v) > limits.MAX_PATH_POINTS:
            raise err(f"{len(v)} points, more than the limit {limits.MAX_PATH_POINTS} (scenes.limits.MAX_PATH_POINTS)")
        pts = []
        for i, q in enumerate(v):
            if not (isinstance(q, list) and len(q) == 2 and all(_is_number(c) for c in q)):
                raise err(f"point {i} must be [x, y] numbers, got {q!r}")
            pt = [float(q[0]), float(q[1])]
            if not all(math.isfinite(c) and abs(c) <= limits.MAX_EXTENT for c in pt):
                raise err(f"point {i} must be finite and within ±{limits.MAX_EXTENT:g} m "
                          f"(scenes.limits.MAX_EXTENT), got {q!r}")
            pts.append(pt)
        return pts
    if spec.lo is not None and (v <= spec.lo if spec.lo_open else v < spec.lo):
        raise err(f"must be {'>' if spec.lo_open else '>='} {spec.lo}, got {v!r}")
    if spec.hi is not None and (v >= spec.hi if spec.hi_open else v > spec.hi):
        raise err(f"must be {'<' if spec.hi_open else '<='} {spec.hi}, got {v!r}")
    return v


def _errfn(file: str, table: str, key: str | None = None):
    return lambda msg: SceneError(msg, file=file, table=table, key=key)


def _validate(data: dict, file: str, base: Path) -> dict:
    """Check every key and type; return a plain, fully-resolved spec."""
    for k in data:
        if k not in ("scene", "objects"):
            raise _errfn(file, "(top level)", k)("unknown key; expected [scene] and [[objects]]")
    sc = data.get("scene")
    if not isinstance(sc, dict):
        raise _errfn(file, "[scene]")("missing table")
    for k in sc:
        if k == "poses":  # the key's name before angles in files took a _deg suffix
            raise _errfn(file, "[scene]", k)("renamed: write poses_deg = [[x, y, heading_deg], ...] "
                                              "(the same values: m, m, degrees)")
        if k not in _SCENE_KEYS:
            raise _errfn(file, "[scene]", k)(f"unknown key; expected one of {', '.join(_SCENE_KEYS)}")
    if "name" not in sc:
        raise _errfn(file, "[scene]", "name")("missing key")
    for k in ("name", "description"):
        if k in sc and not isinstance(sc[k], str):
            raise _errfn(file, "[scene]", k)(f"must be a string, got {sc[k]!r}")
    settings = {}
    for k, default in (("scan_height", 0.5), ("max_edge", 0.25)):
        err = _errfn(file, "[scene]", k)
        v = _check_extent(_check_float(sc.get(k, default), err), err)
        if v <= 0.0:
            raise err(f"must be > 0, got {v!r}")
        settings[k] = v
    if settings["max_edge"] < limits.MIN_MAX_EDGE:
        raise _errfn(file, "[scene]", "max_edge")(f"must be >= {limits.MIN_MAX_EDGE:g} m (scenes.limits.MIN_MAX_EDGE), "
                                                  f"got {settings['max_edge']!r}")

    poses_raw = sc.get("poses_deg")
    if poses_raw is None:
        raise _errfn(file, "[scene]", "poses_deg")("missing key: a list of [x, y, heading_deg]")
    if not isinstance(poses_raw, list) or not poses_raw:
        raise _errfn(file, "[scene]", "poses_deg")("must be a non-empty list of [x, y, heading_deg]")
    if len(poses_raw) > limits.MAX_POSES:
        raise _errfn(file, "[scene]", "poses_deg")(f"{len(poses_raw)} poses, more than the limit {limits.MAX_POSES} "
                                               f"(scenes.limits.MAX_POSES)")
    poses = []
    for i, q in enumerate(poses_raw):
        err = _errfn(file, "[scene]", f"poses_deg[{i}]")
        if not (isinstance(q, list) and len(q) == 3):
            raise err(f"must be [x, y, heading_deg], got {q!r}")
        x, y, h = (_check_extent(_check_float(c, err), err) for c in q)
        for j, (xj, yj, _) in enumerate(poses):
            # hypot cannot overflow: both positions are within MAX_EXTENT
            gap = math.hypot(x - xj, y - yj)
            if gap < limits.MIN_POSE_SPACING:
                raise err(f"{gap:.3g} m from poses_deg[{j}], closer than {limits.MIN_POSE_SPACING:g} m "
                          f"(scenes.limits.MIN_POSE_SPACING): poses at one position repeat their features "
                          f"trivially; remove the duplicate or move it")
        poses.append((x, y, math.radians(h)))

    objs_raw = data.get("objects")
    if not isinstance(objs_raw, list) or not objs_raw:
        raise _errfn(file, "[[objects]]")("missing: at least one [[objects]] table")
    if len(objs_raw) > limits.MAX_OBJECTS:
        raise _errfn(file, "[[objects]]")(f"{len(objs_raw)} objects, more than the limit {limits.MAX_OBJECTS} "
                                          f"(scenes.limits.MAX_OBJECTS)")
    objects, names = [], set()
    for i, o in enumerate(objs_raw):
        table = f"objects[{i}]"
        if not isinstance(o, dict):
            raise _errfn(file, table)("must be a table")
        if isinstance(o.get("name"), str):
            table = f"objects[{i}] ({o['name']!r})"
        for k in o:
            if k not in _OBJECT_KEYS:
                raise _errfn(file, table, k)(f"unknown key; expected one of {', '.join(sorted(_OBJECT_KEYS))}")
        for k in ("name", "kind", "pose"):
            if k not in o:
                raise _errfn(file, table, k)("missing key")
        if not isinstance(o["name"], str) or not o["name"]:
            raise _errfn(file, table, "name")(f"must be a non-empty string, got {o['name']!r}")
        if o["name"] in names:
            raise _errfn(file, table, "name")("duplicate object name")
        names.add(o["name"])
        kind = o["kind"]
        if not isinstance(kind, str) or kind not in KINDS:
            raise _errfn(file, table, "kind")(f"unknown kind {kind!r}; expected one of {', '.join(KINDS)}")
        pose = o["pose"]
        if not isinstance(pose, dict):
            raise _errfn(file, table, "pose")("must be a table {x, y, yaw_deg}")
        for k in pose:
            if k not in ("x", "y", "yaw_deg"):
                raise _errfn(file, table, f"pose.{k}")("unknown key; expected x, y, yaw_deg")
        for k in ("x", "y"):
            if k not in pose:
                raise _errfn(file, table, f"pose.{k}")("missing key")
        px, py, yaw = (_check_extent(_check_float(pose.get(k, 0.0), _errfn(file, table, f"pose.{k}")),
                                     _errfn(file, table, f"pose.{k}")) for k in ("x", "y", "yaw_deg"))
        seed = o.get("seed", 0)
        if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
            raise _errfn(file, table, "seed")(f"must be an integer >= 0, got {seed!r}")
        rho = _check_float(o.get("reflectance", 0.5), _errfn(file, table, "reflectance"))
        if not 0.0 < rho <= 1.0:
            raise _errfn(file, table, "reflectance")(f"must be in (0, 1], got {rho!r}")
        raw = o.get("params", {})
        if not isinstance(raw, dict):
            raise _errfn(file, table, "params")("must be a table")
        spec = KINDS[kind].params
        params = {}
        for k in raw:
            if k not in spec:
                raise _errfn(file, table, f"params.{k}")(f"unknown parameter of {kind}; expected one of {', '.join(spec)}")
        for k, ps in spec.items():
            if k in raw:
                params[k] = _check_param(ps, raw[k], _errfn(file, table, f"params.{k}"), base)
            elif ps.default is REQUIRED:
                raise _errfn(file, table, f"params.{k}")("missing parameter")
            else:
                params[k] = ps.default
        objects.append({"name": o["name"], "kind": kind, "pose": (px, py, math.radians(yaw)), "seed": seed,
                        "reflectance": rho, "params": params, "table": table})
    return {"name": sc["name"], "description": sc.get("description", ""), **settings, "poses": poses, "objects": objects}


# --------------------------------------------------------------------------- building


def _to_world(xy: np.ndarray, pose) -> np.ndarray:
    c, s = math.cos(pose[2]), math.sin(pose[2])
    xy = np.asarray(xy, dtype=np.float64)
    return np.column_stack((pose[0] + c * xy[:, 0] - s * xy[:, 1], pose[1] + s * xy[:, 0] + c * xy[:, 1]))


def from_dict(data: dict, source: str = "<dict>", scan_height: float | None = None) -> Scene:
    """Build a scene from a dict with the structure of a scene file.

    ``scan_height`` (m, > 0), if given, replaces ``[scene] scan_height``: the truth
    (``scene.truth``) and the meshes that depend on it (a rock face's rows straddle
    that height) are built for it, and a ladar with ``sensor_height=None`` scans
    there.  Use it to get the truth of a sensor at another height.
    """
    if scan_height is not None:
        if not isinstance(data, dict) or not isinstance(data.get("scene"), dict):
            raise SceneError("missing table", file=source, table="[scene]")
        if not _is_number(scan_height) or not math.isfinite(scan_height) or scan_height <= 0.0:
            raise ValueError(f"scan_height must be a finite number > 0 (m) or None, got {scan_height!r}")
        data = {**data, "scene": {**data["scene"], "scan_height": float(scan_height)}}
    src = Path(source)
    # the real file's folder: a scene reached through a symlink finds the meshes beside it
    base = src.resolve().parent if source not in ("<dict>", "<string>") and src.is_file() else Path.cwd()
    spec = _validate(data, source, base)
    ctx = BuildContext(max_edge=spec["max_edge"], scan_height=spec["scan_height"])
    # Triangle limits before any mesh is built: the estimates are upper bounds
    # from the parameters (and, for a mesh, from the file, read once here).
    total = 0
    for o in spec["objects"]:
        try:
            n = KINDS[o["kind"]].estimate(o["params"], ctx)
        except BuildError as exc:
            raise SceneError(str(exc), file=source, table=o["table"], key=f"params.{exc.key}") from None
        if n > limits.MAX_OBJECT_TRIANGLES:
            raise SceneError(f"would have about {n:,} triangles, more than the limit {limits.MAX_OBJECT_TRIANGLES:,} "
                             f"per object (scenes.limits.MAX_OBJECT_TRIANGLES); make it smaller or [scene] max_edge "
                             f"({spec['max_edge']:g} m) larger", file=source, table=o["table"])
        total += n
    if total > limits.MAX_SCENE_TRIANGLES:
        raise SceneError(f"the objects would have about {total:,} triangles, more than the limit "
                         f"{limits.MAX_SCENE_TRIANGLES:,} per scene (scenes.limits.MAX_SCENE_TRIANGLES); use fewer or "
                         f"smaller objects or a larger max_edge ({spec['max_edge']:g} m)", file=source,
                         table="[scene]", key="max_edge")
    objects, truth_rows = [], []
    for idx, o in enumerate(spec["objects"]):
        kind = KINDS[o["kind"]]
        rng = np.random.default_rng(o["seed"])
        try:
            built = kind.build(o["params"], rng, ctx)
        except BuildError as exc:
            raise SceneError(str(exc), file=source, table=o["table"], key=f"params.{exc.key}") from None
        # A safety net: the built-in estimates are tested bounds, a mesh's (4 triangles
        # per halving) is not proven for trimesh's splitting of long edges only.
        built_total = sum(ob.faces.shape[0] for ob in objects) + built.faces.shape[0]
        if built.faces.shape[0] > limits.MAX_OBJECT_TRIANGLES or built_total > limits.MAX_SCENE_TRIANGLES:
            raise SceneError(f"has {built.faces.shape[0]:,} triangles ({built_total:,} with the objects before it), "
                             f"more than the limit {limits.MAX_OBJECT_TRIANGLES:,} per object or "
                             f"{limits.MAX_SCENE_TRIANGLES:,} per scene (scenes.limits)", file=source, table=o["table"])
        V = built.vertices.copy()
        V[:, :2] = _to_world(V[:, :2], o["pose"])
        # what trimesh.Trimesh(V, faces, process=True) made, without importing trimesh
        V, F = process_mesh(V, built.faces)
        if np.may_share_memory(F, built.faces):  # read-only below: not the builder's own array
            F = F.copy()
        V.flags.writeable = False
        F.flags.writeable = False
        info = dict(built.info)
        for k in _POINT_INFO:
            if k in info:
                v = info[k]
                info[k] = [_to_world(q, o["pose"]) for q in v] if isinstance(v, list) else _to_world(v, o["pose"])
        objects.append(SceneObject(name=o["name"], kind=o["kind"], label=kind.label, vertices=V, faces=F,
                                   reflectance=o["reflectance"], pose=o["pose"], seed=o["seed"],
                                   params=dict(o["params"]), info=info))
        for x, y, what, radius in built.truth:
            truth_rows.append((_to_world(np.array([[x, y]]), o["pose"])[0], idx, o["name"], kind.label, what, radius))
    if truth_rows:
        truth = SceneTruth(
            points=np.array([r[0] for r in truth_rows]),
            object_index=np.array([r[1] for r in truth_rows], dtype=np.int64),
            object_name=np.array([r[2] for r in truth_rows]),
            label=np.array([r[3] for r in truth_rows]),
            kind=np.array([r[4] for r in truth_rows]),
            radius=np.array([r[5] for r in truth_rows], dtype=np.float64),
        )
    else:
        e = np.empty(0, dtype=str)
        truth = SceneTruth(np.empty((0, 2)), np.empty(0, dtype=np.int64), e, e, e, np.empty(0))
    return Scene(name=spec["name"], description=spec["description"], source=source,
                 scan_height=spec["scan_height"], max_edge=spec["max_edge"], objects=tuple(objects),
                 poses=tuple(spec["poses"]), truth=truth)
