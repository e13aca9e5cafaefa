"""The compiled unscented kernel (kind "unscented" of gradedge._kernel) against the
Python UnscentedGradientDetector, bit for bit: events field by field and every trace
float by its bits, as tests/unit/gradedge/test_kernel.py does for the gradient and planar kinds; and
its two steps on one input (the eigensolvers of gradedge.eigen3 and _predict) on
fuzzed near-degenerate covariances.  The kernel never calls back into Python.  The
C-side tests skip when the extension is not built."""

import math
import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import gradedge as ge
import gradedge.eigen3 as eigen3
import gradedge.stream as gdet
import gradedge.unscented as gun
from tests.helpers import ray_polygon, examples
from tests.unit.gradedge.test_kernel import (GAMMA, _spliced, assert_same_events, assert_same_result, limits,
                               noisy_wall, ranges, variances)

U = ge.UnscentedGradientDetector
RULES = ["both", "nearer"]
_needs_c_built = pytest.mark.skipif(gdet._kernel is None,
                                    reason="gradedge._kernel is not built (no C compiler at install)")


def needs_c(test):
    """A check of the compiled path against the Python reference: twin (make test runs it,
    make test-quick does not: pyproject.toml), skipped where the extension is not built."""
    return pytest.mark.twin(_needs_c_built(test))


def compare_run(rule, r, v, gamma=GAMMA, **config):
    py, c = U(gamma, update=rule, kernel="python", **config), U(gamma, update=rule, kernel="c", **config)
    assert py.kernel == "python" and c.kernel == "c"
    a, b = py.run(r, v), c.run(r, v)
    assert_same_result(a, b)
    return a


def test_kernel_choice():
    assert U(GAMMA).kernel == ge.KERNEL
    assert U(GAMMA, kernel="python").kernel == "python"

    class Weighted(U):  # a weighted centre point: Python only
        kappa = 1.0

    assert Weighted(GAMMA).kernel == "python"

    class Tweaked(U):
        def _principal_axes(self, P):
            return super()._principal_axes(P)

    assert Tweaked(GAMMA).kernel == "python"
    if gdet._kernel is not None:
        with pytest.raises(ValueError, match="kappa"):
            Weighted(GAMMA, kernel="c")
        with pytest.raises(ValueError, match="_principal_axes"):
            Tweaked(GAMMA, kernel="c")


@pytest.mark.slow
@needs_c
@pytest.mark.parametrize("rule", RULES)
@pytest.mark.parametrize("sigma", [0.002, 0.01, 0.03])
def test_noisy_wall_stream(rule, sigma, monkeypatch):
    calls = []
    original = U._predict
    monkeypatch.setattr(U, "_predict", lambda self, *a: calls.append(1) or original(self, *a))
    z, v = noisy_wall(6_000, sigma, 1)  # 15 periods of the wall (tests/unit/gradedge/test_kernel.py)
    c = U(GAMMA, update=rule, kernel="c", gate=9.0)
    monkeypatch.undo()
    res = compare_run(rule, z, v, gate=9.0)
    assert len(res.of_kind("gap")) > 12
    b = c.run(z, v)
    assert_same_result(res, b)
    assert not calls  # the C side never calls the Python step (it once did for repeated eigenvalues)


def wall_ring(n, sigma, seed=0):
    """A wall ring seen from its centre: n beams over the full turn at 10 m (σ m noise),
    whose P keep (nearly) repeated eigenvalues all along the track."""
    rng = np.random.default_rng(seed)
    r = np.full(n, 10.0) + (rng.normal(0.0, sigma, n) if sigma else 0.0)
    return r, np.full(n, 1e-4), 2.0 * math.pi / n


@pytest.mark.slow
@needs_c
@pytest.mark.parametrize("rule", RULES)
@pytest.mark.parametrize("n", [1440, 3600, 7200])
@pytest.mark.parametrize("sigma", [0.0, 0.005])
def test_wall_rings(n, sigma, rule):
    r, v, gamma = wall_ring(n, sigma)
    res = compare_run(rule, r, v, gamma)
    assert np.count_nonzero(res.phase == 2) > n // 2  # tracked, not restarted sample by sample
    # and ge.detect (its own detector) on the compiled kernel gives the reference's run
    # (the Python run once: it costs 30-70 µs a sample here)
    assert_same_result(res, ge.detect(r, v, gamma, detector="unscented", update=rule, kernel="c"))


