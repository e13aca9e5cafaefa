"""Eigen-decomposition of a symmetric 3×3 matrix on Python floats: the square root of P
that :mod:`gradedge.unscented` spreads its sigma points along.

Two solvers, both returning ``((w0, v0), (w1, v1), (w2, v2))`` (eigenvalues with unit
eigenvectors, ``vj`` 3-tuples) from the six entries ``a00, a01, a02, a11, a12, a22``:

* :func:`closed_form`: Smith's trigonometric solution with the axes refined through
  null vectors and a 2×2 Jacobi rotation; fast, but it declines (None) where two
  eigenvalues (nearly) coincide, or on values it cannot trust.
* :func:`tridiagonal_ql`: what ``numpy.linalg.eigh`` runs (LAPACK ``dsyevd`` for
  n = 3: ``dsytd2`` Householder tridiagonalisation, ``dsteqr`` implicit QL/QR with
  Wilkinson shifts, ``dorm2r`` back-transformation, with ``dsyevd``'s and ``dsteqr``'s
  scalings), written out operation for operation.  It handles repeated and nearly
  repeated eigenvalues and every finite matrix, in a bounded number of steps (at most
  90 QL/QR sweeps, LAPACK's limit).

Why the second is a port of LAPACK and not any other robust solver (cyclic Jacobi, a
deflated closed form): where two eigenvalues coincide, the eigenvectors are any
orthonormal pair of their plane, and the unscented transform of the detector's
strongly nonlinear f± depends on that choice at first order — rotating the pair of a
young track's P within its plane changes the predicted covariance by up to its own
size (measured on the rows pinned in tests/fixtures/, where a 2-ulp change of P moves
eigh's pair enough to change 812 of 890 such predictions by more than their 2e-10
tolerance, and a cyclic Jacobi solver misses 799 of them).  So "accurate" there means
"the pair the reference picked", and the reference is ``numpy.linalg.eigh``: only its
own algorithm, with its own rounding, picks the same pair.  This one does, bit for bit,
on every pinned row and on 28,000 random, repeated, rank-deficient, indefinite and
extreme-scale (1e-320–1e308) matrices (tests/unit/gradedge/test_eigen3.py compares 8,000 of them with
``numpy.linalg.eigh``).  Where OpenBLAS's BLAS steps inside LAPACK differ from the
reference BLAS (``dsyr2`` adds its two rank-one terms in the other order), this follows
OpenBLAS, the LAPACK of numpy's wheels; with another LAPACK under numpy, eigh may pick
another pair, and the pinned results stay this one's.

The compiled kernel (``gradedge/_kernel_eigen3.c``: the closed form, also two matrices
at once, interleaved; ``gradedge/_kernel_eigen3_ql.c``: the QL solver) performs the same
floating-point operations in the same order, so that the detector's traces are
bit-identical on both.
"""

from __future__ import annotations

import math

__all__ = ["closed_form", "tridiagonal_ql"]

_INF = math.inf
_TURN3 = 2.0 * math.pi / 3.0
#: Two eigenvalues closer than this (relative to the largest |eigenvalue|) are treated
#: as repeated by :func:`closed_form`: their axes are then :func:`tridiagonal_ql`'s.
REPEATED = 1e-6


