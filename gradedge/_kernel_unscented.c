/* gradedge._kernel: UnscentedGradientDetector._predict (gradedge/unscented.py), an
 * exact port: the closed-form 3x3 eigen-decomposition, the principal axes and the
 * sigma-point moments.  The rare cases that the Python class hands to
 * numpy.linalg.eigh (and the few comparisons C cannot decide exactly as Python's own
 * math.hypot would) call back the Python _predict for that bound.  Arithmetic: see
 * _kernel.h.
 */
#include "_kernel.h"

/* ---- UnscentedGradientDetector._predict (gradedge/unscented.py) ------------------ */

#define UNS_REPEATED 1e-6
static const double TURN3 = 2.0 * 3.141592653589793 / 3.0;  /* 2.0 * math.pi / 3.0 */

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

/* _eigh3 into w[3], v[3][3] (in the order Python returns them): 1, or 0 where Python
 * returns None or where C cannot be sure it would not (math.hypot is CPython's own, not
 * libm's: a comparison within 1e-12 of its threshold is left to Python). */
static int eigh3(double a00, double a01, double a02, double a11, double a12, double a22, double w[3], double v[3][3])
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
    double h = hypot(d00 - d11, 2.0 * d01), thr = UNS_REPEATED * scale;
    if (!(fabs(h - thr) > 1e-12 * thr))
        return 0;  /* too close to call with libm's hypot (or NaN): Python decides */
    if (!(h > thr))
        return 0;
    double theta = 0.5 * atan2(2.0 * d01, d00 - d11);
    double c = cos(theta), sn = sin(theta);
    double e[3] = {c * u0 + sn * t0, c * u1 + sn * t1, c * u2 + sn * t2};
    double f[3] = {c * t0 - sn * u0, c * t1 - sn * u1, c * t2 - sn * u2};
    double we = rayleigh(a00, a01, a02, a11, a12, a22, e[0], e[1], e[2]);
    double wf = rayleigh(a00, a01, a02, a11, a12, a22, f[0], f[1], f[2]);
    if (fabs(ww - we) <= UNS_REPEATED * scale || fabs(ww - wf) <= UNS_REPEATED * scale)
        return 0;
    if (isnan(ww) || isnan(we) || isnan(wf))
        return 0;  /* sorted() with NaN keys: left to Python */
    /* sorted(((w, v), (we, e), (wf, f)), key=w): a stable sort of three */
    double ws[3] = {ww, we, wf};
    const double *vs[3] = {vv, e, f};
    double vcopy[3] = {v0, v1, v2};
    vs[0] = vcopy;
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

/* _principal_axes: 1 with the three axes in ax, 0 for False (P not finite), -1 for
 * None or for a case left to Python. */
static int principal_axes(const double P[3][3], double ax[3][3])
{
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            if (!isfinite(P[i][j])) return 0;
    double a00 = 0.5 * (P[0][0] + P[0][0]), a11 = 0.5 * (P[1][1] + P[1][1]), a22 = 0.5 * (P[2][2] + P[2][2]);
    double a01 = 0.5 * (P[0][1] + P[1][0]), a02 = 0.5 * (P[0][2] + P[2][0]), a12 = 0.5 * (P[1][2] + P[2][1]);
    if (!(fabs(a00) + fabs(a11) + fabs(a22) + fabs(a01) + fabs(a02) + fabs(a12) < INFINITY))
        return -1;
    double w[3], v[3][3];
    if (!eigh3(a00, a01, a02, a11, a12, a22, w, v))
        return -1;
    for (int i = 0; i < 3; i++) {
        double sc = sqrt((w[i] > 0.0 ? w[i] : 0.0) * 3.0);
        ax[i][0] = v[i][0] * sc; ax[i][1] = v[i][1] * sc; ax[i][2] = v[i][2] * sc;
    }
    return 1;
}

/* num and den of f-/f+, as _f_minus/_f_plus. */
static inline void f_parts(int plus, double d0, double d1, double d2, double c1, double c2, double *num, double *den)
{
    double n_m = 2.0 * d0 * c1 - d1;
    double k = 1.0 + 2.0 * c2;
    if (!plus) {
        *num = d2 * n_m;
        *den = d0 * k - 2.0 * d1 * c1;
        return;
    }
    double D_m = d0 * k - 2.0 * d1 * c1;
    double L = d0 * d0 + d1 * d1 - 2.0 * d0 * d1 * c1;
    double Q = c1 * d0 * d1 + c1 * d1 * d2 - d1 * d1 - c2 * d0 * d2;
    double M = 2.0 * L * d1 - Q * n_m;
    double e = 2.0 * d1 * c1 - d2;
    *num = d2 * M;
    *den = 2.0 * L * e - Q * D_m;
}

