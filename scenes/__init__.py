"""Scenes: triangle-mesh worlds described in TOML scene files.

>>> import gradedge.scenes as scenes
>>> scenes.available()                      # doctest: +SKIP
['built_up', 'cliff', 'paper_outdoor', 'small', 'trees', 'wall']
>>> scene = scenes.load("paper_outdoor")    # or a path to a .toml file
>>> scene.objects[0].vertices, scene.objects[0].faces, scene.poses, scene.truth.points   # doctest: +SKIP

Layering: ``scenes`` depends on numpy, and on trimesh only to read and tessellate
mesh files, derive their truth and give ``SceneObject.mesh`` (imported there, not
with the package: the built-in kinds need numpy alone); ``sim`` builds on it and
``gradedge`` never imports it.  The file format is documented in
:mod:`gradedge.scenes.loader`, the object kinds and their parameters in
:mod:`gradedge.scenes.builders`.
"""

from gradedge.scenes.builders import KINDS
from gradedge.scenes.loader import available, from_dict, load, loads, scene_path
from gradedge.scenes.scene import Scene, SceneError, SceneObject, SceneTruth

__all__ = [
    "KINDS",
    "Scene",
    "SceneError",
    "SceneObject",
    "SceneTruth",
    "available",
    "from_dict",
    "load",
    "loads",
    "scene_path",
]
