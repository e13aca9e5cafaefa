"""gradedge.io: CARMEN logs and ROS bags in, Scans out; writers round-trip; bad input located."""

import dataclasses
import io
import math
import pickle

import numpy as np
import pytest

import gradedge as ge
import gradedge.io as gio


GAMMA = math.pi / 360.0


def make_scans(count=4, n=12, *, inf_at=(3,), intensities=False, poses=True, origin=True):
    """A few small scans with poses, laser origins, no-returns and optional intensities."""
    rng = np.random.default_rng(7)
    scans = []
    for k in range(count):
        r = np.round(rng.uniform(0.5, 20.0, n), 2)
        r[list(inf_at)] = np.inf
        pose = (0.3 * k, -0.1 * k, 0.05 * k) if poses else None
        orig = None
        if poses and origin:
            c, s = math.cos(pose[2]), math.sin(pose[2])
            orig = (pose[0] - 0.04 * c, pose[1] - 0.04 * s, 0.0)
        scans.append(ge.Scan(
            ranges=r, variances=gio.DEFAULT_VARIANCE.variances(r), angle_min=-math.pi / 2,
            angle_increment=GAMMA, range_min=0.0, range_max=50.0,
            intensities=np.round(rng.uniform(0, 100, n), 1) if intensities else None,
            pose=pose, origin=orig, meta={"timestamp": 100.0 + k, "logger_timestamp": 0.5 * k},
        ))
    return scans


def robotlaser(n=3, ranges=None, *, pose=(1.0, 2.0, 0.5), laser=None, remissions=()):
    """One ROBOTLASER1 line as text."""
    ranges = ranges if ranges is not None else ["1.00"] * n
    laser = laser if laser is not None else pose
    rem = [str(len(remissions)), *map(str, remissions)]
    fields = ["ROBOTLASER1", "0", "-1.570796", "3.141720", "0.008727", "50.000000", "0.100000", "0",
              str(n), *ranges, *rem, *map(str, laser), *map(str, pose), *["0.0"] * 5, "12.5", "host", "0.1"]
    return " ".join(fields)


def write(tmp_path, text, name="log.txt"):
    path = tmp_path / name
    path.write_text(text)
    return path


# -- variance model --------------------------------------------------------------------

def test_variance_model_constant_linear_and_dict():
    const = gio.VarianceModel.constant(0.02)
    assert np.allclose(const.variances(np.array([1.0, 30.0])), 0.02**2)
    lin = gio.VarianceModel.linear(0.01, 0.001)
    assert np.allclose(lin.sigma(np.array([0.0, 10.0])), [0.01, 0.02])
    v = lin.variances(np.array([np.inf, np.nan, -np.inf, 5.0]))
    assert np.isnan(v[:3]).all() and v[3] == pytest.approx(0.015**2)
    d = lin.to_dict()
    assert d["kind"] == "linear" and "0.001 * r" in d["description"]
    assert gio.VarianceModel.from_dict(d) == lin
    assert gio.VarianceModel.parse("0.01+0.001r") == lin
    assert gio.VarianceModel.parse(" 0.02 ") == const
    assert gio.DEFAULT_VARIANCE == gio.VarianceModel(0.01, 0.0)


@pytest.mark.parametrize("args", [(-0.01, 0.0), (0.0, 0.0), (math.nan, 0.0), (0.01, math.inf), ("x", 0.0)])
def test_variance_model_rejects_bad_parameters(args):
    with pytest.raises(ValueError):
        gio.VarianceModel(*args)


@pytest.mark.parametrize("text", ["", "abc", "0.01+r", "0.01*r", "-0.01"])
def test_variance_model_parse_rejects(text):
    with pytest.raises(ValueError, match="SIGMA"):
        gio.VarianceModel.parse(text)


# -- CARMEN: round trips ---------------------------------------------------------------

