"""Poses from bags: nav_msgs/Odometry and /tf interpolated to each scan's stamp (issue 13).

The bags are written here (tests/bags.py) from a known trajectory, linear in time,
whose yaw crosses ±π: the interpolated poses must be the construction.
"""

import json
import math

import numpy as np
import pytest

import gradedge.io as gio
from gradedge.experiments import cli
from gradedge.experiments.config import ExperimentConfig
from gradedge.experiments.pipeline.log_run import run_log_repeatability
from gradedge.io.poses import PoseTrack, compose, yaw_of_quaternion
from tests import bags
from tests.bags import MAP_OFFSET, MOUNT, BagPlan, laser_pose, truth, write_bag

pytest.importorskip("rosbags")


def _bag(tmp_path, version, name="b", **plan):
    path = tmp_path / (f"{name}.bag" if version == 1 else name)
    write_bag(path, version, BagPlan(**plan))
    return path


def _close(a, b, tol=1e-9):
    return all(abs(math.remainder(x - y, math.tau) if i == 2 else x - y) <= tol for i, (x, y) in enumerate(zip(a, b)))


# -- PoseTrack ----------------------------------------------------------------------

def test_pose_track_interpolates_linearly_and_along_the_short_arc():
    track = PoseTrack(np.array([0.0, 1.0, 3.0]), np.array([[0.0, 0.0, 3.0], [1.0, 2.0, -3.0], [3.0, 2.0, -3.0]]))
    x, y, yaw = track.at(0.5)
    assert (x, y) == (0.5, 1.0)
    # 3.0 -> -3.0 is 0.283 rad through ±π, not 6 rad the other way
    assert math.remainder(yaw - (3.0 + 0.5 * (math.tau - 6.0)), math.tau) == pytest.approx(0.0, abs=1e-12)
    assert abs(yaw) > 3.0
    assert track.at(2.0) == pytest.approx((2.0, 2.0, -3.0))
    assert track.at(3.0) == (3.0, 2.0, -3.0) and track.at(0.0) == (0.0, 0.0, 3.0)
    assert track.at(-1e-9) is None and track.at(3.0 + 1e-9) is None and track.at(math.nan) is None


def test_pose_track_from_samples_sorts_and_drops_duplicate_stamps():
    track, dropped = PoseTrack.from_samples([2.0, 0.0, 1.0, 1.0], [[2, 0, 0], [0, 0, 0], [1, 0, 0], [9, 9, 9]])
    assert dropped == 1 and track.stamps.tolist() == [0.0, 1.0, 2.0] and track.poses[1].tolist() == [1, 0, 0]
    for bad in ([0.0, 0.0], [1.0, 0.0]):
        with pytest.raises(ValueError, match="strictly increasing"):
            PoseTrack(np.array(bad), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="finite"):
        PoseTrack(np.array([0.0]), np.array([[0.0, math.nan, 0.0]]))


def test_yaw_of_quaternion_and_compose():
    for yaw in (-3.1, -1.0, 0.0, 0.5, 3.1):
        assert yaw_of_quaternion(0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)) == pytest.approx(yaw)
    a = (1.0, 2.0, math.pi / 2)
    assert compose(a, (1.0, 0.0, 0.0)) == pytest.approx((1.0, 3.0, math.pi / 2))


# -- the readers against the construction ---------------------------------------------

@pytest.mark.parametrize("version", [1, 2])
@pytest.mark.parametrize("poses", ["odom", "tf"])
def test_bag_poses_are_the_construction(tmp_path, version, poses):
    path = _bag(tmp_path, version, poses=poses)
    assert gio.pose_topics(path) == ({"/odom": gio.ODOMETRY} if poses == "odom" else {"/tf": gio.TFMESSAGE})
    log = gio.read_scans(path)
    source = "odometry" if poses == "odom" else "tf"
    assert len(log) == 24 and log.stats.poses == {source: 24} and log.stats.dropped == 0
    assert log.stats.pose_topic == ("/odom" if poses == "odom" else "/tf")
    for scan in log:
        t = scan.meta["stamp"]
        assert _close(scan.pose, truth(t)), (t, scan.pose, truth(t))
        lx, ly, lyaw = laser_pose(t)
        assert scan.origin == pytest.approx((lx, ly, MOUNT[3]), abs=1e-9)
        # the mounting yaw goes into angle_min (float32 in the message)
        assert scan.angle_min == pytest.approx(-math.pi / 2 + MOUNT[2], abs=1e-6)
        assert scan.meta["pose_source"] == source and scan.meta["pose_frames"] == ["odom", "base_link", "laser"]
        # the points are where the construction put them
        valid = np.isfinite(scan.ranges)
        world = lyaw - math.pi / 2 + bags.GAMMA * np.arange(bags.N_BEAMS)
        expect = np.column_stack([lx + scan.ranges * np.cos(world), ly + scan.ranges * np.sin(world)])
        assert np.allclose(scan.points()[valid], expect[valid], atol=1e-5)


