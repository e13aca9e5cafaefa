"""Write the mesh files the shipped scene ``mesh_example`` uses (run from anywhere).

    python scenes/assets/make_assets.py

``l_building.obj``: an L-plan building, 8 m x 6 m, wings 3 m deep, 4 m high, flat
roof: 20 triangles, closed, wound outward, written by trimesh (OBJ text).
``fence.ply``: a folded sheet fence 2 m high, three panels turning by 60°: an open
surface (no thickness) whose cross-section ends at its two ends, 6 triangles
(PLY text).  Both are deliberately coarse: the loader tessellates them to the
scene's ``max_edge``; the output is the same bytes on every run.
"""

from pathlib import Path

import numpy as np
import trimesh

HERE = Path(__file__).resolve().parent


def l_building(height: float = 4.0) -> trimesh.Trimesh:
    plan = np.array([[0, 0], [8, 0], [8, 3], [3, 3], [3, 6], [0, 6]], dtype=np.float64)  # CCW
    k = len(plan)
    V = np.vstack((np.column_stack((plan, np.zeros(k))), np.column_stack((plan, np.full(k, height)))))
    faces = []
    for i in range(k):  # sides: CCW plan x up = outward
        j = (i + 1) % k
        faces += [[i, j, k + j], [i, k + j, k + i]]
    for a, b, c in ((0, 1, 2), (0, 2, 3), (0, 3, 4), (0, 4, 5)):  # ears of the L, all from vertex 0
        faces += [[k + a, k + b, k + c], [c, b, a]]  # roof up, floor down
    return trimesh.Trimesh(V, np.array(faces), process=False)


def fence(height: float = 2.0) -> trimesh.Trimesh:
    turn = np.radians(60.0)
    heading = np.array([0.0, turn, 0.0])  # panels 3 m long: straight, turned 60°, back parallel
    pts = [np.zeros(2)]
    for h in heading:
        pts.append(pts[-1] + 3.0 * np.array([np.cos(h), np.sin(h)]))
    plan = np.array(pts)
    k = len(plan)
    V = np.vstack((np.column_stack((plan, np.zeros(k))), np.column_stack((plan, np.full(k, height)))))
    faces = []
    for i in range(k - 1):
        faces += [[i, i + 1, k + i + 1], [i, k + i + 1, k + i]]
    return trimesh.Trimesh(V, np.array(faces), process=False)


if __name__ == "__main__":
    b = l_building()
    assert b.is_watertight and b.volume > 0.0
    (HERE / "l_building.obj").write_text(trimesh.exchange.obj.export_obj(b, include_normals=False, header=None))
    (HERE / "fence.ply").write_bytes(trimesh.exchange.ply.export_ply(fence(), encoding="ascii"))