@pytest.mark.parametrize("intensities", [False, True])
def test_carmen_robotlaser_round_trip(tmp_path, intensities):
    scans = make_scans(intensities=intensities)
    path = tmp_path / "rt.log"
    assert gio.write_carmen(path, scans, no_return_code=81.91) == len(scans)
    assert "81.91" in path.read_text()
    log = gio.read_carmen(path)
    assert len(log) == len(scans)
    for k, (a, b) in enumerate(zip(scans, log)):
        assert np.array_equal(a.ranges, b.ranges)  # +inf written as 81.91 and read back as +inf
        assert np.array_equal(a.variances, b.variances, equal_nan=True)
        assert b.angle_min == a.angle_min and b.angle_increment == a.angle_increment
        assert b.range_max == a.range_max
        assert b.pose == pytest.approx(a.pose, abs=1e-12)
        assert b.origin == pytest.approx(a.origin, abs=1e-12)
        assert np.allclose(b.points()[np.isfinite(b.ranges)], a.points()[np.isfinite(a.ranges)])
        if intensities:
            assert np.array_equal(a.intensities, b.intensities)
        else:
            assert b.intensities is None
        assert b.meta["pose_source"] == "VERTEX2" and b.meta["vertex_id"] == k
        assert b.meta["no_return"] == 1 and b.meta["index"] == k
        assert b.meta["timestamp"] == 100.0 + k
        assert b.meta["variance_model"] == gio.DEFAULT_VARIANCE.to_dict()
    assert log.stats.scans == 4 and log.stats.no_return == 4 and log.stats.poses == {"VERTEX2": 4}


def test_a_reading_at_range_max_reads_back_as_no_return_as_documented(tmp_path):
    # CARMEN's readers take every reading at or above max_range as none: the writer's
    # docstring says so, and this is what happens (one beam, the rest unchanged)
    scan = make_scans()[0]
    r = scan.ranges.copy()
    r[3] = scan.range_max
    path = tmp_path / "max.log"
    gio.write_carmen(path, [dataclasses.replace(scan, ranges=r)], no_return_code=81.91)
    back = gio.read_carmen(path)[0]
    assert back.ranges[3] == np.inf and "reads back as no" in gio.write_carmen.__doc__
    keep = np.arange(r.size) != 3
    assert np.array_equal(back.ranges[keep], r[keep])


def test_carmen_rawlaser_and_flaser_round_trip(tmp_path):
    scans = make_scans(count=2, n=361, poses=False)
    path = tmp_path / "raw.log"
    gio.write_carmen(path, scans, record="RAWLASER2")
    log = gio.read_carmen(path)
    assert [s.pose for s in log] == [None, None] and log.stats.poses == {"none": 2}
    assert np.array_equal(log[0].ranges, scans[0].ranges) and log.stats.laser == "RAWLASER2"

    # FLASER logs no config: 361 readings read back with CARMEN's guess of 0.5°, from −90°.
    posed = make_scans(count=2, n=361)
    path = tmp_path / "flaser.log"
    gio.write_carmen(path, posed, record="FLASER", vertices=False)
    log = gio.read_carmen(path)
    assert log[0].angle_increment == pytest.approx(math.pi / 360) and log[0].angle_min == pytest.approx(-math.pi / 2)
    assert log[1].pose == pytest.approx(posed[1].pose) and log[1].origin == pytest.approx(posed[1].origin)
    assert log.stats.poses == {"logged": 2} and log[0].range_max == 80.0  # CARMEN's FLASER default


def test_carmen_writer_to_file_object_and_errors():
    buf = io.StringIO()
    gio.write_carmen(buf, make_scans(count=1))
    assert buf.getvalue().startswith("VERTEX2 0 ")
    endless = ge.Scan(ranges=[1.0, np.inf], variances=[1e-4, 1e-4], angle_min=0.0, angle_increment=0.1)
    with pytest.raises(ValueError, match="no_return_code"):
        gio.write_carmen(io.StringIO(), [endless])
    with pytest.raises(ValueError, match="record must be"):
        gio.write_carmen(io.StringIO(), [endless], record="LASER9")


