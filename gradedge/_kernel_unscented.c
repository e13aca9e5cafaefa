/* gradedge._kernel: UnscentedGradientDetector._predict (gradedge/unscented.py), an
 * exact port: the principal axes (through _kernel_eigen3.c: the closed form, and
 * LAPACK's dsyevd path where eigenvalues (nearly) coincide) and the sigma-point
 * moments.  No case is left to Python: a sample costs the same whatever the scan.
 * Arithmetic: see _kernel.h.
 */
#include "_kernel.h"

/* ---- UnscentedGradientDetector._predict (gradedge/unscented.py) ------------------ */

/* _principal_axes: 1 with the three axes in ax, 0 for False (P not finite, or no
 * convergence). */
static int principal_axes(const double P[3][3], double ax[3][3])
{
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            if (!isfinite(P[i][j])) return 0;
    double a00 = 0.5 * (P[0][0] + P[0][0]), a11 = 0.5 * (P[1][1] + P[1][1]), a22 = 0.5 * (P[2][2] + P[2][2]);
    double a01 = 0.5 * (P[0][1] + P[1][0]), a02 = 0.5 * (P[0][2] + P[2][0]), a12 = 0.5 * (P[1][2] + P[2][1]);
    double w[3], v[3][3];
    int ok = 0;
    if (fabs(a00) + fabs(a11) + fabs(a22) + fabs(a01) + fabs(a02) + fabs(a12) < INFINITY)
        ok = eigen3_closed_form(a00, a01, a02, a11, a12, a22, w, v);
    if (!ok && !eigen3_tridiagonal_ql(a00, a01, a02, a11, a12, a22, w, v))
        return 0;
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

/* UnscentedGradientDetector._predict: 1 with *out, 0 for None (a singular bound); never
 * the -1 (a Python error) that the caller also handles.  axes/have: the principal axes
 * of e->P, computed here when *have is 0 (1: axes, 0: not yet, -1: no finite bound). */
int unscented_predict(const Kernel *s, int plus, const Est *e, Est *out, double ax[3][3], int *have)
{
    if (*have == 0) {
        *have = principal_axes(e->P, ax) ? 1 : -1;
    }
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

/* ---- for the tests: the compiled steps on one input ------------------------------ */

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
    if (!ok)
        Py_RETURN_NONE;
    return Py_BuildValue("((d(ddd))(d(ddd))(d(ddd)))", w[0], v[0][0], v[0][1], v[0][2], w[1], v[1][0], v[1][1],
                         v[1][2], w[2], v[2][0], v[2][1], v[2][2]);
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
    if (!unscented_predict(&k, plus, &e, &out, ax, &have))
        Py_RETURN_NONE;
    return Py_BuildValue("((ddd)((ddd)(ddd)(ddd)))", out.x[0], out.x[1], out.x[2], out.P[0][0], out.P[0][1],
                         out.P[0][2], out.P[1][0], out.P[1][1], out.P[1][2], out.P[2][0], out.P[2][1], out.P[2][2]);
}
