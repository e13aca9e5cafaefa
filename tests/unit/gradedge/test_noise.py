"""estimate_range_sigma: σ from the scans themselves (gradedge/noise.py).

Simulated logs of known σ (polygon rooms with exact ranges, the PyBullet ladar with
constant-σ Gaussian noise, a CARMEN log written and read back), quantised readings,
range-dependent σ, bad values, too little data, determinism and fr079.
"""

import dataclasses
import json
import math
import time

import numpy as np
import pytest

import gradedge as ge
import gradedge.io as gio
from gradedge.noise import MAD_TO_SIGMA, _chi2_quantile
from tests.helpers import ray_polygon


ROOM = np.array([[-8, -6], [12, -5], [10, 9], [2, 10], [-7, 7]], float)
PILLAR = np.array([[3, 1], [4, 1], [4, 2], [3, 2]], float)


def room_ranges(count, gamma, sigma, seed=0, quantum=None, sigma_slope=0.0):
    """(count, n) ranges (m) of polygon rooms of random size seen from random points.

    Each room has a square pillar (jump edges) besides its corners.  Noise: Gaussian,
    σ = sigma + sigma_slope · r; rounded to ``quantum`` when given.
    """
    rng = np.random.default_rng(seed)
    bearings = gamma * np.arange(int(round(2 * math.pi / gamma)))
    out = []
    for _ in range(count):
        scale = rng.uniform(0.5, 1.5)
        origin = rng.uniform(-2, 0, 2)
        r = np.minimum(ray_polygon(ROOM * scale, origin, bearings), ray_polygon(PILLAR * scale, origin, bearings))
        z = r + rng.normal(0.0, 1.0, r.size) * (sigma + sigma_slope * r)
        if quantum:
            z = np.round(z / quantum) * quantum
        out.append(z)
    return np.array(out)


def to_scans(ranges, gamma, range_max=60.0):
    return [ge.Scan(r, np.full(r.size, 1e-4), 0.0, gamma, 0.0, range_max, pose=(0.0, 0.0, 0.0)) for r in ranges]


@pytest.mark.slow
@pytest.mark.parametrize("sigma", [0.005, 0.01, 0.03])
@pytest.mark.parametrize("gamma_deg", [0.25, 0.5, 1.0])
def test_recovers_sigma_on_simulated_rooms(sigma, gamma_deg):
    gamma = math.radians(gamma_deg)
    ranges = room_ranges(60, gamma, sigma, seed=int(sigma * 1000) + int(gamma_deg * 4))
    for method in ("line", "plane3"):
        est = ge.estimate_range_sigma(ranges, gamma, method=method)
        assert abs(est.sigma / sigma - 1.0) < 0.20, (method, est)
        assert abs(est.sigma / sigma - 1.0) < 0.05, (method, est)  # in fact within a few %
        assert est.scans == 60 and est.sigma == est.sigma_raw
    # Scans in, the same estimate as the array.
    assert ge.estimate_range_sigma(to_scans(ranges, gamma)) == ge.estimate_range_sigma(ranges, gamma)


@pytest.mark.parametrize("window", [3, 5, 7, 9, 15])
def test_every_window_is_unbiased(window):
    gamma = math.radians(0.5)
    est = ge.estimate_range_sigma(room_ranges(60, gamma, 0.01, seed=5), gamma, window=window)
    assert abs(est.sigma / 0.01 - 1.0) < 0.05
    assert est.window == window


def test_scale_factor_of_the_line_fit_is_exact():
    # One long straight wall at normal incidence: every window is clean, so the
    # standardised centre residuals must have std σ (the √(1 − h_c) factor; at equal
    # ranges 1 − 1/window), not std √(1 − 1/w) σ.
    gamma = math.radians(0.25)
    b = (np.arange(2000) - 1000) * gamma * 0.05  # ±12.5°: ranges nearly equal
    rng = np.random.default_rng(11)
    truth = 5.0 / np.cos(b)
    ranges = truth[None, :] + rng.normal(0, 0.01, (50, b.size))
    from gradedge.noise import _concatenate, _line_residuals, _rows_from_array

    r, theta, _, _ = _concatenate(_rows_from_array(ranges, gamma * 0.05, 0.0, math.inf, 100))
    z, q, _ = _line_residuals(r, theta, 5)
    assert abs(np.std(z) / 0.01 - 1.0) < 0.01  # 10⁵ residuals: std error 0.3 %
    assert abs(np.mean(q) / 0.01**2 / 3.0 - 1.0) < 0.01  # q ≈ σ² χ²₃


