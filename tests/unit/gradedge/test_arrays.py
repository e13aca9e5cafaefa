"""gradedge.arrays: what is no real number is refused by name at every entry point (a bool
read as 1 m, a string "5" as 5 m, a date as days since 1970 were silent wrong answers),
on both kernels alike; NaN and ±inf stay numbers (invalid samples, REP 117)."""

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
    for value in ([1, 2, 3], np.arange(3, dtype=np.uint8), np.array([1.0, np.nan, np.inf], dtype=np.float32),
                  np.array([1, 2.5, np.int64(3), fractions.Fraction(1, 2)], dtype=object), 7.0):
        out = real_array("x", value)
        assert out.dtype == np.float64
        np.testing.assert_array_equal(out, np.asarray(value, dtype=np.float64))
    a = np.linspace(0, 1, 5)
    assert real_array("x", a) is a  # no copy of an array that is one already
    assert real_array("ids", [1, 2], np.int64).dtype == np.int64


def test_check_real_takes_numbers_and_refuses_the_rest():
    for v in (1, 2.5, np.float32(3), np.int64(4), fractions.Fraction(1, 3), math.nan, -math.inf, 10**400):
        assert check_real("v", v) is v
    for v in (True, np.True_, "5", b"5", 1 + 0j, np.complex128(1), None, [1.0]):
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


@pytest.mark.parametrize("kernel", KERNELS)
def test_update_reads_numbers_of_every_kind_as_the_other_kernel_does(kernel):
    # np.float64 (a float), np.float32, numpy and Python ints, a Fraction, an int past the
    # float range (+inf: an invalid sample): the same events as the Python reference
    samples = [5.0, np.float64(5.01), np.float32(5.02), np.int64(5), 5, fractions.Fraction(503, 100), 10**400,
               5.0, 5.01, np.float64(9.0), 5.0]
    got = ge.GradientEdgeDetector(GAMMA, kernel=kernel)
    ref = ge.GradientEdgeDetector(GAMMA, kernel="python")
    for z in samples:
        assert got.update(z, 1e-4) == ref.update(float(z) if not isinstance(z, int) or abs(z) < 2**1000 else math.inf,
                                                 1e-4)


def test_the_range_noise_estimate_refuses_ranges_that_are_no_numbers():
    from gradedge.noise import estimate_range_sigma

    with pytest.raises(ge.GradedgeError, match="ranges must hold real numbers"):
        estimate_range_sigma(np.ones((4, 50), dtype=bool), GAMMA)
