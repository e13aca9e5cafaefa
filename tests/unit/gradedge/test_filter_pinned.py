"""The filter's equations pinned (issue 14, item 9).

Three layers:

1. The pure functions of :mod:`gradedge.model` (Eqs. 8–11, the EKF update, the
   footnote-4 carry) against a textbook Kalman filter written out here with numpy
   matrices (Joseph-form covariance update, matrix inverse of S) and against the
   scalar reading of Eqs. 8–9 case by case.
2. The detector classes (Python path and the default kernel) against a reference
   stream built from those pure functions: each trace row, each feature and, on the
   Python path, the state the class holds after every sample.
3. D recomputed from the traced d±, s±, z of every gated sample.

Each of the four mistakes listed in the issue (residual scaled in the update, the
wrong bound's s above the interval, the planar P₀₀ never updated, the carried
variance scaled) makes tests of layers 2 and 3 fail; the targeted tests at the end
pin each one on a constructed state as well.
"""

import functools
import math

import numpy as np
import pytest

import gradedge as ge
from gradedge import model
from tests.helpers import plane_ranges, ray_polygon
from tests.unit.gradedge.filter_reference import eq1, gradient_step, planar_step

GAMMA = np.radians(0.25)
KERNELS = ["python", "auto"]  # "auto" is the compiled kernel when it is built


def _spd(rng, n, scale=1e-4):
    A = rng.normal(0.0, math.sqrt(scale), (n, n))
    return A @ A.T + scale * 0.1 * np.eye(n)


# ---- 1. the pure functions against the textbook ----------------------------------------

def textbook_update(x, P, z, R, H):
    """A textbook linear Kalman measurement update, matrices throughout, Joseph form."""
    x = np.asarray(x, float).reshape(-1, 1)
    H = np.asarray(H, float).reshape(1, -1)
    R = np.array([[R]], float)
    y = np.array([[z]]) - H @ x  # innovation
    S = H @ P @ H.T + R  # innovation covariance
    K = P @ H.T @ np.linalg.inv(S)  # Kalman gain
    I_KH = np.eye(P.shape[0]) - K @ H
    return (x + K @ y).ravel(), I_KH @ P @ I_KH.T + K @ R @ K.T, S[0, 0]


@pytest.mark.parametrize("n", [2, 3])
def test_ekf_update_matches_the_textbook_joseph_form(n):
    rng = np.random.default_rng(100)
    H = np.eye(n)[-1]
    for _ in range(200):
        x = 10.0 + rng.normal(0.0, 0.1, n)
        P = _spd(rng, n, 10.0 ** rng.uniform(-6, -2))
        var = 10.0 ** rng.uniform(-6, -2)
        z = x[-1] + rng.normal(0.0, 0.05)
        x_ref, P_ref, S_ref = textbook_update(x, P, z, var, H)
        x_new, P_new = model.ekf_update(x, P, z, var)
        np.testing.assert_allclose(x_new, x_ref, rtol=1e-13)
        np.testing.assert_allclose(P_new, P_ref, rtol=1e-7, atol=1e-12 * np.abs(P).max())
        assert model.innovation_variance(P, var) == pytest.approx(S_ref, rel=1e-14)  # Eq. 10
        # the update moved the state: the residual was used, not skipped
        assert not np.allclose(x_new, x, rtol=1e-9)


def test_ekf_update_is_bayes_fusion_on_the_observed_range():
    """On the observed component the update is the product of two Gaussians."""
    rng = np.random.default_rng(101)
    x = np.array([10.0, 10.02, 10.05])
    P = _spd(rng, 3)
    var, z = 4e-4, 10.2
    x_new, P_new = model.ekf_update(x, P, z, var)
    p = P[2, 2]
    assert x_new[2] == pytest.approx((x[2] * var + z * p) / (p + var), rel=1e-14)
    assert P_new[2, 2] == pytest.approx(p * var / (p + var), rel=1e-12)
    # the unobserved components move along their covariance with x3: P[j,2]/p each
    np.testing.assert_allclose(x_new[:2] - x[:2], P[:2, 2] / p * (x_new[2] - x[2]), rtol=1e-12)
    np.testing.assert_allclose(P_new, P_new.T, rtol=0, atol=1e-20)


