"""The baselines of issue 6 on scans whose answer is known, bad input and construction."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import gradedge as ge
from gradedge.baselines import (BASELINES, BreakpointDetector, CurvatureDetector, RangeJumpDetector,
                                ScanDetector, SplitMergeDetector, curvature, fit_line, split_and_merge)
from gradedge import Detector
from tests.helpers import plane_ranges, ray_polygon

GAMMA = np.radians(0.25)
NAMES = sorted(BASELINES)
ONLINE = ["breakpoint", "range_jump"]
WHOLE = ["curvature", "split_merge"]

# The room of tests/unit/gradedge/test_detector.py: five corners seen from inside, a full turn.
ROOM = np.array([[-8.0, -6.0], [12.0, -5.0], [10.0, 9.0], [-7.0, 7.0], [-9.0, 1.0]])
ORIGIN = np.array([1.0, 0.5])
ROOM_BEARINGS = np.arange(1440) * GAMMA
ROOM_CORNERS = np.mod(np.arctan2(*(ROOM - ORIGIN).T[::-1]), 2 * np.pi) / GAMMA  # sample positions


def _var(r, sigma=1e-2):
    return np.full(np.shape(r), sigma**2)


def _jump(near, far, n=100):
    b = np.arange(-n, n) * GAMMA
    r = np.where(b < 0, plane_ranges(near, 0.0, b), plane_ranges(far, 0.2, b))
    return r, int(np.argmax(b >= 0))


def _near(indices, targets, tol=1.0):
    return all(np.min(np.abs(np.asarray(indices) - t)) <= tol for t in targets)


def test_registry_names_and_types():
    assert NAMES == ["breakpoint", "curvature", "range_jump", "split_merge"]
    for name, cls in BASELINES.items():
        assert cls.name == name and issubclass(cls, Detector)
        assert not set(BASELINES) & {"gradient", "planar", "unscented"}
    assert all(issubclass(BASELINES[n], ScanDetector) for n in WHOLE)
    assert not any(issubclass(BASELINES[n], ScanDetector) for n in ONLINE)
    det = BASELINES["curvature"](GAMMA)
    assert det.config()["detector"] == "curvature" and det.config()["gate"] == pytest.approx(GAMMA)


# -- range jump ---------------------------------------------------------------------------

@pytest.mark.parametrize("near,far", [(10.0, 20.0), (20.0, 10.0), (5.0, 5.6)])
def test_range_jump_notes_the_sample_after_the_jump(near, far):
    r, jump = _jump(near, far)
    res = RangeJumpDetector(GAMMA).run(r, _var(r))
    assert res.indices.tolist() == [jump]
    (event,) = res.events
    assert event.last_index == jump - 1 and event.next_index == jump
    assert event.D == pytest.approx(abs(r[jump] - r[jump - 1])) and event.gate == 0.5
    assert event.near_index == (jump - 1 if near < far else jump)
    # the trace is the test: a feature exactly where z leaves [lower, upper]
    gated = res.phase == 2
    outside = (r < res.lower) | (r > res.upper)
    assert np.array_equal(outside[gated], res.D[gated] > 0.5)
    assert res.phase[0] == 0 and np.all(res.phase[1:] == 2)


def test_range_jump_relative_is_scale_free():
    r, jump = _jump(10.0, 10.5)  # 10 m to 10.71 m: a 6.7 % jump
    assert RangeJumpDetector(GAMMA, gate=1.0).run(r, _var(r)).indices.size == 0
    res = RangeJumpDetector(GAMMA, relative=True, gate=0.05).run(r, _var(r))
    assert res.indices.tolist() == [jump]
    assert res.events[0].D == pytest.approx(1 - r[jump - 1] / r[jump])
    for scale in (0.01, 100.0):
        assert RangeJumpDetector(GAMMA, relative=True, gate=0.05).run(r * scale, _var(r)).indices.tolist() == [jump]
        assert RangeJumpDetector(GAMMA, relative=True, gate=0.08).run(r * scale, _var(r)).indices.size == 0
    assert RangeJumpDetector(GAMMA, relative=True).gate == 0.1


def test_range_jump_on_a_plane_fires_only_beyond_the_incidence_its_threshold_allows():
    b = np.arange(-200, 200) * GAMMA
    assert RangeJumpDetector(GAMMA).run(*(lambda r: (r, _var(r)))(plane_ranges(10.0, 0.0, b))).indices.size == 0
    # ranges of a plane grow like d / cos θ: at 85° incidence, 10 m off, they step by > 0.5 m
    b = np.radians(80.0) + np.arange(0, 36) * GAMMA
    r = plane_ranges(10.0, 0.0, b)
    steps = np.abs(np.diff(r))
    res = RangeJumpDetector(GAMMA).run(r, _var(r))
    assert res.indices.tolist() == (np.flatnonzero(steps > 0.5) + 1).tolist() and res.indices.size > 0


# -- adaptive breakpoint ------------------------------------------------------------------

@pytest.mark.parametrize("near,far", [(10.0, 20.0), (20.0, 10.0), (5.0, 5.5)])
def test_breakpoint_notes_the_sample_after_the_jump(near, far):
    r, jump = _jump(near, far)
    res = BreakpointDetector(GAMMA).run(r, _var(r))
    assert res.indices.tolist() == [jump]
    (event,) = res.events
    assert event.last_index == jump - 1 and event.next_index == jump and event.D > 1.0


def test_breakpoint_threshold_is_borges_and_aldon_dmax():
    lam, sigma = np.radians(10.0), 0.01
    r, jump = _jump(10.0, 20.0)
    v = _var(r, sigma)
    v[jump] = (2 * sigma) ** 2  # the larger of the two variances is used
    res = BreakpointDetector(GAMMA).run(r, v)
    rk, z = r[jump - 1], r[jump]
    gap = math.hypot(z * math.cos(GAMMA) - rk, z * math.sin(GAMMA))
    assert gap == pytest.approx(math.dist((rk, 0.0), (z * math.cos(GAMMA), z * math.sin(GAMMA))))
    d_max = rk * math.sin(GAMMA) / math.sin(lam - GAMMA) + 3 * 2 * sigma
    assert res.D[jump] == pytest.approx(gap / d_max)
    # lower/upper are where ray k+1 crosses the circle of radius D_max about p(k)
    for bound in (res.lower[jump], res.upper[jump]):
        assert math.hypot(bound * math.cos(GAMMA) - rk, bound * math.sin(GAMMA)) == pytest.approx(d_max)
    gated = res.phase == 2
    outside = (r < res.lower) | (r > res.upper)
    assert np.array_equal(outside[gated], res.D[gated] > 1.0)


def test_breakpoint_breaks_a_plane_only_beyond_the_incidence_limit():
    # λ is the smallest angle between surface and beam that is still one surface:
    # incidence beyond 90° − λ = 80° breaks (noise-free, tiny σ so that D_max is the geometry)
    b = np.radians(60.0) + np.arange(0, 140) * GAMMA  # incidence 60°…95°(missing past 90°)
    r = plane_ranges(10.0, 0.0, b)
    ok = np.isfinite(r)
    res = BreakpointDetector(GAMMA).run(r, _var(r, 1e-6))
    incidence = np.degrees(b[res.indices])
    assert res.indices.size > 0 and np.all(incidence > 79.5)
    assert np.all(ok[res.indices])
    assert np.degrees(b[ok][-1]) - incidence.min() > 5  # every sample past ~80° breaks
    assert BreakpointDetector(GAMMA, incidence_limit=np.radians(2.0)).run(r, _var(r, 1e-6)).indices.size \
        < res.indices.size


@pytest.mark.parametrize("name", ONLINE)
def test_online_baselines_give_the_same_events_for_any_chunking(name):
    rng = np.random.default_rng(3)
    r = ray_polygon(ROOM, ORIGIN, ROOM_BEARINGS) + rng.normal(0, 0.02, ROOM_BEARINGS.size)
    r[[100, 101, 500]] = [np.inf, np.nan, -np.inf]
    v = _var(r, 0.02)
    whole = BASELINES[name](GAMMA).run(r, v).events
    det = BASELINES[name](GAMMA)
    chunked = []
    for chunk in np.array_split(np.arange(r.size), 17):
        chunked += det.feed(r[chunk], v[chunk])
    assert repr(chunked) == repr(whole) and len(whole) > 3  # repr: NaN ranges in gap events
    det.reset()
    assert repr([e for e in (det.update(z, s) for z, s in zip(r, v)) if e is not None]) == repr(whole)


# -- LOAM curvature -----------------------------------------------------------------------

def test_curvature_is_loam_equation_one():
    rng = np.random.default_rng(5)
    r = rng.uniform(2.0, 5.0, 40)
    valid = np.ones(40, bool)
    valid[30] = False
    c = curvature(r, valid, GAMMA)
    X = np.column_stack([r * np.cos(np.arange(40) * GAMMA), r * np.sin(np.arange(40) * GAMMA)])
    for i in range(40):
        if 5 <= i < 35 and valid[i - 5:i + 6].all():
            S = [j for j in range(i - 5, i + 6) if j != i]
            expected = np.linalg.norm(np.sum(X[i] - X[S], axis=0)) / (len(S) * np.linalg.norm(X[i]))
            assert c[i] == pytest.approx(expected, rel=1e-9)
        else:
            assert np.isnan(c[i])
    assert np.allclose(curvature(r * 1e250, valid, GAMMA), c, equal_nan=True)  # scale-free, no overflow


def test_curvature_finds_the_sharp_room_corners_and_nothing_on_planes():
    r = ray_polygon(ROOM, ORIGIN, ROOM_BEARINGS)
    res = CurvatureDetector(GAMMA).run(r, _var(r))
    sharp = ROOM_CORNERS[[0, 1, 2, 3]]  # the fifth (153°) is too flat for c > γ
    assert res.indices.size == 4 and _near(res.indices, sharp)
    assert np.nanmax(res.D) == pytest.approx(res.D[res.indices].max())
    assert np.all(res.phase == 0) and np.all(np.isnan(res.lower))
    b = np.arange(-300, 300) * GAMMA
    for normal in (0.0, 0.6, -1.1):
        r = plane_ranges(8.0, normal, b)
        assert CurvatureDetector(GAMMA).run(r, _var(r)).indices.size == 0


def test_curvature_takes_the_occluding_edge_not_the_occluded_side():
    for near, far in ((5.0, 9.0), (9.0, 5.0)):
        r, jump = _jump(near, far)
        res = CurvatureDetector(GAMMA, sectors_per_turn=1).run(r, _var(r))
        edge, far_side = (jump - 1, jump) if near < far else (jump, jump - 1)
        assert res.indices.tolist() == [edge]
        # the far side is a candidate too, but it is occluded
        assert res.D[far_side] > 10 * GAMMA
        blind = CurvatureDetector(GAMMA, sectors_per_turn=1, occlusion_gap=1e9).run(r, _var(r))
        assert blind.indices.tolist() == sorted([edge, far_side])
        (event,) = res.events
        assert event.index == event.last_index == event.next_index == edge and event.D == res.D[edge]


def test_curvature_selects_at_most_max_sharp_per_sector_and_suppresses_neighbours():
    # a saw-tooth: every tooth is a corner
    b = np.arange(1440) * GAMMA
    r = 10.0 + 0.3 * np.abs(((np.arange(1440) % 40) - 20) / 20.0)
    res = CurvatureDetector(GAMMA).run(r, _var(r))
    sectors = 6
    edges = [5 + (1430 * j) // sectors for j in range(sectors + 1)]
    counts = np.histogram(res.indices, bins=edges)[0]
    assert np.all(counts == 2)
    assert np.all(np.diff(res.indices) > 5)
    more = CurvatureDetector(GAMMA, max_sharp=5).run(r, _var(r)).indices.size
    assert more > res.indices.size


def test_curvature_skips_near_parallel_surfaces():
    # noise on a plane; with a tiny threshold every sample qualifies unless excluded
    rng = np.random.default_rng(4)
    for first, expected in ((77.0, 0), (20.0, 2)):  # incidence first…first+10°
        b = np.radians(first) + np.arange(0, 40) * GAMMA
        r = plane_ranges(3.0, 0.0, b) + rng.normal(0, 0.02, b.size)
        det = CurvatureDetector(GAMMA, gate=1e-6, sectors_per_turn=1)
        assert det.run(r, _var(r)).indices.size == expected
    wide = CurvatureDetector(GAMMA, gate=1e-6, sectors_per_turn=1, max_incidence=np.radians(89.9))
    assert wide.run(r, _var(r)).indices.size == 2


# -- split-and-merge ----------------------------------------------------------------------

def test_split_merge_finds_each_room_corner_and_the_scan_ends():
    r = ray_polygon(ROOM, ORIGIN, ROOM_BEARINGS)
    det = SplitMergeDetector(GAMMA)
    res = det.run(r, _var(r))
    corners = [int(i) for i in res.indices if i not in (0, r.size - 1)]
    assert res.indices[0] == 0 and res.indices[-1] == r.size - 1  # the turn is not closed
    assert len(corners) == 5 and _near(corners, ROOM_CORNERS)
    assert all(res.events[k].D is not None and res.events[k].D >= 3.0 for k in range(1, 6))
    # six lines (the wall through bearing 0 is cut by the scan's start) on the room's walls
    assert len(det.lines) == 6
    for line in det.lines:
        n = np.array([math.cos(line.angle), math.sin(line.angle)])
        walls = [abs(n @ (a - ORIGIN) - line.radius) + abs(n @ (b - ORIGIN) - line.radius)
                 for a, b in zip(ROOM, np.roll(ROOM, -1, axis=0))]
        # exact, but for the corner sample that the split gave to the next wall
        assert min(walls) < 2e-3
        assert np.all(np.diff(line.indices) > 0)


def test_split_merge_on_a_jump_gives_the_ends_of_both_lines():
    r, jump = _jump(5.0, 9.0)
    res = SplitMergeDetector(GAMMA).run(r, _var(r))
    assert res.indices.tolist() == [0, jump - 1, jump, r.size - 1]
    assert all(e.D is None for e in res.events)
    b = np.arange(-240, 240) * GAMMA
    r = plane_ranges(8.0, 0.0, b)
    assert SplitMergeDetector(GAMMA).run(r, _var(r)).indices.tolist() == [0, r.size - 1]


def test_split_merge_merges_what_noise_split_and_drops_short_lines():
    rng = np.random.default_rng(11)
    b = np.arange(-240, 240) * GAMMA
    r = plane_ranges(10.0, 0.0, b)
    r[300] -= 0.5  # one outlier point: filtered
    r[500:503] -= 0.3  # a 3-sample box in front: split off, too short to be a line
    noisy = r + rng.normal(0, 0.01, r.size)
    det = SplitMergeDetector(GAMMA)
    res = det.run(noisy, _var(r, 0.01))
    assert all(300 not in line.indices for line in det.lines)
    # the pieces noise made are merged, and so are the two sides of the box: the
    # package merges consecutive collinear lines whatever the gap between them
    assert len(det.lines) == 1
    assert res.indices.tolist() == [0, r.size - 1]
    assert not set(range(500, 503)) & set(det.lines[0].indices)
    unmerged = SplitMergeDetector(GAMMA, min_split_dist=0.02, gate=1e-9)
    unmerged.run(noisy, _var(r, 0.01))
    assert len(unmerged.lines) > 1  # with no merging, the pieces stay
    # 2.5 cm of noise splits a wall; the package's understated covariance keeps more
    # of the pieces apart than the Fisher covariance does
    counts = {"fisher": 0, "package": 0}
    for seed in range(5):
        wall = plane_ranges(6.0, 0.0, np.arange(-200, 200) * GAMMA) + np.random.default_rng(seed).normal(0, 0.025, 400)
        for cov in counts:
            det = SplitMergeDetector(GAMMA, covariance=cov)
            det.run(wall, _var(wall, 0.025))
            counts[cov] += len(det.lines)
    assert counts["fisher"] < counts["package"]


def test_weighted_line_fit_recovers_the_line_and_a_sane_covariance():
    rng = np.random.default_rng(2)
    phi = np.radians(20.0) + np.arange(200) * GAMMA
    r_true = plane_ranges(6.0, np.radians(-2.0), phi)
    rhos, alphas = [], []
    for _ in range(200):
        rho, alpha, cov = fit_line(r_true + rng.normal(0, 0.02, phi.size), phi, np.full(phi.size, 4e-4), 1e-8)
        rhos.append(rho)
        alphas.append(alpha)
    assert np.mean(rhos) == pytest.approx(6.0, abs=2e-3)
    assert np.mean(alphas) == pytest.approx(np.radians(-2.0), abs=1e-3)
    # the reported covariance matches the spread of repeated fits within sampling error
    assert np.var(rhos) == pytest.approx(cov[0, 0], rel=0.3)
    assert np.var(alphas) == pytest.approx(cov[1, 1], rel=0.3)
    # the package's formulas: each parameter's variance as if the other were known
    _, _, cov_package = fit_line(r_true, phi, np.full(phi.size, 4e-4), 1e-8, covariance="package")
    assert cov_package[1, 1] < cov[1, 1] / 3


def test_split_and_merge_function_needs_enough_points():
    r = np.full(9, 5.0)
    assert split_and_merge(r, _var(r), GAMMA, np.ones(9, bool)) == []


# -- the whole-scan stream interface ------------------------------------------------------

@pytest.mark.parametrize("name", WHOLE)
def test_whole_scan_baselines_buffer_the_stream(name):
    r = ray_polygon(ROOM, ORIGIN, ROOM_BEARINGS)
    r[[40, 41, 900]] = [np.nan, np.inf, 0.0]
    v = _var(r)
    det = BASELINES[name](GAMMA, range_min=0.1)
    online = det.feed(r[:700], v[:700]) + [det.update(z, s) for z, s in zip(r[700:], v[700:])]
    online = [e for e in online if e is not None]
    assert [e.kind for e in online] == ["gap", "resume", "gap", "resume"]
    assert det.samples_seen == r.size
    res = det.end_scan()
    assert det.samples_seen == 0  # the next scan starts at 0
    assert [repr(e) for e in res.of_kind("gap", "resume")] == [repr(e) for e in online]  # NaN ranges
    assert res.indices.tolist() == [e.index for e in res.features]
    assert res.indices.size > 0 and [e.index for e in res.events] == sorted(e.index for e in res.events)
    again = BASELINES[name](GAMMA, range_min=0.1).run(r, v)
    assert repr(again.events) == repr(res.events) and np.array_equal(again.D, res.D, equal_nan=True)


# -- bad input (as tests/unit/gradedge/test_bad_input.py for the core) ----------------------------------

special = st.sampled_from([math.nan, math.inf, -math.inf, -1.0, 0.0, 1e-300, 1e300, 1.7e308, 200.0])
ranges = st.one_of(st.floats(0.5, 60.0), special, st.floats(allow_nan=True, allow_infinity=True))
variances = st.one_of(st.floats(1e-8, 1e-2), st.sampled_from([0.0, -1e-4, math.nan, math.inf, 1e300]),
                      st.floats(allow_nan=True, allow_infinity=True))


@pytest.mark.parametrize("name", NAMES)
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_random_scans_never_raise_nor_leak_nan(name, data):
    n = 300
    b = np.arange(n) * GAMMA
    # a wall with a corner and a jump, so that every baseline has features to find
    r = np.where(b < 0.4, plane_ranges(10.0, 0.3, b), plane_ranges(6.0, 1.4, b))
    r[200:] += 3.0
    v = np.full(n, 1e-4)
    n_bad = data.draw(st.integers(0, 30))
    for i, (z, var) in zip(data.draw(st.lists(st.integers(0, n - 1), min_size=n_bad, max_size=n_bad)),
                           data.draw(st.lists(st.tuples(ranges, variances), min_size=n_bad, max_size=n_bad))):
        r[i], v[i] = z, var
    range_max = data.draw(st.sampled_from([math.inf, 80.0]))
    res = BASELINES[name](GAMMA, range_max=range_max).run(r, v)
    valid = np.isfinite(r) & (r >= 0.0) & (r <= range_max) & np.isfinite(v) & (v > 0)
    gated = res.phase > 0
    assert not np.any(gated & ~valid)
    for arr in (res.D, res.lower, res.upper, res.d_minus, res.d_plus):
        assert not np.any(np.isnan(arr[gated]))
    assert np.all(res.D[gated] >= 0.0)
    assert not np.any(~np.isnan(res.D) & ~valid)
    assert {e.index for e in res.of_kind("gap")} == {i for i in range(1, n) if not valid[i] and valid[i - 1]}
    assert {e.index for e in res.of_kind("resume")} == {i for i in range(1, n) if valid[i] and not valid[i - 1]}
    assert all(valid[i] for i in res.indices)
    assert np.all(np.diff(res.indices) > 0)
    for e in res.features:
        assert e.D is None or (math.isfinite(e.D) and e.D >= 0.0)
        assert math.isfinite(e.range)


@pytest.mark.parametrize("name", NAMES)
@settings(max_examples=30, deadline=None)
@given(stream=st.lists(st.tuples(ranges, variances), min_size=0, max_size=60))
def test_fully_random_streams_never_raise(name, stream):
    det = BASELINES[name](GAMMA)
    for z, var in stream:
        event = det.update(z, var)
        assert event is None or event.kind in ge.EVENT_KINDS
        if event is not None and event.D is not None:
            assert math.isfinite(event.D)
    if isinstance(det, ScanDetector):
        res = det.end_scan()
        assert all(e.D is None or math.isfinite(e.D) for e in res.events)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("kwargs,param", [
    ({"angle_increment": 0.0}, "angle_increment"),
    ({"angle_increment": math.pi / 6}, "angle_increment"),
    ({"angle_increment": math.nan}, "angle_increment"),
    ({"angle_increment": "fast"}, "angle_increment"),
    ({"gate": 0.0}, "gate"),
    ({"gate": -9.0}, "gate"),
    ({"gate": math.inf}, "gate"),
    ({"gate": "high"}, "gate"),
    ({"range_min": 5.0, "range_max": 5.0}, "range_max"),
    ({"range_min": -1.0}, "range_min"),
    ({"range_max": math.nan}, "range_max"),
])
def test_bad_common_parameters_are_named(name, kwargs, param):
    args = {"angle_increment": GAMMA, **kwargs}
    with pytest.raises(ValueError, match=param):
        BASELINES[name](args.pop("angle_increment"), **args)


@pytest.mark.parametrize("name,kwargs,param", [
    ("range_jump", {"relative": "yes"}, "relative"),
    ("range_jump", {"relative": True, "gate": 1.0}, "gate"),
    ("breakpoint", {"incidence_limit": GAMMA / 2}, "incidence_limit"),
    ("breakpoint", {"incidence_limit": 2.0}, "incidence_limit"),
    ("breakpoint", {"incidence_limit": math.nan}, "incidence_limit"),
    ("breakpoint", {"sigma_factor": -1.0}, "sigma_factor"),
    ("curvature", {"neighbours": 0}, "neighbours"),
    ("curvature", {"neighbours": 2.5}, "neighbours"),
    ("curvature", {"sectors_per_turn": True}, "sectors_per_turn"),
    ("curvature", {"max_sharp": 0}, "max_sharp"),
    ("curvature", {"occlusion_gap": -0.3}, "occlusion_gap"),
    ("curvature", {"max_incidence": math.pi / 2}, "max_incidence"),
    ("curvature", {"neighbour_gap": math.inf}, "neighbour_gap"),
    ("split_merge", {"min_line_points": 1}, "min_line_points"),
    ("split_merge", {"min_split_dist": 0.0}, "min_split_dist"),
    ("split_merge", {"outlier_dist": math.nan}, "outlier_dist"),
    ("split_merge", {"max_line_gap": "wide"}, "max_line_gap"),
    ("split_merge", {"bearing_std_dev": 0.0}, "bearing_std_dev"),
    ("split_merge", {"range_std_dev": -0.02}, "range_std_dev"),
    ("split_merge", {"least_sq_angle_thresh": 0.0}, "least_sq_angle_thresh"),
    ("split_merge", {"covariance": "exact"}, "covariance"),
])
def test_bad_own_parameters_are_named(name, kwargs, param):
    with pytest.raises(ValueError, match=param):
        BASELINES[name](GAMMA, **kwargs)


@pytest.mark.parametrize("name", NAMES)
def test_bad_arrays_raise_value_error(name):
    det = BASELINES[name](GAMMA)
    with pytest.raises(ValueError, match="same length"):
        det.feed(np.ones(5), np.ones(4))
    with pytest.raises(ValueError, match="1-D"):
        det.run(np.ones((3, 3)), np.ones((3, 3)))
    with pytest.raises(ValueError, match="must be numbers"):
        det.update("far", 1.0)
    assert det.samples_seen == 0
    empty = det.run(np.array([]), np.array([]))
    assert empty.indices.size == 0 and empty.events == [] and empty.D.shape == (0,)


def test_breakpoint_default_incidence_limit_fits_a_coarse_scanner():
    """A default the caller never set must not make a valid increment fail (issue 14)."""
    import math

    r = np.full(50, 5.0)
    res = ge.detect(r, np.full(50, 1e-4), 0.5, detector="breakpoint")
    assert res.indices.size == 0
    assert ge.make_detector("breakpoint", 0.5).incidence_limit == pytest.approx((0.5 + math.pi / 2) / 2)
    assert ge.make_detector("breakpoint", 0.004).incidence_limit == math.radians(10.0)
    with pytest.raises(ValueError, match="incidence_limit"):
        ge.make_detector("breakpoint", 0.5, incidence_limit=math.radians(10.0))


def test_random_control_strengths_are_uniform_and_do_not_move_its_features():
    n, rate = 2000, 0.05
    ranges, variances = np.full(n, 5.0), np.full(n, 1e-4)
    res = ge.detect(ranges, variances, 0.01, detector="random", rate=rate, seed=[3, 1])
    # one draw of the main stream per valid sample decides the firing, as documented;
    # the strengths come from a stream of their own
    fire = np.random.default_rng([3, 1]).random(n) < rate
    fire[0] = False  # the first sample carries the resume, never a feature
    assert res.indices.tolist() == np.flatnonzero(fire).tolist()
    strengths = np.array([e.strength for e in res.events if e.kind == "random"])
    assert strengths.size == fire.sum() > 50
    assert np.all((strengths >= 0.0) & (strengths < 1.0)) and len(set(strengths.tolist())) == strengths.size
    assert [e.strength for e in ge.detect(ranges, variances, 0.01, detector="random", rate=rate,
                                          seed=[3, 1]).events] == [e.strength for e in res.events]


def test_event_strength_is_D_or_nan():
    from gradedge.events import Event

    assert Event(3, "jump", 2.5, 1.0, 4.0, 2, 4.0, 3, 4.0).strength == 2.5
    assert math.isnan(Event(3, "line_end", None, 1.0, 4.0, 2, 4.0, 3, 4.0).strength)
