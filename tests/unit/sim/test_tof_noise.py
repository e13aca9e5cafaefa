"""The time-of-flight noise model (the shared log's twin, fed back into the simulator):
its σ line, tail, rounding and no-returns, each checked on many draws against its
definition, and the model in a simulated scan."""

import math

import numpy as np
import pytest

import gradedge.scenes as scenes
import gradedge.sim as sim
from gradedge.sim.noise_models import TofNoise, make_noise

N = 200_000


def _robust_sigma(e):
    """σ from the median absolute deviation (the tail does not move it)."""
    return 1.4826 * float(np.median(np.abs(e - np.median(e))))


def test_sigma_follows_its_line_and_the_tail_is_its_share():
    m = TofNoise(quantum=0.0)
    rng = np.random.default_rng(0)
    for r in (2.0, 10.0, 25.0):
        ranges = np.full(N, r)
        measured, var, _ = m.apply(ranges, np.ones(N), rng)
        e = measured - r
        want = m.sigma0 + m.slope * r
        assert abs(_robust_sigma(e) / want - 1.0) < 0.03, r  # MAD on 2e5 draws: ~0.3 % plus the tail's pull
        assert np.allclose(var, want * want)  # the reported variance: the line's, not the tail's
        far = np.abs(e) > 6.0 * want  # a Gaussian puts 2e-9 there: all tail
        expect = m.tail_fraction * math.erfc(6.0 * want / m.tail_sigma / math.sqrt(2.0))
        assert abs(far.mean() - expect) < 5.0 * math.sqrt(expect / N), r


def test_ranges_are_rounded_to_the_quantum():
    m = TofNoise()  # the log's 1 cm
    measured, _, _ = m.apply(np.full(1000, 7.3), np.ones(1000), np.random.default_rng(1))
    assert np.allclose(measured / 0.01, np.round(measured / 0.01), atol=1e-9)


def test_no_returns_close_in_beside_jumps_and_in_runs():
    m = TofNoise()
    # P on a flat stretch: its formula; beside a jump (either side, edge_beams each way): ×1.7 + 1 %
    r = np.concatenate([np.full(50, 0.5), np.full(50, 6.0)])
    p = m.drop_probability(r)
    near_close = m.drop_floor + m.drop_close * math.exp(-0.5 / m.drop_close_range)
    assert p[10] == pytest.approx(near_close) and p[80] == pytest.approx(m.drop_floor + m.drop_close *
                                                                         math.exp(-6.0 / m.drop_close_range))
    for k in (47, 48, 49, 50, 51, 52):  # the jump lies between samples 49 and 50
        assert p[k] > 1.5 * p[10 if k < 50 else 80]
    assert p[46] == p[10] and p[53] == p[80]
    assert m.drop_probability(np.array([5.0, np.inf, 5.0]))[1] == 0.0  # nothing returned: nothing to drop
    # the rate drawn is P, in runs of `burst`
    rng = np.random.default_rng(2)
    ranges = np.full(N, 0.5)
    drops = np.zeros(N, dtype=bool)
    for _ in range(5):
        drops |= m.apply(ranges, np.ones(N), rng)[2]
    rate = 1.0 - (1.0 - near_close) ** 5
    assert abs(drops.mean() - rate) < 5.0 * math.sqrt(rate / N)
    blocks = drops.reshape(-1, int(m.burst))
    assert np.all(blocks.all(axis=1) | ~blocks.any(axis=1))  # one flat stretch: a block drops whole


def test_one_seed_one_sequence_and_a_fixed_number_of_draws():
    m = TofNoise()
    r = np.linspace(0.3, 30.0, 1440)
    a = m.apply(r, np.ones_like(r), np.random.default_rng(3))
    b = m.apply(r, np.ones_like(r), np.random.default_rng(3))
    assert all(x.tobytes() == y.tobytes() for x, y in zip(a, b))
    g = np.random.default_rng(4)
    m.apply(r, np.ones_like(r), g)
    h = np.random.default_rng(4)
    h.standard_normal(r.size), h.random(r.size), h.random(r.size)
    assert g.random() == h.random()  # the same three draws a sample, whatever the ranges


@pytest.mark.parametrize("change,words", [({"sigma0": 0.0}, "sigma0 must be > 0"),
                                          ({"tail_fraction": 1.5}, "tail_fraction is a probability"),
                                          ({"burst": 2.5}, "whole numbers"),
                                          ({"slope": -1.0}, "slope must be a finite number >= 0"),
                                          ({"quantum": 50.0}, "quantum must be 0 or in")])
def test_bad_parameters_are_named(change, words):
    with pytest.raises(ValueError, match=words):
        TofNoise(**change)


def test_a_preset_a_config_round_trip_and_a_scan():
    assert isinstance(make_noise("tof"), TofNoise)
    d = TofNoise().to_dict()
    assert d["model"] == "tof" and make_noise(d) == TofNoise()
    scene = scenes.load("small")
    ladar = sim.Ladar(noise="tof")
    with sim.World(scene) as world:
        scan = ladar.scan(world, scene.poses[0], np.random.default_rng(0))
    fin = np.isfinite(scan.ranges)
    assert fin.sum() > 100 and np.all(scan.variances[fin] > 0) and np.all(np.isnan(scan.variances[~fin]))
    assert scan.meta["noise"]["model"] == "tof"
    hit = fin & np.isfinite(scan.true_range)
    assert np.median(np.abs(scan.ranges[hit] - scan.true_range[hit])) < 0.05