def test_special_readings_inf_nan_zero(tmp_path):
    ranges = ["1.5", "81.91", "50.0", "49.99", "0.0", "-1.0", "nan", "-inf", "inf"]
    path = write(tmp_path, robotlaser(len(ranges), ranges) + "\n")
    log = gio.read_carmen(path)
    r = log[0].ranges
    assert r[0] == 1.5 and r[3] == 49.99
    assert np.isposinf(r[[1, 2, 8]]).all()            # >= max_range 50 → +inf (REP 117)
    assert np.isnan(r[[4, 5, 6]]).all()               # finite <= 0 and nan → NaN (erroneous)
    assert np.isneginf(r[7])
    assert log[0].meta["no_return"] == 3 and log.stats.no_return == 3
    # the two finite readings <= 0 and the one written as nan (it went uncounted)
    assert log[0].meta["erroneous"] == 3 and log.stats.erroneous == 3
    assert log[0].valid.tolist() == [True, False, False, True, False, False, False, False, False]
    # a lower range_max override turns more readings into no-returns
    assert gio.read_carmen(path, range_max=10.0).stats.no_return == 4


def test_laser_offset_rotation_goes_into_angle_min(tmp_path):
    # A rear laser: mounted 0.2 m behind the robot, facing backwards.
    pose = (1.0, 2.0, 0.5)
    c, s = math.cos(0.5), math.sin(0.5)
    laser = (1.0 - 0.2 * c, 2.0 - 0.2 * s, 0.5 + math.pi)
    path = write(tmp_path, robotlaser(3, pose=pose, laser=laser) + "\n")
    scan = gio.read_carmen(path)[0]
    assert scan.pose == pytest.approx(pose)
    assert scan.origin == pytest.approx((laser[0], laser[1], 0.0))
    assert scan.angle_min == pytest.approx(-math.pi / 2 + math.pi)
    # the VERTEX2 pose moves the laser with it
    path = write(tmp_path, "VERTEX2 0 10 20 0\n" + robotlaser(3, pose=pose, laser=laser) + "\n", "v.log")
    scan = gio.read_carmen(path)[0]
    assert scan.pose == (10.0, 20.0, 0.0) and scan.origin == pytest.approx((9.8, 20.0, 0.0))


def test_negative_increment_is_reversed(tmp_path):
    line = robotlaser(3, ["1.0", "2.0", "3.0"]).replace(" 0.008727 ", " -0.1 ")
    scan = gio.read_carmen(write(tmp_path, line + "\n"))[0]
    assert scan.angle_increment == pytest.approx(0.1) and scan.angle_min == pytest.approx(-1.570796 - 0.2)
    assert scan.ranges.tolist() == [3.0, 2.0, 1.0] and scan.meta["reversed"]


# -- CARMEN: poses -----------------------------------------------------------------------

def test_vertex2_after_the_scans_needs_corrected_mode(tmp_path):
    lines = [robotlaser(3, pose=(k, 0, 0)) for k in range(3)] + [f"VERTEX2 {k} {10 + k} 0 0" for k in range(3)]
    path = write(tmp_path, "\n".join(lines) + "\n")
    with pytest.raises(gio.LogError, match="poses='corrected'") as err:
        list(gio.CarmenReader(path))
    assert err.value.line == 4 and err.value.record == "VERTEX2"
    log = gio.read_carmen(path, poses="corrected")
    assert [s.pose[0] for s in log] == [10.0, 11.0, 12.0]
    log = gio.read_carmen(path, poses="logged")
    assert [s.pose[0] for s in log] == [0.0, 1.0, 2.0] and log.stats.ignored == {"VERTEX2": 3}


def test_vertex2_count_mismatch(tmp_path):
    few = write(tmp_path, "VERTEX2 0 5 5 0\n" + robotlaser() + "\n" + robotlaser() + "\n", "few.log")
    with pytest.raises(gio.LogError, match="1 of 2 ROBOTLASER1 records have no VERTEX2"):
        list(gio.CarmenReader(few))
    log = gio.read_carmen(few, lenient=True)  # the unpaired scan keeps its logged pose
    assert [s.meta["pose_source"] for s in log] == ["VERTEX2", "logged"] and log.stats.skipped == 1
    many = write(tmp_path, "VERTEX2 0 5 5 0\n" + robotlaser() + "\nVERTEX2 1 6 6 0\n", "many.log")
    with pytest.raises(gio.LogError, match="2 VERTEX2 records for 1 ROBOTLASER1"):
        list(gio.CarmenReader(many))