def test_ekf_update_is_vectorised_and_takes_another_observation_row():
    rng = np.random.default_rng(102)
    xs = 10.0 + rng.normal(0.0, 0.1, (5, 4, 3))
    Ps = np.stack([[_spd(rng, 3) for _ in range(4)] for _ in range(5)])
    zs = xs[..., 2] + rng.normal(0.0, 0.01, (5, 4))
    vs = np.full((5, 4), 1e-4)
    x_new, P_new = model.ekf_update(xs, Ps, zs, vs)
    assert x_new.shape == (5, 4, 3) and P_new.shape == (5, 4, 3, 3)
    for i, j in np.ndindex(5, 4):
        x_ref, P_ref, _ = textbook_update(xs[i, j], Ps[i, j], zs[i, j], vs[i, j], [0, 0, 1])
        np.testing.assert_allclose(x_new[i, j], x_ref, rtol=1e-13)
        np.testing.assert_allclose(P_new[i, j], P_ref, rtol=1e-7, atol=1e-16)
    H = np.array([0.0, 1.0, 0.0])
    x_ref, P_ref, _ = textbook_update(xs[0, 0], Ps[0, 0], 10.3, 1e-4, H)
    x_new, P_new = model.ekf_update(xs[0, 0], Ps[0, 0], 10.3, 1e-4, C_obs=H)
    np.testing.assert_allclose(x_new, x_ref, rtol=1e-13)
    np.testing.assert_allclose(P_new, P_ref, rtol=1e-7, atol=1e-16)
    with pytest.raises(ValueError, match="C must have shape"):
        model.ekf_update(xs[0, 0], Ps[0, 0], 10.3, 1e-4, C_obs=[0.0, 1.0])


def _innovation_by_cases(z, d_minus, d_plus, s_minus, s_plus):
    """Eqs. 8–11 read case by case, on floats."""
    bounds = [(d_minus, s_minus, 0), (d_plus, s_plus, 1)]
    (lo, s_lo, i_lo), (hi, s_hi, i_hi) = sorted(bounds, key=lambda b: (b[0], b[2]))
    if z < lo:
        v, s, i = lo - z, s_lo, i_lo
    elif z > hi:
        v, s, i = z - hi, s_hi, i_hi
    elif z - lo <= hi - z:
        v, s, i = 0.0, s_lo, i_lo
    else:
        v, s, i = 0.0, s_hi, i_hi
    return v, s, v * v / s, i


def test_innovation_on_worked_examples():
    # minus is the lower bound: 10.0 (s 1e-4), plus the upper: 10.2 (s 4e-4)
    cases = [
        (9.9, 0.1, 1e-4, 100.0, 0),  # below: distance to the lower bound, its s
        (10.5, 0.3, 4e-4, 225.0, 1),  # above: distance to the upper bound, its s
        (10.05, 0.0, 1e-4, 0.0, 0),  # inside, nearer the lower bound
        (10.15, 0.0, 4e-4, 0.0, 1),  # inside, nearer the upper bound
        (10.1, 0.0, 1e-4, 0.0, 0),  # midway: ties go to the lower bound
    ]
    for z, v, s, D, nearer in cases:
        got = model.innovation(z, 10.0, 10.2, 1e-4, 4e-4)
        assert got[0] == pytest.approx(v, abs=1e-12) and got[1] == s and got[3] == nearer
        assert got[2] == pytest.approx(D, rel=1e-9)
        # the same with the bounds' roles swapped (d⁻ above d⁺: Δ of the other sign)
        got = model.innovation(z, 10.2, 10.0, 4e-4, 1e-4)
        assert got[0] == pytest.approx(v, abs=1e-12) and got[1] == s and got[3] == 1 - nearer
        assert got[2] == pytest.approx(D, rel=1e-9)