def test_quantised_readings():
    gamma = math.radians(0.5)
    q = 0.01
    # σ = 1 cm rounded to 1 cm: the estimator sees √(σ² + q²/12); quantum= removes it.
    est = ge.estimate_range_sigma(room_ranges(100, gamma, 0.01, seed=2, quantum=q), gamma, quantum=q)
    assert abs(est.sigma_raw / math.hypot(0.01, q / math.sqrt(12)) - 1.0) < 0.03
    assert abs(est.sigma / 0.01 - 1.0) < 0.03
    # σ = 5 mm (= q/2): still within 5 % after the correction.
    est = ge.estimate_range_sigma(room_ranges(100, gamma, 0.005, seed=3, quantum=q), gamma, quantum=q)
    assert abs(est.sigma / 0.005 - 1.0) < 0.05
    # Noise-free readings rounded to 1 cm (documented): raw ≈ 3.3 mm, corrected < q/2.
    est = ge.estimate_range_sigma(room_ranges(100, gamma, 0.0, seed=4, quantum=q), gamma, quantum=q)
    assert 0.0029 < est.sigma_raw < 0.0037
    assert est.sigma < q / 2
    assert est.to_dict()["quantum_m"] == q


def test_range_dependent_sigma():
    gamma = math.radians(0.5)
    ranges = room_ranges(150, gamma, 0.003, seed=6, sigma_slope=0.002)
    est = ge.estimate_range_sigma(ranges, gamma, range_bins=6)
    assert len(est.bins) == 6 and sum(b[4] for b in est.bins) == est.residuals
    assert abs(est.sigma_slope / 0.002 - 1.0) < 0.2
    assert abs(est.sigma0 - 0.003) < 0.002
    for lo, hi, mid, sigma, _ in est.bins:
        assert lo <= mid <= hi
        assert abs(sigma / (0.003 + 0.002 * mid) - 1.0) < 0.15
    model = est.variance_model(linear=True)
    assert model.kind == "linear" and model.sigma_slope == pytest.approx(est.sigma_slope)
    assert ge.estimate_range_sigma(ranges, gamma).variance_model().kind == "constant"
    with pytest.raises(ValueError, match="range_bins"):
        ge.estimate_range_sigma(ranges, gamma).variance_model(linear=True)


def test_bad_values_never_crash_or_give_nan():
    gamma = math.radians(0.5)
    ranges = room_ranges(60, gamma, 0.01, seed=7)
    rng = np.random.default_rng(8)
    bad = ranges.copy()
    idx = rng.random(bad.shape)
    bad[idx < 0.03] = np.nan
    bad[(idx >= 0.03) & (idx < 0.05)] = np.inf
    bad[(idx >= 0.05) & (idx < 0.06)] = -np.inf
    bad[(idx >= 0.06) & (idx < 0.07)] = -1.0
    bad[(idx >= 0.07) & (idx < 0.08)] = 0.0
    bad[(idx >= 0.08) & (idx < 0.09)] = 1e3  # beyond range_max: invalid
    spikes = (idx >= 0.09) & (idx < 0.11)
    bad[spikes] += rng.choice([-1, 1], spikes.sum()) * rng.uniform(0.05, 2.0, spikes.sum())  # outliers
    bad[5] = np.nan  # a scan with no valid sample at all
    bad[6, ::2] = np.inf  # a scan with no two consecutive valid samples
    scans = to_scans(bad, gamma, range_max=100.0)
    for method in ("line", "plane3"):
        est = ge.estimate_range_sigma(scans, method=method)
        assert math.isfinite(est.sigma)
        assert abs(est.sigma / 0.01 - 1.0) < 0.20, (method, est)
    est = ge.estimate_range_sigma(bad, gamma, range_max=100.0)
    assert abs(est.sigma / 0.01 - 1.0) < 0.20
    # range limits of an array: beyond them is invalid, not an outlier
    assert est == ge.estimate_range_sigma(np.where(bad > 100.0, np.nan, bad), gamma)


