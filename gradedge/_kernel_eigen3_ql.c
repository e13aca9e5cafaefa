/* gradedge._kernel: gradedge/eigen3.py's tridiagonal_ql, LAPACK dsyevd for n = 3 as
 * numpy.linalg.eigh runs it (dsytd2 Householder tridiagonalisation, dsteqr implicit
 * QL/QR, dorm2r), an exact port, for every finite matrix: where eigenvalues coincide
 * the unscented transform depends on the axes chosen in their plane, and the
 * reference's axes are eigh's (gradedge/eigen3.py says why).  The unscented kind runs
 * it where the closed form (_kernel_eigen3.c) declines.  It writes w[i] and the unit
 * eigenvector v[i][0..2], ascending in w.  Every floating-point operation is the
 * Python one, in its order (see _kernel.h).
 */
#include "_kernel.h"

/* ---- tridiagonal_ql: LAPACK dsyevd for n = 3 --------------------------------------- */

static const double SAFMIN = 2.2250738585072014e-308;   /* dlamch('S') */
static const double EPS = 1.1102230246251565e-16;       /* dlamch('E') = 2**-53 */
#define MAXSWEEPS 90                                     /* dsteqr's n * MAXIT */
/* gradedge.eigen3's _SAFMAX, _SSFMAX, _SSFMIN (dsteqr's scaling window), _RMIN, _RMAX
 * (dsyevd's), _RTMIN, _RTMAX (dlartg's safe range), as Python computes them: 1/SAFMIN,
 * sqrt(SAFMAX)/3, sqrt(SAFMIN)/EPS**2, sqrt(SAFMIN/(2 EPS)), its inverse, sqrt(SAFMIN),
 * sqrt(SAFMAX/2); written as their shortest round-trip decimals (0x1p+1022,
 * 0x1.5555555555555p+509, 0x1p-405, 0x1p-485, 0x1p+485, 0x1p-511,
 * 0x1.6a09e667f3bcdp+510). */
static const double SAFMAX = 4.49423283715579e+307, SSFMAX = 2.2346346549904327e+153,
                    SSFMIN = 1.210184973390412e-122, RMIN = 1.0010415475915505e-146,
                    RMAX = 9.989595361011175e+145, RTMIN = 1.4916681462400413e-154,
                    RTMAX = 4.740375954054589e+153;

static double lapy2(double x, double y)
{
    double xa = fabs(x), ya = fabs(y);
    double w = xa >= ya ? xa : ya, z = xa >= ya ? ya : xa;
    if (z == 0.0 || w > DBL_MAX)
        return w;
    double t = z / w;
    return w * sqrt(1.0 + t * t);
}

static void lartg(double f, double g, double *c, double *s, double *r)
{
    double f1 = fabs(f), g1 = fabs(g);
    if (g == 0.0) { *c = 1.0; *s = 0.0; *r = f; return; }
    if (f == 0.0) { *c = 0.0; *s = copysign(1.0, g); *r = g1; return; }
    if (RTMIN < f1 && f1 < RTMAX && RTMIN < g1 && g1 < RTMAX) {
        double d = sqrt(f * f + g * g);
        *r = copysign(d, f);
        *c = f1 / d;
        *s = g / *r;
        return;
    }
    /* u = min(SAFMAX, max(SAFMIN, f1, g1)) */
    double u = SAFMIN;
    if (f1 > u) u = f1;
    if (g1 > u) u = g1;
    if (SAFMAX < u) u = SAFMAX;
    double fs = f / u, gs = g / u;
    double d = sqrt(fs * fs + gs * gs);
    double rr = copysign(d, f);
    *c = fabs(fs) / d;
    *s = gs / rr;
    *r = rr * u;
}