def test_innovation_matches_the_case_by_case_reading_on_random_input():
    rng = np.random.default_rng(103)
    n = 2000
    z = 10.0 + rng.normal(0.0, 0.2, n)
    d_m, d_p = 10.0 + rng.normal(0.0, 0.1, n), 10.0 + rng.normal(0.0, 0.1, n)
    d_p[:50] = d_m[:50]  # equal bounds: a plane
    s_m, s_p = 10.0 ** rng.uniform(-5, -2, n), 10.0 ** rng.uniform(-5, -2, n)
    v, s, D, nearer = model.innovation(z, d_m, d_p, s_m, s_p)
    assert v.shape == s.shape == D.shape == nearer.shape == (n,)
    for i in range(n):
        ref = _innovation_by_cases(z[i], d_m[i], d_p[i], s_m[i], s_p[i])
        assert (v[i], s[i], nearer[i]) == ref[:2] + (ref[3],)
        assert D[i] == pytest.approx(ref[2], rel=1e-15)
    assert 0.1 < np.mean(v == 0.0) < 0.5 and np.all(v >= 0.0)  # all three cases drawn


def test_innovation_with_singular_bounds():
    # the plus bound singular (footnote 4): the gate runs from d⁻ to the maximum range
    v, s, D, nearer = model.innovation([9.5, 10.5, 50.0], 10.0, np.inf, 1e-2, np.nan)
    np.testing.assert_allclose(v, [0.5, 0.0, 0.0])
    np.testing.assert_array_equal(s, [1e-2] * 3)
    np.testing.assert_allclose(D, [25.0, 0.0, 0.0])
    np.testing.assert_array_equal(nearer, [0, 0, 0])
    v, s, D, nearer = model.innovation(9.0, np.inf, 10.0, np.nan, 1e-2)
    assert (float(v), float(s), float(D), int(nearer)) == (1.0, 1e-2, pytest.approx(100.0), 1)
    # both singular: the whole range, no innovation
    v, s, D, nearer = model.innovation(3.0, np.inf, np.inf, np.nan, np.nan)
    assert float(v) == 0.0 and float(D) == 0.0 and math.isnan(s) and int(nearer) == -1


def test_carry_shifts_z_in_with_its_own_variance():
    rng = np.random.default_rng(104)
    x = np.array([10.0, 10.1, 10.2])
    P = _spd(rng, 3)
    x_new, P_new = model.carry(x, P, 12.5, 3e-3)
    np.testing.assert_array_equal(x_new, [10.1, 10.2, 12.5])
    expected = np.zeros((3, 3))
    expected[:2, :2] = P[1:, 1:]
    expected[2, 2] = 3e-3
    np.testing.assert_array_equal(P_new, expected)
    x2, P2 = model.carry(x[:2], P[:2, :2], 12.5, 3e-3)  # the planar filter's two states
    np.testing.assert_array_equal(x2, [10.1, 12.5])
    np.testing.assert_array_equal(P2, [[P[1, 1], 0.0], [0.0, 3e-3]])


@pytest.mark.parametrize("which", ["minus", "plus"])
def test_predict_is_eqs_6_and_7(which):
    rng = np.random.default_rng(105)
    x = plane_ranges(10.0, 0.4, np.arange(3) * GAMMA) + rng.normal(0.0, 0.005, 3)
    P = _spd(rng, 3)
    xp, Pp = model.predict(which, x, P, GAMMA)
    F = model.F_minus if which == "minus" else model.F_plus
    J = model.jacobian_minus(x, GAMMA) if which == "minus" else model.jacobian_plus(x, GAMMA)
    np.testing.assert_array_equal(xp, F(x, GAMMA))
    np.testing.assert_allclose(Pp, J @ P @ J.T, rtol=1e-14)
    np.testing.assert_array_equal(xp[:2], x[1:])  # the shift of Eq. 4