def test_map_odom_base_link_laser_chain(tmp_path):
    log = gio.read_scans(_bag(tmp_path, 2, poses="tf", map_frame=True))
    for scan in log:
        assert _close(scan.pose, compose(MAP_OFFSET, truth(scan.meta["stamp"])))
        assert scan.meta["pose_frames"] == ["map", "odom", "base_link", "laser"]


def test_without_tf_static_the_laser_sits_at_the_robot_frame(tmp_path):
    log = gio.read_scans(_bag(tmp_path, 1, poses="odom", static=False))
    scan = log[5]
    assert _close(scan.pose, truth(scan.meta["stamp"]))
    assert scan.origin == pytest.approx((*scan.pose[:2], 0.0)) and scan.angle_min == pytest.approx(-math.pi / 2)
    assert "not linked to 'base_link'" in scan.meta["pose_note"]


def test_mcap_and_db3_paths(tmp_path):
    path = tmp_path / "m"
    write_bag(path, 2, BagPlan(scan_times=[0.05, 0.15], pose_times=[0.0, 0.2]), storage="mcap")
    mcap = next(path.glob("*.mcap"))
    for p in (path, mcap):
        assert gio.is_rosbag(p)
        log = gio.read_scans(p)
        assert len(log) == 2 and _close(log[1].pose, truth(0.15))
    db3 = next(_bag(tmp_path, 2, scan_times=[0.05], pose_times=[0.0, 0.2]).glob("*.db3"))
    assert _close(gio.read_scans(db3)[0].pose, truth(0.05))


def test_scans_outside_the_pose_range_are_dropped_and_counted(tmp_path):
    # poses from 0.3 s to 1.7 s; scans every 0.1 s from 0.05 s
    path = _bag(tmp_path, 1, pose_times=[0.3 + 0.07 * k for k in range(21)])
    log = gio.read_scans(path)
    stamps = [s.meta["stamp"] for s in log]
    assert log.stats.dropped == 3 + 7 and len(log) == 24 - 10  # 0.05-0.25 s and 1.75-2.35 s
    assert min(stamps) > 0.3 and max(stamps) < 0.3 + 0.07 * 20
    assert [s.meta["index"] for s in log] == list(range(3, 17))  # the message numbers stay those of the bag
    assert log.stats.to_dict()["dropped"] == 10
    late = _bag(tmp_path, 2, name="late", pose_times=[5.0, 6.0])
    with pytest.raises(gio.LogError, match=r"all 24 scans on /scan are stamped outside .* /odom \(base_link: 5\.0"):
        gio.read_scans(late)


def test_pose_messages_out_of_order_are_sorted(tmp_path):
    from tests.bags import BagWriter, laserscan, odometry

    path = tmp_path / "shuffled.bag"
    order = [0.4, 0.0, 0.2, 0.1, 0.3]
    with BagWriter(path, 1) as w:
        for k, t in enumerate(order):  # bag time in writing order, header stamps shuffled
            w.add("/odom", gio.ODOMETRY, 0.01 * k, odometry(w.store, t, truth(t)))
        for k, t in enumerate([0.05, 0.25, 0.35]):
            w.add("/scan", gio.LASERSCAN, 1.0 + k, laserscan(w.store, t, np.ones(5), frame="base_link"))
    log = gio.read_scans(path)
    for scan in log:
        assert _close(scan.pose, truth(scan.meta["stamp"]))
        assert scan.meta["pose_frames"] == ["odom", "base_link"]