/* The Python _predict for one bound: 1 with *out, 0 for None, -1 on a Python error. */
static int py_predict(const Kernel *s, int plus, const Est *e, Est *out)
{
    const double (*P)[3] = e->P;
    PyObject *res = PyObject_CallFunction(s->py_predict, "s(ddd)((ddd)(ddd)(ddd))", plus ? "plus" : "minus",
                                          e->x[0], e->x[1], e->x[2], P[0][0], P[0][1], P[0][2],
                                          P[1][0], P[1][1], P[1][2], P[2][0], P[2][1], P[2][2]);
    if (res == NULL)
        return -1;
    if (res == Py_None) {
        Py_DECREF(res);
        return 0;
    }
    int ok = PyArg_ParseTuple(res, "(ddd)((ddd)(ddd)(ddd))", &out->x[0], &out->x[1], &out->x[2],
                              &out->P[0][0], &out->P[0][1], &out->P[0][2], &out->P[1][0], &out->P[1][1],
                              &out->P[1][2], &out->P[2][0], &out->P[2][1], &out->P[2][2]);
    Py_DECREF(res);
    return ok ? 1 : -1;
}

/* UnscentedGradientDetector._predict: 1 with *out, 0 for None (a singular bound), -1 on
 * a Python error.  axes/have: the principal axes of e->P, computed here when *have is
 * 0 (1: axes, 0: not yet, -1: P not finite, -2: left to Python). */
int unscented_predict(const Kernel *s, int plus, const Est *e, Est *out, double ax[3][3], int *have)
{
    if (*have == 0) {
        int a = principal_axes(e->P, ax);
        *have = a == 1 ? 1 : a == 0 ? -1 : -2;
    }
    if (*have == -2)
        return py_predict(s, plus, e, out);
    if (*have == -1)
        return 0;
    double x0 = e->x[0], x1 = e->x[1], x2 = e->x[2], c1 = s->c1, c2 = s->c2;
    double num, den, f;
    f_parts(plus, x0, x1, x2, c1, c2, &num, &den);
    if (den == 0.0)
        return 0;
    f = num / den;
    if (!(0.0 < f && f < INFINITY))
        return 0;
    double Y[6][3];
    int n = 0;
    for (int sg = 0; sg < 2; sg++) {
        double sign = sg == 0 ? 1.0 : -1.0;
        for (int i = 0; i < 3; i++) {
            double y0 = x0 + sign * ax[i][0], y1 = x1 + sign * ax[i][1], y2 = x2 + sign * ax[i][2];
            f_parts(plus, y0, y1, y2, c1, c2, &num, &den);
            if (den == 0.0)
                return 0;
            f = num / den;
            if (!(0.0 < f && f < INFINITY))
                return 0;
            Y[n][0] = y1; Y[n][1] = y2; Y[n][2] = f;
            n++;
        }
    }
    const double wt = 0.5 / 3.0;
    double m0 = 0.0, m1 = 0.0, m2 = 0.0;
    for (int i = 0; i < 6; i++) {
        m0 += wt * Y[i][0];
        m1 += wt * Y[i][1];
        m2 += wt * Y[i][2];
    }
    double s00 = 0.0, s01 = 0.0, s02 = 0.0, s11 = 0.0, s12 = 0.0, s22 = 0.0;
    for (int i = 0; i < 6; i++) {
        double e0 = Y[i][0] - m0, e1 = Y[i][1] - m1, e2 = Y[i][2] - m2;
        double w0 = e0 * wt, w1 = e1 * wt, w2 = e2 * wt;
        s00 += w0 * e0;
        s01 += w0 * e1;
        s02 += w0 * e2;
        s11 += w1 * e1;
        s12 += w1 * e2;
        s22 += w2 * e2;
    }
    if (!(isfinite(m0) && isfinite(m1) && isfinite(m2) && isfinite(s00) && isfinite(s01) && isfinite(s02)
          && isfinite(s11) && isfinite(s12) && isfinite(s22)))
        return 0;
    out->x[0] = m0; out->x[1] = m1; out->x[2] = m2;
    out->P[0][0] = s00; out->P[0][1] = s01; out->P[0][2] = s02;
    out->P[1][0] = s01; out->P[1][1] = s11; out->P[1][2] = s12;
    out->P[2][0] = s02; out->P[2][1] = s12; out->P[2][2] = s22;
    return 1;
}