# ---- 2. a reference stream from the pure functions (filter_reference.py) -----------------

def _class_state(det):
    """The state a Python-path detector holds, in the reference's form."""
    if isinstance(det, ge.PlanarEdgeDetector):
        est = None if det._x is None else (np.array(det._x), np.array(det._P))
        return est, det._start
    as_arrays = (lambda e: None if e is None else (np.array(e[0]), np.array(e[1])))
    return as_arrays(det._minus), as_arrays(det._plus), list(det._start)


def _assert_state_equal(got, ref, where):
    if len(got) == 2:
        pairs = [(got[0], ref[0])]  # planar: (est, start)
        assert (got[1] is None) == (ref[1] is None), where
    else:
        pairs = [(got[0], ref[0]), (got[1], ref[1])]
        assert got[2] == ref[2], where
    for g, r in pairs:
        assert (g is None) == (r is None), where
        if g is None:
            continue
        _assert_close(g[0], r[0], 1e-12, 0.0, f"x at {where}")
        _assert_close(g[1], r[1], 1e-7, 1e-9 * np.abs(r[1]).max(), f"P at {where}")


def _assert_close(got, ref, rtol, atol, msg):
    """``np.testing.assert_allclose``'s test (|got − ref| <= atol + rtol |ref|, NaNs
    equal), its message only when it fails: it runs on every sample of every stream."""
    got, ref = np.asarray(got, dtype=float), np.asarray(ref, dtype=float)
    if got.shape == ref.shape and np.all((np.abs(got - ref) <= atol + rtol * np.abs(ref)) |
                                         (np.isnan(got) & np.isnan(ref))):
        return
    np.testing.assert_allclose(got, ref, rtol=rtol, atol=atol, err_msg=msg)


def _assert_rows_equal(got, ref, name, drift=False):
    """Trace rows ((N, 8): D, lower, upper, d_minus, d_plus, s_minus, s_plus, phase) against
    the reference's, row by row, at once.  One step from the same state they agree to
    rounding; a free-running reference (``drift``) accumulates the rounding of the less
    linear d⁺ filter along a track, measured up to ~2e-6 in D, ~4e-8 relative in the
    ranges and ~7e-8 in the variances on these streams.  Names the first sample that
    fails."""
    got, ref = np.asarray(got, float), np.asarray(ref, float)
    nan_differs = np.isnan(got) != np.isnan(ref)
    if nan_differs.any():
        k = int(np.flatnonzero(nan_differs.any(axis=1))[0])
        raise AssertionError(f"trace NaNs at {name} sample {k}: {got[k]!r} != {ref[k]!r}")
    ok = ~np.isnan(ref)
    if drift:
        rtol, atol_D = np.array([1e-5, 1e-7, 1e-7, 1e-7, 1e-7, 1e-6, 1e-6, 0.0]), 1e-5
    else:
        rtol, atol_D = np.array([1e-9, 1e-12, 1e-12, 1e-12, 1e-12, 1e-10, 1e-10, 0.0]), 1e-9
    atol = np.zeros(ref.shape)
    atol[:, 0] = atol_D
    # the bounds' scale in each row (lower − √gate √s may cancel to near 0); a row of NaN
    # bounds has none and needs none
    scale = np.where(ok[:, 1:5], np.abs(ref[:, 1:5]), -np.inf).max(axis=1, initial=-np.inf)
    atol[:, 1:5] = rtol[1:5] * np.where(np.isfinite(scale), scale, 0.0)[:, None]
    bad = ok & ~(np.abs(got - ref) <= atol + rtol * np.abs(ref))
    if bad.any():
        k = int(np.flatnonzero(bad.any(axis=1))[0])
        raise AssertionError(f"trace at {name} sample {k}: {got[k][bad[k]]!r} != {ref[k][bad[k]]!r} "
                             f"(columns {np.flatnonzero(bad[k])})")


