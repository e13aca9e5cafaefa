"""gradedge.arrays: what is no real number is refused by name at every entry point (a bool
read as 1 m, a string "5" as 5 m, a date as days since 1970 were silent wrong answers),
on both kernels alike; NaN and ±inf stay numbers (invalid samples, REP 117)."""

import decimal
import fractions
import math

import numpy as np
import pytest

import gradedge as ge
import gradedge.stream as gdet
from gradedge.api import make_detector
from gradedge.arrays import check_real, real_array

GAMMA = math.radians(0.25)
NOT_REAL = {
    "bool": np.ones(6, dtype=bool),
    "complex": np.full(6, 5.0 + 1.0j),
    "text": np.array(["5.0"] * 6),
    "bytes": np.array([b"5"] * 6),
    "dates": np.array(["2020-01-01"] * 6, dtype="datetime64[D]"),
    "time spans": np.array([5] * 6, dtype="timedelta64[s]"),
    "object holding str": np.array([5.0] * 5 + ["x"], dtype=object),
    "object holding bool": np.array([5.0] * 5 + [True], dtype=object),
}
KERNELS = ["python"] + (["c"] if gdet._kernel is not None else [])


@pytest.mark.parametrize("kind", NOT_REAL)
def test_real_array_refuses_what_is_no_real_number_and_names_it(kind):
    with pytest.raises(ge.GradedgeError, match=r"^ranges must hold real numbers \(int or float\), got ") as info:
        real_array("ranges", NOT_REAL[kind])
    words = {"object holding str": "object array holding str 'x'", "object holding bool": "holding bool True"}
    assert words.get(kind, kind) in str(info.value)


def test_real_array_takes_numbers_of_every_width_and_keeps_nan_and_inf():
    # what np.asarray(x, float) read as numbers before, it still reads the same
    for value in ([1, 2, 3], np.arange(3, dtype=np.uint8), np.array([1.0, np.nan, np.inf], dtype=np.float32),
                  np.array([1, 2.5, np.int64(3), fractions.Fraction(1, 2), decimal.Decimal("0.25")], dtype=object),
                  [5.0, None, 6.0], 7.0, np.ma.masked_array([1.0, 2.0], mask=[False, True]), []):
        out = real_array("x", value)
        assert out.dtype == np.float64 and type(out) is np.ndarray  # a masked array as its plain data, as before
        np.testing.assert_array_equal(out, np.asarray(value, dtype=np.float64))
    a = np.linspace(0, 1, 5)
    assert real_array("x", a) is a  # no copy of an array that is one already
    assert real_array("x", [10**400, -10**400]).tolist() == [math.inf, -math.inf]  # past the float range


def test_an_integer_array_takes_only_whole_numbers_in_its_range():
    assert real_array("ids", [1, 2.0, -3], np.int64).tolist() == [1, 2, -3]
    for bad in ([1.5], [np.nan], [np.inf], [1e30], np.array([2**63 + 5], dtype=np.uint64)):
        with pytest.raises(ge.GradedgeError, match=r"^ids must hold whole numbers from -9223372036854775808 to "):
            real_array("ids", bad, np.int64)


def test_a_scans_arrays_and_numbers_are_checked_by_name():
    base = dict(ranges=np.full(3, 5.0), variances=np.full(3, 1e-4), angle_min=0.0, angle_increment=GAMMA,
                range_min=0.0, range_max=50.0)
    with pytest.raises(ge.GradedgeError, match="object_id must hold whole numbers"):
        ge.Scan(**base, object_id=[np.nan, 1.0, 2.0])  # once the minimum int64, with a warning
    with pytest.raises(ge.GradedgeError, match="hit_normal must hold real numbers"):
        ge.Scan(**base, hit_normal=np.ones((3, 3), dtype=bool))
    for key, value in (("range_max", True), ("range_max", "50"), ("angle_increment", "0.01"), ("elevation", None)):
        with pytest.raises(ge.GradedgeError, match=rf"^{key} must be a real number"):
            ge.Scan(**{**base, key: value})
    with pytest.raises(ValueError, match="pose must be 3 finite numbers"):
        ge.Scan(**base, pose=(0.0, "1", 0.0))
    assert ge.Scan(**base, object_id=[0, 1.0, np.int64(2)]).object_id.tolist() == [0, 1, 2]


@pytest.mark.parametrize("key,value", [("gate", True), ("range_max", np.True_), ("angle_increment", np.True_)])
def test_a_detectors_parameters_are_numbers_not_bools(key, value):
    # (a number's text, gate="9", is read as 9.0: tests/unit/gradedge/test_bad_input.py)
    for name, _ in ge.available_detectors():
        kwargs = {"angle_increment": GAMMA, key: value}
        with pytest.raises(ValueError, match=rf"{key} must be a number, got "):
            make_detector(name, **kwargs)


