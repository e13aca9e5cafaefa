"""Shared test fixtures: the one way tests find the data in ``../shared``.

``../shared`` is resolved from the repository root (the folder above ``tests/``),
never from an absolute path; tests that need its data take the fixture and skip,
with the reason, when a checkout has no ``../shared`` beside it.
"""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
FR079 = SHARED / "data" / "fr079" / "fr079.log"


@pytest.fixture(scope="session")
def fr079() -> Path:
    """Path of the fr079 CARMEN log in ``../shared/data/fr079``; skips when absent."""
    if not FR079.is_file():
        pytest.skip(f"the fr079 log is not beside this checkout (looked for {FR079})")
    return FR079


@pytest.fixture(scope="session")
def outdoor_sweeps():
    """(scene, sweeps): a VLP-16 (0.4° azimuth steps, to keep tests fast) at 1.8 m from
    each pose of the shipped 3-D scene, seed 0; cast with Embree when it is installed
    (the same hits as PyBullet, tests/test_embree.py), else PyBullet."""
    import math

    import numpy as np

    import gradedge.scenes as scenes
    import gradedge.sim as sim
    from gradedge.sim.world import embree_available

    scene = scenes.load("outdoor_3d")
    ladar = sim.MultiBeamLadar(sim.sensor_preset("vlp16", sensor_height=1.8,
                                                 azimuth_increments=(math.radians(0.4),) * 16))
    with sim.World(scene, backend="embree" if embree_available() else "pybullet") as world:
        sweeps = [ladar.sweep(world, pose, np.random.default_rng([0, i])) for i, pose in enumerate(scene.poses)]
    return scene, sweeps
