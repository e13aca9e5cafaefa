"""The simulated ladar: noise, mixed pixels, its config, and the per-scan truth."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

import gradedge.scenes as scenes
import gradedge.sim as sim
from tests.unit.sim.test_sim import _scene, paper, room_world  # noqa: F401 (paper, room_world: fixtures)


def _far_wall(distance, rho=0.5):
    return _scene([{"name": "w", "kind": "brick_wall", "pose": {"x": -10.0, "y": distance + 0.15},
                    "reflectance": rho, "params": {"length": 20.0}}])


def test_empirical_variance_matches_reported():
    scene = _far_wall(15.0)
    ladar = sim.Ladar(noise="amcw", beam_divergence=0.0, fov=math.radians(40), angle_min=math.radians(70))
    rng = np.random.default_rng(42)
    with sim.World(scene) as w:
        scans = [ladar.scan(w, (0.0, 0.0, 0.0), rng) for _ in range(150)]
    err = np.array([s.ranges - s.true_range for s in scans])
    var = np.array([s.variances for s in scans])
    assert np.all(np.isfinite(err))
    assert np.all(var == var[0])  # the variance depends on geometry only
    ratio = np.mean(err**2, axis=0) / var[0]
    assert abs(np.mean(err**2 / var) - 1.0) < 0.05  # pooled, ~2 % standard error
    assert np.all(np.abs(ratio - 1.0) < 0.5)  # per sample, 150 draws
    # it is the documented formula: σ² = σ0² + (k/A)², A = ρ cos ψ / r²
    s = scans[0]
    A = 0.5 * np.cos(s.incidence) / s.true_range**2
    assert np.allclose(s.intensities, A, rtol=1e-12)
    assert np.allclose(s.variances, 0.003**2 + (1.7e-5 / A) ** 2, rtol=1e-12)
    sigma = np.sqrt(s.variances)
    assert 0.003 < sigma.min() < 0.01  # a few mm at 15 m, normal incidence


def test_sigma_a_few_mm_near_and_a_few_cm_at_30_m():
    noise = sim.AmcwNoise()
    r = np.array([5.0, 30.0])
    sig = np.sqrt(noise.variance(r, 0.5 / r**2))
    assert 0.002 < sig[0] < 0.005 and 0.02 < sig[1] < 0.05


def test_dropouts_and_rep117():
    ladar = sim.Ladar(noise="amcw", beam_divergence=0.0, range_max=100.0, fov=math.radians(20), angle_min=math.radians(80))
    with sim.World(_far_wall(75.0)) as w:
        s = ladar.scan(w, (0.0, 0.0, 0.0), np.random.default_rng(0))
    on = np.isfinite(s.true_range)
    assert on.sum() > 20 and np.all(np.isposinf(s.ranges))  # A < min_amplitude: dropouts
    assert np.all(np.isnan(s.variances))
    close = sim.Ladar(noise="ideal", range_min=0.5, fov=math.radians(10), angle_min=math.radians(85))
    with sim.World(_far_wall(0.3)) as w:
        s = close.scan(w, (0.0, 0.0, 0.0))
    assert np.all(np.isneginf(s.ranges)) and not np.any(s.valid)


def test_same_seed_same_scan_bytes(paper):
    scene, world = paper
    ladar = sim.Ladar()
    a = ladar.scan(world, scene.poses[1], np.random.default_rng(7))
    b = ladar.scan(world, scene.poses[1], np.random.default_rng(7))
    c = ladar.scan(world, scene.poses[1], np.random.default_rng(8))
    for f in ("ranges", "variances", "intensities", "true_range", "object_id", "hit_normal", "incidence"):
        assert getattr(a, f).tobytes() == getattr(b, f).tobytes(), f
    assert a.ranges.tobytes() != c.ranges.tobytes()
    with pytest.raises(ValueError, match="rng"):
        ladar.scan(world, scene.poses[1])


_SCAN_FIELDS = ("ranges", "variances", "intensities", "true_range", "object_id", "hit_normal", "incidence")


def test_one_geometry_measured_again_is_each_realisation_cast_afresh(paper):
    # what SceneSource relies on: the cast is geometry, only measure() draws; a geometry
    # measured twice is two fresh scans' bytes, and measuring it leaves it unchanged
    scene, world = paper
    ladar = sim.Ladar()
    geo = ladar.geometry(world, scene.poses[2])
    before = [getattr(geo, f).copy() for f in ("combined_range", "amplitude", "true_range", "hit_normal")]
    for seed in (3, 4):
        fresh = ladar.scan(world, scene.poses[2], np.random.default_rng(seed))
        again = ladar.measure(geo, np.random.default_rng(seed))
        for f in _SCAN_FIELDS:
            assert getattr(again, f).tobytes() == getattr(fresh, f).tobytes(), f
        assert again.meta == fresh.meta and again.pose == fresh.pose and again.origin == fresh.origin
        assert not np.shares_memory(again.true_range, geo.true_range)  # the scan owns its arrays
    for b, f in zip(before, ("combined_range", "amplitude", "true_range", "hit_normal")):
        assert getattr(geo, f).tobytes() == b.tobytes(), f
    with pytest.raises(ValueError, match="another config"):  # a geometry knows its ladar
        sim.Ladar(noise="ideal").measure(geo)


def test_reused_axis_normals_equal_parsed_normals(paper):
    scene, world = paper
    fast = sim.Ladar(noise="ideal", beam_divergence=0.003, sub_rays=5)
    exact = sim.Ladar(noise="ideal", beam_divergence=0.003, sub_rays=5)
    exact._all_normals = True
    for pose in scene.poses[:2]:
        a, b = fast.scan(world, pose), exact.scan(world, pose)
        assert np.array_equal(np.isfinite(a.ranges), np.isfinite(b.ranges))
        fin = np.isfinite(a.ranges)
        assert np.max(np.abs(a.ranges[fin] - b.ranges[fin])) < 1e-9
        assert np.allclose(a.intensities, b.intensities, rtol=1e-9, atol=0.0)


def test_mixed_pixels_only_at_jump_edges():
    """A footprint straddling a jump gives intermediate ranges; elsewhere the range is the
    beam axis's, up to the footprint averaging a crease (a few cm) or a curved face (mm)."""
    scene = scenes.load("built_up")
    div = 0.006
    ladar = sim.Ladar(noise="ideal", beam_divergence=div, sub_rays=7)
    reach = int(math.ceil(div / 2 / ladar.config.angle_increment)) + 1
    n_mixed = n_between = 0
    with sim.World(scene) as w:
        for pose in scene.poses:
            s = ladar.scan(w, pose)
            truth = sim.scan_truth(s, scene)
            jumps = truth.index[np.isin(truth.kind, ("jump", "sky"))]
            edges = truth.index
            both = np.isfinite(s.ranges) & np.isfinite(s.true_range)
            dev = np.full(len(s), np.inf)
            dev[both] = np.abs(s.ranges[both] - s.true_range[both])
            dev[~np.isfinite(s.ranges) & ~np.isfinite(s.true_range)] = 0.0
            for k in np.flatnonzero(dev > 0.005):  # at an edge of some kind
                assert np.min(np.abs(edges - k)) <= reach, (pose, k)
            mixed = np.flatnonzero(dev > 0.05)  # a true mixed pixel: only at jumps
            for k in mixed:
                assert np.min(np.abs(jumps - k)) <= reach, (pose, k, dev[k])
            n_mixed += len(mixed)
            for k in mixed:  # some lie strictly between the two surfaces
                lo, hi = s.true_range[max(k - reach, 0)], s.true_range[min(k + reach, len(s) - 1)]
                if np.isfinite(lo) and np.isfinite(hi) and min(lo, hi) + 0.05 < s.ranges[k] < max(lo, hi) - 0.05:
                    n_between += 1
    assert n_mixed > 10 and n_between > 3