@needs_c
def test_wall_rings_take_the_repeated_eigenvalue_path():
    # The streams above exercise tridiagonal_ql, not just the closed form: on a third of
    # the samples of the noiseless 3600-beam ring the closed form declines.
    r, v, gamma = wall_ring(3600, 0.0)
    det = U(gamma, kernel="python")
    declined = []
    original = eigen3.tridiagonal_ql

    def counting(*a):
        declined.append(1)
        return original(*a)

    gun._eigh3_ql, saved = counting, gun._eigh3_ql
    try:
        det.run(r, v)
    finally:
        gun._eigh3_ql = saved
    assert len(declined) > r.size // 4


@needs_c
@pytest.mark.parametrize("rule", RULES)
def test_noisy_rooms_with_limits(rule):
    rng = np.random.default_rng(7)
    bearings = np.arange(1440) * GAMMA
    verts = np.array([[-8.0, -6.0], [12.0, -5.0], [10.0, 9.0], [-7.0, 7.0], [-9.0, 1.0]])
    for seed in range(6):
        origin = rng.uniform(-2, 2, 2)
        sigma = 0.01 * (1 + seed % 3)
        r = ray_polygon(verts, origin, bearings) + rng.normal(0, sigma, bearings.size)
        compare_run(rule, r, np.full(r.size, sigma**2), range_min=0.5, range_max=9.0 + seed)


@pytest.mark.slow
@needs_c
@pytest.mark.parametrize("rule", RULES)
def test_fr079(rule, fr079):
    import gradedge.io as gio

    scans = list(gio.open_scans(fr079))[::40]
    s0 = scans[0]
    py = U(s0.angle_increment, update=rule, kernel="python", range_min=s0.range_min, range_max=s0.range_max)
    c = U(s0.angle_increment, update=rule, kernel="c", range_min=s0.range_min, range_max=s0.range_max)
    features = 0
    for scan in scans:
        a, b = py.run(scan.ranges, scan.variances), c.run(scan.ranges, scan.variances)
        assert_same_result(a, b)
        features += a.indices.size
    assert features > 50
    py.reset(), c.reset()
    for scan in scans[::3]:
        assert_same_events(py.feed(scan.ranges, scan.variances), c.feed(scan.ranges, scan.variances))


@pytest.fixture(scope="module")
def simulated_scans(paper_scans):
    return list(paper_scans[:4])  # the first four poses of paper_outdoor (tests/conftest.py)


@needs_c
@pytest.mark.parametrize("rule", RULES)
def test_simulated_scans(simulated_scans, rule):
    for scan in simulated_scans:
        compare_run(rule, scan.ranges, scan.variances, scan.angle_increment, range_min=scan.range_min,
                    range_max=scan.range_max)