def test_lenient_skip_keeps_vertex_pairing(tmp_path):
    # The bad second scan still owns the second VERTEX2: the third scan gets the third.
    lines = []
    for k in range(3):
        lines.append(f"VERTEX2 {k} {k}.5 0 0")
        lines.append(robotlaser(3) if k != 1 else robotlaser(3)[:-20])
    log = gio.read_carmen(write(tmp_path, "\n".join(lines) + "\n"), lenient=True)
    assert [s.pose[0] for s in log] == [0.5, 2.5] and [s.meta["index"] for s in log] == [0, 2]
    assert log.stats.skipped == 1 and ":4:" in log.stats.skipped_lines[0]


# -- CARMEN: bad input -------------------------------------------------------------------

GOOD = robotlaser(3, ["1.0", "2.0", "3.0"])
BAD_LINES = {
    "truncated": (GOOD[: GOOD.index(" 2.0 ")], "range[1]", "truncated"),
    "truncated tail": (GOOD.rsplit(" ", 3)[0], "ipc_timestamp", "truncated"),
    "too few readings": (GOOD.replace(" 3 1.0 2.0 3.0 ", " 3 1.0 2.0 "), "num_remissions", "num_readings=3"),
    "too many readings": (GOOD.replace(" 3 1.0 2.0 3.0 ", " 2 1.0 2.0 3.0 "), "num_remissions", "num_readings=2"),
    "extra field": (GOOD + " 7", "num_readings", "the line has"),
    "not a number": (GOOD.replace(" 2.0 ", " 2.O "), "range[1]", "not a number"),
    "bad pose": (GOOD.replace(" 1.0 2.0 0.5 ", " 1.0 x 0.5 ", 1), "laser_y", "not a number"),
    "non-integer count": (GOOD.replace(" 3 1.0", " 3.5 1.0"), "num_readings", "not an integer"),
    "zero readings": (GOOD.replace(" 3 1.0 2.0 3.0 ", " 0 "), "num_readings", ">= 1"),
    "zero increment": (GOOD.replace(" 0.008727 ", " 0 "), "angular_resolution", "must not be 0"),
    "infinite start": (GOOD.replace(" -1.570796 ", " inf "), "start_angle", "finite"),
    "unknown record": ("LASERSCAN 3 1 2 3", "type", "unknown record type"),
    "bad vertex": ("VERTEX2 0 1.0 2.0", "theta", "truncated"),
    "long vertex": ("VERTEX2 0 1.0 2.0 3.0 4.0", "theta", "VERTEX2 id x y theta"),
    "odd remissions": (robotlaser(3, remissions=(1, 2)), "num_remissions", "must be 0 or num_readings"),
}


@pytest.mark.parametrize("case", sorted(BAD_LINES))
def test_bad_line_is_located(tmp_path, case):
    bad, field, words = BAD_LINES[case]
    # vertex cases: a good VERTEX2 first, so that the log is read with corrected poses
    first = "VERTEX2 0 1.0 2.0 3.0" if "vertex" in case else "ODOM 0 0 0 0 0 0 1 h 1"
    path = write(tmp_path, "\n".join([first, GOOD, bad, GOOD]) + "\n", "bad.log")
    with pytest.raises(gio.LogError) as err:
        list(gio.CarmenReader(path))
    message = str(err.value)
    assert isinstance(err.value, ValueError)
    assert err.value.path == str(path) and err.value.line == 3 and err.value.field == field
    assert f"{path}:3:" in message and repr(field) in message and words in message
    # lenient: the bad line is skipped and counted, the good ones are read
    log = gio.read_carmen(path, lenient=True)
    assert len(log) == 2 and log.stats.skipped == 1 and log.stats.skipped_lines == [message]
    if "vertex" in case:  # the second scan lost its VERTEX2 and keeps its logged pose
        assert [scan.meta["pose_source"] for scan in log] == ["VERTEX2", "logged"]
    else:
        assert log.stats.ignored == {"ODOM": 1}


def test_log_error_pickles():
    err = gio.LogError("a.log", 3, "bad", record="FLASER", field="x")
    again = pickle.loads(pickle.dumps(err))
    assert str(again) == str(err) == "a.log:3: FLASER field 'x': bad"


