"""Multi-beam sensors (gradedge.sim.sensors, gradedge.sim.multibeam): preset tables, ring geometry against
closed forms, a level ring against gradedge.sim.Ladar byte for byte, point clouds and bags."""

from __future__ import annotations

import math

import numpy as np
import pytest

import gradedge.scenes as scenes
import gradedge.sim as sim
from gradedge.sim.multibeam import POINT_FIELDS, MultiBeamLadar, read_pointcloud_bag, write_pointcloud_bag
from gradedge.sim.sensors import SENSOR_PRESETS, SensorConfig, SensorError, sensor_preset

H = 1.5  # sensor height above a flat ground at z = 0 (m)


def _scene(objects, poses=((0.0, 0.0, 0.0),), **settings):
    data = {"scene": {"name": "test", "poses_deg": [list(q) for q in poses], **settings}, "objects": objects}
    return scenes.from_dict(data)


FLAT = _scene([{"name": "ground", "kind": "terrain", "pose": {"x": 0.0, "y": 0.0},
                "params": {"length": 200.0, "width": 200.0, "amplitude": 0.0, "resolution": 5.0}}])
#: a wall 10 m ahead (x = 10 .. 10.3), 20 m wide, 3 m tall, on flat ground
WALL = _scene([{"name": "ground", "kind": "terrain", "pose": {"x": 0.0, "y": 0.0},
                "params": {"length": 80.0, "width": 80.0, "amplitude": 0.0, "resolution": 2.0}},
               {"name": "w", "kind": "block", "pose": {"x": 10.15, "y": 0.0},
                "params": {"length": 0.3, "width": 20.0, "height": 3.0}}], scan_height=H)


@pytest.fixture(scope="module")
def flat_world():
    with sim.World(FLAT) as w:
        yield w


@pytest.fixture(scope="module")
def wall_world():
    with sim.World(WALL) as w:
        yield w


def test_one_sweep_geometry_measured_again_is_each_realisation_cast_afresh(wall_world):
    ladar = sim.MultiBeamLadar("vlp16")
    pose = (0.0, 0.0, 0.3)
    geo = ladar.geometry(wall_world, pose)
    kept = [r.combined_range.copy() for r in geo.rings]
    for seed in (5, 6):
        fresh = ladar.sweep(wall_world, pose, np.random.default_rng(seed))
        again = ladar.measure(geo, np.random.default_rng(seed))
        assert len(again.rings) == len(fresh.rings) == 16
        for a, b in zip(again.rings, fresh.rings):
            for f in ("ranges", "variances", "intensities", "true_range", "object_id", "hit_normal", "incidence"):
                assert getattr(a, f).tobytes() == getattr(b, f).tobytes(), f
            assert a.meta == b.meta and a.angle_increment == b.angle_increment
        for f in ("origin", "rotation"):
            assert getattr(again, f).tobytes() == getattr(fresh, f).tobytes()
        assert all(x.tobytes() == y.tobytes() for x, y in zip(again.directions, fresh.directions))
    assert all(r.combined_range.tobytes() == k.tobytes() for r, k in zip(geo.rings, kept))
    with pytest.raises(ValueError, match="another config"):
        sim.MultiBeamLadar("hdl32e").measure(geo, np.random.default_rng(0))
    # a ring's geometry is a whole one: its ring's ladar measures it as the sweep's ring 0 has it
    ring0 = sim.Ladar(ladar.config.ring(0)).measure(geo.rings[0], np.random.default_rng(5))
    assert ring0.ranges.tobytes() == ladar.measure(geo, np.random.default_rng(5)).rings[0].ranges.tobytes()