def test_config_defaults_validation_and_round_trip():
    c = sim.LadarConfig()
    assert c.n_samples == 1440 and math.isclose(c.angle_min, -math.pi)
    assert isinstance(c.noise, sim.AmcwNoise) and c.beam_divergence == 0.003 and c.sub_rays == 5
    ideal = sim.LadarConfig(noise="ideal")
    assert ideal.beam_divergence == 0.0 and ideal.sub_rays == 1
    for bad, name in [({"angle_increment": -0.1}, "angle_increment"), ({"fov": 7.0}, "fov"),
                      ({"range_max": 0.1}, "range_max"), ({"noise": "laser"}, "noise"),
                      ({"sub_rays": 4}, "sub_rays"), ({"elevation": 2.0}, "elevation"),
                      ({"noise": {"model": "amcw", "sigma0": -1.0}}, "sigma0"), ({"angle_min": 7.0}, "angle_min")]:
        with pytest.raises(ValueError, match=name):
            sim.LadarConfig(**bad)
    d = sim.LadarConfig(angle_increment=math.radians(0.5), noise={"model": "amcw", "k": 2e-5}).to_dict()
    assert sim.LadarConfig.from_dict(d) == sim.LadarConfig(**{**d, "noise": sim.AmcwNoise(k=2e-5)})
    for cfg in (sim.LadarConfig(), sim.LadarConfig(noise="ideal", elevation=0.1), sim.LadarConfig(noise="gaussian")):
        assert sim.LadarConfig.from_dict(cfg.to_dict()) == cfg  # saved resolved, read back identical
    assert sim.LadarConfig.from_dict({"angle_increment_deg": 0.5}).n_samples == 720
    with pytest.raises(ValueError, match="unknown ladar parameter 'gamma'"):
        sim.LadarConfig.from_dict({"gamma": 0.1})
    assert sim.Ladar(angle_increment=math.radians(1.0)).config.n_samples == 360
    partial = sim.LadarConfig(fov=math.radians(90), angle_increment=math.radians(1.0))
    assert partial.n_samples == 91 and math.isclose(partial.angle_min, -math.pi / 4)


