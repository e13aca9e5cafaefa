"""The float rewrite of the unscented detector against the array version it replaced
(``numpy.linalg.eigh`` on each 3×3 P), pinned: tests/fixtures/unscented.json.gz holds
that version's events and phase on whole runs, unscented_predictions.npz its answer to
predictions it was asked for on those runs (see tests/fixtures/README.md).  Every
pinned prediction must be met within ~1e-10 of P (the array version's own distance
from the exact transform), and whole runs must give the same events."""

import math
from functools import lru_cache

import numpy as np
import pytest

import gradedge as ge
import gradedge.io as gio
from gradedge.unscented import _eigh3
from tests import pinned

#: Per prediction, new against old, relative to the largest |entry| of the predicted P.
#: Both are that far from a 50-digit evaluation of the same transform (measured up to
#: 2.7e-11 for the array version): the moments of f over sigma points a few mm apart
#: at 10 m cancel four or five digits, whichever square root is used — f carries a
#: rounding of a few ε·|f| ≈ 1e-15 m, a deviation f − f̄ of ~1e-4–1e-3 m keeps
#: 1e-12–1e-11 of it relative, and P_ff = Σ w (f − f̄)² doubles that.  On the pinned
#: rows (and on 300 random streams of the fuzzed kind) the worst is 0.56 × P_RTOL.
P_RTOL = 2e-10
#: The mean is a weighted sum of the sigma points x̂ ± r (and of f at them): six terms,
#: each rounded to ε of the spread |x̂| + |r|, so within 6 ε·spread < 1e-15·spread of
#: exact (the absolute part), and f̄ within 1e-12 relative (worst pinned: 0.58 of it).
X_RTOL = 1e-12
RULES = ("both", "nearer")


@lru_cache(maxsize=None)
def fixture():
    """(streams by name, prediction table) of the pinned files."""
    streams = {s["name"]: s for s in pinned.load("unscented")["streams"]}
    return streams, pinned.load_arrays("unscented_predictions")


def names(prefix):
    return [n for n in fixture()[0] if n.startswith(prefix)]


def stream(name):
    """(stream, ranges, variances) of a pinned stream with stored samples."""
    s = fixture()[0][name]
    return s, np.array(s["ranges"], dtype=np.float64), np.array(s["variances"], dtype=np.float64)


def check_predictions(s):
    """Today's ``_predict`` on every pinned row of stream ``s`` (both update rules)
    against the array version's answer: the same singular ones (None), the mean within
    X_RTOL, P within P_RTOL.  Returns the number of rows compared and the worst P
    difference (relative)."""
    table = fixture()[1]
    n, worst = 0, 0.0
    for rule in RULES:
        new = ge.UnscentedGradientDetector(s["angle_increment"], update=rule, **s["config"])
        first, count = s["runs"][rule]["rows"]
        for i in range(first, first + count):
            which = "plus" if table["plus"][i] else "minus"
            x = tuple(table["x"][i].tolist())
            p00, p01, p02, p11, p12, p22 = table["P"][i].tolist()
            P = ((p00, p01, p02), (p01, p11, p12), (p02, p12, p22))  # it was symmetric
            b = new._predict(which, x, P)
            assert (b is not None) == table["answered"][i], (s["name"], rule, which, x, P)
            if b is None:
                continue
            # the mean is a sum over points x̂ ± r: relative to the spread of the points
            spread = max(map(abs, x)) + math.sqrt(3.0 * np.abs(np.array(P)).max())
            np.testing.assert_allclose(b[0], table["mean"][i], rtol=X_RTOL, atol=X_RTOL * 1e-3 * spread)
            Pa, Pb = table["cov"][i].reshape(3, 3), np.array(b[1])
            err = np.abs(Pa - Pb).max() / np.abs(Pa).max()
            assert err <= P_RTOL, (s["name"], rule, which, x, P, err)
            n += 1
            worst = max(worst, err)
    return n, worst


def check_events(s, ranges, variances):
    """Whole runs of today's detector, on the Python path and the default kernel, give
    the array version's events and phase under both update rules.

    Whole runs are not compared trace for trace: the filter recursion amplifies
    rounding — the array version run on the other triangle of P (eigh UPLO='U')
    differs from itself by up to 1e-2 in s⁺ after a few hundred samples — so the
    per-prediction check is the exactness test."""
    for rule in RULES:
        want = s["runs"][rule]
        for kernel in ("python", "auto"):
            res = ge.UnscentedGradientDetector(s["angle_increment"], update=rule, kernel=kernel,
                                               **s["config"]).run(ranges, variances)
            assert [[e.index, e.kind, e.last_index, e.next_index] for e in res.events] == want["events"]
            assert res.phase.tolist() == want["phase"]


@pytest.mark.parametrize("sigma", [0.002, 0.01, 0.03])
def test_noisy_wall_sweeps(sigma):
    s, r, v = stream(f"wall/{sigma}")
    n, _ = check_predictions(s)
    assert n > 200  # of the ~7900 the array version made on the run
    check_events(s, r, v)


def test_noisy_room_with_limits():
    s, r, v = stream("room")
    assert s["config"] == {"range_min": 0.5, "range_max": 10.0}
    check_predictions(s)
    check_events(s, r, v)


def test_fr079_scans(fr079):
    # The pinned rows are the log's own states; the samples are read from ../shared.
    scans = list(gio.open_scans(fr079))[::500]
    assert len(scans) == len(names("fr079/"))
    for i, scan in enumerate(scans):
        s = fixture()[0][f"fr079/{i * 500}"]
        assert s["angle_increment"] == scan.angle_increment
        assert s["config"] == {"range_min": scan.range_min, "range_max": scan.range_max}
        check_predictions(s)
        check_events(s, scan.ranges, scan.variances)


@pytest.mark.parametrize("name", names("fuzzed/"))
def test_fuzzed_streams(name):
    # Streams with NaN, ±inf, 0, negative, 1e-300 and 1e300 ranges and 0, NaN, inf,
    # 1e-300, 1e300 and 1e-8 variances: per prediction only (their runs may part at a
    # D next to the gate, as the recursion amplifies rounding).
    s, r, v = stream(name)
    assert s["runs"]["both"]["rows"][1] > 0
    check_predictions(s)


def test_the_pinned_rows_include_singular_and_young_track_predictions():
    # The rows the float version handles differently: singular answers (None) and the
    # first samples of tracks, where P has nearly repeated eigenvalues and the closed
    # form hands over to the QL solver, eigh's own algorithm (rows where _eigh3 declines).
    table = fixture()[1]
    assert (~table["answered"]).sum() >= 10
    declined = sum(_eigh3(*row) is None for row in table["P"].tolist())
    assert declined >= 10