def closed_form(a00, a01, a02, a11, a12, a22):
    """Eigenvalues and unit eigenvectors of the symmetric 3×3 [[a00, a01, a02], …].

    Returns ``((w0, v0), (w1, v1), (w2, v2))`` in ascending order of w, or None where
    the closed form is not to be trusted (repeated eigenvalues, non-finite values): the
    caller then uses :func:`tridiagonal_ql`.  A diagonal matrix returns its diagonal,
    in its order, and the unit axes.
    """
    p1 = a01 * a01 + a02 * a02 + a12 * a12
    if p1 == 0.0:
        return (a00, (1.0, 0.0, 0.0)), (a11, (0.0, 1.0, 0.0)), (a22, (0.0, 0.0, 1.0))
    # Smith's trigonometric solution of the characteristic cubic.
    q = (a00 + a11 + a22) / 3.0
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    p = math.sqrt((b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * p1) / 6.0)
    if not 0.0 < p < _INF:
        return None
    c00, c11, c22, c01, c02, c12 = b00 / p, b11 / p, b22 / p, a01 / p, a02 / p, a12 / p
    r = 0.5 * (c00 * (c11 * c22 - c12 * c12) - c01 * (c01 * c22 - c12 * c02) + c02 * (c01 * c12 - c11 * c02))
    if not -1.0 < r < 1.0:  # NaN too; |r| = 1 is a repeated eigenvalue
        return None
    phi = math.acos(r) / 3.0
    hi = q + 2.0 * p * math.cos(phi)
    lo = q + 2.0 * p * math.cos(phi + _TURN3)
    mid = 3.0 * q - hi - lo
    # The trigonometric values lose digits near a double root (acos near ±1); only the
    # eigenvalue farther from the other two is well separated.  Its axis from the null
    # space of A − w I, refined once through its Rayleigh quotient; the other two axes
    # from the 2×2 problem on the plane normal to it (a Jacobi rotation), which stays
    # accurate however close their eigenvalues are.
    top = hi - mid > mid - lo
    w = hi if top else lo
    v = _null_vector(a00, a01, a02, a11, a12, a22, w)
    if v is None:
        return None
    v = _null_vector(a00, a01, a02, a11, a12, a22, _rayleigh(a00, a01, a02, a11, a12, a22, v))
    if v is None:
        return None
    v0, v1, v2 = v
    w = _rayleigh(a00, a01, a02, a11, a12, a22, v)
    # An orthonormal pair (u, t) normal to v: u = v × (the unit axis least along v).
    if abs(v0) <= abs(v1) and abs(v0) <= abs(v2):
        u0, u1, u2 = 0.0, v2, -v1
    elif abs(v1) <= abs(v2):
        u0, u1, u2 = -v2, 0.0, v0
    else:
        u0, u1, u2 = v1, -v0, 0.0
    norm = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
    u0, u1, u2 = u0 / norm, u1 / norm, u2 / norm
    t0, t1, t2 = v1 * u2 - v2 * u1, v2 * u0 - v0 * u2, v0 * u1 - v1 * u0
    Au0, Au1, Au2 = a00 * u0 + a01 * u1 + a02 * u2, a01 * u0 + a11 * u1 + a12 * u2, a02 * u0 + a12 * u1 + a22 * u2
    At0, At1, At2 = a00 * t0 + a01 * t1 + a02 * t2, a01 * t0 + a11 * t1 + a12 * t2, a02 * t0 + a12 * t1 + a22 * t2
    b00 = u0 * Au0 + u1 * Au1 + u2 * Au2
    b01 = u0 * At0 + u1 * At1 + u2 * At2
    b11 = t0 * At0 + t1 * At1 + t2 * At2
    scale = max(abs(hi), abs(lo))
    # The pair's split |λe − λf| = hypot(b00 − b11, 2 b01), by its square (math.hypot is
    # CPython's own, not libm's: the square is what C computes alike).  An overflow or a
    # NaN declines: tridiagonal_ql answers every finite matrix.
    dd, d2 = b00 - b11, 2.0 * b01
    if not math.sqrt(dd * dd + d2 * d2) > REPEATED * scale:
        return None  # a (nearly) repeated eigenvalue: its axes are arbitrary
    theta = 0.5 * math.atan2(2.0 * b01, b00 - b11)
    c, s = math.cos(theta), math.sin(theta)
    e = (c * u0 + s * t0, c * u1 + s * t1, c * u2 + s * t2)  # the larger of the pair
    f = (c * t0 - s * u0, c * t1 - s * u1, c * t2 - s * u2)
    we = _rayleigh(a00, a01, a02, a11, a12, a22, e)
    wf = _rayleigh(a00, a01, a02, a11, a12, a22, f)
    if abs(w - we) <= REPEATED * scale or abs(w - wf) <= REPEATED * scale:
        return None
    if math.isnan(w) or math.isnan(we) or math.isnan(wf):
        return None  # no order to sort by
    pairs = sorted(((w, v), (we, e), (wf, f)), key=lambda pair: pair[0])
    return tuple(pairs)