def _streams():
    """(name, ranges, variances, config): each sample has its own variance."""
    rng = np.random.default_rng(110)
    out = []
    b = np.arange(-300, 300) * GAMMA
    r = plane_ranges(10.0, 1.0, b)
    sigma = 0.004 + 0.002 * rng.random(r.size)
    z = r + rng.normal(0.0, sigma)
    z[[200, 201]] = [np.nan, np.inf]  # a gap: the track ends and restarts
    out.append(("plane", z, sigma**2, {"gate": 9.0}))
    bearings = np.arange(1440) * GAMMA
    verts = np.array([[-8.0, -6.0], [12.0, -5.0], [10.0, 9.0], [-7.0, 7.0], [-9.0, 1.0]])
    r = ray_polygon(verts, [1.0, 0.5], bearings)
    sigma = 0.01 * (1.0 + 0.5 * rng.random(r.size))
    out.append(("room", r + rng.normal(0.0, sigma), sigma**2, {"range_max": 12.0}))
    n = 1500
    saw = 10.0 + 0.05 * np.abs((np.arange(n) % 40) - 20) / 20
    out.append(("sawtooth", saw + rng.normal(0.0, 0.003, n), np.full(n, 0.003**2), {}))
    # huge noise on random ranges: singular bounds (footnote 4), one or both at once
    sigma = rng.uniform(1.0, 2.0, 2000)
    out.append(("singular", rng.uniform(2.0, 30.0, 2000), sigma**2, {"range_max": 40.0}))
    return out


STREAMS = _streams()
STREAM_IDS = [s[0] for s in STREAMS]
VARIANTS = [(ge.GradientEdgeDetector, {"update": "both"}, gradient_step),
            (ge.GradientEdgeDetector, {"update": "nearer"}, gradient_step),
            (ge.PlanarEdgeDetector, {}, planar_step)]
VARIANT_IDS = ["gradient-both", "gradient-nearer", "planar"]


def _make(cls, kw, config, kernel):
    det = cls(GAMMA, kernel=kernel, **kw, **config)
    cfg = {"gamma": GAMMA, "gate": det.gate, "range_min": det.range_min, "range_max": det.range_max,
           "update": kw.get("update")}
    return det, cfg


def _empty(step):
    return (None, None, []) if step is gradient_step else (None, None)


@pytest.mark.parametrize("cls,kw,step", VARIANTS, ids=VARIANT_IDS)
@pytest.mark.parametrize("name,z,var,config", STREAMS, ids=STREAM_IDS)
def test_python_class_holds_the_reference_state_after_every_sample(cls, kw, step, name, z, var, config):
    """Sample by sample: from the state the class holds, the pure functions give the
    next state it holds, the trace row it writes and the feature it notes."""
    det, cfg = _make(cls, kw, config, "python")
    counts = {"updates": 0, "features": 0, "singular": 0}
    rows, ref_rows = [], []
    for k, (zk, vk) in enumerate(zip(z.tolist(), var.tolist())):
        before = _class_state(det)
        ref_state, ref_row, ref_feature = step(before, zk, vk, cfg)
        event, row = det._step(zk, vk)
        where = f"{name} sample {k}"
        assert (event is not None and event.kind == "gradient") == ref_feature, where
        rows.append(row)
        ref_rows.append(ref_row)
        _assert_state_equal(_class_state(det), ref_state, where)
        counts["features"] += ref_feature
        counts["updates"] += ref_row[7] == 2.0 and not ref_feature
        counts["singular"] += ref_row[7] == 2.0 and (math.isnan(ref_row[5]) or math.isnan(ref_row[6]))
    _assert_rows_equal(rows, ref_rows, name)  # each row from the state both held before it
    assert counts["updates"] > (0.3 if name == "singular" else 0.5) * z.size
    assert counts["features"] >= (3 if name == "room" else 1 if name in ("singular", "sawtooth") else 0)
    if name == "singular" and cls is ge.GradientEdgeDetector:
        assert counts["singular"] > 20  # the carry is exercised


