/* gradedge._kernel: UnscentedGradientDetector._predict (gradedge/unscented.py), an
 * exact port: the principal axes (the closed form of _kernel_eigen3.c, and LAPACK's
 * dsyevd path of _kernel_eigen3_ql.c where eigenvalues (nearly) coincide) and the
 * sigma-point moments.  The kernel predicts both bounds of a sample in one call
 * (unscented_predict_both): two P decomposed with their chains interleaved, or one
 * x̂ and P with the sigma points shared.  No case is left to Python: a sample costs
 * the same whatever the scan.  Arithmetic: see _kernel.h.
 */
#include "_kernel.h"

/* ---- UnscentedGradientDetector._predict (gradedge/unscented.py) ------------------ */

/* The symmetric part 0.5 (P + Pᵀ) as a[6] = a00, a01, a02, a11, a12, a22; 0 where P is
 * not finite (_principal_axes returns False). */
static inline int symmetric_part(const double P[3][3], double a[6])
{
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            if (!isfinite(P[i][j])) return 0;
    a[0] = 0.5 * (P[0][0] + P[0][0]); a[3] = 0.5 * (P[1][1] + P[1][1]); a[5] = 0.5 * (P[2][2] + P[2][2]);
    a[1] = 0.5 * (P[0][1] + P[1][0]); a[2] = 0.5 * (P[0][2] + P[2][0]); a[4] = 0.5 * (P[1][2] + P[2][1]);
    return 1;
}

/* Whether the closed form may run: else its sums overflow. */
static inline int closed_form_applies(const double a[6])
{
    return fabs(a[0]) + fabs(a[3]) + fabs(a[5]) + fabs(a[1]) + fabs(a[2]) + fabs(a[4]) < INFINITY;
}

/* The columns of sqrt(3 P) along the axes: 1, or 0 where the QL solver did not
 * converge (False).  ok: the closed form's result, else the QL solver runs. */
static inline int axes_from(const double a[6], int ok, double w[3], double v[3][3], double ax[3][3])
{
    if (!ok && !eigen3_tridiagonal_ql(a[0], a[1], a[2], a[3], a[4], a[5], w, v))
        return 0;
    for (int i = 0; i < 3; i++) {
        double sc = sqrt((w[i] > 0.0 ? w[i] : 0.0) * 3.0);  /* negative w clipped, as np.clip does */
        ax[i][0] = v[i][0] * sc; ax[i][1] = v[i][1] * sc; ax[i][2] = v[i][2] * sc;
    }
    return 1;
}

/* _principal_axes: 1 with the three axes in ax, 0 for False (P not finite, or no
 * convergence). */
static int principal_axes(const double P[3][3], double ax[3][3])
{
    double a[6], w[3], v[3][3];
    if (!symmetric_part(P, a))
        return 0;
    int ok = closed_form_applies(a) && eigen3_closed_form(a[0], a[1], a[2], a[3], a[4], a[5], w, v);
    return axes_from(a, ok, w, v, ax);
}

/* _principal_axes of two matrices (the "both" rule's bounds): have[l] 1 or -1 as
 * principal_axes(P[l]) is 1 or 0.  Where both take the closed form, its two chains
 * run interleaved (_kernel_eigen3.c says why). */