def test_empty_and_scanless_logs(tmp_path):
    for text in ("", "\n\n  \n"):
        with pytest.raises(gio.LogError, match="empty log"):
            list(gio.CarmenReader(write(tmp_path, text)))
    path = write(tmp_path, "# a comment\nPARAM robot_name x 0 h 0\nEDGE2 0 1 0 0 0 1 0 1 1 0 0\n", "noscan.log")
    with pytest.raises(gio.LogError, match="no laser scans") as err:
        list(gio.CarmenReader(path, lenient=True))
    assert "EDGE2 ×1" in str(err.value) and err.value.line is None
    only_bad = write(tmp_path, GOOD[:30] + "\n", "onlybad.log")
    with pytest.raises(gio.LogError, match="1 bad lines skipped"):
        list(gio.CarmenReader(only_bad, lenient=True))
    with pytest.raises(gio.LogError, match="cannot open"):
        list(gio.CarmenReader(tmp_path / "missing.log"))


def test_known_records_ignored_and_laser_selection(tmp_path):
    # 181 readings: CARMEN guesses 1° (3 readings would be 90°, which no detector takes)
    r181 = "181 " + " ".join(["2"] * 181)
    text = "\n".join([
        "PARAM robot_front_laser_max 81.9 nohost 0", "SYNC tag 0 h 0", "ODOM 0 0 0 0 0 0 1 h 1",
        f"FLASER {r181} 0 0 0 0 0 0 1 h 1", f"RLASER {r181} 0 0 3.14 0 0 0 1 h 1", f"FLASER {r181} 0 0 0 0 0 0 2 h 2",
    ]) + "\n"
    path = write(tmp_path, text)
    log = gio.read_carmen(path)
    assert len(log) == 2 and log.stats.laser == "FLASER"
    assert log.stats.ignored == {"PARAM": 1, "SYNC": 1, "ODOM": 1, "RLASER": 1}
    rear = gio.read_carmen(path, laser="RLASER")
    assert len(rear) == 1 and rear[0].angle_min == pytest.approx(-math.pi / 2 + 3.14)
    with pytest.raises(ValueError, match="laser must be"):
        gio.CarmenReader(path, laser="SONAR")
    with pytest.raises(ValueError, match="poses must be"):
        gio.CarmenReader(path, poses="best")


# -- CARMEN: streaming -----------------------------------------------------------------

def test_reader_streams_line_by_line():
    consumed = []

    def lines():
        for k in range(1000):
            consumed.append(k)
            yield f"VERTEX2 {k} {k} 0 0\n"
            yield robotlaser(3) + "\n"

    reader = gio.CarmenReader(lines())
    first = next(iter(reader))
    assert first.pose == (0.0, 0.0, 0.0) and first.meta["source"] == "<stream>"
    assert len(consumed) == 1  # the first scan came out before the second line pair was read
    assert reader.stats.scans == 1


def test_reader_reads_text_file_objects_and_gzip(tmp_path):
    text = "\n".join([GOOD, GOOD]) + "\n"
    log = gio.read_carmen(io.StringIO(text))
    assert len(log) == 2
    import gzip

    path = tmp_path / "log.gz"
    with gzip.open(path, "wt") as fh:
        fh.write(text)
    assert len(gio.read_carmen(path)) == 2


def test_iterating_a_path_twice_restarts(tmp_path):
    reader = gio.CarmenReader(write(tmp_path, GOOD + "\n"))
    assert len(list(reader)) == 1 and len(list(reader)) == 1 and reader.stats.scans == 1


# -- fr079 -----------------------------------------------------------------------------

def test_fr079_end_to_end(fr079):
    reader = gio.open_scans(fr079)
    assert isinstance(reader, gio.CarmenReader)
    count = 0
    previous = None
    travelled = 0.0
    for scan in reader:
        assert len(scan) == 360 and scan.angle_increment == 0.008727 and scan.angle_min == -1.570796
        assert scan.range_max == 50.0 and scan.meta["pose_source"] == "VERTEX2"
        assert scan.meta["vertex_id"] == scan.meta["index"] == count
        assert scan.origin is not None and math.dist(scan.origin[:2], scan.pose[:2]) == pytest.approx(0.04, abs=1e-5)
        assert np.nanmax(scan.ranges[np.isfinite(scan.ranges)]) < 37.0
        if previous is not None:
            travelled += math.dist(previous, scan.pose[:2])
        previous = scan.pose[:2]
        count += 1
    stats = reader.stats
    assert count == stats.scans == 1464 and stats.readings == 1464 * 360
    assert stats.no_return == 10528 and stats.erroneous == 0 and stats.skipped == 0
    assert stats.poses == {"VERTEX2": 1464} and stats.ignored == {"#": 2, "EDGE2": 2307}
    assert stats.lines == 5237 and stats.laser == "ROBOTLASER1"
    assert 350.0 < travelled < 450.0  # ≈ 0.31 m between scans