@functools.lru_cache(maxsize=None)
def _free_running(name, variant):
    """The reference run on its own state from the first sample of stream ``name`` with
    ``VARIANTS[variant]``: (trace rows, feature indices); the same for either kernel's test,
    so computed once per process."""
    _, z, var, config = next(s for s in STREAMS if s[0] == name)
    cls, kw, step = VARIANTS[variant]
    _, cfg = _make(cls, kw, config, "python")
    state, rows, features = _empty(step), [], []
    for k, (zk, vk) in enumerate(zip(z.tolist(), var.tolist())):
        state, ref_row, ref_feature = step(state, zk, vk, cfg)
        rows.append(ref_row)
        if ref_feature:
            features.append(k)
    return tuple(rows), tuple(features)


# the compiled kernel's run is slow-marked here: the Python class is what mutation
# testing mutates, and the kernel is held to it bit for bit in test_kernel.py
@pytest.mark.parametrize("kernel", ["python", pytest.param("auto", marks=pytest.mark.slow)])
@pytest.mark.parametrize("cls,kw,step", VARIANTS, ids=VARIANT_IDS)
@pytest.mark.parametrize("name,z,var,config", STREAMS, ids=STREAM_IDS)
def test_class_runs_match_a_free_running_reference(kernel, cls, kw, step, name, z, var, config):
    """The reference runs on its own state from the first sample; every trace row of
    ``run`` and every feature of the class (either kernel) matches it, to the drift
    of rounding between two correct filters (see ``_assert_rows_equal``)."""
    det, cfg = _make(cls, kw, config, kernel)
    res = det.run(z, var)
    rows, features = _free_running(name, VARIANTS.index((cls, kw, step)))
    got = np.column_stack([getattr(res, f) for f in ("D", "lower", "upper", "d_minus", "d_plus", "s_minus",
                                                      "s_plus")] + [res.phase.astype(float)])
    _assert_rows_equal(got, rows, name, drift=True)
    assert tuple(res.indices.tolist()) == features
    assert np.sum(res.phase == 2) > (0.4 if name == "singular" else 0.6) * z.size


# ---- 3. D from the trace alone -----------------------------------------------------------