@pytest.mark.parametrize("kind", ["odom", "tf"])
def test_poses_at_a_repeated_stamp_keep_the_first_and_are_counted(tmp_path, kind):
    from tests.bags import BagWriter, _transform, laserscan, odometry, tf_message

    path = tmp_path / f"repeated_{kind}.bag"
    stamps = [0.0, 0.1, 0.1, 0.2, 0.3, 0.3, 0.3, 0.4]
    with BagWriter(path, 1) as w:
        for k, t in enumerate(stamps):
            x, y, yaw = truth(t)
            if k in (2, 5, 6):  # the repeats carry a pose far off: they must not be used
                x += 100.0
            if kind == "odom":
                w.add("/odom", gio.ODOMETRY, 0.01 * k, odometry(w.store, t, (x, y, yaw)))
            else:
                w.add("/tf", "tf2_msgs/msg/TFMessage", 0.01 * k,
                      tf_message(w.store, [_transform(w.store, t, "odom", "base_link", x, y, yaw)]))
        for k, t in enumerate([0.05, 0.15, 0.32]):
            w.add("/scan", gio.LASERSCAN, 1.0 + k, laserscan(w.store, t, np.ones(5), frame="base_link"))
    log = gio.read_scans(path)
    topic = "/odom" if kind == "odom" else "/tf"
    assert log.stats.ignored == {f"{topic} (base_link): pose at a repeated stamp": 3}
    assert log.stats.to_dict()["ignored"] == log.stats.ignored
    assert len(log) == 3
    for scan in log:
        assert _close(scan.pose, truth(scan.meta["stamp"]))


def test_pose_topic_choice(tmp_path):
    path = _bag(tmp_path, 2, poses="both")
    with pytest.raises(gio.LogError, match=r"several pose topics.*/odom \(nav_msgs/msg/Odometry\), /tf \("):
        gio.read_scans(path)
    for topic, source in (("/odom", "odometry"), ("/tf", "tf")):
        log = gio.read_scans(path, pose_topic=topic)
        assert log.stats.poses == {source: 24} and _close(log[7].pose, truth(log[7].meta["stamp"]))
    none = gio.read_scans(path, pose_topic="none")
    assert none.stats.poses == {"none": 24} and none[0].pose is None and "'none'" in none[0].meta["pose_note"]
    with pytest.raises(gio.LogError, match="pose topic '/scan' has type sensor_msgs/msg/LaserScan"):
        gio.read_scans(path, pose_topic="/scan")
    with pytest.raises(gio.LogError, match="pose topic '/gps' not in the bag; pose topics: /odom"):
        gio.read_scans(path, pose_topic="/gps")
    with pytest.raises(ValueError, match="pose_topic= is for ROS bags"):
        gio.open_scans(tmp_path / "x.log", pose_topic="/odom")


def test_bad_pose_messages_are_located_and_skipped_when_lenient(tmp_path):
    from tests.bags import BagWriter, laserscan, odometry

    path = tmp_path / "badodom.bag"
    with BagWriter(path, 1) as w:
        for k in range(6):
            t = 0.1 * k
            pose = (math.nan, 0.0, 0.0) if k == 2 else truth(t)
            w.add("/odom", gio.ODOMETRY, t, odometry(w.store, t, pose, child="base_link" if k != 4 else "other"))
            w.add("/scan", gio.LASERSCAN, t + 0.05, laserscan(w.store, t + 0.05, np.ones(5), frame="base_link"))
    with pytest.raises(gio.LogError) as err:
        gio.read_scans(path)
    assert err.value.line == 3 and err.value.record == "/odom" and err.value.field == "position.x"
    assert f"{path}:3: /odom field 'position.x': must be finite" in str(err.value)
    log = gio.read_scans(path, lenient=True)
    assert log.stats.skipped == 2 and "'child_frame_id'" in log.stats.skipped_lines[1]
    assert len(log) == 5 and log.stats.dropped == 1  # of 6 scans, the last (0.55 s) is after the last good pose (0.5 s)
    for scan in log:
        assert _close(scan.pose, truth(scan.meta["stamp"]))


def test_a_scan_frame_the_transforms_do_not_reach(tmp_path):
    from tests.bags import BagWriter, _transform, laserscan, tf_message

    path = tmp_path / "frames"
    with BagWriter(path, 2) as w:
        s = w.store
        for k in range(3):
            t = 0.1 * k
            w.add("/tf", gio.TFMESSAGE, t, tf_message(s, [_transform(s, t, "odom", "a", 0.0, 0.0, 0.0),
                                                          _transform(s, t, "odom", "b", 1.0, 0.0, 0.0)]))
        w.add("/scan", gio.LASERSCAN, 0.15, laserscan(s, 0.15, np.ones(5), frame="camera"))
    with pytest.raises(gio.LogError, match=r":1: /scan field 'header.frame_id': cannot place the scan with /tf: "
                                           r"frame 'camera' is not moved .*child frames: a, b"):
        gio.read_scans(path)


# -- the experiment and the CLI ------------------------------------------------------