def test_fr079_detects_with_both_detectors(fr079):
    scans = [s for _, s in zip(range(5), gio.CarmenReader(fr079))]
    for name in ("gradient", "planar"):
        for scan in scans:
            result = ge.detect_scan(scan, detector=name)
            assert any(e.kind == "gradient" for e in result.events)


# -- ROS bags --------------------------------------------------------------------------

@pytest.mark.parametrize("version", [1, 2])
def test_rosbag_round_trip(tmp_path, version):
    scans = make_scans(count=3, intensities=True)
    path = tmp_path / ("scans.bag" if version == 1 else "scans")
    assert gio.write_rosbag(path, scans, topic="/front/scan", version=version) == 3
    assert gio.is_rosbag(path) and gio.laser_topics(path) == {"/front/scan": 3}
    reader = gio.open_scans(path)
    log = list(reader)
    assert reader.stats.format == f"rosbag{version}" and reader.stats.laser == "/front/scan"
    for a, b in zip(scans, log):
        assert np.allclose(a.ranges, b.ranges, rtol=1e-6) and np.isposinf(b.ranges[3])
        assert np.allclose(a.intensities, b.intensities, rtol=1e-6)
        assert b.angle_increment == pytest.approx(a.angle_increment, rel=1e-6)
        assert b.range_max == 50.0 and b.pose is None and b.origin is None
        assert b.meta["no_return"] == 1 and b.meta["topic"] == "/front/scan"
        assert b.meta["variance_model"]["sigma0_m"] == 0.01
    assert reader.stats.no_return == 3 and reader.stats.poses == {"none": 3}


def test_rosbag_range_max_readings_become_inf_and_variance_model(tmp_path):
    scan = ge.Scan(ranges=[1.0, 10.0, 12.0, 3.0], variances=[1e-4] * 4, angle_min=0.0, angle_increment=0.1,
                   range_min=0.1, range_max=10.0)
    path = tmp_path / "b.bag"
    gio.write_rosbag(path, [scan])
    model = gio.VarianceModel.linear(0.005, 0.01)
    log = gio.read_scans(path, variance=model)
    r = log[0].ranges
    assert r[0] == 1.0 and np.isposinf(r[1:3]).all() and r[3] == 3.0 and log.stats.no_return == 2
    assert log[0].variances[3] == pytest.approx((0.005 + 0.03) ** 2)
    assert log.stats.variance_model == model.to_dict() == log[0].meta["variance_model"]