def test_check_real_takes_numbers_and_refuses_the_rest():
    for v in (1, 2.5, np.float32(3), np.int64(4), fractions.Fraction(1, 3), decimal.Decimal("2.5"), math.nan,
              -math.inf, 10**400, np.array(5.0), np.array(3, dtype=np.int8)):
        assert check_real("v", v) is v
    for v in (True, np.True_, "5", b"5", 1 + 0j, np.complex128(1), None, [1.0], np.array(True), np.array("5"),
              np.array([5.0])):
        with pytest.raises(ge.GradedgeError, match=r"^v must be a real number"):
            check_real("v", v)


@pytest.mark.parametrize("kind", NOT_REAL)
def test_every_entry_point_refuses_a_stream_of_what_is_no_number(kind):
    r, v = NOT_REAL[kind], np.full(6, 1e-4)
    with pytest.raises(ge.GradedgeError, match="ranges must hold real numbers"):
        ge.detect(r, v, GAMMA)
    with pytest.raises(ge.GradedgeError, match="ranges must hold real numbers"):
        ge.Scan(ranges=r, variances=v, angle_min=0.0, angle_increment=GAMMA, range_min=0.0, range_max=50.0)
    with pytest.raises(ge.GradedgeError, match="variances must hold real numbers"):
        ge.Scan(ranges=v + 5, variances=r, angle_min=0.0, angle_increment=GAMMA, range_min=0.0, range_max=50.0)
    for name, _ in ge.available_detectors():
        for method in ("feed", "run"):
            with pytest.raises(ge.GradedgeError, match="ranges must hold real numbers"):
                getattr(make_detector(name, GAMMA), method)(r, v)
    with pytest.raises(ge.GradedgeError, match="ranges must hold real numbers"):
        ge.RingStreams("gradient", [GAMMA, GAMMA]).feed(np.stack([r, r]), np.stack([v, v]))


@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("sample", [True, np.True_, "5.0", np.str_("5"), 5 + 1j, np.complex128(5 + 1j), None])
def test_update_refuses_a_sample_that_is_no_number_on_both_kernels(sample, kernel):
    for rule in ("both", "nearer"):
        det = ge.GradientEdgeDetector(GAMMA, update=rule, kernel=kernel)
        det.update(5.0, 1e-4)
        with pytest.raises(ValueError, match=r"range and variance must be numbers, got "):
            det.update(sample, 1e-4)
        with pytest.raises(ValueError, match=r"range and variance must be numbers, got "):
            det.update(5.0, sample)


class _Float(float):
    """A float whose float() is another number: float() is what a sample is read by."""

    def __float__(self):
        return 1e9


@pytest.mark.parametrize("kernel", KERNELS)
def test_update_reads_numbers_of_every_kind_as_their_float(kernel):
    # np.float64 (a float), np.float32, numpy and Python ints, a Fraction, a Decimal, a 0-d
    # array, a float subclass (its __float__), an int past the float range (+inf: an invalid
    # sample), each twice (the kernel asks once per type): the events of their float() fed
    # as plain floats to the Python reference
    samples = [5.0, np.float64(5.01), np.float32(5.02), np.int64(5), 5, fractions.Fraction(503, 100),
               decimal.Decimal("5.04"), np.array(5.05), 10**400, 5.0, 5.01, np.float32(5.02), np.int64(5),
               decimal.Decimal("5.03"), np.array(5.0), _Float(5.0), 5.0, 5.01, np.float64(9.0), 5.0]
    got = ge.GradientEdgeDetector(GAMMA, kernel=kernel)
    ref = ge.GradientEdgeDetector(GAMMA, kernel="python")
    events = []
    for z in samples:
        plain = math.inf if isinstance(z, int) and z > 2**1000 else float(z)
        assert type(plain) is float
        events.append((got.update(z, 1e-4), ref.update(plain, 1e-4)))
    assert all(a == b for a, b in events) and any(a is not None for a, _ in events)
    # and the types it took once are still checked as such: a 0-d bool after a 0-d float
    with pytest.raises(ValueError, match="must be numbers"):
        got.update(np.array(True), 1e-4)


def test_the_range_noise_estimate_refuses_ranges_that_are_no_numbers():
    from gradedge.noise import estimate_range_sigma

    with pytest.raises(ge.GradedgeError, match="ranges must hold real numbers"):
        estimate_range_sigma(np.ones((4, 50), dtype=bool), GAMMA)
