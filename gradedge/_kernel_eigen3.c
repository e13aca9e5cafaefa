/* gradedge._kernel: gradedge/eigen3.py, the eigen-decomposition of a symmetric 3x3
 * matrix that the unscented kind spreads its sigma points along, an exact port:
 *   closed_form     Smith's trigonometric solution with refined axes; declines (0)
 *                   where two eigenvalues (nearly) coincide;
 *   tridiagonal_ql  LAPACK dsyevd for n = 3 as numpy.linalg.eigh runs it (dsytd2
 *                   Householder tridiagonalisation, dsteqr implicit QL/QR, dorm2r),
 *                   for every finite matrix: where eigenvalues coincide the unscented
 *                   transform depends on the axes chosen in their plane, and the
 *                   reference's axes are eigh's (gradedge/eigen3.py says why).
 * Both write w[i] and the unit eigenvector v[i][0..2], ascending in w.  Every
 * floating-point operation is the Python one, in its order (see _kernel.h).
 */
#include "_kernel.h"

#define E3_REPEATED 1e-6
static const double TURN3 = 2.0 * 3.141592653589793 / 3.0;  /* 2.0 * math.pi / 3.0 */

/* ---- closed_form ----------------------------------------------------------------- */

static inline double rayleigh(double a00, double a01, double a02, double a11, double a12, double a22,
                              double v0, double v1, double v2)
{
    return (v0 * (a00 * v0 + a01 * v1 + a02 * v2) + v1 * (a01 * v0 + a11 * v1 + a12 * v2)
            + v2 * (a02 * v0 + a12 * v1 + a22 * v2));
}

/* _null_vector: 0 where Python returns None. */
static inline int null_vector(double a00, double a01, double a02, double a11, double a12, double a22, double w,
                              double v[3])
{
    double b00 = a00 - w, b11 = a11 - w, b22 = a22 - w;
    double x0 = a01 * a12 - a02 * b11, x1 = a02 * a01 - b00 * a12, x2 = b00 * b11 - a01 * a01;
    double y0 = a01 * b22 - a02 * a12, y1 = a02 * a02 - b00 * b22, y2 = b00 * a12 - a01 * a02;
    double z0 = b11 * b22 - a12 * a12, z1 = a12 * a02 - a01 * b22, z2 = a01 * a12 - b11 * a02;
    double nx = x0 * x0 + x1 * x1 + x2 * x2, ny = y0 * y0 + y1 * y1 + y2 * y2, nz = z0 * z0 + z1 * z1 + z2 * z2;
    if (ny > nx) { x0 = y0; x1 = y1; x2 = y2; nx = ny; }
    if (nz > nx) { x0 = z0; x1 = z1; x2 = z2; nx = nz; }
    if (!(0.0 < nx && nx < INFINITY))
        return 0;
    double norm = sqrt(nx);
    v[0] = x0 / norm; v[1] = x1 / norm; v[2] = x2 / norm;
    return 1;
}

