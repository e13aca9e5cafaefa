"""The embree backend against its own earlier output, bit for bit.

``tests/fixtures/embree_hits.npz`` holds what ``World(..., backend="embree")`` gave
before its float64 re-intersection was rewritten (one table of planes gathered by
the global primitive id, compiled; see tests/fixtures/README.md): the object id, the
distance and the normal of every ray of :func:`pinned_rays` on the 2-D scene
``paper_outdoor`` and the 3-D scene ``outdoor_3d`` (a 2-D ladar's sweep and a
VLP-16's, and seeded segments through ``cast_segments``).  Embree picks the
triangle; the rewrite recomputes the same float64 operations on it in the same
order, so the hits must be identical, on the compiled path and on numpy's.
"""

from __future__ import annotations

import numpy as np

import gradedge.scenes as scenes

#: The scenes pinned: the 2-D benchmark scene and the 3-D one.
SCENES = ("paper_outdoor", "outdoor_3d")


def _round(x: np.ndarray) -> np.ndarray:
    """Rounded to 12 decimals: the rays do not depend on the last bit of a libm cos."""
    return np.round(x, 12)


def pinned_rays(name: str) -> list[tuple[str, np.ndarray, np.ndarray, float | np.ndarray]]:
    """The casts pinned on scene ``name``: (kind, origins, directions, length) with kind
    "rays" (``World.cast``: origin (3,), unit directions (n, 3), length the range in m)
    or "segments" (``World.cast_segments``: starts, ends (n, 3) m; length unused).

    2-D scene: from each of its first two poses, 1440 bearings of 0.25° × 5 sub-rays
    (elevations 0, ±1.5, ±3 mrad, as the default ladar's beam) at 0.5 m, to 60 m;
    3-D scene: from its first pose a VLP-16 sweep (16 rings −15°…15°, 1800 azimuths of
    0.2°) at 1.8 m, to 100 m; each: 1000 seeded segments across the scene (0.1 mm grid).
    """
    scene = scenes.load(name)
    out = []
    if name == "paper_outdoor":
        az = np.radians(np.arange(1440) * 0.25 - 180.0)
        el = np.array([0.0, -1.5e-3, 1.5e-3, -3e-3, 3e-3])
        for pose in scene.poses[:2]:
            a, e = np.meshgrid(az + pose[2], el, indexing="ij")
            d = _round(np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], axis=-1).reshape(-1, 3))
            out.append(("rays", np.array([pose[0], pose[1], 0.5]), d, 60.0))
    else:
        pose = scene.poses[0]
        e, a = np.meshgrid(np.radians(np.arange(-15.0, 16.0, 2.0)), np.radians(np.arange(1800) * 0.2 - 180.0),
                           indexing="ij")
        d = _round(np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], axis=-1).reshape(-1, 3))
        out.append(("rays", np.array([pose[0], pose[1], 1.8]), d, 100.0))
    lo, hi = np.min([o.bounds[0] for o in scene.objects], axis=0), np.max([o.bounds[1] for o in scene.objects], axis=0)
    rng = np.random.default_rng(23)
    pts = np.round(rng.uniform(lo - 2.0, hi + 2.0, (2, 1000, 3)), 4)
    out.append(("segments", pts[0], pts[1], 0.0))
    return out