def test_elevation_tilts_the_scan_plane():
    scene = scenes.load("wall")  # 2.5 m high, front at 7.85 m
    with sim.World(scene) as w:
        s = sim.Ladar(noise="ideal", elevation=math.radians(5.0)).scan(w, (0.0, 0.0, math.pi / 2))
        up = sim.Ladar(noise="ideal", elevation=math.radians(30.0)).scan(w, (0.0, 0.0, math.pi / 2))
    i0 = int(np.argmin(np.abs(s.bearings)))
    assert abs(s.ranges[i0] - 7.85 / math.cos(math.radians(5.0))) < 1e-9
    assert abs(s.points()[i0, 1] - 7.85) < 1e-9 and s.elevation == math.radians(5.0)
    assert np.all(np.isposinf(up.ranges))  # passes over the wall


def test_scan_truth_on_a_wall():
    scene = scenes.load("wall")
    with sim.World(scene) as w:
        s = sim.Ladar(noise="ideal").scan(w, scene.poses[0])
    t = sim.scan_truth(s, scene)
    sky = t.select(t.kind == "sky")
    assert len(sky) == 2 and not sky.view_dependent.any()
    assert set(scene.truth.kind[sky.truth_index]) == {"end"} and set(sky.truth_kind) == {"end"}
    assert np.all(np.linalg.norm(sky.point - scene.truth.points[sky.truth_index], axis=1) < 0.1)
    assert not np.any((t.kind == "crease") & (t.truth_index < 0))  # a smooth face has no other crease