def test_preset_elevation_tables():
    vlp = sensor_preset("vlp16")
    assert np.allclose(np.degrees(vlp.elevations), np.arange(-15, 16, 2), atol=1e-12)
    hdl = sensor_preset("hdl32e")
    assert hdl.n_rings == 32 and math.isclose(math.degrees(hdl.elevations[0]), -30.67)
    assert math.isclose(math.degrees(hdl.elevations[-1]), 10.67)
    assert np.allclose(np.diff(np.degrees(hdl.elevations)), 41.34 / 31)
    for name, n in (("os1_64", 64), ("os1_128", 128)):
        c = sensor_preset(name)
        e = np.degrees(c.elevations)
        assert c.n_rings == n and math.isclose(e[-1] - e[0], 45.0) and np.allclose(np.diff(e), 45.0 / (n - 1))
        assert c.ring_samples == (2048,) * n
    assert math.isclose(sensor_preset("os1_128").samples_per_second, 2_621_440.0)
    sick = sensor_preset("sick")
    assert sick.ring_samples == (541,) and math.isclose(sick.angle_min, -math.radians(135.0))
    assert sensor_preset("paper").ring(0) == sim.LadarConfig()
    nod = sensor_preset("nodding")
    assert set(nod.elevations) == {0.0} and np.allclose(np.degrees(nod.tilts), np.arange(-10, 11, 2))
    for name in SENSOR_PRESETS:  # every preset round-trips through its dict
        c = sensor_preset(name)
        assert SensorConfig.from_dict(c.to_dict()) == c


def test_bad_sensor_configs_name_the_key():
    with pytest.raises(SensorError, match="azimuth_increments must have one angle per ring"):
        SensorConfig(elevations=(0.0, 0.1), azimuth_increments=(0.01,))
    with pytest.raises(SensorError, match=r"elevations\[1\] must be in"):
        SensorConfig(elevations=(0.0, 2.0), azimuth_increments=(0.01, 0.01))
    with pytest.raises(SensorError, match="unknown sensor preset 'vlp17'.*vlp16"):
        sensor_preset("vlp17")
    with pytest.raises(SensorError, match="unknown sensor parameter 'rings'"):
        SensorConfig.from_dict({"preset": "vlp16", "rings": 3})
    with pytest.raises(SensorError, match="give sensor mount_pitch or mount_pitch_deg"):
        SensorConfig.from_dict({"mount_pitch": 0.1, "mount_pitch_deg": 2})
    with pytest.raises(SensorError, match="angle_increment"):
        SensorConfig(azimuth_increments=(0.0,))
    with pytest.raises(SensorError, match="rate_hz"):
        sensor_preset("vlp16", rate_hz=0)
    c = SensorConfig.from_dict({"preset": "vlp16", "mount_pitch_deg": 2.0, "sensor_height": 1.8})
    assert math.isclose(c.mount_pitch, math.radians(2.0)) and c.sensor_height == 1.8 and c.n_rings == 16


def _ideal(preset, **kw):
    return sensor_preset(preset, noise="ideal", beam_divergence=0.0, sub_rays=1, sensor_height=H, **kw)


def test_rings_hit_flat_ground_at_h_over_sin_minus_a(flat_world):
    """A ring at elevation a < 0 meets a flat ground h below the sensor at h / sin(-a),
    at every azimuth; rings at a >= 0 see nothing."""
    for preset in ("vlp16", "hdl32e"):
        sweep = MultiBeamLadar(_ideal(preset, range_max=100.0)).sweep(flat_world, (1.0, -2.0, 0.3))
        for k, scan in enumerate(sweep.rings):
            a = sweep.sensor.elevations[k]
            assert scan.elevation == a and scan.meta["ring"] == k
            if a >= 0 or H / math.sin(-a) > 100.0:
                assert np.all(scan.ranges == math.inf)
                continue
            assert np.max(np.abs(scan.ranges - H / math.sin(-a))) < 1e-6
            pts = sweep.points(k)
            assert np.max(np.abs(pts[:, 2])) < 1e-6  # on the ground
            assert np.max(np.abs(np.hypot(pts[:, 0] - 1.0, pts[:, 1] + 2.0) - H / math.tan(-a))) < 1e-6