static void laev2(double a, double b, double c, double *rt1, double *rt2, double *cs1, double *sn1)
{
    double sm = a + c, df = a - c, adf = fabs(df), tb = b + b, ab = fabs(tb), acmx, acmn, rt, t, cs, tn;
    int sgn1, sgn2;
    if (fabs(a) > fabs(c)) { acmx = a; acmn = c; } else { acmx = c; acmn = a; }
    if (adf > ab) { t = ab / adf; rt = adf * sqrt(1.0 + t * t); }
    else if (adf < ab) { t = adf / ab; rt = ab * sqrt(1.0 + t * t); }
    else rt = ab * sqrt(2.0);
    if (sm < 0.0) {
        *rt1 = 0.5 * (sm - rt); sgn1 = -1;
        *rt2 = (acmx / *rt1) * acmn - (b / *rt1) * b;
    } else if (sm > 0.0) {
        *rt1 = 0.5 * (sm + rt); sgn1 = 1;
        *rt2 = (acmx / *rt1) * acmn - (b / *rt1) * b;
    } else {
        *rt1 = 0.5 * rt; *rt2 = -0.5 * rt; sgn1 = 1;
    }
    if (df >= 0.0) { cs = df + rt; sgn2 = 1; } else { cs = df - rt; sgn2 = -1; }
    if (fabs(cs) > ab) {
        double ct = -tb / cs;
        *sn1 = 1.0 / sqrt(1.0 + ct * ct);
        *cs1 = ct * *sn1;
    } else if (ab == 0.0) {
        *cs1 = 1.0; *sn1 = 0.0;
    } else {
        tn = -cs / tb;
        *cs1 = 1.0 / sqrt(1.0 + tn * tn);
        *sn1 = tn * *cs1;
    }
    if (sgn1 == sgn2) { tn = *cs1; *cs1 = -*sn1; *sn1 = tn; }
}

/* dlascl: x[0..n) * cto/cfrom in steps that neither over- nor underflow. */
static void lascl(double cfrom, double cto, double *x, int n)
{
    double big = 1.0 / SAFMIN, mul;
    int done;
    for (;;) {
        double cfrom1 = cfrom * SAFMIN;
        if (cfrom1 == cfrom) { mul = cto / cfrom; done = 1; }
        else {
            double cto1 = cto / big;
            if (cto1 == cto) { mul = cto; done = 1; cfrom = 1.0; }
            else if (fabs(cfrom1) > fabs(cto) && cto != 0.0) { mul = SAFMIN; done = 0; cfrom = cfrom1; }
            else if (fabs(cto1) > fabs(cfrom)) { mul = big; done = 0; cto = cto1; }
            else {
                mul = cto / cfrom; done = 1;
                if (mul == 1.0) return;
            }
        }
        for (int i = 0; i < n; i++) x[i] = x[i] * mul;
        if (done) return;
    }
}

/* _rotate: columns j, j + 1 of Z (Z[row][col]) times the rotation, unless the identity. */
static inline void rotate(double Z[3][3], int j, double c, double s)
{
    if (c == 1.0 && s == 0.0)
        return;
    for (int i = 0; i < 3; i++) {
        double temp = Z[i][j + 1];
        Z[i][j + 1] = c * temp - s * Z[i][j];
        Z[i][j] = s * temp + c * Z[i][j];
    }
}