def _rayleigh(a00, a01, a02, a11, a12, a22, v):
    """vᵀ A v."""
    v0, v1, v2 = v
    return (v0 * (a00 * v0 + a01 * v1 + a02 * v2) + v1 * (a01 * v0 + a11 * v1 + a12 * v2)
            + v2 * (a02 * v0 + a12 * v1 + a22 * v2))


def _null_vector(a00, a01, a02, a11, a12, a22, w):
    """The unit vector normal to the rows of A − w I (the longest of their three cross
    products), or None if they all vanish."""
    b00, b11, b22 = a00 - w, a11 - w, a22 - w
    # rows r0 = (b00, a01, a02), r1 = (a01, b11, a12), r2 = (a02, a12, b22)
    x0, x1, x2 = a01 * a12 - a02 * b11, a02 * a01 - b00 * a12, b00 * b11 - a01 * a01  # r0 × r1
    y0, y1, y2 = a01 * b22 - a02 * a12, a02 * a02 - b00 * b22, b00 * a12 - a01 * a02  # r0 × r2
    z0, z1, z2 = b11 * b22 - a12 * a12, a12 * a02 - a01 * b22, a01 * a12 - b11 * a02  # r1 × r2
    nx, ny, nz = x0 * x0 + x1 * x1 + x2 * x2, y0 * y0 + y1 * y1 + y2 * y2, z0 * z0 + z1 * z1 + z2 * z2
    if ny > nx:
        x0, x1, x2, nx = y0, y1, y2, ny
    if nz > nx:
        x0, x1, x2, nx = z0, z1, z2, nz
    if not 0.0 < nx < _INF:
        return None
    norm = math.sqrt(nx)
    return x0 / norm, x1 / norm, x2 / norm


# ---- tridiagonal_ql: LAPACK dsyevd for n = 3 ------------------------------------------
# dlamch('S'), dlamch('E') (dsteqr's eps: half an ulp of 1), dlamch('P') (dsyevd's: one).
_SAFMIN = 2.2250738585072014e-308
_EPS = 2.0 ** -53
_EPS2 = _EPS * _EPS
_SAFMAX = 1.0 / _SAFMIN
_SSFMAX = math.sqrt(_SAFMAX) / 3.0          # dsteqr's scaling window
_SSFMIN = math.sqrt(_SAFMIN) / _EPS2
_SMLNUM = _SAFMIN / (2.0 * _EPS)            # dsyevd's
_RMIN = math.sqrt(_SMLNUM)
_RMAX = math.sqrt(1.0 / _SMLNUM)
_RTMIN = math.sqrt(_SAFMIN)                 # dlartg's
_RTMAX = math.sqrt(_SAFMAX / 2.0)
_HUGE = 1.7976931348623157e308
_MAXSWEEPS = 3 * 30                         # dsteqr's n * MAXIT


def _lapy2(x, y):
    """dlapy2: sqrt(x² + y²) without overflow."""
    xa, ya = abs(x), abs(y)
    w, z = (xa, ya) if xa >= ya else (ya, xa)
    if z == 0.0 or w > _HUGE:
        return w
    t = z / w
    return w * math.sqrt(1.0 + t * t)


def _lartg(f, g):
    """dlartg (LAPACK 3.10's): (c, s, r) with [c s; −s c] (f, g) = (r, 0)."""
    f1, g1 = abs(f), abs(g)
    if g == 0.0:
        return 1.0, 0.0, f
    if f == 0.0:
        return 0.0, math.copysign(1.0, g), g1
    if _RTMIN < f1 < _RTMAX and _RTMIN < g1 < _RTMAX:
        d = math.sqrt(f * f + g * g)
        r = math.copysign(d, f)
        return f1 / d, g / r, r
    u = min(_SAFMAX, max(_SAFMIN, f1, g1))
    fs, gs = f / u, g / u
    d = math.sqrt(fs * fs + gs * gs)
    r = math.copysign(d, f)
    return abs(fs) / d, gs / r, r * u


