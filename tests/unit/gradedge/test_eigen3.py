"""gradedge.eigen3: the symmetric 3×3 eigensolvers of the unscented detector.

tridiagonal_ql is LAPACK dsyevd as numpy.linalg.eigh runs it, so it is compared with
eigh bit for bit (where numpy's LAPACK is the OpenBLAS it was ported from) on random,
repeated, rank-deficient, indefinite and extreme-scale matrices; both solvers are
checked for accuracy (eigenvalues, orthonormal axes, A = V diag(w) Vᵀ) everywhere.
The compiled twins are compared with these in tests/unit/gradedge/test_unscented_kernel.py."""

import math
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gradedge import eigen3
from tests.helpers import examples


def _lapack_name():
    try:
        return np.__config__.CONFIG["Build Dependencies"]["lapack"]["name"]
    except (AttributeError, KeyError, TypeError):
        return ""


#: The bitwise comparison holds for the LAPACK it was ported from (numpy's wheels).
same_lapack = pytest.mark.skipif("openblas" not in _lapack_name().lower(),
                                 reason=f"numpy's LAPACK is {_lapack_name()!r}, not OpenBLAS")


def matrices(seed, n):
    """n symmetric 3×3 matrices as their six entries, of eight kinds in turn."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        kind = k % 8
        if kind == 0:
            B = rng.normal(size=(3, 3))
            A = B @ B.T
        elif kind == 1:  # v I − c u uᵀ: v twice (a young track's P)
            u = rng.normal(size=3)
            u /= np.linalg.norm(u)
            v = 10.0 ** rng.uniform(-9, -2)
            A = v * np.eye(3) - rng.uniform(0, 1) * v * np.outer(u, u)
        elif kind == 2:  # a triple, or nearly
            Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
            A = Q @ np.diag([1.0, 1.0, 1.0 + rng.choice([0, 1e-15, 1e-12, 1e-8])]) @ Q.T
        elif kind == 3:  # one off-diagonal pair, zero or tiny or not
            A = np.diag(rng.uniform(0.1, 2, 3))
            i, j = [(0, 1), (0, 2), (1, 2)][rng.integers(3)]
            A[i, j] = A[j, i] = rng.choice([0.0, 1e-20, 0.3])
        elif kind == 4:  # dsyevd's and dsteqr's scalings
            B = rng.normal(size=(3, 3))
            A = (B @ B.T) * 10.0 ** float(rng.choice([-300, -200, -150, -140, 140, 150, 200, 300]))
        elif kind == 5:  # indefinite
            B = rng.normal(size=(3, 3))
            A = B + B.T
        elif kind == 6:  # rank one
            u = rng.normal(size=3)
            A = np.outer(u, u) * rng.choice([1.0, 1e-6])
        else:  # small integers: exact ties
            B = rng.integers(-2, 3, size=(3, 3)).astype(float)
            A = B + B.T
        A = 0.5 * (A + A.T)
        out.append(tuple(float(x) for x in (A[0, 0], A[0, 1], A[0, 2], A[1, 1], A[1, 2], A[2, 2])))
    return out + [(0.0,) * 6, (1.0, 0.0, 0.0, 1.0, 0.0, 1.0), (1e-320, 1e-321, 0.0, 1e-320, 0.0, 1e-320),
                  (1e308, 1e308, 0.0, 1e308, 0.0, 1e308), (2.0, 1.0, 0.0, 2.0, 0.0, 2.0)]


def full(a):
    a00, a01, a02, a11, a12, a22 = a
    return np.array([[a00, a01, a02], [a01, a11, a12], [a02, a12, a22]])


def as_arrays(eig):
    """(w (3,), V (3, 3) with the eigenvectors in its columns), as eigh returns them."""
    return np.array([p[0] for p in eig]), np.array([p[1] for p in eig]).T


def bits(x):
    return struct.pack("12d", *x[0].ravel(), *x[1].ravel())


@same_lapack
@pytest.mark.parametrize("seed", range(4))
def test_tridiagonal_ql_is_numpy_eigh_bit_for_bit(seed):
    for a in matrices(seed, 2000):
        assert bits(as_arrays(eigen3.tridiagonal_ql(*a))) == bits(np.linalg.eigh(full(a))), a


@pytest.mark.parametrize("solver", [eigen3.closed_form, eigen3.tridiagonal_ql])
def test_solvers_are_accurate(solver):
    answered = 0
    for a in matrices(7, 1600):
        A = full(a)
        norm = np.abs(A).max()
        if not 1e-150 < norm < 1e150:
            continue  # the reconstruction below would under/overflow
        eig = solver(*a)
        if eig is None:
            assert solver is eigen3.closed_form
            continue
        answered += 1
        w, V = as_arrays(eig)
        if solver is eigen3.tridiagonal_ql:  # (the closed form keeps a diagonal's order)
            assert np.all(np.diff(w) >= 0.0)
        np.testing.assert_allclose(V.T @ V, np.eye(3), atol=1e-9 if solver is eigen3.closed_form else 1e-14)
        np.testing.assert_allclose(V @ np.diag(w) @ V.T, A, atol=1e-13 * norm, rtol=0)
        np.testing.assert_allclose(np.sort(w), np.linalg.eigvalsh(A), atol=1e-13 * norm, rtol=0)
    assert answered > (1000 if solver is eigen3.tridiagonal_ql else 500)


def test_closed_form_declines_repeated_and_ql_answers():
    a = (2.0, 1e-9, 0.0, 2.0, 0.0, 2.0)  # 2 ± 1e-9 and 2
    assert eigen3.closed_form(*a) is None
    w, V = as_arrays(eigen3.tridiagonal_ql(*a))
    np.testing.assert_allclose(w, [2.0 - 1e-9, 2.0, 2.0 + 1e-9], rtol=1e-15)
    np.testing.assert_allclose(np.abs(V), [[math.sqrt(0.5), 0.0, math.sqrt(0.5)], [math.sqrt(0.5), 0.0,
                                           math.sqrt(0.5)], [0.0, 1.0, 0.0]], atol=1e-15)


@settings(max_examples=examples(100), deadline=None)
@given(a=st.tuples(*[st.floats(-1e6, 1e6, allow_nan=False)] * 6))
def test_ql_answers_every_finite_matrix(a):
    eig = eigen3.tridiagonal_ql(*a)
    w, V = as_arrays(eig)
    assert np.all(np.isfinite(w)) and np.all(np.isfinite(V))
    np.testing.assert_allclose(np.linalg.norm(V, axis=0), 1.0, atol=1e-14)