def test_repeatability_from_a_bag_without_poses_says_why(tmp_path):
    path = _bag(tmp_path, 1, poses="none", static=False)
    with pytest.raises(gio.LogError, match="scan 0 has no pose.*no pose topic in the bag"):
        run_log_repeatability(path, ExperimentConfig(chance_draws=2))


@pytest.mark.parametrize("version,poses", [(1, "odom"), (2, "tf")])
def test_cli_repeatability_on_a_bag(tmp_path, capsys, version, poses):
    path = _bag(tmp_path, version, poses=poses, pose_times=[0.3 + 0.07 * k for k in range(31)])
    out = tmp_path / "res"
    code = cli.main(["repeatability", "--log", str(path), "--out", str(out), "--quiet", "--no-figures",
                     "--spacing", "0.5", "--set", "experiment.chance_draws=3"])
    stdout, stderr = capsys.readouterr()
    assert code == 0, stderr
    topic = "/odom" if poses == "odom" else "/tf"
    assert f"poses from {topic}, 3 scans dropped" in stdout
    metrics = json.loads((out / "latest" / "metrics.json").read_text())
    assert metrics["read"]["pose_topic"] == topic and metrics["read"]["dropped"] == 3
    assert metrics["n_windows"] >= 1 and metrics["windows"][0][0] == 3
    config = (out / "latest" / "config.toml").read_text()
    assert "pose_topic" not in config  # auto-detected, not asked
    code = cli.main(["repeatability", "--log", str(path), "--out", str(out), "--quiet", "--no-figures",
                     "--pose-topic", "/nope"])
    assert code == 2 and "pose topic '/nope' not in the bag" in capsys.readouterr().err


def test_cli_compare_and_detect_on_a_bag_choose_the_pose_topic(tmp_path, capsys):
    path = _bag(tmp_path, 2, poses="both")
    out = tmp_path / "res"
    code = cli.main(["compare", "--log", str(path), "--out", str(out), "--quiet", "--detectors", "gradient",
                     "--workers", "1", "--set", "experiment.chance_draws=2"])
    assert code == 2 and "several pose topics" in capsys.readouterr().err
    code = cli.main(["compare", "--log", str(path), "--out", str(out), "--quiet", "--detectors", "gradient",
                     "--workers", "1", "--pose-topic", "/tf", "--set", "experiment.chance_draws=2"])
    assert code == 0 and "| gradient |" in capsys.readouterr().out
    assert 'pose_topic = "/tf"' in (out / "latest" / "config.toml").read_text()
    code = cli.main(["detect", str(path), "--out", str(out), "--quiet", "--pose-topic", "/odom"])
    stdout = capsys.readouterr().out
    assert code == 0 and "24 scans (24 with poses)" in stdout and "poses from /odom" in stdout
    code = cli.main(["repeatability", "--pose-topic", "/odom", "--out", str(out)])
    assert code == 2 and "--pose-topic only apply to real logs" in capsys.readouterr().err


def test_a_bag_that_breaks_off_while_reading(tmp_path):
    """rosbags raising part-way through the messages (a damaged chunk): strict, one
    LogError at the message reached; lenient, the scans before it, ``stats.truncated``."""
    from gradedge.io import rosbag

    path = _bag(tmp_path, 1, poses="none", static=False)
    real = rosbag.open_bag

    def breaking_open(p):
        reader, error = real(p)
        messages = reader.messages

        def broken(connections=()):
            for k, item in enumerate(messages(connections=connections)):
                if k == 5:
                    raise AssertionError("chunk header damaged")
                yield item

        reader.messages = broken
        return reader, error

    rosbag.open_bag = breaking_open
    try:
        with pytest.raises(gio.LogError) as err:
            gio.read_scans(path)
        assert err.value.line == 6 and err.value.record == "/scan"
        assert "breaks off (damaged or truncated): AssertionError: chunk header damaged; 5 messages" in str(err.value)
        log = gio.read_scans(path, lenient=True)
        assert len(log) == 5 and log.stats.truncated and "breaks off" in log.stats.skipped_lines[0]
    finally:
        rosbag.open_bag = real


def test_a_bag_folder_with_a_broken_metadata_yaml_is_one_line_naming_it(tmp_path):
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information:\n  version: 5\n  relative_file_paths: [x.db3\n"
                                       "  : - oops\n")
    with pytest.raises(gio.LogError) as err:
        list(gio.open_scans(bag))
    message = str(err.value)
    assert "\n" not in message and len(message) < 400
    assert str(bag / "metadata.yaml") in message and "YAML" in message
