"""gradedge.scenes.processing.process_mesh against trimesh's own processing, and the scene
model without trimesh: the default run must neither import trimesh nor scipy, and
give the arrays trimesh gave."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import gradedge.scenes as scenes
import gradedge.scenes.loader as loader
from gradedge.errors import GradedgeError
from gradedge.scenes.processing import MERGE_DIGITS, MeshArrayError, process_mesh
from tests.helpers import examples


def _trimesh_processed(V, F):
    m = trimesh.Trimesh(vertices=V, faces=F, process=True)
    return np.asarray(m.vertices), np.asarray(m.faces), m


def _same_as_trimesh(V, F):
    V1, F1 = process_mesh(V, F)
    V2, F2, _ = _trimesh_processed(V, F)
    assert V1.dtype == V2.dtype == np.float64 and F1.dtype == F2.dtype == np.int64
    assert V1.shape == V2.shape and F1.shape == F2.shape
    assert np.array_equal(V1, V2) and np.array_equal(F1, F2)
    return V1, F1


def test_merge_digits_are_trimeshs():
    assert MERGE_DIGITS == trimesh.util.decimal_to_digits(trimesh.tol.merge)


@pytest.fixture(scope="module")
def recorded():
    """Every shipped scene loaded, with the arrays the loader gave process_mesh and got back."""
    calls = []
    real = loader.process_mesh

    def spy(V, F):
        out = real(V, F)
        calls.append((np.array(V), np.array(F), out))
        return out

    loader.process_mesh = spy
    try:
        loaded = {}
        for name in scenes.available():
            start = len(calls)
            loaded[name] = (scenes.load(name), calls[start:])
    finally:
        loader.process_mesh = real
    return loaded


def test_every_shipped_scene_object_as_trimesh_processes_it(recorded):
    assert set(recorded) >= {"paper_outdoor", "mesh_example", "outdoor_3d", "wall", "trees"}
    merged_somewhere = False
    for name, (scene, calls) in recorded.items():
        assert len(calls) == len(scene.objects), name
        for obj, (V, F, (Vp, Fp)) in zip(scene.objects, calls):
            V2, F2, _ = _trimesh_processed(V, F)
            assert np.array_equal(Vp, V2) and np.array_equal(Fp, F2), (name, obj.name)
            assert np.array_equal(obj.vertices, V2) and np.array_equal(obj.faces, F2), (name, obj.name)
            merged_somewhere |= len(V2) < len(V)
    assert merged_somewhere  # the builders do make duplicates: the merge is exercised


def test_scene_object_mesh_is_the_processed_trimesh(recorded):
    scene, calls = recorded["paper_outdoor"]
    for obj, (V, F, _) in zip(scene.objects, calls):
        _, _, before = _trimesh_processed(V, F)
        m = obj.mesh
        assert isinstance(m, trimesh.Trimesh) and obj.mesh is m  # built once
        assert np.array_equal(m.vertices, before.vertices) and np.array_equal(m.faces, before.faces)
        assert m.metadata == before.metadata
        assert np.array_equal(obj.bounds, before.bounds) and np.array_equal(obj.triangles, before.triangles)
        assert m.is_watertight == before.is_watertight
    b = scene.bounds()
    assert np.array_equal(b, np.array([np.min([o.mesh.bounds[0] for o in scene.objects], axis=0),
                                       np.max([o.mesh.bounds[1] for o in scene.objects], axis=0)]))
    assert scene.triangle_count() == sum(len(o.mesh.faces) for o in scene.objects)


def test_scene_arrays_are_read_only_and_the_mesh_a_copy():
    obj = scenes.load("wall").objects[0]
    with pytest.raises(ValueError):
        obj.vertices[0, 0] = 1.0
    with pytest.raises(ValueError):
        obj.faces[0, 0] = 1
    before = obj.vertices.copy()
    obj.mesh.apply_translation((1.0, 0.0, 0.0))
    assert np.array_equal(obj.vertices, before)


# One coordinate near a quantum boundary: round(x * 1e8) changes at (k + 0.5) * 1e-8.
# Offsets within half a quantum merge with the base point, those beyond it do not,
# and those at exactly half a quantum go either way by the float product's rounding.
_HALF = 0.5 * 10.0**-MERGE_DIGITS
_OFFSETS = [0.0, 1e-12, -1e-12, 0.4 * _HALF, -0.4 * _HALF, _HALF, -_HALF, 0.999 * _HALF, 1.001 * _HALF,
            -1.001 * _HALF, 2 * _HALF, 3 * _HALF, 1e-7, 1e-3]
_SPECIAL = [np.nan, np.inf, -np.inf]

coordinate = st.one_of(
    st.floats(-50.0, 50.0, allow_nan=False),
    st.integers(-2000, 2000).map(lambda k: k * 10.0**-MERGE_DIGITS),  # on the grid
    st.integers(-2000, 2000).map(lambda k: (k + 0.5) * 10.0**-MERGE_DIGITS),  # at a boundary
    st.sampled_from([0.0, -0.0, 1.0, 12.5, 1e4]),
)


@st.composite
def meshes(draw):
    base = draw(st.lists(st.tuples(coordinate, coordinate, coordinate), min_size=1, max_size=8))
    rows = []
    for _ in range(draw(st.integers(1, 24))):
        v = list(draw(st.sampled_from(base)))
        for c in range(3):
            kind = draw(st.integers(0, 9))
            if kind < 6:
                v[c] += draw(st.sampled_from(_OFFSETS))
            elif kind == 6:
                v[c] = draw(st.sampled_from(_SPECIAL))
        rows.append(v)
    V = np.array(rows, dtype=np.float64)
    F = np.array(draw(st.lists(st.tuples(*[st.integers(0, len(rows) - 1)] * 3), max_size=30)),
                 dtype=np.int64).reshape(-1, 3)
    return V, F


@pytest.mark.slow
@settings(max_examples=examples(300), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(meshes())
def test_random_meshes_with_near_and_non_finite_duplicates_as_trimesh(mesh):
    V, F = mesh
    V1, F1 = _same_as_trimesh(V, F)
    assert np.all(np.isfinite(V1))


def test_examples_of_the_rules():
    # exact and within-quantum duplicates merge onto the first; beyond it they stay
    q = 10.0**-MERGE_DIGITS
    V = np.array([[1, 0, 0], [0, 0, 0], [0, 0, 0.4 * q], [0, 0, 2 * q], [1, 0, 0], [np.nan, 0, 0], [0, 1, 0]], float)
    F = np.array([[1, 0, 6], [2, 4, 6], [3, 0, 6], [5, 0, 6]])
    V1, F1 = _same_as_trimesh(V, F)
    assert V1.tolist() == [[1, 0, 0], [0, 0, 0], [0, 0, 2 * q], [0, 1, 0]]
    assert F1.tolist() == [[1, 0, 3], [1, 0, 3], [2, 0, 3]]  # the NaN vertex's face dropped
    # no faces: every vertex is kept (and merged); an unused vertex is dropped otherwise
    V2, F2 = _same_as_trimesh(V[[0, 4, 6]], np.zeros((0, 3), dtype=np.int64))
    assert V2.tolist() == [[1, 0, 0], [0, 1, 0]] and F2.shape == (0, 3)
    V3, _ = _same_as_trimesh(V[[0, 1, 6]], np.array([[0, 2, 2]]))
    assert V3.tolist() == [[1, 0, 0], [0, 1, 0]]
    # all vertices non-finite, and an empty mesh
    V4, F4 = _same_as_trimesh(np.full((3, 3), np.inf), np.array([[0, 1, 2]]))
    assert V4.shape == (0, 3) and F4.shape == (0, 3)
    V5, F5 = process_mesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64))
    assert V5.shape == (0, 3) and F5.shape == (0, 3)


@pytest.mark.parametrize("V, F, what", [
    (np.zeros((3, 2)), [[0, 1, 2]], "vertices must be an (n, 3) array of numbers"),
    (np.array([["a", "b", "c"]] * 3), [[0, 1, 2]], "vertices must be an (n, 3) array of numbers"),
    (np.zeros((3, 3)), [[0, 1]], "faces must be an (m, 3) array of integer"),
    (np.zeros((3, 3)), [[0.0, 1.0, 2.0]], "faces must be an (m, 3) array of integer"),
    (np.zeros((3, 3)), [[0, 1, 3]], "indices into the 3 vertices (0 to 2), got indices from 0 to 3"),
    (np.zeros((3, 3)), [[0, -1, 2]], "got indices from -1 to 2"),
])
def test_bad_arrays_are_named(V, F, what):
    with pytest.raises(MeshArrayError) as info:
        process_mesh(V, F)
    assert isinstance(info.value, GradedgeError) and what in str(info.value)


@pytest.mark.slow
def test_default_scene_loads_and_simulates_without_trimesh_or_scipy():
    code = textwrap.dedent("""
        import sys
        import gradedge.scenes as scenes, gradedge.sim as sim
        from gradedge.experiments.config import ExperimentConfig
        from gradedge.experiments.sources.frames import SceneSource
        cfg = ExperimentConfig()
        scene = scenes.load(cfg.scene)
        window = next(SceneSource(scene, cfg.ladar_config(), cfg.seed, visibility=False).windows())
        scans = [f.rings[0] for f in window.frames]
        assert len(scans) == len(scene.poses) and all(len(s) for s in scans)
        print(sorted({m.split(".")[0] for m in sys.modules} & {"trimesh", "scipy"}))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr


@pytest.mark.slow
def test_default_run_imports_neither_trimesh_nor_scipy_in_its_main_process(tmp_path):
    # the whole default run (figures in their worker processes, which may import what
    # they like): the main process's modules at its end
    code = textwrap.dedent(f"""
        import sys
        if __name__ == "__main__":
            from gradedge.experiments.cli import main
            assert main(["-q", "repeatability", "--out", {str(tmp_path)!r}]) == 0
            print(sorted({{m.split(".")[0] for m in sys.modules}} & {{"trimesh", "scipy"}}))
    """)
    script = tmp_path / "run.py"
    script.write_text(code)
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, check=True, cwd=tmp_path)
    assert out.stdout.strip().splitlines()[-1] == "[]", out.stdout + out.stderr
    assert len(list((tmp_path / "latest").glob("*.png"))) == 4
