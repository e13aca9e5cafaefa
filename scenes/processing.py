"""What ``trimesh.Trimesh(vertices, faces, process=True)`` does to a mesh, in numpy alone.

Every built object's mesh used to be made by trimesh with ``process=True``, which
drops non-finite vertices and merges duplicate ones; those processed arrays are what
the simulator casts rays against, so every scan depends on them bit for bit.  Importing
trimesh (and the scipy it imports) took about 0.7 s of the default run's 2 s, for
this step alone, so :func:`process_mesh` does the same in numpy and the scene keeps
the arrays (``SceneObject.vertices``, ``.faces``); trimesh is imported only where its
other functions are used.

It replicates trimesh 5.2.5 (``Trimesh.process`` without ``validate``:
``remove_infinite_values`` then ``merge_vertices`` with its defaults, for a mesh with
neither vertex normals nor texture coordinates, as the builders make):

1. Drop every face that uses a vertex with a NaN or ±inf coordinate, then every such
   vertex (the others renumbered in order).
2. Quantise each coordinate to ``round(x * 10**8)`` as int64 (``trimesh.tol.merge``
   is 1e-8 m: :data:`MERGE_DIGITS`); vertices whose three integers are equal are one
   vertex, the first in the array stands for them, the kept vertices stay in their
   order of first occurrence; vertices no face uses are dropped (kept, and merged,
   when there are no faces at all).

``tests/test_processing.py`` checks the result against the installed trimesh with
``np.array_equal`` on every shipped scene's objects and on random meshes with exact,
near (within and just outside the quantum) and non-finite duplicates.
"""

from __future__ import annotations

import numpy as np

from gradedge.errors import GradedgeError

__all__ = ["MERGE_DIGITS", "MeshArrayError", "process_mesh"]

#: Decimal digits trimesh merges vertex coordinates to: ``trimesh.tol.merge`` = 1e-8
#: (metres here), as ``trimesh.util.decimal_to_digits`` turns it into digits.
MERGE_DIGITS = 8


class MeshArrayError(GradedgeError):
    """Vertex or face arrays that are no triangle mesh; the message names the array."""


def _update_vertices(V: np.ndarray, F: np.ndarray, keep: np.ndarray, inverse: np.ndarray):
    """Keep the vertices ``keep`` (bool mask or indices) and renumber faces by ``inverse``,
    as ``Trimesh.update_vertices`` does (which does nothing for an all-true or empty mask)."""
    if (keep.dtype == np.bool_ and keep.all()) or len(keep) == 0:
        return V, F
    return V[keep], inverse[F.reshape(-1)].reshape((-1, 3))


def process_mesh(vertices, faces) -> tuple[np.ndarray, np.ndarray]:
    """Non-finite vertices removed and duplicate vertices merged, as trimesh's ``process=True``.

    Parameters
    ----------
    vertices : (n, 3) float
        Vertex positions (m); NaN or ±inf coordinates allowed (the vertex and every
        face using it are dropped).
    faces : (m, 3) int
        Triangles, indices into ``vertices`` in [0, n).

    Returns
    -------
    V : (k, 3) float64, C-contiguous
        The kept vertices, each the first of its duplicates, in their order in
        ``vertices``; ``k <= n``.
    F : (j, 3) int64
        The kept faces in their order, renumbered into ``V``; ``j <= m``.  Faces that
        become degenerate by a merge are kept, as trimesh keeps them.

    Coordinates beyond about ±9.2e10 m overflow the quantisation (``x * 1e8`` past
    int64), as in trimesh, and such vertices merge wrongly; scenes are far smaller
    (:data:`gradedge.scenes.limits.MAX_EXTENT`).

    Raises
    ------
    MeshArrayError
        ``vertices`` not (n, 3) numbers, ``faces`` not (m, 3) integers, or a face
        index out of range.
    """
    V = np.asarray(vertices)
    F = np.asarray(faces)
    if V.ndim != 2 or V.shape[1] != 3 or not (V.dtype.kind in "fiu" or V.size == 0):
        raise MeshArrayError(f"vertices must be an (n, 3) array of numbers (m), got {V.dtype} of shape {V.shape}")
    if F.ndim != 2 or F.shape[1] != 3 or not (F.dtype.kind in "iu" or F.size == 0):
        raise MeshArrayError(f"faces must be an (m, 3) array of integer vertex indices, got {F.dtype} of shape {F.shape}")
    V = np.asarray(V, dtype=np.float64, order="C")
    F = np.asarray(F, dtype=np.int64)
    if F.size and (F.min() < 0 or F.max() >= V.shape[0]):
        raise MeshArrayError(f"faces must be indices into the {V.shape[0]} vertices (0 to {V.shape[0] - 1}), "
                             f"got indices from {F.min()} to {F.max()}")
    if V.shape[0] == 0:  # trimesh's "empty mesh": left as it is
        return V, F

    # 1. remove_infinite_values: faces first (one touching a dropped vertex would
    # otherwise be renumbered onto vertex 0), then the vertices.
    finite = np.isfinite(V).all(axis=1)
    if not finite.all():
        F = F[finite[F].all(axis=1)]
        inverse = np.zeros(V.shape[0], dtype=np.int64)
        inverse[finite] = np.arange(int(finite.sum()))
        V, F = _update_vertices(V, F, finite, inverse)
    if V.shape[0] == 0:
        return V, F

    # 2. merge_vertices, over the vertices some face uses (all of them without faces).
    if F.shape[0] > 0:
        referenced = np.zeros(V.shape[0], dtype=bool)
        referenced[F] = True
    else:
        referenced = np.ones(V.shape[0], dtype=bool)
    # the same float operations as trimesh (x * 10**8, round half to even, int64), so
    # values at a quantum's edge fall on the same side
    q = (V * (10**MERGE_DIGITS)).round().astype(np.int64)[referenced]
    # one (n,) void value per row: equal exactly when the three integers are
    rows = np.ascontiguousarray(q).view(np.dtype((np.void, q.dtype.itemsize * 3))).reshape(-1)
    _, first, group = np.unique(rows, return_index=True, return_inverse=True)  # first: stable, lowest index
    order = first.argsort()  # groups numbered by their first vertex, as trimesh's unique_ordered
    kept = np.nonzero(referenced)[0][first[order]]
    inverse = np.zeros(V.shape[0], dtype=np.int64)
    inverse[referenced] = order.argsort()[group.reshape(-1)]
    return _update_vertices(V, F, kept, inverse)