def test_rosbag_topic_choice(tmp_path):
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    LaserScan, Header, Time = (store.types[t] for t in (
        gio.LASERSCAN, "std_msgs/msg/Header", "builtin_interfaces/msg/Time"))
    String = store.types["std_msgs/msg/String"]

    def msg(n, inc=0.1, rmin=0.0, rmax=20.0, intensities=()):
        return LaserScan(header=Header(seq=0, stamp=Time(sec=1, nanosec=0), frame_id="l"), angle_min=0.0,
                         angle_max=1.0, angle_increment=inc, time_increment=0.0, scan_time=0.1, range_min=rmin,
                         range_max=rmax, ranges=np.ones(n, np.float32), intensities=np.array(intensities, np.float32))

    path = tmp_path / "multi.bag"
    with Writer(path) as w:
        front = w.add_connection("/front", gio.LASERSCAN, typestore=store)
        rear = w.add_connection("/rear", gio.LASERSCAN, typestore=store)
        chat = w.add_connection("/chatter", "std_msgs/msg/String", typestore=store)
        w.write(front, 1, store.serialize_ros1(msg(5), gio.LASERSCAN))
        w.write(front, 2, store.serialize_ros1(msg(5, inc=0.0), gio.LASERSCAN))
        w.write(front, 3, store.serialize_ros1(msg(5, intensities=(1, 2)), gio.LASERSCAN))
        w.write(front, 4, store.serialize_ros1(msg(5, rmin=30.0), gio.LASERSCAN))
        w.write(rear, 5, store.serialize_ros1(msg(7, inc=-0.1), gio.LASERSCAN))
        w.write(chat, 6, store.serialize_ros1(String(data="hi"), "std_msgs/msg/String"))
    assert gio.laser_topics(path) == {"/front": 4, "/rear": 1}
    with pytest.raises(gio.LogError, match="several LaserScan topics.*/front \\(4 messages\\).*/rear"):
        list(gio.RosbagReader(path))
    with pytest.raises(gio.LogError, match="'/chatter' has type std_msgs/msg/String"):
        list(gio.RosbagReader(path, topic="/chatter"))
    with pytest.raises(gio.LogError, match="not in the bag"):
        list(gio.RosbagReader(path, topic="/nope"))
    rear_scan = gio.read_rosbag(path, topic="/rear")[0]
    assert rear_scan.angle_increment == pytest.approx(0.1) and rear_scan.angle_min == pytest.approx(-0.6)
    assert rear_scan.meta["reversed"]
    with pytest.raises(gio.LogError) as err:
        list(gio.RosbagReader(path, topic="/front"))
    assert err.value.line == 2 and err.value.field == "angle_increment" and f"{path}:2:" in str(err.value)
    log = gio.read_rosbag(path, topic="/front", lenient=True)
    assert len(log) == 1 and log.stats.skipped == 3 and log.stats.lines == 4
    assert [m.split(": ")[1] for m in log.stats.skipped_lines] == [
        "/front field 'angle_increment'", "/front field 'intensities'", "/front field 'range_min'"]


def test_rosbag_errors(tmp_path):
    with pytest.raises(gio.LogError, match="cannot open"):
        list(gio.RosbagReader(tmp_path / "missing.bag"))
    junk = tmp_path / "junk.bag"
    junk.write_bytes(b"not a bag at all")
    with pytest.raises(gio.LogError, match="not a readable ROS bag"):
        list(gio.RosbagReader(junk))
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    empty = tmp_path / "nolaser"
    with Writer(empty, version=9) as w:
        w.add_connection("/chatter", "std_msgs/msg/String", typestore=store)
    with pytest.raises(gio.LogError, match="no sensor_msgs/msg/LaserScan topic"):
        list(gio.open_scans(empty))


def test_open_scans_options(tmp_path):
    path = write(tmp_path, GOOD + "\n")
    assert isinstance(gio.open_scans(path, topic=None, poses=None, laser=None, range_max=None), gio.CarmenReader)
    with pytest.raises(ValueError, match="topic= is for ROS bags"):
        gio.open_scans(path, topic="/scan")
    with pytest.raises(ValueError, match="unknown options"):
        gio.open_scans(path, sigma=1)
    with pytest.raises(ValueError, match="not for ROS bags"):
        gio.open_scans(tmp_path / "x.bag", poses="logged")
    assert gio.read_scans(path, poses="logged").stats.poses == {"logged": 1}


def test_write_carmen_refuses_a_mix_of_posed_and_pose_less_scans_and_leaves_the_file(tmp_path):
    # the reader pairs the k-th VERTEX2 with the k-th scan: a mix was written and then refused on reading
    import gradedge as ge
    import gradedge.io as gio

    r = np.full(10, 3.0)
    bare = ge.Scan(r, np.full(10, 1e-4), 0.0, 0.01, range_max=50.0)
    posed = ge.Scan(r, np.full(10, 1e-4), 0.0, 0.01, range_max=50.0, pose=(1.0, 2.0, 0.5))
    path = tmp_path / "mix.log"
    for scans in ([bare, posed], [posed, bare]):
        with pytest.raises(ValueError, match=r"scans\[1\] has .*pose but scans\[0\].*every scan or for none"):
            gio.write_carmen(path, scans)
        assert list(tmp_path.iterdir()) == []  # the half a log this call made is gone
    assert gio.write_carmen(path, [bare, posed], vertices=False) == 2 and len(gio.read_carmen(path)) == 2
    assert gio.write_carmen(path, [posed, posed]) == 2
    assert [s.pose for s in gio.read_carmen(path)] == [(1.0, 2.0, 0.5)] * 2
