"""The twin's dropout fit (gradedge.experiments.twin.fit.fit_dropout) on erroneous readings."""

import numpy as np

from gradedge.experiments.twin.fit import Cast, fit_dropout


def _half(seed=3, N=6, n=80):
    """A half and its cast: the map returns from most beams (ranges 1-20 m, incidences
    0-80°, hit points on a 3 m square), misses a few; the real sensor drops some of both."""
    rng = np.random.default_rng(seed)
    ranges = rng.uniform(1.0, 20.0, (N, n))
    ranges[rng.random((N, n)) < 0.1] = np.inf  # the map has nothing there
    hit = np.isfinite(ranges)
    incidence = np.where(hit, np.radians(rng.uniform(0.0, 80.0, (N, n))), np.nan)
    points = np.where(hit[..., None], rng.uniform(0.0, 3.0, (N, n, 2)), np.nan)
    real = ranges + rng.normal(0.0, 0.01, (N, n))
    real[rng.random((N, n)) < 0.15] = np.inf  # no return
    edge = rng.integers(0, 6, (N, n)).astype(float)
    return real, Cast(ranges, incidence, points), edge


def test_erroneous_readings_count_neither_as_returns_nor_as_no_returns():
    real, twin, edge = _half()
    rng = np.random.default_rng(4)
    bad = rng.random(real.shape) < 0.2
    real_bad = np.where(bad, np.nan, real)
    got = fit_dropout(real_bad, twin, edge)
    # closed forms over the beams with a reading
    known = ~bad
    drop = np.isposinf(real_bad)
    hit = np.isfinite(twin.ranges)
    assert got.overall == drop[known].sum() / known.sum()
    assert got.miss_rate == (drop[~hit & known].sum() + 1.0) / ((~hit & known).sum() + 2.0)
    assert got.table_counts.sum() == (hit & known).sum()
    assert sum(n for _, n in got.patch_rates.values()) == (hit & known).sum()
    assert sum(d for d, _ in got.patch_rates.values()) == (drop & hit & known).sum()
    # and by construction: what the map shows at those beams changes nothing
    moved = Cast(np.where(bad, 5.0, twin.ranges), np.where(bad, 0.1, twin.incidence),
                 np.where(bad[..., None], 9.0, twin.points))
    again = fit_dropout(real_bad, moved, np.where(bad, 0.0, edge))
    assert again.overall == got.overall and again.miss_rate == got.miss_rate
    np.testing.assert_array_equal(again.table, got.table)
    np.testing.assert_array_equal(again.table_counts, got.table_counts)
    assert again.patch_rates == got.patch_rates
    # while a NaN read as a return (the old count) moves the rates
    assert got.overall != drop.sum() / drop.size


def test_a_half_without_erroneous_readings_fits_as_before():
    real, twin, edge = _half(seed=5)
    got = fit_dropout(real, twin, edge)
    drop = np.isposinf(real)
    assert got.overall == drop.mean()
    assert got.table_counts.sum() == np.isfinite(twin.ranges).sum()


def test_the_mixed_share_is_of_the_beams_with_a_reading():
    from gradedge.experiments.twin.fit import fit_mixed, jump_sides

    # one scan: a jump 5 m -> 9 m between beams 3 and 4; the real beams there read 7 m
    # (between the sides: mixed) and NaN (erroneous)
    ranges = np.array([[5.0, 5.0, 5.0, 5.0, 9.0, 9.0, 9.0]])
    twin = Cast(ranges, np.zeros_like(ranges), np.zeros(ranges.shape + (2,)))
    mask, _, _ = jump_sides(ranges)
    assert mask[0].tolist() == [False, False, False, True, True, False, False]
    real = ranges.copy()
    real[0, 3], real[0, 4] = 7.0, np.nan
    got = fit_mixed(real, twin)
    assert got["beams"] == 1 and got["rate"] == 1.0
    real[0, 4] = 9.0  # a reading on the far side: not mixed, and counted
    got = fit_mixed(real, twin)
    assert got["beams"] == 2 and got["rate"] == 0.5