def test_too_little_data_is_a_clear_error():
    gamma = math.radians(0.5)
    with pytest.raises(ValueError, match=r"0 residuals found from 0 scans.*need at least 200"):
        ge.estimate_range_sigma([])
    with pytest.raises(ValueError, match=r"0 residuals found from 3 scans"):
        ge.estimate_range_sigma(np.full((3, 100), np.nan), gamma)
    short = room_ranges(1, gamma, 0.01)[:, :50]
    with pytest.raises(ValueError, match=r"44 residuals found .* need at least 200"):
        ge.estimate_range_sigma(short, gamma)
    assert ge.estimate_range_sigma(short, gamma, min_residuals=20).residuals >= 20


def test_bad_parameters():
    gamma = math.radians(0.5)
    ranges = room_ranges(2, gamma, 0.01)
    for kw, msg in ((dict(method="tls"), "method"), (dict(window=6), "odd"), (dict(window=1), "window"),
                    (dict(max_scans=0), "max_scans"), (dict(quantum=-0.01), "quantum"),
                    (dict(range_bins=1), "range_bins"), (dict(range_min=5.0, range_max=1.0), "range_min")):
        with pytest.raises(ValueError, match=msg):
            ge.estimate_range_sigma(ranges, gamma, **kw)
    with pytest.raises(ValueError, match="angle_increment"):
        ge.estimate_range_sigma(ranges)
    with pytest.raises(ValueError, match="2-D"):
        ge.estimate_range_sigma(ranges[0], gamma)
    with pytest.raises(TypeError, match="Scan"):
        ge.estimate_range_sigma([ranges[0]])
    with pytest.raises(TypeError):
        ge.estimate_range_sigma(3.0)


def test_deterministic_and_sampling():
    gamma = math.radians(0.5)
    ranges = room_ranges(30, gamma, 0.01, seed=9)
    scans = to_scans(ranges, gamma)
    a, b = ge.estimate_range_sigma(scans), ge.estimate_range_sigma(list(scans))
    assert a == b and a.scans == 30
    assert ge.estimate_range_sigma(tuple(scans)) == a
    assert ge.estimate_range_sigma(scans[0]).scans == 1
    # a list is sampled evenly over the whole log, a stream from the start (no more read)
    spread = ge.estimate_range_sigma(scans, max_scans=4)
    assert spread == ge.estimate_range_sigma([scans[i] for i in (0, 10, 19, 29)])
    consumed = []

    def stream():
        for s in scans:
            consumed.append(s)
            yield s

    first = ge.estimate_range_sigma(stream(), max_scans=4)
    assert first == ge.estimate_range_sigma(scans[:4]) and len(consumed) == 4
    d = a.to_dict()
    assert json.loads(json.dumps(d)) == d
    assert d["sigma_m"] == a.sigma and d["residuals"] == a.residuals and d["method"] == "line"
    assert 0.9 < a.kept_fraction <= 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.sigma = 1.0


def test_constants():
    from statistics import NormalDist

    assert MAD_TO_SIGMA == pytest.approx(1.0 / NormalDist().inv_cdf(0.75), rel=1e-12)
    # Wilson–Hilferty against tabulated 99.9 % quantiles of χ² (df 3, 5, 7, 13)
    for df, exact in ((3, 16.266), (5, 20.515), (7, 24.322), (13, 34.528)):
        assert _chi2_quantile(df) == pytest.approx(exact, rel=0.02)