def _laev2(a, b, c):
    """dlaev2: eigen-decomposition of [[a, b], [b, c]]: (rt1, rt2, cs1, sn1), |rt1| ≥
    |rt2|, (cs1, sn1) the unit eigenvector of rt1."""
    sm, df = a + c, a - c
    adf, tb = abs(df), b + b
    ab = abs(tb)
    acmx, acmn = (a, c) if abs(a) > abs(c) else (c, a)
    if adf > ab:
        t = ab / adf
        rt = adf * math.sqrt(1.0 + t * t)
    elif adf < ab:
        t = adf / ab
        rt = ab * math.sqrt(1.0 + t * t)
    else:
        rt = ab * math.sqrt(2.0)
    if sm < 0.0:
        rt1, sgn1 = 0.5 * (sm - rt), -1
        rt2 = (acmx / rt1) * acmn - (b / rt1) * b
    elif sm > 0.0:
        rt1, sgn1 = 0.5 * (sm + rt), 1
        rt2 = (acmx / rt1) * acmn - (b / rt1) * b
    else:
        rt1, rt2, sgn1 = 0.5 * rt, -0.5 * rt, 1
    if df >= 0.0:
        cs, sgn2 = df + rt, 1
    else:
        cs, sgn2 = df - rt, -1
    if abs(cs) > ab:
        ct = -tb / cs
        sn1 = 1.0 / math.sqrt(1.0 + ct * ct)
        cs1 = ct * sn1
    elif ab == 0.0:
        cs1, sn1 = 1.0, 0.0
    else:
        tn = -cs / tb
        cs1 = 1.0 / math.sqrt(1.0 + tn * tn)
        sn1 = tn * cs1
    if sgn1 == sgn2:
        cs1, sn1 = -sn1, cs1
    return rt1, rt2, cs1, sn1


def _lascl(cfrom, cto, values):
    """dlascl: values × cto/cfrom in steps that neither over- nor underflow."""
    big = 1.0 / _SAFMIN
    while True:
        cfrom1 = cfrom * _SAFMIN
        if cfrom1 == cfrom:  # cfrom is inf
            mul, done = cto / cfrom, True
        else:
            cto1 = cto / big
            if cto1 == cto:  # cto is 0 or inf
                mul, done, cfrom = cto, True, 1.0
            elif abs(cfrom1) > abs(cto) and cto != 0.0:
                mul, done, cfrom = _SAFMIN, False, cfrom1
            elif abs(cto1) > abs(cfrom):
                mul, done, cto = big, False, cto1
            else:
                mul, done = cto / cfrom, True
                if mul == 1.0:
                    return values
        values = [x * mul for x in values]
        if done:
            return values


def _rotate(Z, j, c, s):
    """dlasr('R', 'V', …) for one plane: columns j, j + 1 of Z times the rotation (none
    if it is the identity)."""
    if c == 1.0 and s == 0.0:
        return
    for row in Z:
        temp = row[j + 1]
        row[j + 1] = c * temp - s * row[j]
        row[j] = s * temp + c * row[j]