def test_scan_truth_view_dependence(paper):
    scene, world = paper
    ladar = sim.Ladar(noise="ideal")
    seen = {o: 0 for o in ("B", "C", "D")}
    for pose in scene.poses:
        t = sim.scan_truth(ladar.scan(world, pose), scene)
        trees = t.label == "tree"
        assert trees.any() and t.view_dependent[trees & (t.kind != "crease")].all()  # silhouettes
        assert t.view_dependent[t.side == "far"].all()  # shadow starts
        vi = t.select(~t.view_dependent & (t.kind != "crease"))
        for name in seen:
            k = scene.index(name)
            seen[name] += int(np.any(vi.object_id == k))
        assert np.all(vi.range > 10.0)  # the paper's features lie beyond 10 m
    assert all(v == 5 for v in seen.values()), seen  # every object's edges are seen from all five poses


@pytest.mark.parametrize("kwargs,match", [
    (dict(sub_rays=100001), "sub_rays must be at most 101"),
    (dict(angle_increment=1e-6), "rays per sweep"),
    (dict(range_max=1e300), "range_max must be at most 10000 m"),
    (dict(sensor_height=1e9), r"sensor_height must be a finite number \(m\) within ±10000"),
    (dict(sensor_height=-1e5), r"within ±10000 \(the scenes' extent\)"),
])
def test_absurd_ladar_settings_fail_at_once_naming_the_key(kwargs, match):
    with pytest.raises(ValueError, match=match):
        sim.LadarConfig(**kwargs)


def test_absurd_chance_draws_fail_naming_the_key():
    from gradedge.experiments.config import ConfigError, ExperimentConfig

    with pytest.raises(ConfigError, match=r"\[experiment\]: chance_draws: expected at most 100000"):
        ExperimentConfig(chance_draws=10**8)


@pytest.mark.parametrize("noise, match", [
    ({"model": "amcw", "sigma0": 1e300}, "sigma0 must be 0 or in [1e-06, 10], got 1e+300"),  # overflowed in the draw
    ({"model": "amcw", "sigma0": 1e-200}, "sigma0 must be 0 or in [1e-06, 10]"),  # sigma0² is 0
    ({"model": "amcw", "k": 1e3}, "k must be 0 or in"),
    ({"model": "amcw", "min_amplitude": 2.0}, "min_amplitude must be 0 or in"),
    ({"model": "gaussian", "sigma": 1e-200}, "sigma must be 0 or in [1e-06, 10]"),
    ({"model": "ideal", "variance_floor": 1e300}, "variance_floor must be 0 or in"),
])
def test_noise_parameters_beyond_what_a_range_sigma_can_be_are_refused(noise, match):
    with pytest.raises(ValueError, match=re.escape(match)):
        sim.LadarConfig(noise=noise)


def test_noise_parameters_at_their_bounds_still_simulate(room_world):
    for sigma0 in (1e-6, 10.0):
        scan = sim.Ladar(sim.LadarConfig(noise={"model": "amcw", "sigma0": sigma0})).scan(
            room_world, (0.0, 0.0, 0.0), np.random.default_rng(0))
        v = scan.variances[np.isfinite(scan.ranges)]
        assert v.size and np.all(np.isfinite(v)) and np.all(v >= sigma0 ** 2)


def test_a_bad_rng_or_pose_is_named():
    # a seed as rng failed in the noise draw ('int' object has no attribute ...), a string pose
    # in float()
    scene = scenes.load("small")
    lad = sim.Ladar()
    with sim.World(scene) as world:
        with pytest.raises(TypeError, match=r"rng must be a numpy.random.Generator .* got int"):
            lad.scan(world, scene.poses[0], 5)
        with pytest.raises(TypeError, match=r"rng must be a numpy.random.Generator"):
            lad.measure(lad.geometry(world, scene.poses[0]), 5)
        for pose in ("abc", None, (1.0, "x", 0.0)):
            with pytest.raises(ValueError, match=r"pose must be 3 finite numbers \(x, y, heading\)"):
                lad.scan(world, pose, np.random.default_rng(0))