# ------------------------------------------------------------ the simulator and a log
@pytest.fixture(scope="module")
def sim_scans():
    """PyBullet scans of a room (10 m × 6 m) with a pillar: constant σ = 1 cm."""
    sim = pytest.importorskip("gradedge.sim")
    import gradedge.scenes as scenes

    data = {"scene": {"name": "noise", "poses_deg": [[0.0, 0.0, 0.0]]},
            "objects": [{"name": "room", "kind": "brick_wall", "pose": {"x": 0.0, "y": 0.0},
                         "params": {"path": [[-5, -3], [5, -3], [5, 3], [-5, 3]], "closed": True, "thickness": 0.2}},
                        {"name": "wall", "kind": "brick_wall", "pose": {"x": 1.0, "y": 1.0},
                         "params": {"length": 2.0}}]}
    scene = scenes.from_dict(data)
    ladar = sim.Ladar(noise={"model": "gaussian", "sigma": 0.01}, beam_divergence=0.0,
                      angle_increment=math.radians(0.5))
    rng = np.random.default_rng(12)
    with sim.World(scene) as world:
        return [ladar.scan(world, (x, y, h), rng) for x, y, h in
                zip(np.linspace(-3.5, 3.5, 12), np.linspace(-2, 0, 12), np.linspace(0, 3, 12))]


def test_recovers_sigma_from_the_simulator(sim_scans):
    assert np.allclose(sim_scans[0].variances, 0.01**2)
    est = ge.estimate_range_sigma(sim_scans)
    assert abs(est.sigma / 0.01 - 1.0) < 0.20, est
    assert abs(est.sigma / 0.01 - 1.0) < 0.05, est


def test_a_carmen_log_written_and_read_back(sim_scans, tmp_path):
    path = tmp_path / "sim.log"
    gio.write_carmen(path, sim_scans)
    log = gio.read_scans(path, variance=gio.VarianceModel.constant(0.05))  # the assumed σ plays no part
    streamed = ge.estimate_range_sigma(gio.open_scans(path))
    est = ge.estimate_range_sigma(log)
    assert est == streamed == ge.estimate_range_sigma(sim_scans)
    assert abs(est.sigma / 0.01 - 1.0) < 0.20
    # the same log rounded to whole centimetres, as fr079 records it
    rounded = [dataclasses.replace(s, ranges=np.round(s.ranges, 2)) for s in sim_scans]
    gio.write_carmen(tmp_path / "cm.log", rounded)
    est = ge.estimate_range_sigma(gio.read_scans(tmp_path / "cm.log"), quantum=0.01)
    assert abs(est.sigma / 0.01 - 1.0) < 0.20


@pytest.mark.slow
def test_fr079(fr079):
    log = gio.read_scans(fr079)
    t0 = time.perf_counter()
    est = ge.estimate_range_sigma(log, quantum=0.01)
    elapsed = time.perf_counter() - t0
    print(f"fr079: sigma {est.sigma * 1000:.2f} mm (raw {est.sigma_raw * 1000:.2f} mm), "
          f"{est.residuals} of {est.windows} windows kept, {est.scans} scans, {elapsed:.3f} s")
    assert est.scans == 200
    assert 0.003 < est.sigma < 0.012  # a SICK LMS at 1 cm resolution: millimetres, not centimetres
    assert elapsed < 2.0  # ~0.05 s on the reference machine
    assert est == ge.estimate_range_sigma(log, quantum=0.01)


def test_a_quantum_larger_than_the_spread_is_refused_not_a_zero_sigma():
    # sigma 0 came back, which no VarianceModel takes
    rng = np.random.default_rng(0)
    z = 5.0 + rng.normal(0.0, 0.01, (20, 300))
    with pytest.raises(ValueError, match=r"vary less .* than rounding to quantum=1 m alone would make them"):
        ge.estimate_range_sigma(z, 0.005, quantum=1.0)
    assert ge.estimate_range_sigma(z, 0.005, quantum=0.001).sigma == pytest.approx(0.01, rel=0.05)