def _steqr(d, e):
    """dsteqr('I'): eigenvalues (d, ascending) and eigenvectors (the columns of Z) of the
    symmetric tridiagonal matrix with diagonal d (3) and off-diagonal e (2), both
    overwritten; Z is returned, or None if 90 sweeps did not converge."""
    Z = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    rc, rs = [1.0, 1.0], [0.0, 0.0]  # the rotations of one sweep, applied to Z after it
    sweeps = 0
    l1 = 0
    while l1 <= 2:
        # Split off the block l1..m at the first negligible off-diagonal.
        if l1 > 0:
            e[l1 - 1] = 0.0
        m = 2
        for k in range(l1, 2):
            tst = abs(e[k])
            if tst == 0.0:
                m = k
                break
            if tst <= (math.sqrt(abs(d[k])) * math.sqrt(abs(d[k + 1]))) * _EPS:
                e[k] = 0.0
                m = k
                break
        l, lend = l1, m
        lsv, lendsv = l, lend
        l1 = m + 1
        if lend == l:
            continue
        # Scale the block into the range where the shifts cannot over/underflow.
        anorm = 0.0
        for x in d[l:lend + 1] + e[l:lend]:
            if anorm < abs(x) or math.isnan(x):
                anorm = abs(x)
        if anorm == 0.0:
            continue
        iscale = 0
        if anorm > _SSFMAX:
            iscale, to = 1, _SSFMAX
        elif anorm < _SSFMIN:
            iscale, to = 2, _SSFMIN
        if iscale:
            d[l:lend + 1] = _lascl(anorm, to, d[l:lend + 1])
            e[l:lend] = _lascl(anorm, to, e[l:lend])
        if abs(d[lend]) < abs(d[l]):  # QR from the larger end, else QL
            l, lend = lendsv, lsv
        if lend > l:  # QL iteration
            while l <= lend:
                m = lend
                for k in range(l, lend):
                    tst = abs(e[k])
                    if tst * tst <= (_EPS2 * abs(d[k])) * abs(d[k + 1]) + _SAFMIN:
                        m = k
                        break
                if m < lend:
                    e[m] = 0.0
                p = d[l]
                if m == l:  # an eigenvalue found
                    l += 1
                    continue
                if m == l + 1:  # a 2×2 block: directly
                    rt1, rt2, c, s = _laev2(d[l], e[l], d[l + 1])
                    _rotate(Z, l, c, s)
                    d[l], d[l + 1], e[l] = rt1, rt2, 0.0
                    l += 2
                    continue
                if sweeps == _MAXSWEEPS:
                    break
                sweeps += 1
                g = (d[l + 1] - p) / (2.0 * e[l])  # the Wilkinson shift
                r = _lapy2(g, 1.0)
                g = d[m] - p + (e[l] / (g + math.copysign(r, g)))
                s, c, p = 1.0, 1.0, 0.0
                for i in range(m - 1, l - 1, -1):  # chase the bulge up
                    f, b = s * e[i], c * e[i]
                    c, s, r = _lartg(g, f)
                    if i != m - 1:
                        e[i + 1] = r
                    g = d[i + 1] - p
                    r = (d[i] - g) * s + 2.0 * c * b
                    p = s * r
                    d[i + 1] = g + p
                    g = c * r - b
                    rc[i], rs[i] = c, -s
                for j in range(m - 1, l - 1, -1):  # dlasr('R', 'V', 'B')
                    _rotate(Z, j, rc[j], rs[j])
                d[l] = d[l] - p
                e[l] = g
        else:  # QR iteration
            while l >= lend:
                m = lend
                for k in range(l, lend, -1):
                    tst = abs(e[k - 1])
                    if tst * tst <= (_EPS2 * abs(d[k])) * abs(d[k - 1]) + _SAFMIN:
                        m = k
                        break
                if m > lend:
                    e[m - 1] = 0.0
                p = d[l]
                if m == l:
                    l -= 1
                    continue
                if m == l - 1:
                    rt1, rt2, c, s = _laev2(d[l - 1], e[l - 1], d[l])
                    _rotate(Z, l - 1, c, s)
                    d[l - 1], d[l], e[l - 1] = rt1, rt2, 0.0
                    l -= 2
                    continue
                if sweeps == _MAXSWEEPS:
                    break
                sweeps += 1
                g = (d[l - 1] - p) / (2.0 * e[l - 1])
                r = _lapy2(g, 1.0)
                g = d[m] - p + (e[l - 1] / (g + math.copysign(r, g)))
                s, c, p = 1.0, 1.0, 0.0
                for i in range(m, l):  # chase the bulge down
                    f, b = s * e[i], c * e[i]
                    c, s, r = _lartg(g, f)
                    if i != m:
                        e[i - 1] = r
                    g = d[i] - p
                    r = (d[i + 1] - g) * s + 2.0 * c * b
                    p = s * r
                    d[i] = g + p
                    g = c * r - b
                    rc[i], rs[i] = c, s
                for j in range(m, l):  # dlasr('R', 'V', 'F')
                    _rotate(Z, j, rc[j], rs[j])
                d[l] = d[l] - p
                e[l - 1] = g
        if iscale:
            d[lsv:lendsv + 1] = _lascl(to, anorm, d[lsv:lendsv + 1])
            e[lsv:lendsv] = _lascl(to, anorm, e[lsv:lendsv])
        if sweeps >= _MAXSWEEPS:
            return None
    # Selection sort, ascending, swapping the columns of Z along.
    for i in range(2):
        k, p = i, d[i]
        for j in range(i + 1, 3):
            if d[j] < p:
                k, p = j, d[j]
        if k != i:
            d[k], d[i] = d[i], p
            for row in Z:
                row[i], row[k] = row[k], row[i]
    return Z


