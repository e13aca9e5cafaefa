"""Shared test fixtures, and the one Hypothesis profile every run of the suite uses.

Layout: ``tests/unit/<package>/`` holds the tests of one module each (``gradedge``,
``sim``, ``scenes``, ``experiments``), ``tests/integration/`` the workflows (a command
run end to end, the docs and the packaging); both share the helpers here
(``helpers.py``, ``bags.py``, ``pinned.py`` and the pinned results in ``fixtures/``).

``../shared`` is resolved from the repository root (the folder above ``tests/``),
never from an absolute path; tests that need its data take the fixture and skip,
with the reason, when a checkout has no ``../shared`` beside it.

Hypothesis profiles
-------------------
``gradedge`` (the default, whatever the environment): derandomized and without an
example database, so ``make test`` draws exactly the examples CI draws (Hypothesis
itself would derandomize only where ``CI`` is set, and replay a local database
elsewhere: two different suites).  ``fuzz`` (``GRADEDGE_HYPOTHESIS_PROFILE=fuzz``,
what ``make fuzz`` sets): random examples, for a longer hunt by hand, with
``GRADEDGE_FUZZ_SCALE`` times as many (:func:`tests.helpers.examples`).  A failure
found there prints its ``@reproduce_failure`` blob; pin it as an ``@example``.

The protocol's table in tests
-----------------------------
Every run scores the per-feature protocol; its default table (8 windows, 25 cells, 200
draws, 1,000 resamples: ``run_config.PROTOCOL_DEFAULTS``) is what a user runs.  Tests
that run a command for what it writes or how it fails get a smaller table of the same
machinery (:data:`QUICK_PROTOCOL`: 2 windows, 2 × 2 cells around the headline, 30
draws) — the protocol's own tests give theirs explicitly, and
``tests/integration/test_one_pipeline.py`` runs the real default once.  A subprocess
runs the defaults.
"""

from __future__ import annotations

import gc
import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

settings.register_profile("gradedge", derandomize=True, database=None, deadline=None, print_blob=True,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("fuzz", derandomize=False, database=None, deadline=None, print_blob=True,
                          suppress_health_check=[HealthCheck.too_slow])
PROFILE = os.environ.get("GRADEDGE_HYPOTHESIS_PROFILE", "gradedge")
if PROFILE not in ("gradedge", "fuzz"):
    raise pytest.UsageError(f"GRADEDGE_HYPOTHESIS_PROFILE={PROFILE!r}: expected 'gradedge' or 'fuzz'")
settings.load_profile(PROFILE)

#: The [protocol] defaults in-process tests run with (module docstring).
QUICK_PROTOCOL = {"enabled": True, "repeats": 2, "eps_m": (0.1, 0.2), "counts": (10, 20), "draws": 30,
                  "bootstrap": 200}


@pytest.fixture(autouse=True, scope="session")
def quick_protocol():
    """The quick protocol table for the whole session, module and session fixtures
    included (module docstring)."""
    from gradedge.experiments import run_config

    real = run_config.PROTOCOL_DEFAULTS
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(run_config, "PROTOCOL_DEFAULTS", QUICK_PROTOCOL)
        yield real


@pytest.fixture(autouse=True)
def real_protocol_when_marked(request, quick_protocol, monkeypatch):
    """``@pytest.mark.default_protocol``: this test runs the real defaults."""
    if request.node.get_closest_marker("default_protocol") is not None:
        from gradedge.experiments import run_config

        monkeypatch.setattr(run_config, "PROTOCOL_DEFAULTS", quick_protocol)


ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
#: The real log: ``GRADEDGE_FR079`` when set (a clone that is not beside ``shared/``), else
#: ``../shared/data/fr079/fr079.log`` seen from the repository root.
FR079 = Path(os.environ.get("GRADEDGE_FR079") or SHARED / "data" / "fr079" / "fr079.log")


@pytest.fixture(scope="session")
def fr079() -> Path:
    """Path of the fr079 CARMEN log (:data:`FR079`); skips, naming where it looked, when absent."""
    if not FR079.is_file():
        pytest.skip(f"the fr079 log is not at {FR079} (set GRADEDGE_FR079 to its path)")
    return FR079


#: The suite's own heap (its ~1,850 collected tests, Hypothesis' strategies, every imported
#: library) is large and lives to the end, and with Python's default thresholds (700, 10, 10)
#: a full collection scans all of it every few seconds: ~0.25 s each, 9 s of a whole run's CPU
#: (counted with ``gc.callbacks``).  The test processes take the thresholds the ``gradedge``
#: program sets for itself (``cli.GC_THRESHOLDS``: fewer, larger young collections, rare full
#: ones), and freeze the heap as it stands once the tests are collected out of every later
#: scan; the commands a test starts set theirs as the program does.
from gradedge.experiments.cli import GC_THRESHOLDS  # noqa: E402 - the program's, not a copy

gc.set_threshold(*GC_THRESHOLDS)


def pytest_collection_finish(session):
    gc.collect()
    gc.freeze()


def pytest_report_header(config):
    return f"hypothesis profile: {PROFILE} (tests/conftest.py)"


@pytest.fixture(scope="session")
def paper_world():
    """``(scene, world)``: ``paper_outdoor`` and one PyBullet world of it for the whole
    session (a cast only reads the world), shared by the tests of the simulator and the
    kernels instead of a world built by each module."""
    import gradedge.scenes as scenes
    import gradedge.sim as sim

    scene = scenes.load("paper_outdoor")
    with sim.World(scene) as world:
        yield scene, world


@pytest.fixture(scope="session")
def paper_scans(paper_world):
    """A tuple of AMCW scans of ``paper_outdoor``, one a pose in pose order, drawn from
    ``default_rng(11)`` (so the first k are those of a run over the first k poses); their
    arrays are read-only, so a test that would change a shared scan fails instead."""
    import numpy as np

    import gradedge.sim as sim

    scene, world = paper_world
    ladar, rng = sim.Ladar(noise="amcw"), np.random.default_rng(11)
    scans = tuple(ladar.scan(world, pose, rng=rng) for pose in scene.poses)
    for scan in scans:
        for value in vars(scan).values():
            if isinstance(value, np.ndarray):
                value.flags.writeable = False
    return scans


@pytest.fixture(scope="session")
def outdoor_sweeps():
    """(scene, sweeps): a VLP-16 (0.4° azimuth steps, to keep tests fast) at 1.8 m from
    each pose of the shipped 3-D scene, seed 0; cast with Embree when it is installed
    (the same hits as PyBullet, tests/unit/sim/test_embree.py), else PyBullet."""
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


def pytest_collection_modifyitems(config, items):
    """Every test of ``tests/integration/`` (a whole command, a workflow) is ``slow``:
    ``make test-quick`` runs the unit tests of ``tests/unit/`` that are not (nor ``twin``:
    a compiled kernel against its Python reference, pyproject.toml)."""
    for item in items:
        if "integration" in Path(str(item.fspath)).relative_to(ROOT).parts[:2]:
            item.add_marker(pytest.mark.slow)