static void principal_axes2(const double P0[3][3], const double P1[3][3], double ax[2][3][3], int have[2])
{
    double a[2][6], w[2][3], v[2][3][3];
    int fin[2] = {symmetric_part(P0, a[0]), symmetric_part(P1, a[1])}, cf[2], ok[2] = {0, 0};
    for (int l = 0; l < 2; l++)
        cf[l] = fin[l] && closed_form_applies(a[l]);
    if (cf[0] && cf[1])
        eigen3_closed_form2((const double (*)[6])a, w, v, ok);
    else
        for (int l = 0; l < 2; l++)
            ok[l] = cf[l] && eigen3_closed_form(a[l][0], a[l][1], a[l][2], a[l][3], a[l][4], a[l][5], w[l], v[l]);
    for (int l = 0; l < 2; l++)
        have[l] = fin[l] && axes_from(a[l], ok[l], w[l], v[l], ax[l]) ? 1 : -1;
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

/* The first half of _predict: (x1, x2, f) of the six sigma points x̂ ± r_i into Y, 1;
 * 0 where the centre point or any of them is singular (None). */
static inline int sigma_points(const Kernel *s, int plus, const Est *e, const double ax[3][3], double Y[6][3])
{
    double x0 = e->x[0], x1 = e->x[1], x2 = e->x[2], c1 = s->c1, c2 = s->c2;
    double num, den, f;
    f_parts(plus, x0, x1, x2, c1, c2, &num, &den);
    if (den == 0.0)
        return 0;
    f = num / den;
    if (!(0.0 < f && f < INFINITY))
        return 0;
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
    return 1;
}

/* The second half: their weighted moments into *out, 1; 0 where they overflow (None). */
static inline int moments(const double Y[6][3], Est *out)
{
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

/* UnscentedGradientDetector._predict of one bound: 1 with *out, 0 for None (a singular
 * bound).  axes/have: the principal axes of e->P, computed here when *have is 0 (1:
 * axes, 0: not yet, -1: no finite bound). */
int unscented_predict(const Kernel *s, int plus, const Est *e, Est *out, double ax[3][3], int *have)
{
    double Y[6][3];
    if (*have == 0)
        *have = principal_axes(e->P, ax) ? 1 : -1;
    return *have == 1 && sigma_points(s, plus, e, ax, Y) && moments(Y, out);
}

/* Both bounds from one x̂ and P (the "nearer" rule; the start of a track): the sigma
 * points are the same and only f differs, so the moments of (x1, x2) are shared too.
 * Each bound's values are those of sigma_points and moments, computed once; h[l] 0
 * where that bound is singular. */
static inline void predict_shared(const Kernel *s, const Est *e, const double ax[3][3], Est *m, Est *p, int h[2])
{
    double x0 = e->x[0], x1 = e->x[1], x2 = e->x[2], c1 = s->c1, c2 = s->c2;
    double Y[6][2], F[2][6], num, den, f;
    for (int l = 0; l < 2; l++) {  /* the centre point */
        f_parts(l, x0, x1, x2, c1, c2, &num, &den);
        f = num / den;  /* (a division by 0 only marks the bound singular) */
        h[l] = den != 0.0 && 0.0 < f && f < INFINITY;
    }
    int n = 0;
    for (int sg = 0; sg < 2; sg++) {
        double sign = sg == 0 ? 1.0 : -1.0;
        for (int i = 0; i < 3; i++) {
            double y0 = x0 + sign * ax[i][0], y1 = x1 + sign * ax[i][1], y2 = x2 + sign * ax[i][2];
            for (int l = 0; l < 2; l++) {
                f_parts(l, y0, y1, y2, c1, c2, &num, &den);
                f = num / den;
                h[l] = h[l] && den != 0.0 && 0.0 < f && f < INFINITY;
                F[l][n] = f;
            }
            Y[n][0] = y1; Y[n][1] = y2;
            n++;
        }
    }
    if (!h[0] && !h[1])
        return;
    const double wt = 0.5 / 3.0;
    double m0 = 0.0, m1 = 0.0, m2[2] = {0.0, 0.0};
    for (int i = 0; i < 6; i++) {
        m0 += wt * Y[i][0];
        m1 += wt * Y[i][1];
        m2[0] += wt * F[0][i];
        m2[1] += wt * F[1][i];
    }
    double s00 = 0.0, s01 = 0.0, s11 = 0.0, s02[2] = {0.0, 0.0}, s12[2] = {0.0, 0.0}, s22[2] = {0.0, 0.0};
    for (int i = 0; i < 6; i++) {
        double e0 = Y[i][0] - m0, e1 = Y[i][1] - m1;
        double w0 = e0 * wt, w1 = e1 * wt;
        s00 += w0 * e0;
        s01 += w0 * e1;
        s11 += w1 * e1;
        for (int l = 0; l < 2; l++) {
            double e2 = F[l][i] - m2[l], w2 = e2 * wt;
            s02[l] += w0 * e2;
            s12[l] += w1 * e2;
            s22[l] += w2 * e2;
        }
    }
    int shared = isfinite(m0) && isfinite(m1) && isfinite(s00) && isfinite(s01) && isfinite(s11);
    for (int l = 0; l < 2; l++) {
        Est *out = l ? p : m;
        h[l] = h[l] && shared && isfinite(m2[l]) && isfinite(s02[l]) && isfinite(s12[l]) && isfinite(s22[l]);
        if (!h[l])
            continue;
        out->x[0] = m0; out->x[1] = m1; out->x[2] = m2[l];
        out->P[0][0] = s00;    out->P[0][1] = s01;    out->P[0][2] = s02[l];
        out->P[1][0] = s01;    out->P[1][1] = s11;    out->P[1][2] = s12[l];
        out->P[2][0] = s02[l]; out->P[2][1] = s12[l]; out->P[2][2] = s22[l];
    }
}

/* _predict of both bounds of one sample (minus, then plus), into *m and *p: h[0], h[1]
 * 1 or 0 as unscented_predict's.  The axes are a function of P alone: the same P (the
 * "nearer" rule, a new track) needs them once, as the Python class caches them, and
 * with the same x̂ the sigma points are shared (predict_shared); two different P
 * are decomposed interleaved, and the two bounds' sigma points and moments follow
 * interleaved too, each bound's operations those of unscented_predict. */
void unscented_predict_both(const Kernel *s, const Est *em, const Est *ep, Est *m, Est *p, int h[2])
{
    double ax[2][3][3], Y[2][6][3];
    int have[2];
    if (memcmp(em->P, ep->P, sizeof em->P) == 0) {
        if (!principal_axes(em->P, ax[0])) {
            h[0] = h[1] = 0;
            return;
        }
        if (memcmp(em->x, ep->x, sizeof em->x) == 0) {
            predict_shared(s, em, (const double (*)[3])ax[0], m, p, h);
            return;
        }
        have[0] = have[1] = 1;
        memcpy(ax[1], ax[0], sizeof ax[0]);
    } else {
        principal_axes2(em->P, ep->P, ax, have);
    }
    h[0] = have[0] == 1 && sigma_points(s, 0, em, (const double (*)[3])ax[0], Y[0]);
    h[1] = have[1] == 1 && sigma_points(s, 1, ep, (const double (*)[3])ax[1], Y[1]);
    h[0] = h[0] && moments((const double (*)[3])Y[0], m);
    h[1] = h[1] && moments((const double (*)[3])Y[1], p);
}

/* ---- for the tests: the compiled steps on one input ------------------------------ */

/* What gradedge.eigen3's solvers return: None, or ((w0, v0), (w1, v1), (w2, v2)). */
static PyObject *eig_value(int ok, const double w[3], const double v[3][3])
{
    if (!ok)
        Py_RETURN_NONE;
    return Py_BuildValue("((d(ddd))(d(ddd))(d(ddd)))", w[0], v[0][0], v[0][1], v[0][2], w[1], v[1][0], v[1][1],
                         v[1][2], w[2], v[2][0], v[2][1], v[2][2]);
}

/* What _predict returns: None, or (x̂, P) as tuples. */
static PyObject *est_value(int ok, const Est *e)
{
    if (!ok)
        Py_RETURN_NONE;
    return Py_BuildValue("((ddd)((ddd)(ddd)(ddd)))", e->x[0], e->x[1], e->x[2], e->P[0][0], e->P[0][1],
                         e->P[0][2], e->P[1][0], e->P[1][1], e->P[1][2], e->P[2][0], e->P[2][1], e->P[2][2]);
}

/* _kernel.eigh3(solver, a00, a01, a02, a11, a12, a22): what gradedge.eigen3's
 * closed_form (solver 0) or tridiagonal_ql (1) returns. */
PyObject *kernel_eigh3(PyObject *self, PyObject *args)
{
    int solver;
    double a00, a01, a02, a11, a12, a22, w[3], v[3][3];
    (void)self;
    if (!PyArg_ParseTuple(args, "idddddd", &solver, &a00, &a01, &a02, &a11, &a12, &a22))
        return NULL;
    int ok = solver ? eigen3_tridiagonal_ql(a00, a01, a02, a11, a12, a22, w, v)
                    : eigen3_closed_form(a00, a01, a02, a11, a12, a22, w, v);
    return eig_value(ok, w, v);
}

/* _kernel.eigh3_pair(a, b): (closed_form(*a), closed_form(*b)) as eigen3_closed_form2
 * computes them, interleaved (a, b: the six entries each). */
PyObject *kernel_eigh3_pair(PyObject *self, PyObject *args)
{
    double a[2][6], w[2][3], v[2][3][3];
    int ok[2];
    (void)self;
    if (!PyArg_ParseTuple(args, "(dddddd)(dddddd)", &a[0][0], &a[0][1], &a[0][2], &a[0][3], &a[0][4], &a[0][5],
                          &a[1][0], &a[1][1], &a[1][2], &a[1][3], &a[1][4], &a[1][5]))
        return NULL;
    eigen3_closed_form2((const double (*)[6])a, w, v, ok);
    PyObject *r0 = eig_value(ok[0], w[0], v[0]), *r1 = r0 ? eig_value(ok[1], w[1], v[1]) : NULL;
    PyObject *out = r1 ? PyTuple_Pack(2, r0, r1) : NULL;
    Py_XDECREF(r0);
    Py_XDECREF(r1);
    return out;
}

/* _kernel.unscented_predict(which, x, P, c1, c2): what UnscentedGradientDetector's
 * _predict(which, x, P) returns, for a detector of those c1, c2. */
PyObject *kernel_unscented_predict(PyObject *self, PyObject *args)
{
    const char *which;
    Est e, out;
    Kernel k;
    double ax[3][3];
    int have = 0;
    (void)self;
    if (!PyArg_ParseTuple(args, "s(ddd)((ddd)(ddd)(ddd))dd", &which, &e.x[0], &e.x[1], &e.x[2], &e.P[0][0],
                          &e.P[0][1], &e.P[0][2], &e.P[1][0], &e.P[1][1], &e.P[1][2], &e.P[2][0], &e.P[2][1],
                          &e.P[2][2], &k.c1, &k.c2))
        return NULL;
    int plus = strcmp(which, "plus") == 0;
    if (!plus && strcmp(which, "minus") != 0) {
        PyErr_Format(PyExc_ValueError, "which must be 'minus' or 'plus', got '%s'", which);
        return NULL;
    }
    return est_value(unscented_predict(&k, plus, &e, &out, ax, &have), &out);
}

/* _kernel.unscented_predict_both(x_minus, P_minus, x_plus, P_plus, c1, c2): what
 * _predict("minus", x_minus, P_minus) and _predict("plus", x_plus, P_plus) return, as
 * the kernel computes them for one sample (unscented_predict_both). */
PyObject *kernel_unscented_predict_both(PyObject *self, PyObject *args)
{
    Est e[2], out[2];
    Kernel k;
    int h[2];
    (void)self;
    if (!PyArg_ParseTuple(args, "(ddd)((ddd)(ddd)(ddd))(ddd)((ddd)(ddd)(ddd))dd", &e[0].x[0], &e[0].x[1],
                          &e[0].x[2], &e[0].P[0][0], &e[0].P[0][1], &e[0].P[0][2], &e[0].P[1][0], &e[0].P[1][1],
                          &e[0].P[1][2], &e[0].P[2][0], &e[0].P[2][1], &e[0].P[2][2], &e[1].x[0], &e[1].x[1],
                          &e[1].x[2], &e[1].P[0][0], &e[1].P[0][1], &e[1].P[0][2], &e[1].P[1][0], &e[1].P[1][1],
                          &e[1].P[1][2], &e[1].P[2][0], &e[1].P[2][1], &e[1].P[2][2], &k.c1, &k.c2))
        return NULL;
    unscented_predict_both(&k, &e[0], &e[1], &out[0], &out[1], h);
    PyObject *r0 = est_value(h[0], &out[0]), *r1 = r0 ? est_value(h[1], &out[1]) : NULL;
    PyObject *res = r1 ? PyTuple_Pack(2, r0, r1) : NULL;
    Py_XDECREF(r0);
    Py_XDECREF(r1);
    return res;
}