def tridiagonal_ql(a00, a01, a02, a11, a12, a22):
    """Eigenvalues and unit eigenvectors of the symmetric 3×3 [[a00, a01, a02], …] (finite
    entries) as ``numpy.linalg.eigh`` computes them, bit for bit (module docstring).

    Returns ``((w0, v0), (w1, v1), (w2, v2))`` in ascending order of w, or None if the
    QL/QR iteration did not converge in 90 sweeps (LAPACK's limit, where eigh raises;
    not met by any finite 3×3 matrix tried).
    """
    # dsyevd: scale a matrix whose largest entry is outside [RMIN, RMAX] (dlascl on the
    # lower triangle), to scale the eigenvalues back at the end.
    anrm = max(abs(a00), abs(a01), abs(a02), abs(a11), abs(a12), abs(a22))
    sigma = 0.0
    if 0.0 < anrm < _RMIN:
        sigma = _RMIN / anrm
    elif anrm > _RMAX:
        sigma = _RMAX / anrm
    if sigma:
        a00, a01, a02, a11, a12, a22 = _lascl(1.0, sigma, [a00, a01, a02, a11, a12, a22])
    # dsytd2 ('L'): the reflector H = I − τ u uᵀ, u = (1, u1), that maps column 0's
    # (a01, a02) to (β, 0) (dlarfg), and T = H A H on rows/columns 1, 2 (dsymv, ddot,
    # daxpy, dsyr2 with OpenBLAS's order of the rank-two terms).
    alpha, x = a01, a02
    if x == 0.0:
        tau, u1, e0 = 0.0, x, alpha
        t11, t21, t22 = a11, a12, a22
    else:
        beta = -math.copysign(_lapy2(alpha, abs(x)), alpha)
        tiny = _SAFMIN / _EPS
        knt = 0
        if abs(beta) < tiny:  # rescue a subnormal β's digits
            while True:
                knt += 1
                x, beta, alpha = x * (1.0 / tiny), beta * (1.0 / tiny), alpha * (1.0 / tiny)
                if abs(beta) >= tiny:
                    break
            beta = -math.copysign(_lapy2(alpha, abs(x)), alpha)
        tau = (beta - alpha) / beta
        u1 = x * (1.0 / (alpha - beta))
        for _ in range(knt):
            beta = beta * tiny
        e0 = beta
        # y = τ A₂₂ u (dsymv, lower), then y += −½ τ (yᵀu) u
        y0 = 0.0 + tau * a11
        y1 = 0.0 + tau * a12
        y0 = y0 + tau * (0.0 + a12 * u1)
        y1 = y1 + (tau * u1) * a22
        y1 = y1 + tau * 0.0
        al = -0.5 * tau * ((0.0 + y0 * 1.0) + y1 * u1)
        y0, y1 = y0 + al * 1.0, y1 + al * u1
        # A₂₂ −= u yᵀ + y uᵀ, lower triangle, per column: first (−u_j) y, then (−y_j) u
        t11 = a11 + (-1.0) * y0
        t21 = a12 + (-1.0) * y1
        t11 = t11 + (-y0) * 1.0
        t21 = t21 + (-y0) * u1
        t22 = a22 + (-u1) * y1
        t22 = t22 + (-y1) * u1
    d, e = [a00, t11, t22], [e0, t21]
    Z = _steqr(d, e)
    if Z is None:
        return None
    # dormtr/dorm2r: the eigenvectors of A are H times those of T (rows 1, 2; dlarf
    # skips u's trailing zero and Z's trailing zero columns).
    if tau != 0.0:
        u = (1.0, u1)
        rows = 2 if u1 != 0.0 else 1
        cols = 0
        for j in (2, 1, 0):
            if any(Z[1 + i][j] != 0.0 for i in range(rows)):
                cols = j + 1
                break
        for j in range(cols):
            w = 0.0
            for i in range(rows):
                w = w + Z[1 + i][j] * u[i]
            if w != 0.0:
                t = -tau * w
                for i in range(rows):
                    Z[1 + i][j] = Z[1 + i][j] + u[i] * t
    if sigma:
        d = [x * (1.0 / sigma) for x in d]
    return tuple((d[j], (Z[0][j], Z[1][j], Z[2][j])) for j in range(3))