def test_nodding_and_pitched_mounts_against_closed_forms(flat_world):
    """A scan line pitched down by t meets the ground straight ahead at h / sin t; a
    sensor pitched down by p puts its horizontal ring's forward beam there too."""
    nod = MultiBeamLadar(_ideal("nodding", range_max=100.0)).sweep(flat_world, (0.0, 0.0, 1.0))
    for k, scan in enumerate(nod.rings):
        t = nod.sensor.tilts[k]
        i = int(np.argmin(np.abs(scan.bearings)))  # azimuth 0: straight ahead
        assert scan.bearings[i] == pytest.approx(0.0, abs=1e-12)
        if t > 0:
            assert scan.ranges[i] == pytest.approx(H / math.sin(t), abs=1e-6)
        else:
            assert scan.ranges[i] == math.inf
    p = math.radians(5.0)
    cfg = SensorConfig(noise="ideal", beam_divergence=0.0, sensor_height=H, mount_pitch=p, range_max=100.0,
                       azimuth_increments=(math.radians(1.0),))
    sw = MultiBeamLadar(cfg).sweep(flat_world, (0.0, 0.0, 0.0))
    r = sw.rings[0].ranges
    assert r[180] == pytest.approx(H / math.sin(p), abs=1e-6)  # azimuth 0 (angle_min -pi)
    assert r[0] == math.inf  # the backward beam points up
    # azimuth phi of a ring pitched by p: the beam drops by sin p cos phi
    phi = sw.rings[0].bearings
    down = np.sin(p) * np.cos(phi)
    ok = down > 1.0 * H / 100.0
    assert np.max(np.abs(r[ok] - H / down[ok])) < 1e-6


def test_a_level_ring_is_the_scan_of_sim_ladar_byte_for_byte(wall_world):
    """Same elevation, step, noise and generator: the ring is Ladar.scan's scan."""
    def fields(s):
        return [getattr(s, f).tobytes() for f in
                ("ranges", "variances", "intensities", "true_range", "object_id", "hit_normal", "incidence")]

    for e_deg, kw in ((0.0, {}), (-4.0, {"noise": "gaussian"}), (3.0, {"beam_divergence": 0.006, "sub_rays": 7})):
        cfg = sim.LadarConfig(elevation=math.radians(e_deg), angle_increment=math.radians(0.5), **kw)
        lad = sim.Ladar(cfg)
        lad._all_normals = True  # Ladar may reuse the axis normal; the ring parses every one
        mb = MultiBeamLadar(SensorConfig(elevations=(cfg.elevation,), azimuth_increments=(cfg.angle_increment,),
                                         **kw))
        for pose in ((0.0, 0.0, 0.0), (2.0, 3.0, 2.5)):
            a = lad.scan(wall_world, pose, np.random.default_rng(5))
            b = mb.sweep(wall_world, pose, np.random.default_rng(5)).rings[0]
            assert fields(a) == fields(b), (e_deg, kw, pose)
            assert np.isfinite(a.ranges).sum() > 100


def test_multibeam_hits_the_wall_where_geometry_says(wall_world):
    """Rings whose beam clears the 3 m wall top at 10 m miss; rings below it hit at
    10 / cos a, or the ground first."""
    sw = MultiBeamLadar(_ideal("hdl32e")).sweep(wall_world, (0.0, 0.0, 0.0))
    for k, scan in enumerate(sw.rings):
        a = sw.sensor.elevations[k]
        i = int(np.argmin(np.abs(scan.bearings)))
        z_at_wall = H + 10.0 * math.tan(a)
        if 0.0 < z_at_wall < 3.0:
            assert scan.ranges[i] == pytest.approx(10.0 / math.cos(a), abs=1e-6)
        elif z_at_wall > 3.0:
            assert scan.ranges[i] == math.inf
        else:
            assert scan.ranges[i] == pytest.approx(H / math.sin(-a), abs=1e-6)