int eigen3_closed_form(double a00, double a01, double a02, double a11, double a12, double a22, double w[3],
                       double v[3][3])
{
    double p1 = a01 * a01 + a02 * a02 + a12 * a12;
    if (p1 == 0.0) {
        w[0] = a00; w[1] = a11; w[2] = a22;
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++) v[i][j] = i == j ? 1.0 : 0.0;
        return 1;
    }
    double q = (a00 + a11 + a22) / 3.0;
    double b00 = a00 - q, b11 = a11 - q, b22 = a22 - q;
    double p = sqrt((b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * p1) / 6.0);
    if (!(0.0 < p && p < INFINITY))
        return 0;
    double c00 = b00 / p, c11 = b11 / p, c22 = b22 / p, c01 = a01 / p, c02 = a02 / p, c12 = a12 / p;
    double r = 0.5 * (c00 * (c11 * c22 - c12 * c12) - c01 * (c01 * c22 - c12 * c02) + c02 * (c01 * c12 - c11 * c02));
    if (!(-1.0 < r && r < 1.0))
        return 0;
    double phi = acos(r) / 3.0;
    double hi = q + 2.0 * p * cos(phi);
    double lo = q + 2.0 * p * cos(phi + TURN3);
    double mid = 3.0 * q - hi - lo;
    int top = hi - mid > mid - lo;
    double ww = top ? hi : lo;
    double vv[3];
    if (!null_vector(a00, a01, a02, a11, a12, a22, ww, vv))
        return 0;
    if (!null_vector(a00, a01, a02, a11, a12, a22, rayleigh(a00, a01, a02, a11, a12, a22, vv[0], vv[1], vv[2]), vv))
        return 0;
    double v0 = vv[0], v1 = vv[1], v2 = vv[2];
    ww = rayleigh(a00, a01, a02, a11, a12, a22, v0, v1, v2);
    double u0, u1, u2;
    if (fabs(v0) <= fabs(v1) && fabs(v0) <= fabs(v2)) {
        u0 = 0.0; u1 = v2; u2 = -v1;
    } else if (fabs(v1) <= fabs(v2)) {
        u0 = -v2; u1 = 0.0; u2 = v0;
    } else {
        u0 = v1; u1 = -v0; u2 = 0.0;
    }
    double norm = sqrt(u0 * u0 + u1 * u1 + u2 * u2);
    u0 = u0 / norm; u1 = u1 / norm; u2 = u2 / norm;
    double t0 = v1 * u2 - v2 * u1, t1 = v2 * u0 - v0 * u2, t2 = v0 * u1 - v1 * u0;
    double Au0 = a00 * u0 + a01 * u1 + a02 * u2, Au1 = a01 * u0 + a11 * u1 + a12 * u2,
           Au2 = a02 * u0 + a12 * u1 + a22 * u2;
    double At0 = a00 * t0 + a01 * t1 + a02 * t2, At1 = a01 * t0 + a11 * t1 + a12 * t2,
           At2 = a02 * t0 + a12 * t1 + a22 * t2;
    double d00 = u0 * Au0 + u1 * Au1 + u2 * Au2;
    double d01 = u0 * At0 + u1 * At1 + u2 * At2;
    double d11 = t0 * At0 + t1 * At1 + t2 * At2;
    double fhi = fabs(hi), flo = fabs(lo);
    double scale = flo > fhi ? flo : fhi;  /* max(abs(hi), abs(lo)) */
    double dd = d00 - d11, d2 = 2.0 * d01;
    if (!(sqrt(dd * dd + d2 * d2) > E3_REPEATED * scale))
        return 0;
    double theta = 0.5 * atan2(2.0 * d01, d00 - d11);
    double c = cos(theta), sn = sin(theta);
    double e[3] = {c * u0 + sn * t0, c * u1 + sn * t1, c * u2 + sn * t2};
    double f[3] = {c * t0 - sn * u0, c * t1 - sn * u1, c * t2 - sn * u2};
    double we = rayleigh(a00, a01, a02, a11, a12, a22, e[0], e[1], e[2]);
    double wf = rayleigh(a00, a01, a02, a11, a12, a22, f[0], f[1], f[2]);
    if (fabs(ww - we) <= E3_REPEATED * scale || fabs(ww - wf) <= E3_REPEATED * scale)
        return 0;
    if (isnan(ww) || isnan(we) || isnan(wf))
        return 0;
    /* sorted(((w, v), (we, e), (wf, f)), key=w): a stable sort of three */
    double ws[3] = {ww, we, wf};
    const double *vs[3] = {vv, e, f};
    int order[3] = {0, 1, 2};
    for (int i = 1; i < 3; i++)
        for (int j = i; j > 0 && ws[order[j]] < ws[order[j - 1]]; j--) {
            int t = order[j]; order[j] = order[j - 1]; order[j - 1] = t;
        }
    for (int i = 0; i < 3; i++) {
        w[i] = ws[order[i]];
        for (int j = 0; j < 3; j++) v[i][j] = vs[order[i]][j];
    }
    return 1;
}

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
