"""Scans of a simulated scene: one sweep of the 2-D ladar per vehicle pose."""

from __future__ import annotations

import numpy as np

__all__ = ["simulate_scans"]


def simulate_scans(scene, ladar_config, seed: int, progress=None, visibility: bool = False, on_scan=None):
    """One sweep per pose of ``scene``; pose ``i`` draws from ``default_rng([seed, i])``.

    With ``visibility`` also returns which of ``scene.truth``'s points each pose sees
    (``(t, P)`` bool, :func:`gradedge.sim.scene_truth_visibility`, in the same world), as
    ``(scans, visible)``.  ``on_scan(i, scan)`` (optional) is called as each scan is made.
    """
    import gradedge.sim as sim

    ladar = sim.Ladar(ladar_config)
    scans = []
    with sim.World(scene) as world:
        for i, pose in enumerate(scene.poses):
            scans.append(ladar.scan(world, pose, np.random.default_rng([seed, i])))
            if on_scan is not None:
                on_scan(i, scans[-1])
            if progress is not None:
                progress(1)
        visible = sim.scene_truth_visibility(scene, world, ladar=ladar) if visibility else None
    return (scans, visible) if visibility else scans
