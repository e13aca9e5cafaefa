"""The protocol's chance draws (experiments/scoring/protocol_draws.py) have the law they
claim: a uniform draw is the candidates in a uniformly random order, thinned; whatever
the batch's row length, so also when rows run out and are continued.

Frequencies are checked against exact probabilities within 5 binomial standard
deviations (+1 for the discreteness): with at most a few thousand cells checked, a
correct law fails one of them with probability below 1e-3 (5 σ two-sided is 5.7e-7
a cell), while the biases these tests are there to catch (a continuation in ascending
order, the first draw not uniform) are tens of σ at these counts.  Seeds are fixed: the
outcome is the same at every run."""

import itertools
import math
from collections import Counter

import numpy as np
import pytest

from gradedge.experiments.scoring import protocol as P
from gradedge.experiments.scoring import protocol_draws, protocol_fast


def _line_view(xs):
    """A scan whose samples lie on the x axis at ``xs``, every one a candidate."""
    n = len(xs)
    pts = np.column_stack([np.asarray(xs, dtype=float), np.zeros(n)])
    return P.ScanView(pts, np.ones(n, bool), np.ones((1, n), bool), np.array([0]), np.ones(1), np.zeros(1, bool))


def _within(count: int, draws: int, p: float) -> bool:
    return abs(count - draws * p) <= 5.0 * math.sqrt(draws * p * (1.0 - p)) + 1.0


class _Calls:
    """A generator that counts the calls made of it (the continuation path taken or not)."""

    def __init__(self, seed):
        self.rng, self.calls = np.random.default_rng(seed), []

    def integers(self, *a, **kw):
        self.calls.append("integers")
        return self.rng.integers(*a, **kw)


def _paths():
    return ["python", "c"] if protocol_fast.built() else ["python"]


def _uniform(kernel, view, k, eps, draws, rng):
    """The uniform draws of ``view`` on one path: the reference, or the compiled rows."""
    if kernel == "python":
        return P._uniform_draws(view, k, eps, draws, rng)  # noqa: SLF001 - the draw under test
    cand = np.flatnonzero(view.candidate)
    kept, count = protocol_fast.uniform_draws(cand, k, view.blocked_by(eps), len(view.candidate), draws, rng)
    return [kept[d, :count[d]] for d in range(draws)]


@pytest.mark.parametrize("kernel", _paths())
@pytest.mark.parametrize("width", [None, 40])
def test_a_uniform_draw_of_every_candidate_is_a_uniformly_random_order(monkeypatch, kernel, width):
    # 40 candidates 1 m apart (suppression at 0.1 m blocks none), 40 a draw: the draw is the
    # whole order.  A row of batch_width(40) = 192 misses some candidate with probability
    # about 0.27; one of 40 names about 25 of them, the continuation orders the other 15
    monkeypatch.setattr(P, "KERNEL", "python")
    if width is not None:
        monkeypatch.setattr(protocol_draws, "batch_width", lambda k: width)
        monkeypatch.setattr(protocol_fast, "batch_width", lambda k: width)
    n, draws = 40, 8000
    view = _line_view(np.arange(n, dtype=float))
    rng = _Calls(5)
    got = _uniform(kernel, view, n, 0.1, draws, rng)
    assert rng.calls == ["integers", "integers"]  # the batch, then the continuations
    orders = np.array(got)
    assert orders.shape == (draws, n) and (np.sort(orders, axis=1) == np.arange(n)).all()
    at = np.zeros((n, n), dtype=np.int64)  # at[c, i]: how often candidate c came i-th
    np.add.at(at, (orders, np.broadcast_to(np.arange(n), orders.shape)), 1)
    bad = [(c, i, int(at[c, i])) for c in range(n) for i in range(n) if not _within(at[c, i], draws, 1.0 / n)]
    assert not bad, bad[:5]


def _exact_law(view, eps, k):
    """Each kept tuple's probability under a full uniform permutation of the candidates."""
    cand = np.flatnonzero(view.candidate)
    law = Counter(tuple(P.suppress(view, np.array(p), eps, k).tolist()) for p in itertools.permutations(cand))
    total = math.factorial(cand.size)
    return {key: v / total for key, v in law.items()}


@pytest.mark.parametrize("kernel", _paths())
@pytest.mark.parametrize("width", [None, 1, 3])
def test_thinned_uniform_draws_have_the_law_of_a_full_permutation_whatever_the_row_length(monkeypatch, kernel,
                                                                                           width):
    # two clusters and a loner: at eps 0.15, of 0, 0.1, 0.2 a draw keeps 0.1 alone or 0 and
    # 0.2, of 1.0, 1.1 one, and 5.0, its first 3 in an order; rows of 1 or 3 entries run
    # out nearly always, so the continuation over the open candidates decides most of the law
    monkeypatch.setattr(P, "KERNEL", "python")
    view = _line_view([0.0, 0.1, 0.2, 1.0, 1.1, 5.0])
    eps, k, draws = 0.15, 3, 6000
    law = _exact_law(view, eps, k)
    if width is not None:
        monkeypatch.setattr(protocol_draws, "batch_width", lambda k: width)
        monkeypatch.setattr(protocol_fast, "batch_width", lambda k: width)
    rng = _Calls(11)
    seen = Counter(tuple(s.tolist()) for s in _uniform(kernel, view, k, eps, draws, rng))
    assert set(seen) <= set(law)
    bad = [(key, seen[key], p) for key, p in law.items() if not _within(seen[key], draws, p)]
    assert not bad, bad[:5]
    assert rng.calls[0] == "integers" and len(rng.calls) <= 2  # the batch, then any continuations' one call
    if width is not None:  # rows of 1 or 3 entries: some run out
        assert len(rng.calls) == 2


@pytest.mark.parametrize("kernel", _paths())
def test_a_uniform_draws_first_candidate_is_each_with_probability_one_over_n(monkeypatch, kernel):
    # the first of each draw's order: 1/n each, here with suppression keeping one only
    monkeypatch.setattr(P, "KERNEL", "python")
    n, draws = 25, 10000
    view = _line_view(np.arange(n) * 0.01)  # all within 0.5 m: the first one blocks the rest
    got = _uniform(kernel, view, 1, 0.5, draws, np.random.default_rng(2))
    first = Counter(int(s[0]) for s in got)
    assert all(_within(first[c], draws, 1.0 / n) for c in range(n)), first


def test_rotated_draws_shift_by_a_uniform_number_of_samples_and_drop_what_lands_on_no_candidate():
    n, draws = 10, 9000
    candidate = np.ones(n, bool)
    candidate[3] = False
    got = protocol_draws.rotated_draws(candidate, np.array([0, 1]), draws, np.random.default_rng(4))
    assert all(3 not in s.tolist() for s in got)

    def shift(s):  # samples 0 and 1 land on d and d + 1; shift 2 or 3 lands one of them on 3
        return int(s[0]) if s.size == 2 else {2: 2, 4: 3}[int(s[0])]

    shifts = Counter(shift(s) for s in got)
    assert set(shifts) == set(range(1, n))  # never 0: the selection always moves
    assert all(_within(shifts[d], draws, 1.0 / (n - 1)) for d in range(1, n)), shifts
    assert protocol_draws.rotated_draws(candidate, np.array([0, 1]), 0, np.random.default_rng(4)) == []
    one = protocol_draws.rotated_draws(candidate[:1], np.array([0]), 2, None)  # one sample: kept, nothing drawn
    assert [s.tolist() for s in one] == [[0], [0]]