def test_point_cloud_fields_frames_and_bag_round_trip(wall_world, tmp_path):
    cfg = sensor_preset("vlp16", mount_yaw=0.3, mount_pitch=0.05, mount_x=0.5, sensor_height=H,
                        azimuth_increments=(math.radians(1.0),) * 16)
    sw = MultiBeamLadar(cfg).sweep(wall_world, (1.0, 2.0, 0.4), np.random.default_rng(0))
    cloud = sw.point_cloud()
    assert cloud.dtype == POINT_FIELDS and POINT_FIELDS.names == ("x", "y", "z", "intensity", "ring", "time")
    n_valid = sum(int(s.valid.sum()) for s in sw.rings)
    assert cloud.shape == (n_valid,) and n_valid > 1000
    world = sw.point_cloud(frame="world")
    pts = np.concatenate([sw.points(k)[s.valid] for k, s in enumerate(sw.rings)])
    assert np.allclose(np.column_stack([world["x"], world["y"], world["z"]]), pts, atol=1e-4)
    # sensor frame: R^T (p - origin); ranges are the norms
    local = (pts - sw.origin) @ sw.rotation
    assert np.allclose(np.column_stack([cloud["x"], cloud["y"], cloud["z"]]), local, atol=1e-4)
    ranges = np.concatenate([s.ranges[s.valid] for s in sw.rings])
    assert np.allclose(np.linalg.norm(local, axis=1), ranges, rtol=1e-6)
    assert list(np.unique(cloud["ring"])) == sorted({k for k, s in enumerate(sw.rings) if s.valid.any()})
    assert cloud["time"].min() >= 0.0 and cloud["time"].max() < 1.0 / cfg.rate_hz
    full = sw.point_cloud(keep_invalid=True)
    assert full.shape == (sw.n_samples,) and np.isnan(full["x"]).sum() == sw.n_samples - n_valid
    for version, name in ((2, "bag2"), (1, "run.bag")):
        path = tmp_path / name
        assert write_pointcloud_bag(path, [sw, sw], version=version) == 2
        back = read_pointcloud_bag(path)
        assert len(back) == 2 and all(b.tobytes() == cloud.tobytes() for b in back)
        with pytest.raises(sim.multibeam.GradedgeError, match="exists already"):
            write_pointcloud_bag(path, [sw], version=version)
    with pytest.raises(sim.multibeam.GradedgeError, match="has no topic '/x'"):
        read_pointcloud_bag(tmp_path / "bag2", topic="/x")


def test_scan_points_of_a_level_ring_are_the_plan_of_its_3d_points(wall_world):
    cfg = sensor_preset("hdl32e", mount_yaw=0.7, mount_x=0.4, mount_y=-0.2, sensor_height=H)
    sw = MultiBeamLadar(cfg).sweep(wall_world, (1.0, -1.0, 0.3), np.random.default_rng(0))
    for k, scan in enumerate(sw.rings):
        ok = scan.valid
        assert np.allclose(scan.points()[ok], sw.points(k)[ok, :2], atol=1e-9)
    assert sw.origin[:2] == pytest.approx([1.0 + 0.4 * math.cos(0.3) + 0.2 * math.sin(0.3),
                                           -1.0 + 0.4 * math.sin(0.3) - 0.2 * math.cos(0.3)])


def test_same_seed_same_sweep_bytes(wall_world):
    m = MultiBeamLadar(sensor_preset("vlp16", sensor_height=H))
    a = m.sweep(wall_world, (0.0, 1.0, 0.2), np.random.default_rng(3))
    b = m.sweep(wall_world, (0.0, 1.0, 0.2), np.random.default_rng(3))
    assert a.point_cloud().tobytes() == b.point_cloud().tobytes()
    with pytest.raises(sim.PoseError, match="inside object 'w'"):
        m.sweep(wall_world, (10.1, 0.0, 0.0))
