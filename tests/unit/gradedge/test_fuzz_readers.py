"""Fuzzing the readers (issue 14): random and mutated CARMEN lines, bag messages with bad
fields.  Every input must end in scans that every detector takes, or in one
:class:`gradedge.GradedgeError` — in strict and in lenient mode — never in another
exception.

Inputs are written only below pytest's temporary folders, and hypothesis keeps no
example database (``database=None``), so no existing file is touched (hypothesis's
own caches in the git-ignored ``.hypothesis/`` aside, which every hypothesis test of
the suite writes).

The suite's run is derandomized: the same examples every time, ~10 s (the bag cases
cost ~0.6 s each, mostly rosbags compiling its (de)serialisers for each bag written
and opened).  ``GRADEDGE_FUZZ_SCALE=10`` runs ten times as many random examples, a
longer hunt.  With the readers' angle-increment check removed, the suite's examples
fail (checked by hand: a scan the detectors refuse gets through).
"""

import math
import os
import string

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

import gradedge as ge
import gradedge.io as gio
from tests.helpers import FUZZ_SCALE, examples

# random inputs by the hundred: the full suite and `make fuzz` run them, the edit loop not
pytestmark = pytest.mark.slow

SCALE = FUZZ_SCALE
# derandomized in the suite, random under `make fuzz` (the profiles of tests/conftest.py)
FUZZ = settings(max_examples=examples(120), deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
# no shrinking for bags: at ~0.3 s an example it takes minutes; the example found is printed as is
FUZZ_BAGS = settings(FUZZ, max_examples=examples(12), phases=[Phase.explicit, Phase.reuse, Phase.generate])


def _check_outcome(make_reader):
    """Read everything; a GradedgeError is an answer, any other exception fails the test.
    Every scan read must be one the detectors take."""
    try:
        scans = list(make_reader())
    except ge.GradedgeError as exc:
        assert str(exc)  # one message, naming something
        assert len(str(exc)) < 2000
        return None
    for scan in scans:
        assert isinstance(scan, ge.Scan)
        ge.detect_scan(scan, detector="gradient")
    return scans


# -- CARMEN -----------------------------------------------------------------------------

VALID = [
    "VERTEX2 0 1.0 2.0 0.5",
    "ROBOTLASER1 0 -1.570796 3.141593 0.017453 50.0 0.01 0 5 1.0 2.0 81.91 -1 nan 0 "
    "0.1 0.2 0.5 0.0 0.0 0.5 0.0 0.0 0.0 0.0 0.0 12.5 host 0.1",
    "FLASER 8 1 2 3 4 5 6 7 8 0 0 0 0 0 0 1.0 host 1.0",
    "RAWLASER1 0 -1.0 2.0 0.1 20.0 0.01 0 3 1.0 2.0 3.0 3 10 20 30 5.0 host 5.0",
    "ODOM 0 0 0 0 0 0 1 h 1",
    "# a comment",
    "",
]
COARSE = [math.pi / 6, -math.pi / 6, 0.6, -0.6, 1.0, 3.2, 1e30, 1e-300, 0.0]
BAD_TOKENS = ["nan", "inf", "-inf", "-1", "0", "1e400", "-1e308", "abc", "", "9" * 40, "0x10", "1,5", "\x00",
              "\ufffd", "3.", ".5e", "1e-400", "2147483648", "-0"]
junk_text = st.text(alphabet=st.characters(codec="utf-8", exclude_categories=("Cs",)), max_size=60)


@st.composite
def mutated_line(draw, base=None):
    tokens = (base if base is not None else draw(st.sampled_from(VALID))).split(" ")
    for _ in range(draw(st.integers(1, 2))):
        kind = draw(st.sampled_from(["replace", "delete", "insert", "truncate", "duplicate", "count", "increment",
                                     "increment"]))
        if not tokens:
            break
        i = draw(st.integers(0, len(tokens) - 1))
        if kind == "replace":
            tokens[i] = draw(st.sampled_from(BAD_TOKENS) | junk_text)
        elif kind == "delete":
            del tokens[i]
        elif kind == "insert":
            tokens.insert(i, draw(st.sampled_from(BAD_TOKENS)))
        elif kind == "truncate":
            text = " ".join(tokens)
            tokens = text[: draw(st.integers(0, len(text)))].split(" ")
        elif kind == "duplicate":
            tokens = tokens[:i] + tokens[i:i + 3] + tokens[i:]
        elif kind == "increment":  # the laser's angular resolution (RAWLASER/ROBOTLASER field 4)
            if len(tokens) > 4 and tokens[0].startswith(("RAW", "ROBOT")):
                tokens[4] = repr(draw(st.sampled_from(COARSE) | st.floats(-1.0, 1.0)))
        else:
            tokens[i] = str(draw(st.integers(-3, 400)))
    return " ".join(tokens)


valid_line = st.sampled_from(VALID)
# mostly good and mutated lines, so that many examples get as far as scans (a strict read
# stops at the first bad line)
carmen_line = st.one_of(valid_line, valid_line, mutated_line(), mutated_line(), junk_text,
                        st.text(string.printable, max_size=40))


@st.composite
def carmen_log(draw):
    """A good log (VERTEX2 + laser pairs of one record type), a few lines mutated, junk
    lines inserted: most examples get as far as scans."""
    laser = draw(st.sampled_from(VALID[1:4]))
    pairs = draw(st.integers(1, 4))
    lines = []
    for k in range(pairs):
        lines += [f"VERTEX2 {k} {k}.5 0.0 0.1", laser]
    for _ in range(draw(st.integers(0, 3))):
        i = draw(st.integers(0, len(lines) - 1))
        lines[i] = draw(mutated_line(lines[i]))
    for _ in range(draw(st.integers(0, 2))):
        lines.insert(draw(st.integers(0, len(lines))), draw(carmen_line))
    return lines


@FUZZ
@given(lines=carmen_log() | st.lists(carmen_line, min_size=0, max_size=8), lenient=st.booleans(),
       poses=st.sampled_from(gio.POSE_MODES))
def test_carmen_lines_give_scans_or_one_error(lines, lenient, poses):
    text = "\n".join(lines) + "\n"
    _check_outcome(lambda: gio.CarmenReader(text.splitlines(True), lenient=lenient, poses=poses))


@FUZZ
@given(data=st.binary(max_size=300), valid=st.lists(st.sampled_from(VALID[:3]), max_size=3), gz=st.booleans(),
       cut=st.floats(0.0, 1.0), lenient=st.booleans())
def test_carmen_files_with_binary_junk_and_truncation(tmp_path_factory, data, valid, gz, cut, lenient):
    import gzip

    raw = ("\n".join(valid) + "\n").encode() + data
    if gz:
        raw = gzip.compress(raw, mtime=0)
        raw = raw[: max(1, int(len(raw) * cut))] if cut < 0.9 else raw
    folder = tmp_path_factory.mktemp("fuzz", numbered=True)
    path = folder / ("log.gz" if gz else "log.txt")
    path.write_bytes(raw)
    _check_outcome(lambda: gio.CarmenReader(path, lenient=lenient))


# -- bags ---------------------------------------------------------------------------------

# Bag messages are drawn from a seeded random.Random with set odds (each field bad
# with probability BAD_ODDS), not from per-field strategies: hypothesis favours its
# "simple" choices, which left almost no message whole enough to become a scan.
BAD_ODDS = 0.12
BAD_FLOATS = [math.nan, math.inf, -math.inf, -1.0, 3e38, -3e38, 1e-40, 0.0]


def _maybe(rnd, valid, bad):
    return rnd.choice(bad) if rnd.random() < BAD_ODDS else valid()


def laser_message(rnd):
    n = _maybe(rnd, lambda: rnd.randint(1, 12), [0])
    return {
        "t": rnd.uniform(0.0, 5.0),
        "ranges": [_maybe(rnd, lambda: rnd.uniform(0.0, 60.0), BAD_FLOATS) for _ in range(n)],
        "intensities": _maybe(rnd, lambda: rnd.choice([0, n]), [n + 1, max(n - 1, 0)]),
        "angle_increment": _maybe(rnd, lambda: rnd.uniform(-0.3, 0.3), COARSE + [-0.0, 1e-30, math.nan, math.inf]),
        "angle_min": _maybe(rnd, lambda: rnd.uniform(-4.0, 4.0), BAD_FLOATS),
        "range_min": _maybe(rnd, lambda: rnd.choice([0.0, 0.1]), [-1.0, 100.0, math.nan, math.inf]),
        "range_max": _maybe(rnd, lambda: rnd.choice([50.0, math.inf]), [0.05, math.nan, -1.0, 0.0]),
        "frame": _maybe(rnd, lambda: "laser", ["base_link", "", "/laser", "camera"]),
    }


def pose_message(rnd):
    return {
        "t": _maybe(rnd, lambda: rnd.uniform(0.0, 5.0), [0.0, 1e9, 2147483647.0]),
        "xyz": tuple(_maybe(rnd, lambda: rnd.uniform(-50.0, 50.0), BAD_FLOATS) for _ in range(3)),
        "yaw": rnd.uniform(-10.0, 10.0),
        "zero_quaternion": rnd.random() < BAD_ODDS,
        "child": _maybe(rnd, lambda: "base_link", ["other", ""]),
    }


@st.composite
def bag_plan(draw):
    rnd = draw(st.randoms(use_true_random=True))  # a seeded random.Random: uniform draws
    kind = _maybe(rnd, lambda: rnd.choice(["odom", "tf"]), ["none"])
    return {
        "version": rnd.choice([1, 2]),
        "lasers": [laser_message(rnd) for _ in range(rnd.randint(0, 40))],
        "poses": [] if kind == "none" else [pose_message(rnd) for _ in range(rnd.randint(1, 6))],
        "kind": kind,
        "static": rnd.random() < 0.5,
        "junk": [rnd.randbytes(rnd.randint(0, 40)) for _ in range(rnd.choice([0, 0, 0, 1, 2]))],
    }


def _write_fuzz_bag(path, version, lasers, poses, kind, static, junk):
    from tests.bags import BagWriter, _quat, _transform, laserscan, odometry, tf_message

    with BagWriter(path, version) as w:
        s = w.store
        if static:
            w.add("/tf_static", gio.TFMESSAGE, 0.0, tf_message(s, [_transform(s, 0.0, "base_link", "laser",
                                                                              0.1, 0.0, 0.02, 0.3)]))
        for k, p in enumerate(poses):  # bag time in order of writing; header stamps as drawn
            pose = (*p["xyz"][:2], p["yaw"])
            if kind == "odom":
                msg = odometry(s, p["t"], pose, child=p["child"] or "base_link")
                if p["zero_quaternion"]:
                    msg.pose.pose.orientation = type(msg.pose.pose.orientation)(x=0.0, y=0.0, z=0.0, w=0.0)
                w.add("/odom", gio.ODOMETRY, 0.001 * k, msg)
            else:
                tf = _transform(s, p["t"], "odom", p["child"], *pose)
                if p["zero_quaternion"]:
                    tf.transform.rotation = type(_quat(s, 0.0))(x=0.0, y=0.0, z=0.0, w=0.0)
                w.add("/tf", gio.TFMESSAGE, 0.001 * k, tf_message(s, [tf]))
        for k, m in enumerate(lasers):
            n = len(m["ranges"])
            msg = laserscan(s, m["t"], np.array(m["ranges"], np.float32), frame=m["frame"],
                            angle_increment=m["angle_increment"], angle_min=m["angle_min"],
                            range_min=m["range_min"], range_max=m["range_max"])
            msg.intensities = np.ones(m["intensities"], np.float32) if n or m["intensities"] else msg.intensities
            w.add("/scan", gio.LASERSCAN, 1.0 + 0.001 * k, msg)
        for k, data in enumerate(junk):
            w.add("/scan", gio.LASERSCAN, 2.0 + 0.001 * k, raw=data)


@pytest.mark.slow
@FUZZ_BAGS
@given(plan=bag_plan())
def test_bag_messages_give_scans_or_one_error(tmp_path_factory, plan):
    pytest.importorskip("rosbags")
    folder = tmp_path_factory.mktemp("fuzzbag", numbered=True)
    path = folder / ("b.bag" if plan["version"] == 1 else "b")
    _write_fuzz_bag(path, plan["version"], plan["lasers"], plan["poses"], plan["kind"], plan["static"], plan["junk"])
    for lenient in (False, True):  # writing the bag costs more than reading it twice
        scans = _check_outcome(lambda: gio.RosbagReader(path, lenient=lenient))
        if scans is not None and plan["poses"]:
            for scan in scans:  # every scan read was placed with a finite pose
                assert scan.pose is not None and all(map(math.isfinite, scan.pose))


def test_bags_with_bytes_changed_give_scans_or_one_error(tmp_path):
    """A few bytes of a ROS 1 bag changed at random: rosbags then raises its own errors,
    AssertionError, KeyError, UnicodeDecodeError, ... — each must become one LogError."""
    pytest.importorskip("rosbags")
    import random

    from tests.bags import BagPlan, write_bag

    src = tmp_path / "src.bag"
    write_bag(src, 1, BagPlan(scan_times=[0.05 + 0.1 * k for k in range(8)], pose_times=[0.0, 0.5, 1.0]))
    data = src.read_bytes()
    rnd = random.Random(4)
    for k in range(8 * SCALE):
        x = bytearray(data)
        for _ in range(rnd.randint(1, 6)):
            x[rnd.randrange(len(x))] = rnd.randrange(256)
        path = tmp_path / f"changed{k}.bag"
        path.write_bytes(bytes(x))
        for lenient in (False, True):
            _check_outcome(lambda: gio.RosbagReader(path, lenient=lenient))