@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("cls,kw", [(v[0], v[1]) for v in VARIANTS], ids=VARIANT_IDS)
def test_traced_D_is_recomputed_from_the_traced_bounds(kernel, cls, kw):
    """For every gated sample, Eqs. 8–11 on the traced d±, s± and z give the traced D,
    and the traced envelope is [lower bound − √gate √s, upper bound + √gate √s]."""
    gated = above_distinct = singular = 0
    for name, z, var, config in STREAMS:
        det = cls(GAMMA, kernel=kernel, **kw, **config)
        res = det.run(z, var)
        g = res.phase > 0
        gated += g.sum()
        assert np.all(np.isin(res.phase, [0, 1, 2])) and np.all(np.isnan(res.D[~g]))
        both = g & np.isnan(res.s_minus) & np.isnan(res.s_plus)
        np.testing.assert_array_equal(res.D[both], 0.0)
        np.testing.assert_array_equal(res.lower[both], det.range_min)
        np.testing.assert_array_equal(res.upper[both], det.range_max)
        singular += both.sum()
        one = g & ~both
        # a singular bound is traced at range_max with s NaN; Eqs. 8–9 take it as +inf
        d_m = np.where(np.isnan(res.s_minus), np.inf, res.d_minus)[one]
        d_p = np.where(np.isnan(res.s_plus), np.inf, res.d_plus)[one]
        s_m, s_p, zz = res.s_minus[one], res.s_plus[one], z[one]
        v, s, D, nearer = model.innovation(zz, d_m, d_p, s_m, s_p)
        np.testing.assert_allclose(res.D[one], D, rtol=1e-12, atol=0)
        np.testing.assert_array_equal(res.D[one] > det.gate, np.isin(np.flatnonzero(one), res.indices))
        low, high = np.minimum(d_m, d_p), np.maximum(d_m, d_p)
        s_low = np.where(d_m <= d_p, s_m, s_p)
        s_high = np.where(d_m <= d_p, s_p, s_m)
        np.testing.assert_allclose(res.lower[one], low - math.sqrt(det.gate) * np.sqrt(s_low), rtol=1e-14)
        with np.errstate(invalid="ignore"):
            up = np.where(np.isfinite(high), high + math.sqrt(det.gate) * np.sqrt(s_high), det.range_max)
        np.testing.assert_allclose(res.upper[one], up, rtol=1e-14)
        # samples above the interval whose two bounds' s differ by more than 10 %:
        # here the traced D tells which bound's s was used
        above = (zz > high) & np.isfinite(high) & (np.abs(np.log(s_high / s_low)) > 0.1)
        above_distinct += above.sum()
    assert gated > 4000
    if cls is ge.GradientEdgeDetector:
        assert above_distinct > 100
        assert singular > 0


# ---- targeted: each equation on a constructed state ---------------------------------------

def _hypothesis(rng):
    x = plane_ranges(10.0, 0.5, np.arange(1, 4) * GAMMA) + rng.normal(0.0, 0.003, 3)
    return tuple(x), tuple(map(tuple, _spd(rng, 3)))


def test_the_update_method_is_the_ekf_update():
    """``GradientEdgeDetector._update`` against :func:`model.ekf_update` (the residual
    z − C x̂ unscaled, K = P Cᵀ/s, P ← (I − K C) P)."""
    rng = np.random.default_rng(120)
    for _ in range(100):
        hyp = _hypothesis(rng)
        z, var = hyp[0][2] + rng.normal(0.0, 0.02), 10.0 ** rng.uniform(-6, -3)
        x, P = ge.GradientEdgeDetector._update(hyp, z, var)
        x_ref, P_ref = model.ekf_update(np.array(hyp[0]), np.array(hyp[1]), z, var)
        np.testing.assert_allclose(x, x_ref, rtol=1e-14)
        np.testing.assert_allclose(P, P_ref, rtol=1e-8, atol=1e-12 * np.abs(P_ref).max())


def test_the_carry_method_keeps_the_sample_variance():
    rng = np.random.default_rng(121)
    est = _hypothesis(rng)
    x, P = ge.GradientEdgeDetector._carry(est, 11.0, 2.5e-3)
    x_ref, P_ref = model.carry(np.array(est[0]), np.array(est[1]), 11.0, 2.5e-3)
    np.testing.assert_array_equal(x, x_ref)
    np.testing.assert_array_equal(P, P_ref)
    assert P[2][2] == 2.5e-3


def _tracking(update):
    """A Python-path detector tracking a wall, with its two states made very different."""
    det = ge.GradientEdgeDetector(GAMMA, kernel="python", update=update, gate=1e6)
    rng = np.random.default_rng(122)
    wall = plane_ranges(10.0, 0.5, np.arange(20) * GAMMA)
    for zk in wall[:10]:
        det.update(zk, 1e-4)
    x = det._minus[0]
    det._minus = (x, tuple(tuple(1e-6 * (i == j) for j in range(3)) for i in range(3)))
    det._plus = (det._plus[0], tuple(map(tuple, _spd(rng, 3, 1e-2))))
    return det, wall


