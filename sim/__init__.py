"""A rotating ladar emulated by PyBullet ray casting over :mod:`scenes` worlds.

>>> import numpy as np, gradedge.scenes as scenes, gradedge.sim as sim
>>> scene = scenes.load("paper_outdoor")
>>> ladar = sim.Ladar(noise="amcw")                     # or sim.Ladar(sim.LadarConfig(...))
>>> with sim.World(scene) as world:                     # doctest: +SKIP
...     scan = ladar.scan(world, scene.poses[0], np.random.default_rng(0))
...     truth = sim.scan_truth(scan, scene)
...     seen = sim.scene_truth_visibility(scene, world)   # (truth points, poses) bool

Layering: ``sim`` imports ``gradedge`` (for :class:`gradedge.Scan`) and
``scenes``; neither imports ``sim``.
"""

from gradedge.sim.ladar import SPEED_OF_LIGHT, Ladar, LadarConfig, PoseError
from gradedge.sim.multibeam import MultiBeamLadar, Sweep, read_pointcloud_bag, write_pointcloud_bag
from gradedge.sim.noise_models import NOISE_PRESETS, AmcwNoise, GaussianNoise, IdealNoise, NoiseModel, TofNoise, make_noise
from gradedge.sim.scan_truth import ScanTruth, scan_sensor_height, scan_truth
from gradedge.sim.sensors import SENSOR_PRESETS, SensorConfig, SensorError, sensor_preset
from gradedge.sim.visibility import scan_visibility, scene_truth_visibility, truth_visibility
from gradedge.sim.world import MAX_BATCH, MAX_MESH_INDICES, MAX_MESH_VERTICES, RayHits, World, cast_raw

__all__ = [
    "AmcwNoise",
    "GaussianNoise",
    "TofNoise",
    "IdealNoise",
    "Ladar",
    "LadarConfig",
    "MAX_BATCH",
    "MAX_MESH_INDICES",
    "MAX_MESH_VERTICES",
    "MultiBeamLadar",
    "NOISE_PRESETS",
    "NoiseModel",
    "PoseError",
    "RayHits",
    "SENSOR_PRESETS",
    "SPEED_OF_LIGHT",
    "SensorConfig",
    "SensorError",
    "Sweep",
    "ScanTruth",
    "World",
    "cast_raw",
    "make_noise",
    "read_pointcloud_bag",
    "scan_sensor_height",
    "scan_truth",
    "scan_visibility",
    "scene_truth_visibility",
    "sensor_preset",
    "truth_visibility",
    "write_pointcloud_bag",
]