@pytest.mark.slow
@needs_c
@pytest.mark.parametrize("rule", RULES)
@settings(max_examples=examples(40), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_fuzzed_runs_are_identical(rule, data):
    r, v = _spliced(data)
    lo, hi = data.draw(limits)
    gate = data.draw(st.sampled_from([16.0, 1e-6, 4.0, 1e6]))
    compare_run(rule, r, v, range_min=lo, range_max=hi, gate=gate)


@needs_c
@pytest.mark.parametrize("rule", RULES)
@settings(max_examples=examples(40), deadline=None)
@given(stream=st.lists(st.tuples(ranges, variances), max_size=80), lim=limits)
def test_fuzzed_updates_are_identical(rule, stream, lim):
    py = U(GAMMA, update=rule, kernel="python", range_min=lim[0], range_max=lim[1])
    c = U(GAMMA, update=rule, kernel="c", range_min=lim[0], range_max=lim[1])
    a = [py.update(z, var) for z, var in stream]
    b = [c.update(z, var) for z, var in stream]
    assert [x is None for x in a] == [x is None for x in b]
    assert_same_events([x for x in a if x is not None], [x for x in b if x is not None])


@needs_c
def test_the_kernel_makes_no_python_step(monkeypatch):
    # Every Python step the kernel could reach raises; the C runs still equal the
    # Python class's (computed before), on a track-heavy wall, a wall ring and fr079-like
    # streams with restarts.
    streams = [noisy_wall(2000, 0.01, 4)[:2] + (GAMMA,), wall_ring(3600, 0.005)]
    want = [(U(g, kernel="python").run(z, v), U(g, kernel="python", update="nearer").run(z, v))
            for z, v, g in streams]

    def broken(*a, **k):
        raise RuntimeError("a Python step ran")

    for name in ("_predict", "_principal_axes", "_predict_numpy", "_sigma_point_prediction"):
        monkeypatch.setattr(U, name, broken)
    monkeypatch.setattr(gun, "_eigh3", broken)
    monkeypatch.setattr(gun, "_eigh3_ql", broken)
    monkeypatch.setattr(np.linalg, "eigh", broken)
    for (z, v, g), (both, nearer) in zip(streams, want):
        assert_same_result(U(g, kernel="c").run(z, v), both)
        assert_same_result(U(g, kernel="c", update="nearer").run(z, v), nearer)
        det = U(g, kernel="c")
        assert_same_events(det.feed(z[:700], v[:700]) + det.feed(z[700:], v[700:]), both.events)


def _bits(x):
    """The bytes of a (nested) tuple of floats, or None: signed zeros and NaNs count."""
    if x is None:
        return None
    flat = []

    def walk(t):
        for y in t:
            walk(y) if isinstance(y, tuple) else flat.append(y)

    walk(x)
    return struct.pack(f"{len(flat)}d", *flat)


unit = st.floats(-1.0, 1.0, allow_nan=False)
scale = st.sampled_from([1e-300, 1e-160, 1e-9, 1e-4, 1.0, 1e4, 1e150, 1e300])


@st.composite
def near_degenerate(draw):
    """The six entries of a symmetric P with (nearly) repeated eigenvalues: v I − c u uᵀ
    (a young track's P after one update: v twice, exactly in exact arithmetic), a
    rotated diag with close eigenvalues, or v I; then a few ulps of noise on some
    entries, and the scale."""
    kind = draw(st.sampled_from(["downdate", "rotated", "multiple"]))
    u = np.array([draw(unit), draw(unit), draw(unit)])
    if not np.linalg.norm(u) > 1e-3:
        u = np.array([0.6, -0.48, 0.64])
    u = u / np.linalg.norm(u)
    if kind == "downdate":
        A = np.eye(3) - draw(st.floats(0.0, 1.0)) * np.outer(u, u)
    elif kind == "rotated":
        gap = draw(st.sampled_from([0.0, 1e-16, 1e-13, 1e-10, 1e-7, 1e-6, 1e-5]))
        t = np.array([u, np.cross(u, [1.0, 0.0, 0.0] if abs(u[0]) < 0.9 else [0.0, 1.0, 0.0]), [0, 0, 0]])
        t[1] /= np.linalg.norm(t[1])
        t[2] = np.cross(t[0], t[1])
        A = t.T @ np.diag([1.0, 1.0 + gap, draw(st.floats(0.0, 2.0))]) @ t
    else:
        A = np.eye(3)
    a = [A[0, 0], A[0, 1], A[0, 2], A[1, 1], A[1, 2], A[2, 2]]
    for i in draw(st.lists(st.integers(0, 5), max_size=3)):
        a[i] = a[i] * (1.0 + draw(st.integers(-3, 3)) * 2.0**-52)
    s = draw(scale)
    return tuple(float(x) * s for x in a)


@needs_c
@settings(max_examples=examples(300), deadline=None)
@given(a=near_degenerate())
def test_fuzzed_near_degenerate_eigensolvers_are_identical(a):
    from gradedge import _kernel

    assert _bits(_kernel.eigh3(0, *a)) == _bits(eigen3.closed_form(*a))
    assert _bits(_kernel.eigh3(1, *a)) == _bits(eigen3.tridiagonal_ql(*a))


@needs_c
@pytest.mark.parametrize("which", ["minus", "plus"])
@settings(max_examples=examples(200), deadline=None)
@given(a=near_degenerate(), x=st.tuples(st.floats(0.5, 40.0), st.floats(0.5, 40.0), st.floats(0.5, 40.0)),
       var=st.sampled_from([1e-8, 1e-6, 1e-4, 1e-2]))
def test_fuzzed_near_degenerate_predictions_are_identical(which, a, x, var):
    # P as a track holds it: the entries scaled to a variance, then the full 3×3
    from gradedge import _kernel

    a00, a01, a02, a11, a12, a22 = (y / max(map(abs, a)) * var if max(map(abs, a)) else 0.0 for y in a)
    P = ((a00, a01, a02), (a01, a11, a12), (a02, a12, a22))
    det = U(GAMMA, kernel="python")
    assert _bits(_kernel.unscented_predict(which, x, P, det._c1, det._c2)) == _bits(det._predict(which, x, P))


def test_repeated_eigenvalues_go_to_the_ql_solver():
    """The closed form declines (returns None) for a P with repeated eigenvalues; the
    QL solver answers it, with orthonormal axes that reproduce P."""
    assert gun._eigh3(1.0, 1e-20, 0.0, 1.0, 0.0, 2.0) is None
    assert not math.isnan(gun._eigh3(3.0, 1.0, 0.5, 2.0, 0.2, 1.0)[0][0])
    a = (0.75, -0.25, 0.25, 0.75, 0.25, 0.75)  # I − ¾ u uᵀ, |u| = 1, u ∝ (1, −1, 1): ¼, 1, 1
    assert gun._eigh3(*a) is None
    eig = gun._eigh3_ql(*a)
    w = [p[0] for p in eig]
    V = np.array([p[1] for p in eig]).T
    np.testing.assert_allclose(w, [0.25, 1.0, 1.0], rtol=1e-15)
    np.testing.assert_allclose(V.T @ V, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(V @ np.diag(w) @ V.T, [[0.75, -0.25, 0.25], [-0.25, 0.75, 0.25], [0.25, 0.25, 0.75]],
                               atol=1e-15)


# ---- the kernel's two-at-once paths: both bounds of a sample in one call ---------------
# The "both" rule decomposes the two bounds' P interleaved (eigen3_closed_form2) and
# predicts them together; one P (the "nearer" rule, a new track) shares its sigma
# points.  Each bound must come out as the one-bound steps give it, whatever the other
# does: declines to the QL solver, is not finite, overflows the closed form.

@st.composite
def covariance(draw):
    """Six entries of a P: a near-degenerate one, a well-separated random one, or one
    the closed form cannot take (an entry of 1e300: its sums overflow; inf; NaN)."""
    kind = draw(st.sampled_from(["degenerate", "random", "huge", "inf", "nan"]))
    if kind == "degenerate":
        return draw(near_degenerate())
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    A = rng.normal(size=(3, 3))
    A = A @ A.T * 10.0 ** draw(st.integers(-8, 0))
    a = [A[0, 0], A[0, 1], A[0, 2], A[1, 1], A[1, 2], A[2, 2]]
    if kind != "random":
        a[draw(st.integers(0, 5))] = {"huge": 1e300, "inf": math.inf, "nan": math.nan}[kind]
    return tuple(float(x) for x in a)


def _pair_bits(pair):
    return tuple(_bits(x) for x in pair)


def full(a):
    a00, a01, a02, a11, a12, a22 = a
    return ((a00, a01, a02), (a01, a11, a12), (a02, a12, a22))


position = st.tuples(st.floats(0.5, 40.0), st.floats(0.5, 40.0), st.floats(0.5, 40.0))


@needs_c
@settings(max_examples=examples(300), deadline=None)
@given(a=covariance(), b=covariance())
def test_fuzzed_eigensolver_pairs_are_identical(a, b):
    from gradedge import _kernel

    assert _pair_bits(_kernel.eigh3_pair(a, b)) == (_bits(eigen3.closed_form(*a)), _bits(eigen3.closed_form(*b)))


@needs_c
def test_an_eigensolver_pair_with_one_declining_lane():
    from gradedge import _kernel

    apart = (3.0, 1.0, 0.5, 2.0, 0.2, 1.0)
    repeated = (0.75, -0.25, 0.25, 0.75, 0.25, 0.75)  # eigenvalues ¼, 1, 1: declined
    diagonal = (1.0, 0.0, 0.0, 2.0, 0.0, 3.0)  # done at the first stage
    assert eigen3.closed_form(*repeated) is None and eigen3.closed_form(*apart) is not None
    for a, b in [(apart, repeated), (repeated, apart), (diagonal, apart), (apart, diagonal), (repeated, repeated)]:
        assert _pair_bits(_kernel.eigh3_pair(a, b)) == (_bits(eigen3.closed_form(*a)), _bits(eigen3.closed_form(*b)))


@needs_c
@settings(max_examples=examples(300), deadline=None)
@given(pm=covariance(), pp=covariance(), xm=position, xp=position,
       share=st.sampled_from(["none", "P", "x and P"]), var=st.sampled_from([1e-8, 1e-4, 1e-2, None]))
def test_fuzzed_predictions_of_both_bounds_are_identical(pm, pp, xm, xp, share, var):
    from gradedge import _kernel

    if var is not None:  # P as a track holds it: scaled to a variance (where finite)
        pm, pp = ([y / max(map(abs, a)) * var if 0.0 < max(map(abs, a)) < math.inf else y for y in a]
                  for a in (pm, pp))
    Pm, Pp = full(pm), full(pp)
    if share != "none":
        Pp = Pm
    if share == "x and P":
        xp = xm
    det = U(GAMMA, kernel="python")
    want = (_bits(det._predict("minus", xm, Pm)), _bits(det._predict("plus", xp, Pp)))
    assert _pair_bits(_kernel.unscented_predict_both(xm, Pm, xp, Pp, det._c1, det._c2)) == want
    # and each alone, as the one-bound step computes it
    assert want == (_bits(_kernel.unscented_predict("minus", xm, Pm, det._c1, det._c2)),
                    _bits(_kernel.unscented_predict("plus", xp, Pp, det._c1, det._c2)))


def _declines_per_sample(r, v, gamma, rule):
    """(minus declined, plus declined) → samples, of the Python reference's closed form,
    per sample whose two bounds it decomposed apart."""
    seen = []
    det = U(gamma, update=rule, kernel="python")
    original = gun._eigh3

    def recording(*a):
        res = original(*a)
        seen.append(res is None)
        return res

    gun._eigh3, saved = recording, gun._eigh3
    try:
        calls = []
        predict = det._predict

        def tagged(which, x, P):
            calls.append((which, len(seen)))
            return predict(which, x, P)

        det._predict = tagged
        det.run(r, v)
    finally:
        gun._eigh3 = saved
    # calls[i] = (bound, closed-form calls before it): the closed-form calls of one
    # sample are its minus's, then its plus's (none where the plus reuses minus's axes)
    counts = {}
    marks = [n for _, n in calls] + [len(seen)]
    for i in range(len(calls) - 1):
        if calls[i][0] == "minus" and calls[i + 1][0] == "plus":
            m = seen[marks[i]:marks[i + 1]]
            p = seen[marks[i + 1]:marks[i + 2]]
            if len(m) == 1 and len(p) == 1:
                counts[(m[0], p[0])] = counts.get((m[0], p[0]), 0) + 1
    return counts


@needs_c
def test_the_both_rule_with_one_bound_declining_equals_the_reference():
    # The noiseless wall ring in "both": on many samples one bound's P has (nearly)
    # repeated eigenvalues (QL) and the other's not (the interleaved closed form runs
    # for both, then QL for one), on most both take the closed form.
    r, v, gamma = wall_ring(3600, 0.0)
    counts = _declines_per_sample(r, v, gamma, "both")
    assert counts.get((False, False), 0) > 1000
    assert counts.get((False, True), 0) + counts.get((True, False), 0) > 500
    compare_run("both", r, v, gamma)


@needs_c
@pytest.mark.parametrize("rule", RULES)
@pytest.mark.parametrize("seed", range(4))
def test_seeded_streams_with_absurd_values_are_identical(rule, seed):
    # A noisy wall with spikes of absurd ranges and variances (the bounds' P overflow,
    # one bound singular, the other not), NaN and inf, restarts: all in C, equal to Python.
    rng = np.random.default_rng(100 + seed)
    z, v = noisy_wall(3000, 0.01, seed)
    z, v = z.copy(), v.copy()
    idx = rng.choice(z.size, 60, replace=False)
    z[idx[:20]] = rng.choice([1e150, 1e300, 1e-300, math.inf, math.nan], 20)
    v[idx[20:40]] = rng.choice([1e150, 1e300, 1e-300, math.inf, 0.0], 20)
    z[idx[40:]] = z[idx[40:]] * rng.uniform(1.5, 3.0, 20)
    res = compare_run(rule, z, v)
    assert res.indices.size > 10


def _absurd_stream(n, seed):
    """A noisy wall with NaN gaps, and samples the stream rejects (inf, NaN, out of
    [range_min, range_max], variance 0 or inf) or that overflow a track (1e300 m)."""
    rng = np.random.default_rng(seed)
    z, v = noisy_wall(n, 0.01, seed)
    z, v = z.copy(), v.copy()
    idx = rng.choice(n, n // 25, replace=False)
    k = idx.size // 3
    z[idx[:k]] = rng.choice([1e150, 1e300, 1e-300, 0.01, 99.0, math.inf, -math.inf, math.nan], k)
    v[idx[k:2 * k]] = rng.choice([1e150, 1e300, 1e-300, math.inf, 0.0, math.nan], k)
    z[idx[2 * k:]] = z[idx[2 * k:]] * rng.uniform(1.5, 3.0, idx.size - 2 * k)
    return z, v


@needs_c
@pytest.mark.parametrize("rule", RULES)
def test_no_python_step_on_any_stream(rule, monkeypatch):
    # Every way a stream reaches the built-in detector (run, feed in chunks, update()
    # per sample, ring streams serial and in threads, with rejected samples, gaps,
    # overflowing tracks and sweep ends) runs in C: with every Python step broken the
    # events and traces are still the reference's (computed before).
    from gradedge.detector import GradientEdgeDetector
    from gradedge.multiring import ParallelRingStreams, RingStreams
    from gradedge.stream import Detector

    cfg = dict(update=rule, range_min=0.05, range_max=60.0)
    streams = [_absurd_stream(2400, s) for s in range(3)]
    want = [U(GAMMA, kernel="python", **cfg).run(z, v) for z, v in streams]
    rings_z, rings_v = np.array([z for z, _ in streams]), np.array([v for _, v in streams])
    incs = [GAMMA] * len(streams)

    def broken(*a, **k):
        raise RuntimeError("a Python step ran")

    for cls, names in ((U, ("_predict", "_principal_axes", "_predict_numpy", "_sigma_point_prediction")),
                       (GradientEdgeDetector, ("_predict", "_track", "_start_track")),
                       (Detector, ("_step", "_feature"))):
        for name in names:
            monkeypatch.setattr(cls, name, broken)
    monkeypatch.setattr(GradientEdgeDetector, "_carry", staticmethod(broken))
    monkeypatch.setattr(GradientEdgeDetector, "_update", staticmethod(broken))
    monkeypatch.setattr(gun, "_eigh3", broken)
    monkeypatch.setattr(gun, "_eigh3_ql", broken)
    monkeypatch.setattr(np.linalg, "eigh", broken)
    for (z, v), res in zip(streams, want):
        assert len(res.of_kind("gap")) > 20 and res.indices.size > 10
        assert_same_result(U(GAMMA, kernel="c", **cfg).run(z, v), res)
        det = U(GAMMA, kernel="c", **cfg)
        assert det.kernel == "c"
        assert_same_events(det.feed(z[:700], v[:700]) + det.feed(z[700:], v[700:]), res.events)
        det.reset()
        one = [det.update(a, b) for a, b in zip(z.tolist(), v.tolist())]
        assert_same_events([e for e in one if e is not None], res.events)
    serial = RingStreams("unscented", incs, **cfg)
    for _ in range(2):  # a second sweep starts afresh after end_sweep
        got = [a + b for a, b in zip(serial.feed(rings_z[:, :1000], rings_v[:, :1000]),
                                     serial.feed(rings_z[:, 1000:], rings_v[:, 1000:]))]
        assert serial.end_sweep() == [[] for _ in streams]
        for g, res in zip(got, want):
            assert_same_events(g, res.events)
    with ParallelRingStreams("unscented", incs, workers=2, mode="thread", **cfg) as par:
        for g, res in zip(par.feed(rings_z, rings_v), want):
            assert_same_events(g, res.events)