/* _steqr: 1 with d ascending and the eigenvectors in Z's columns, 0 without convergence. */
static int steqr(double d[3], double e[2], double Z[3][3])
{
    double rc[2] = {1.0, 1.0}, rs[2] = {0.0, 0.0}, to = 0.0;
    int sweeps = 0, l1 = 0;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) Z[i][j] = i == j ? 1.0 : 0.0;
    while (l1 <= 2) {
        if (l1 > 0)
            e[l1 - 1] = 0.0;
        int m = 2;
        for (int k = l1; k < 2; k++) {
            double tst = fabs(e[k]);
            if (tst == 0.0) { m = k; break; }
            if (tst <= (sqrt(fabs(d[k])) * sqrt(fabs(d[k + 1]))) * EPS) { e[k] = 0.0; m = k; break; }
        }
        int l = l1, lend = m, lsv = l, lendsv = lend;
        l1 = m + 1;
        if (lend == l)
            continue;
        double anorm = 0.0;
        for (int k = l; k <= lend; k++)
            if (anorm < fabs(d[k]) || isnan(d[k])) anorm = fabs(d[k]);
        for (int k = l; k < lend; k++)
            if (anorm < fabs(e[k]) || isnan(e[k])) anorm = fabs(e[k]);
        if (anorm == 0.0)
            continue;
        int iscale = 0;
        if (anorm > SSFMAX) { iscale = 1; to = SSFMAX; }
        else if (anorm < SSFMIN) { iscale = 2; to = SSFMIN; }
        if (iscale) {
            lascl(anorm, to, d + l, lend - l + 1);
            lascl(anorm, to, e + l, lend - l);
        }
        if (fabs(d[lend]) < fabs(d[l])) { l = lendsv; lend = lsv; }
        if (lend > l) {  /* QL */
            while (l <= lend) {
                m = lend;
                for (int k = l; k < lend; k++) {
                    double tst = fabs(e[k]);
                    if (tst * tst <= (EPS * EPS * fabs(d[k])) * fabs(d[k + 1]) + SAFMIN) { m = k; break; }
                }
                if (m < lend)
                    e[m] = 0.0;
                double p = d[l];
                if (m == l) { l += 1; continue; }
                if (m == l + 1) {
                    double rt1, rt2, c, s;
                    laev2(d[l], e[l], d[l + 1], &rt1, &rt2, &c, &s);
                    rotate(Z, l, c, s);
                    d[l] = rt1; d[l + 1] = rt2; e[l] = 0.0;
                    l += 2;
                    continue;
                }
                if (sweeps == MAXSWEEPS)
                    break;
                sweeps += 1;
                double g = (d[l + 1] - p) / (2.0 * e[l]);
                double r = lapy2(g, 1.0);
                g = d[m] - p + (e[l] / (g + copysign(r, g)));
                double s = 1.0, c = 1.0;
                p = 0.0;
                for (int i = m - 1; i >= l; i--) {
                    double f = s * e[i], b = c * e[i];
                    lartg(g, f, &c, &s, &r);
                    if (i != m - 1)
                        e[i + 1] = r;
                    g = d[i + 1] - p;
                    r = (d[i] - g) * s + 2.0 * c * b;
                    p = s * r;
                    d[i + 1] = g + p;
                    g = c * r - b;
                    rc[i] = c; rs[i] = -s;
                }
                for (int j = m - 1; j >= l; j--)
                    rotate(Z, j, rc[j], rs[j]);
                d[l] = d[l] - p;
                e[l] = g;
            }
        } else {  /* QR */
            while (l >= lend) {
                m = lend;
                for (int k = l; k > lend; k--) {
                    double tst = fabs(e[k - 1]);
                    if (tst * tst <= (EPS * EPS * fabs(d[k])) * fabs(d[k - 1]) + SAFMIN) { m = k; break; }
                }
                if (m > lend)
                    e[m - 1] = 0.0;
                double p = d[l];
                if (m == l) { l -= 1; continue; }
                if (m == l - 1) {
                    double rt1, rt2, c, s;
                    laev2(d[l - 1], e[l - 1], d[l], &rt1, &rt2, &c, &s);
                    rotate(Z, l - 1, c, s);
                    d[l - 1] = rt1; d[l] = rt2; e[l - 1] = 0.0;
                    l -= 2;
                    continue;
                }
                if (sweeps == MAXSWEEPS)
                    break;
                sweeps += 1;
                double g = (d[l - 1] - p) / (2.0 * e[l - 1]);
                double r = lapy2(g, 1.0);
                g = d[m] - p + (e[l - 1] / (g + copysign(r, g)));
                double s = 1.0, c = 1.0;
                p = 0.0;
                for (int i = m; i < l; i++) {
                    double f = s * e[i], b = c * e[i];
                    lartg(g, f, &c, &s, &r);
                    if (i != m)
                        e[i - 1] = r;
                    g = d[i] - p;
                    r = (d[i + 1] - g) * s + 2.0 * c * b;
                    p = s * r;
                    d[i] = g + p;
                    g = c * r - b;
                    rc[i] = c; rs[i] = s;
                }
                for (int j = m; j < l; j++)
                    rotate(Z, j, rc[j], rs[j]);
                d[l] = d[l] - p;
                e[l - 1] = g;
            }
        }
        if (iscale) {
            lascl(to, anorm, d + lsv, lendsv - lsv + 1);
            lascl(to, anorm, e + lsv, lendsv - lsv);
        }
        if (sweeps >= MAXSWEEPS)
            return 0;
    }
    for (int i = 0; i < 2; i++) {
        int k = i;
        double p = d[i];
        for (int j = i + 1; j < 3; j++)
            if (d[j] < p) { k = j; p = d[j]; }
        if (k != i) {
            d[k] = d[i]; d[i] = p;
            for (int r = 0; r < 3; r++) { double t = Z[r][i]; Z[r][i] = Z[r][k]; Z[r][k] = t; }
        }
    }
    return 1;
}