@pytest.mark.parametrize("update", ["both", "nearer"])
def test_above_the_interval_D_uses_the_upper_bounds_s(update):
    det, wall = _tracking(update)
    (xm, Pm), (xp, Pp) = det._minus, det._plus
    dm, Pm_pred = model.predict("minus", np.array(xm), np.array(Pm), GAMMA)
    dp, Pp_pred = model.predict("plus", np.array(xp), np.array(Pp), GAMMA)
    s_m, s_p = model.innovation_variance(Pm_pred, 1e-4), model.innovation_variance(Pp_pred, 1e-4)
    high, s_high, s_low = (dp[2], s_p, s_m) if dp[2] >= dm[2] else (dm[2], s_m, s_p)
    assert s_high / s_low > 10 or s_low / s_high > 10
    z = max(dm[2], dp[2]) + 0.05
    _, row = det._step(z, 1e-4)
    assert row[7] == 2.0
    assert row[0] == pytest.approx((z - high) ** 2 / s_high, rel=1e-9)  # Eqs. 9–11 with the upper bound


def test_below_the_interval_D_uses_the_lower_bounds_s():
    det, wall = _tracking("both")
    (xm, Pm), (xp, Pp) = det._minus, det._plus
    dm, Pm_pred = model.predict("minus", np.array(xm), np.array(Pm), GAMMA)
    dp, Pp_pred = model.predict("plus", np.array(xp), np.array(Pp), GAMMA)
    s_m, s_p = model.innovation_variance(Pm_pred, 1e-4), model.innovation_variance(Pp_pred, 1e-4)
    low, s_low = (dm[2], s_m) if dm[2] <= dp[2] else (dp[2], s_p)
    z = min(dm[2], dp[2]) - 0.05
    _, row = det._step(z, 1e-4)
    assert row[0] == pytest.approx((low - z) ** 2 / s_low, rel=1e-9)


def test_planar_update_shrinks_the_whole_covariance():
    det = ge.PlanarEdgeDetector(GAMMA, kernel="python", gate=1e6)
    wall = plane_ranges(10.0, 0.5, np.arange(10) * GAMMA)
    for zk in wall[:5]:
        det.update(zk, 1e-4)
    x, P = np.array(det._x), np.array(det._P)
    f, g = eq1(x[0], x[1], GAMMA)
    J = np.array([[0.0, 1.0], g])
    x_ref, P_ref = model.ekf_update(np.array([x[1], f]), J @ P @ J.T, wall[5] + 0.01, 1e-4)
    det.update(wall[5] + 0.01, 1e-4)
    np.testing.assert_allclose(det._x, x_ref, rtol=1e-13)
    np.testing.assert_allclose(det._P, P_ref, rtol=1e-8, atol=1e-12 * np.abs(P_ref).max())
    assert det._P[0][0] < (J @ P @ J.T)[0, 0]  # the update reduced P₀₀ too


def test_carry_over_a_singular_bound_in_the_stream():
    """A state whose d⁻ line meets the next ray behind the sensor (footnote 4): the
    class carries z into that state with the sample's own variance."""
    det = ge.GradientEdgeDetector(GAMMA, kernel="python", range_max=100.0)
    d0, d1 = 10.0, 16.0  # D⁻ = d0 (1 + 2 cos 2γ) − 2 d1 cos γ < 0 < N⁻: f⁻ < 0
    rng = np.random.default_rng(123)
    P = tuple(map(tuple, _spd(rng, 3, 1e-2)))
    state = ((d0, d1, 16.0), P)
    det._minus, det._plus = state, ((10.0, 10.01, 10.02), P)
    assert det._predict("minus", *state) is None
    _, row = det._step(10.03, 2e-3)
    assert math.isnan(row[5]) and row[3] == det.range_max
    x_ref, P_ref = model.carry(np.array(state[0]), np.array(P), 10.03, 2e-3)
    np.testing.assert_array_equal(det._minus[0], x_ref)
    np.testing.assert_array_equal(det._minus[1], P_ref)