int eigen3_tridiagonal_ql(double a00, double a01, double a02, double a11, double a12, double a22, double w[3],
                          double v[3][3])
{
    double anrm = fabs(a00);
    if (fabs(a01) > anrm) anrm = fabs(a01);   /* max() of finite values */
    if (fabs(a02) > anrm) anrm = fabs(a02);
    if (fabs(a11) > anrm) anrm = fabs(a11);
    if (fabs(a12) > anrm) anrm = fabs(a12);
    if (fabs(a22) > anrm) anrm = fabs(a22);
    double sigma = 0.0;
    if (0.0 < anrm && anrm < RMIN) sigma = RMIN / anrm;
    else if (anrm > RMAX) sigma = RMAX / anrm;
    if (sigma != 0.0) {
        double a[6] = {a00, a01, a02, a11, a12, a22};
        lascl(1.0, sigma, a, 6);
        a00 = a[0]; a01 = a[1]; a02 = a[2]; a11 = a[3]; a12 = a[4]; a22 = a[5];
    }
    double alpha = a01, x = a02, tau, u1, e0, t11, t21, t22;
    if (x == 0.0) {
        tau = 0.0; u1 = x; e0 = alpha;
        t11 = a11; t21 = a12; t22 = a22;
    } else {
        double beta = -copysign(lapy2(alpha, fabs(x)), alpha), tiny = SAFMIN / EPS;
        int knt = 0;
        if (fabs(beta) < tiny) {
            for (;;) {
                knt += 1;
                x = x * (1.0 / tiny); beta = beta * (1.0 / tiny); alpha = alpha * (1.0 / tiny);
                if (fabs(beta) >= tiny) break;
            }
            beta = -copysign(lapy2(alpha, fabs(x)), alpha);
        }
        tau = (beta - alpha) / beta;
        u1 = x * (1.0 / (alpha - beta));
        for (int k = 0; k < knt; k++) beta = beta * tiny;
        e0 = beta;
        double y0 = 0.0 + tau * a11;
        double y1 = 0.0 + tau * a12;
        y0 = y0 + tau * (0.0 + a12 * u1);
        y1 = y1 + (tau * u1) * a22;
        y1 = y1 + tau * 0.0;
        double al = -0.5 * tau * ((0.0 + y0 * 1.0) + y1 * u1);
        y0 = y0 + al * 1.0;
        y1 = y1 + al * u1;
        t11 = a11 + (-1.0) * y0;
        t21 = a12 + (-1.0) * y1;
        t11 = t11 + (-y0) * 1.0;
        t21 = t21 + (-y0) * u1;
        t22 = a22 + (-u1) * y1;
        t22 = t22 + (-y1) * u1;
    }
    double d[3] = {a00, t11, t22}, e[2] = {e0, t21}, Z[3][3];
    if (!steqr(d, e, Z))
        return 0;
    if (tau != 0.0) {
        double u[2] = {1.0, u1};
        int rows = u1 != 0.0 ? 2 : 1, cols = 0;
        for (int j = 2; j >= 0 && cols == 0; j--)
            for (int i = 0; i < rows; i++)
                if (Z[1 + i][j] != 0.0) { cols = j + 1; break; }
        for (int j = 0; j < cols; j++) {
            double ww = 0.0;
            for (int i = 0; i < rows; i++) ww = ww + Z[1 + i][j] * u[i];
            if (ww != 0.0) {
                double t = -tau * ww;
                for (int i = 0; i < rows; i++) Z[1 + i][j] = Z[1 + i][j] + u[i] * t;
            }
        }
    }
    for (int j = 0; j < 3; j++) {
        w[j] = sigma != 0.0 ? d[j] * (1.0 / sigma) : d[j];
        for (int i = 0; i < 3; i++) v[j][i] = Z[i][j];
    }
    return 1;
}
