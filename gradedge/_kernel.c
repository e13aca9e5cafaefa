/* The compiled on-line kernel of the gradient, unscented and planar detectors.
 *
 * An exact port of the Python reference classes: gradedge.detector.StreamDetector
 * (sample index, validity, gap/resume), GradientEdgeDetector (Eqs. 2-11, footnote 4,
 * the Eq. 1 check of a new track's third sample, both update rules) and
 * gradedge.planar.PlanarEdgeDetector, with gradedge.model.bound_parts and
 * plane_and_gradient written out operation for operation; and
 * gradedge.unscented.UnscentedGradientDetector._predict (the closed-form 3x3
 * eigen-decomposition and the sigma-point moments), whose rare cases that the Python
 * class hands to numpy.linalg.eigh (and the few comparisons C cannot decide exactly
 * as Python's own math.hypot would) call back the Python _predict for that bound.
 *
 * Every floating-point expression below is the Python one with the same operands in
 * the same order (C and Python both evaluate a * b * c as (a * b) * c), so that the
 * events and the per-sample traces are bit-identical to the Python path.  That needs
 * IEEE double arithmetic without reassociation or fused multiply-add: build with
 * -ffp-contract=off and never with -ffast-math (setup.py does).  Python's
 * max(x, 0.0) is (0.0 > x ? 0.0 : x) — it keeps a NaN x, unlike fmax.
 *
 * Plain CPython C API; arrays through the buffer protocol (float64 in, float64 and
 * int8 traces out), so there is no build dependency on numpy.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <float.h>
#include <math.h>
#include <string.h>

/* Refuse the compiler settings that change float results (setup.py turns them off). */
#if defined(__FAST_MATH__) || defined(__ASSOCIATIVE_MATH__) || defined(__RECIPROCAL_MATH__) \
    || defined(__NO_SIGNED_ZEROS__) || (defined(__FINITE_MATH_ONLY__) && __FINITE_MATH_ONLY__)
#error "gradedge._kernel must not be compiled with -ffast-math or its parts: it mirrors Python's float arithmetic"
#endif
#if FLT_EVAL_METHOD != 0
#error "gradedge._kernel needs double arithmetic evaluated in double (FLT_EVAL_METHOD 0, e.g. SSE2, not x87)"
#endif

/* ---- module state: the Event class and the kind strings ------------------------ */
static PyObject *EventType = NULL;   /* gradedge.events.Event */
static PyObject *KIND_GRADIENT = NULL, *KIND_GAP = NULL, *KIND_RESUME = NULL;
/* Event's fields in order; event_direct: build an Event as its dataclass __init__
 * does (object.__new__, then object.__setattr__ per field) without the Python frame.
 * Only while Event is the plain frozen dataclass with these fields and no
 * __post_init__ (checked at import); else the class is called. */
static const char *FIELD_NAMES[9] = {"index", "kind", "D", "gate", "range", "last_index", "last_range",
                                     "next_index", "next_range"};
static PyObject *FIELDS[9];
static PyObject *EMPTY_TUPLE = NULL;
static int event_direct = 0;

enum { EV_ERROR = -1, EV_NONE = 0, EV_GRADIENT = 1, EV_GAP = 2, EV_RESUME = 3 };
enum { PHASE_NONE = 0, PHASE_START = 1, PHASE_TRACK = 2 };

/* An event as plain numbers; has_* = 0 where the Python field is None. */
typedef struct {
    int kind;
    long long index;
    double D;                /* gradient only */
    double range;
    int has_last;
    long long last_index;
    double last_range;
    int has_next;
    long long next_index;
    double next_range;
} Ev;

/* One sample's trace row: D, lower, upper, d_minus, d_plus, s_minus, s_plus; phase. */
typedef struct {
    double v[7];
    int phase;
} Row;

/* x̂ (m) and P (m²) of one hypothesis. */
typedef struct {
    double x[3];
    double P[3][3];
} Est;

typedef struct {
    PyObject_HEAD
    int planar;              /* 0: GradientEdgeDetector, 1: PlanarEdgeDetector */
    int unscented;           /* GradientEdgeDetector with UnscentedGradientDetector._predict */
    PyObject *py_predict;    /* unscented: a Python _predict(which, x, P) for the cases left to it */
    int nearer;              /* update rule "nearer" (else "both") */
    double c1, c2, gate, sqrt_gate, range_min, range_max;
    PyObject *gate_obj;      /* the float the events carry */
    /* StreamDetector */
    long long k;
    int prev_valid;
    int has_last;
    long long last_k;
    double last_z;
    /* GradientEdgeDetector: _minus/_plus (None when !have_track), _start */
    int have_track;
    Est minus, plus;
    int nstart;
    double start_z[2], start_v[2];
    /* PlanarEdgeDetector: _x, _P (None when !p_have), _start */
    int p_have;
    double px[2], pP[2][2];
    int p_has_start;
    double p_start_z, p_start_v;
} Kernel;

static inline double max0(double x) { return 0.0 > x ? 0.0 : x; }  /* Python max(x, 0.0) */

static inline void no_gate(Row *row)
{
    for (int j = 0; j < 7; j++) row->v[j] = NAN;
    row->phase = PHASE_NONE;
}

static inline void set_row(Row *row, double a, double b, double c, double d, double e, double f, double g, int phase)
{
    row->v[0] = a; row->v[1] = b; row->v[2] = c; row->v[3] = d;
    row->v[4] = e; row->v[5] = f; row->v[6] = g; row->phase = phase;
}

/* ---- gradedge.model ------------------------------------------------------------ */

/* plane_and_gradient(d0, d1, c1): 0 where Python returns None. */
static inline int plane_and_gradient(double d0, double d1, double c1, double *f, double *g0, double *g1)
{
    double den = 2.0 * d0 * c1 - d1;
    double den2 = den * den;
    if (!(0.0 < den2 && den2 < INFINITY))
        return 0;
    double ff = d0 * d1 / den;
    if (!(0.0 < ff && ff < INFINITY))
        return 0;
    *f = ff;
    *g0 = -d1 * d1 / den2;
    *g1 = 2.0 * c1 * d0 * d0 / den2;
    return 1;
}

/* bound_parts(which, d0, d1, d2, c1, c2) -> num, den, dn[3], dd[3]. */
static inline void bound_parts(int plus, double d0, double d1, double d2, double c1, double c2,
                               double *num, double *den, double dn[3], double dd[3])
{
    double n_m = 2.0 * d0 * c1 - d1;
    double k = 1.0 + 2.0 * c2;
    double D_m = d0 * k - 2.0 * d1 * c1;
    if (!plus) {
        *num = d2 * n_m;
        *den = D_m;
        dn[0] = 2.0 * c1 * d2; dn[1] = -d2; dn[2] = n_m;
        dd[0] = k; dd[1] = -2.0 * c1; dd[2] = 0.0 * d2;
        return;
    }
    double L = d0 * d0 + d1 * d1 - 2.0 * d0 * d1 * c1;
    double L0 = 2.0 * d0 - 2.0 * d1 * c1, L1 = 2.0 * d1 - 2.0 * d0 * c1;
    double Q = c1 * d0 * d1 + c1 * d1 * d2 - d1 * d1 - c2 * d0 * d2;
    double Q0 = c1 * d1 - c2 * d2, Q1 = c1 * d0 + c1 * d2 - 2.0 * d1, Q2 = c1 * d1 - c2 * d0;
    double M = 2.0 * L * d1 - Q * n_m;
    double M0 = 2.0 * L0 * d1 - Q0 * n_m - Q * 2.0 * c1;
    double M1 = 2.0 * L1 * d1 + 2.0 * L - Q1 * n_m + Q;
    double M2 = -Q2 * n_m;
    double e = 2.0 * d1 * c1 - d2;
    double G = 2.0 * L * e - Q * D_m;
    double G0 = 2.0 * L0 * e - Q0 * D_m - Q * k;
    double G1 = 2.0 * L1 * e + 4.0 * L * c1 - Q1 * D_m + 2.0 * Q * c1;
    double G2 = -2.0 * L - Q2 * D_m;
    *num = d2 * M;
    *den = G;
    dn[0] = d2 * M0; dn[1] = d2 * M1; dn[2] = M + d2 * M2;
    dd[0] = G0; dd[1] = G1; dd[2] = G2;
}

/* ---- GradientEdgeDetector -------------------------------------------------------- */

/* _predict: x̂±(k+1|k), P±(k+1|k) into *out; 0 where the bound is singular. */
static inline int predict(const Kernel *s, int plus, const Est *e, Est *out)
{
    double num, den, dn[3], dd[3];
    bound_parts(plus, e->x[0], e->x[1], e->x[2], s->c1, s->c2, &num, &den, dn, dd);
    if (den == 0.0)
        return 0;
    double f = num / den;  /* Eqs. 2-3 */
    if (!(0.0 < f && f < INFINITY))
        return 0;
    double den2 = den * den;
    if (!(0.0 < den2 && den2 < INFINITY))
        return 0;
    double g0 = (dn[0] * den - num * dd[0]) / den2;
    double g1 = (dn[1] * den - num * dd[1]) / den2;
    double g2 = (dn[2] * den - num * dd[2]) / den2;
    const double (*P)[3] = e->P;
    /* Eq. 7 with the shift structure of ∇F. */
    double h1 = P[1][0] * g0 + P[1][1] * g1 + P[1][2] * g2;
    double h2 = P[2][0] * g0 + P[2][1] * g1 + P[2][2] * g2;
    double h0 = P[0][0] * g0 + P[0][1] * g1 + P[0][2] * g2;
    double q = g0 * h0 + g1 * h1 + g2 * h2;
    /* An overflowed covariance (a huge variance carried in) is a singular bound too. */
    if (!(isfinite(h0) && isfinite(h1) && isfinite(h2) && isfinite(q)))
        return 0;
    out->x[0] = e->x[1]; out->x[1] = e->x[2]; out->x[2] = f;
    out->P[0][0] = P[1][1]; out->P[0][1] = P[1][2]; out->P[0][2] = h1;
    out->P[1][0] = P[2][1]; out->P[1][1] = P[2][2]; out->P[1][2] = h2;
    out->P[2][0] = h1;      out->P[2][1] = h2;      out->P[2][2] = q;
    return 1;
}

/* _carry: shift z into a state without a finite prediction (in place). */
static inline void carry(Est *e, double z, double var)
{
    Est o;
    o.x[0] = e->x[1]; o.x[1] = e->x[2]; o.x[2] = z;
    o.P[0][0] = e->P[1][1]; o.P[0][1] = e->P[1][2]; o.P[0][2] = 0.0;
    o.P[1][0] = e->P[2][1]; o.P[1][1] = e->P[2][2]; o.P[1][2] = 0.0;
    o.P[2][0] = 0.0;        o.P[2][1] = 0.0;        o.P[2][2] = var;
    *e = o;
}

/* _update: x̂(k+1|k+1), P(k+1|k+1) from a predicted hypothesis and the sample. */
static inline void ekf_update(const Est *h, double z, double var, Est *out)
{
    const double (*Pp)[3] = h->P;
    double s = var + max0(Pp[2][2]);
    double k0 = Pp[0][2] / s, k1 = Pp[1][2] / s, k2 = Pp[2][2] / s;  /* K = P Cᵀ s⁻¹ */
    double r = z - h->x[2];
    double x0 = h->x[0] + k0 * r, x1 = h->x[1] + k1 * r, x2 = h->x[2] + k2 * r;
    double p01 = Pp[0][1] - k0 * k1 * s;
    double p02 = Pp[0][2] - k0 * k2 * s;
    double p12 = Pp[1][2] - k1 * k2 * s;
    double p00 = Pp[0][0] - k0 * k0 * s;
    double p11 = Pp[1][1] - k1 * k1 * s;
    double p22 = Pp[2][2] - k2 * k2 * s;
    out->x[0] = x0; out->x[1] = x1; out->x[2] = x2;
    out->P[0][0] = p00; out->P[0][1] = p01; out->P[0][2] = p02;
    out->P[1][0] = p01; out->P[1][1] = p11; out->P[1][2] = p12;
    out->P[2][0] = p02; out->P[2][1] = p12; out->P[2][2] = p22;
}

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
static int unscented_predict(const Kernel *s, int plus, const Est *e, Est *out, double ax[3][3], int *have)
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

static inline void reset_gradient_track(Kernel *s)
{
    s->have_track = 0;
    s->nstart = 0;
}

static inline void restart_from(Kernel *s, double z, double var)
{
    s->have_track = 0;
    s->nstart = 1;
    s->start_z[0] = z;
    s->start_v[0] = var;
}

static inline void feature(const Kernel *s, long long k, double z, double D, Ev *ev)
{
    ev->kind = EV_GRADIENT;
    ev->index = k;
    ev->D = D;
    ev->range = z;
    ev->has_last = s->has_last;
    ev->last_index = s->last_k;
    ev->last_range = s->last_z;
    ev->has_next = 1;
    ev->next_index = k;
    ev->next_range = z;
}

static inline int start_track(Kernel *s, long long k, double z, double var, Ev *ev, Row *row)
{
    if (s->nstart < 2) {
        s->start_z[s->nstart] = z;
        s->start_v[s->nstart] = var;
        s->nstart++;
        no_gate(row);
        return EV_NONE;
    }
    double z0 = s->start_z[0], v0 = s->start_v[0], z1 = s->start_z[1], v1 = s->start_v[1];
    double p, dp0, dp1;
    no_gate(row);
    if (plane_and_gradient(z0, z1, s->c1, &p, &dp0, &dp1)) {
        /* Eq. 1 through the first two samples, its variance propagated to first order. */
        double sv = var + dp0 * dp0 * v0 + dp1 * dp1 * v1;
        double D = (z - p) * (z - p) / sv;
        if (isfinite(D)) {
            double half = s->sqrt_gate * sqrt(sv);
            set_row(row, D, p - half, p + half, p, p, sv, sv, PHASE_START);
            if (D > s->gate) {
                restart_from(s, z, var);
                feature(s, k, z, D, ev);
                return EV_GRADIENT;
            }
        }
    }
    Est e;
    e.x[0] = z0; e.x[1] = z1; e.x[2] = z;
    e.P[0][0] = v0;  e.P[0][1] = 0.0; e.P[0][2] = 0.0;
    e.P[1][0] = 0.0; e.P[1][1] = v1;  e.P[1][2] = 0.0;
    e.P[2][0] = 0.0; e.P[2][1] = 0.0; e.P[2][2] = var;
    s->minus = e;
    s->plus = e;
    s->have_track = 1;
    s->nstart = 0;
    return EV_NONE;
}

static inline int gradient_track(Kernel *s, long long k, double z, double var, Ev *ev, Row *row)
{
    if (!s->have_track)
        return start_track(s, k, z, var, ev, row);
    Est m, p;
    int hm, hp;
    if (s->unscented) {
        double ax[3][3];
        int have = 0;
        hm = unscented_predict(s, 0, &s->minus, &m, ax, &have);
        if (hm < 0)
            return EV_ERROR;
        /* the axes are a function of P alone: the same P (the "nearer" rule, a new
         * track) needs them once, as the Python class caches them */
        if (memcmp(s->minus.P, s->plus.P, sizeof s->plus.P) != 0)
            have = 0;
        hp = unscented_predict(s, 1, &s->plus, &p, ax, &have);
        if (hp < 0)
            return EV_ERROR;
    } else {
        hm = predict(s, 0, &s->minus, &m);
        hp = predict(s, 1, &s->plus, &p);
    }
    if (!hm && !hp) {
        /* Both singular: the gate is the sensor's whole range; carry z in. */
        carry(&s->minus, z, var);
        if (s->nearer)
            s->plus = s->minus;
        else
            carry(&s->plus, z, var);
        set_row(row, 0.0, s->range_min, s->range_max, s->range_max, s->range_max, NAN, NAN, PHASE_TRACK);
        return EV_NONE;
    }
    /* Eq. 10, per bound. */
    double s_m = hm ? var + max0(m.P[2][2]) : NAN;
    double s_p = hp ? var + max0(p.P[2][2]) : NAN;
    double d_m = hm ? m.x[2] : s->range_max;
    double d_p = hp ? p.x[2] : s->range_max;
    double low_d, low_s, high_d, high_s;
    const Est *low_h, *high_h;
    if (!hm || !hp) {
        /* One singular: the gate runs from the finite bound out to range_max. */
        const Est *fin = hm ? &m : &p;
        low_d = fin->x[2]; low_s = hm ? s_m : s_p; low_h = fin;
        high_d = s->range_max; high_s = NAN; high_h = NULL;
    } else if (d_m <= d_p) {
        low_d = d_m; low_s = s_m; low_h = &m; high_d = d_p; high_s = s_p; high_h = &p;
    } else {
        low_d = d_p; low_s = s_p; low_h = &p; high_d = d_m; high_s = s_m; high_h = &m;
    }
    double lower = low_d - s->sqrt_gate * sqrt(low_s);
    double upper = high_h != NULL ? high_d + s->sqrt_gate * sqrt(high_s) : s->range_max;
    /* Eqs. 8-9. */
    double v, sv;
    const Est *nearer;
    if (z < low_d) {
        v = low_d - z; sv = low_s; nearer = low_h;
    } else if (z > high_d) {
        v = z - high_d; sv = high_s; nearer = high_h;
    } else {
        v = 0.0;
        if (high_h == NULL || z - low_d <= high_d - z) {
            sv = low_s; nearer = low_h;
        } else {
            sv = high_s; nearer = high_h;
        }
    }
    double D = v * v / sv;  /* Eq. 11 */
    if (!isfinite(D) || !isfinite(lower)) {
        /* Overflow in the closed forms (absurd ranges): start afresh from z. */
        restart_from(s, z, var);
        no_gate(row);
        return EV_NONE;
    }
    set_row(row, D, lower, upper, d_m, d_p, s_m, s_p, PHASE_TRACK);
    if (D > s->gate) {
        restart_from(s, z, var);
        feature(s, k, z, D, ev);
        return EV_GRADIENT;
    }
    if (s->nearer) {
        if (nearer == NULL) {  /* unreachable: z <= range_max = high_d when high_h is None */
            restart_from(s, z, var);
            return EV_NONE;
        }
        ekf_update(nearer, z, var, &s->minus);
        s->plus = s->minus;
    } else {
        if (hm) ekf_update(&m, z, var, &s->minus); else carry(&s->minus, z, var);
        if (hp) ekf_update(&p, z, var, &s->plus); else carry(&s->plus, z, var);
    }
    return EV_NONE;
}

/* ---- PlanarEdgeDetector -------------------------------------------------------- */

static inline void reset_planar_track(Kernel *s)
{
    s->p_have = 0;
    s->p_has_start = 0;
}

static inline int planar_track(Kernel *s, long long k, double z, double var, Ev *ev, Row *row)
{
    if (!s->p_have) {
        no_gate(row);
        if (!s->p_has_start) {
            s->p_has_start = 1;
            s->p_start_z = z;
            s->p_start_v = var;
            return EV_NONE;
        }
        s->px[0] = s->p_start_z; s->px[1] = z;
        s->pP[0][0] = s->p_start_v; s->pP[0][1] = 0.0;
        s->pP[1][0] = 0.0;          s->pP[1][1] = var;
        s->p_have = 1;
        s->p_has_start = 0;
        return EV_NONE;
    }
    double x1 = s->px[0], x2 = s->px[1];
    double (*P)[2] = s->pP;
    double f, g0, g1;
    if (!plane_and_gradient(x1, x2, s->c1, &f, &g0, &g1)) {  /* Eq. 1 */
        double p11 = P[1][1];
        s->px[0] = x2; s->px[1] = z;
        P[0][0] = p11; P[0][1] = 0.0; P[1][0] = 0.0; P[1][1] = var;
        set_row(row, 0.0, s->range_min, s->range_max, s->range_max, s->range_max, NAN, NAN, PHASE_TRACK);
        return EV_NONE;
    }
    /* Eq. 7 with ∇F = [[0, 1], [g0, g1]]. */
    double h0 = P[0][0] * g0 + P[0][1] * g1;
    double h1 = P[1][0] * g0 + P[1][1] * g1;
    double q = max0(g0 * h0 + g1 * h1);
    double sv = var + q;  /* Eq. 10 */
    double v = z - f;
    double D = v * v / sv;  /* Eq. 11 */
    double half = s->sqrt_gate * sqrt(sv);
    if (!isfinite(D)) {
        reset_planar_track(s);
        s->p_has_start = 1; s->p_start_z = z; s->p_start_v = var;
        no_gate(row);
        return EV_NONE;
    }
    set_row(row, D, f - half, f + half, f, f, sv, sv, PHASE_TRACK);
    if (D > s->gate) {
        reset_planar_track(s);
        s->p_has_start = 1; s->p_start_z = z; s->p_start_v = var;
        feature(s, k, z, D, ev);
        return EV_GRADIENT;
    }
    double Pp00 = P[1][1], Pp01 = h1, Pp10 = h1, Pp11 = q;
    double k0 = Pp01 / sv, k1 = Pp11 / sv;
    s->px[0] = x2 + k0 * v;
    s->px[1] = f + k1 * v;
    P[0][0] = Pp00 - k0 * k0 * sv;
    P[0][1] = Pp01 - k0 * k1 * sv;
    P[1][0] = Pp10 - k1 * k0 * sv;
    P[1][1] = Pp11 - k1 * k1 * sv;
    return EV_NONE;
}

/* ---- StreamDetector ------------------------------------------------------------ */

static inline void reset_track(Kernel *s)
{
    if (s->planar) reset_planar_track(s); else reset_gradient_track(s);
}

static void reset_stream(Kernel *s)
{
    s->k = 0;
    s->prev_valid = 0;
    s->has_last = 0;
    s->last_k = 0;
    s->last_z = 0.0;
    reset_track(s);
}

/* _step on floats: the event (kind EV_NONE for None) and the trace row. */
static inline int step(Kernel *s, double z, double var, Ev *ev, Row *row)
{
    long long k = s->k;
    s->k++;
    if (!(s->range_min <= z && z <= s->range_max && z < INFINITY && 0.0 < var && var < INFINITY)) {
        int kind = EV_NONE;
        if (s->prev_valid) {
            kind = EV_GAP;
            ev->kind = EV_GAP;
            ev->index = k;
            ev->range = z;
            ev->has_last = s->has_last;
            ev->last_index = s->last_k;
            ev->last_range = s->last_z;
            ev->has_next = 0;
        }
        s->prev_valid = 0;
        reset_track(s);
        no_gate(row);
        return kind;
    }
    int resume = !s->prev_valid && k > 0;
    int kind = s->planar ? planar_track(s, k, z, var, ev, row) : gradient_track(s, k, z, var, ev, row);
    if (kind == EV_ERROR)
        return EV_ERROR;
    s->prev_valid = 1;
    s->has_last = 1;
    s->last_k = k;
    s->last_z = z;
    if (kind == EV_NONE && resume) {
        kind = EV_RESUME;
        ev->kind = EV_RESUME;
        ev->index = k;
        ev->range = z;
        ev->has_last = 0;
        ev->has_next = 1;
        ev->next_index = k;
        ev->next_range = z;
    }
    return kind;
}

/* Event(index, kind, D, gate, range, last_index, last_range, next_index, next_range) */
static PyObject *make_event(Kernel *s, int kind, const Ev *ev)
{
    PyObject *args[9] = {NULL};
    PyObject *result = NULL;
    args[0] = PyLong_FromLongLong(ev->index);
    args[1] = kind == EV_GRADIENT ? KIND_GRADIENT : kind == EV_GAP ? KIND_GAP : KIND_RESUME;
    Py_INCREF(args[1]);
    args[2] = kind == EV_GRADIENT ? PyFloat_FromDouble(ev->D) : Py_NewRef(Py_None);
    args[3] = Py_NewRef(s->gate_obj);
    args[4] = PyFloat_FromDouble(ev->range);
    args[5] = ev->has_last ? PyLong_FromLongLong(ev->last_index) : Py_NewRef(Py_None);
    args[6] = ev->has_last ? PyFloat_FromDouble(ev->last_range) : Py_NewRef(Py_None);
    args[7] = ev->has_next ? PyLong_FromLongLong(ev->next_index) : Py_NewRef(Py_None);
    args[8] = ev->has_next ? PyFloat_FromDouble(ev->next_range) : Py_NewRef(Py_None);
    for (int j = 0; j < 9; j++)
        if (args[j] == NULL) goto done;
    if (!event_direct) {
        result = PyObject_Vectorcall(EventType, args, 9, NULL);
        goto done;
    }
    result = PyBaseObject_Type.tp_new((PyTypeObject *)EventType, EMPTY_TUPLE, NULL);
    if (result == NULL)
        goto done;
    for (int j = 0; j < 9; j++) {
        if (PyObject_GenericSetAttr(result, FIELDS[j], args[j]) < 0) {
            Py_CLEAR(result);
            goto done;
        }
    }
done:
    for (int j = 0; j < 9; j++)
        Py_XDECREF(args[j]);
    return result;
}

/* ---- the Python type ----------------------------------------------------------- */

static int Kernel_init(Kernel *self, PyObject *args, PyObject *kwds)
{
    static char *kwlist[] = {"kind", "c1", "c2", "gate", "sqrt_gate", "range_min", "range_max", "update",
                             "predict", NULL};
    const char *kind, *update = "both";
    double c1, c2, gate, sqrt_gate, range_min, range_max;
    PyObject *predict = NULL;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "sdddddd|sO", kwlist, &kind, &c1, &c2, &gate, &sqrt_gate,
                                     &range_min, &range_max, &update, &predict))
        return -1;
    self->unscented = 0;
    if (strcmp(kind, "gradient") == 0) self->planar = 0;
    else if (strcmp(kind, "planar") == 0) self->planar = 1;
    else if (strcmp(kind, "unscented") == 0) {
        self->planar = 0;
        self->unscented = 1;
        if (predict == NULL || !PyCallable_Check(predict)) {
            PyErr_SetString(PyExc_ValueError, "kind 'unscented' needs predict, the Python _predict(which, x, P)");
            return -1;
        }
        Py_INCREF(predict);
        Py_XSETREF(self->py_predict, predict);
    }
    else {
        PyErr_Format(PyExc_ValueError, "kind must be 'gradient', 'planar' or 'unscented', got '%s'", kind);
        return -1;
    }
    if (strcmp(update, "both") == 0) self->nearer = 0;
    else if (strcmp(update, "nearer") == 0) self->nearer = 1;
    else {
        PyErr_Format(PyExc_ValueError, "update must be 'nearer' or 'both', got '%s'", update);
        return -1;
    }
    self->c1 = c1; self->c2 = c2; self->gate = gate; self->sqrt_gate = sqrt_gate;
    self->range_min = range_min; self->range_max = range_max;
    Py_XSETREF(self->gate_obj, PyFloat_FromDouble(gate));
    if (self->gate_obj == NULL)
        return -1;
    reset_stream(self);
    return 0;
}

static void Kernel_dealloc(Kernel *self)
{
    Py_XDECREF(self->gate_obj);
    Py_XDECREF(self->py_predict);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

/* A Kernel made by __new__ without __init__ has no configuration. */
static inline int check_ready(Kernel *self)
{
    if (self->gate_obj == NULL) {
        PyErr_SetString(PyExc_RuntimeError, "Kernel.__init__ was not called");
        return -1;
    }
    return 0;
}

/* float(obj) as StreamDetector._step does it: 0 on success, -1 with the exception set. */
static inline int as_double(PyObject *o, double *out)
{
    if (PyFloat_CheckExact(o)) {
        *out = PyFloat_AS_DOUBLE(o);
        return 0;
    }
    PyObject *f = PyNumber_Float(o);
    if (f == NULL) {
        /* An integer beyond the float range is an out-of-range sample (invalid, as the
           Python path reads it): ±inf by its sign, never an exception. */
        if (!PyErr_ExceptionMatches(PyExc_OverflowError))
            return -1;
        PyErr_Clear();
        PyObject *zero = PyLong_FromLong(0);
        if (zero == NULL)
            return -1;
        int positive = PyObject_RichCompareBool(o, zero, Py_GT);
        Py_DECREF(zero);
        if (positive < 0)
            return -1;
        *out = positive ? INFINITY : -INFINITY;
        return 0;
    }
    *out = PyFloat_AS_DOUBLE(f);
    Py_DECREF(f);
    return 0;
}

/* Build the event of a step and append it to ``events``; -1 with an exception set. */
static int append_event(Kernel *self, int kind, Ev *ev, PyObject *events)
{
    PyObject *e = make_event(self, kind, ev);
    if (e == NULL)
        return -1;
    int rc = PyList_Append(events, e);
    Py_DECREF(e);
    return rc;
}

static PyObject *Kernel_update(Kernel *self, PyObject *const *stack, Py_ssize_t nargs, PyObject *kwnames)
{
    PyObject *args[2] = {NULL, NULL};
    if (kwnames == NULL && nargs == 2) {
        args[0] = stack[0];
        args[1] = stack[1];
    } else {
        /* keywords as the Python method takes them: update(range, variance) */
        Py_ssize_t nkw = kwnames ? PyTuple_GET_SIZE(kwnames) : 0;
        if (nargs > 2) {
            PyErr_Format(PyExc_TypeError, "update() takes 2 arguments (range, variance), got %zd", nargs);
            return NULL;
        }
        for (Py_ssize_t j = 0; j < nargs; j++) args[j] = stack[j];
        for (Py_ssize_t j = 0; j < nkw; j++) {
            PyObject *key = PyTuple_GET_ITEM(kwnames, j);
            int slot = PyUnicode_CompareWithASCIIString(key, "range") == 0 ? 0
                     : PyUnicode_CompareWithASCIIString(key, "variance") == 0 ? 1 : -1;
            if (slot < 0 || args[slot] != NULL) {
                PyErr_Format(PyExc_TypeError, "update() got an unexpected or repeated keyword argument %R", key);
                return NULL;
            }
            args[slot] = stack[nargs + j];
        }
        if (args[0] == NULL || args[1] == NULL) {
            PyErr_SetString(PyExc_TypeError, "update() missing argument: takes (range, variance)");
            return NULL;
        }
    }
    double z, var;
    if (check_ready(self) < 0)
        return NULL;
    if (as_double(args[0], &z) < 0 || as_double(args[1], &var) < 0) {
        if (PyErr_ExceptionMatches(PyExc_TypeError) || PyErr_ExceptionMatches(PyExc_ValueError)) {
            PyErr_Clear();
            PyErr_Format(PyExc_ValueError, "range and variance must be numbers, got %R and %R", args[0], args[1]);
        }
        return NULL;
    }
    Ev ev;
    Row row;
    int kind = step(self, z, var, &ev, &row);
    if (kind == EV_ERROR)
        return NULL;
    if (kind == EV_NONE)
        Py_RETURN_NONE;
    return make_event(self, kind, &ev);
}

/* A C-contiguous buffer of n items of the given struct format ('d' or 'b'). */
static int get_vector(PyObject *o, Py_buffer *view, char fmt, Py_ssize_t itemsize, int writable, const char *name)
{
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(o, view, flags) < 0)
        return -1;
    const char *f = view->format ? view->format : "B";
    if (f[0] == '<' || f[0] == '=' || f[0] == '@') f++;
    if (view->ndim != 1 || view->itemsize != itemsize || f[0] != fmt || f[1] != '\0') {
        PyErr_Format(PyExc_ValueError, "%s must be a 1-D contiguous array of format '%c'", name, fmt);
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

static PyObject *Kernel_feed(Kernel *self, PyObject *args)
{
    PyObject *ro, *vo;
    if (check_ready(self) < 0 || !PyArg_ParseTuple(args, "OO:feed", &ro, &vo))
        return NULL;
    Py_buffer rb, vb;
    if (get_vector(ro, &rb, 'd', 8, 0, "ranges") < 0)
        return NULL;
    if (get_vector(vo, &vb, 'd', 8, 0, "variances") < 0) {
        PyBuffer_Release(&rb);
        return NULL;
    }
    PyObject *events = NULL;
    Py_ssize_t n = rb.shape[0];
    if (vb.shape[0] != n) {
        PyErr_Format(PyExc_ValueError, "ranges and variances must have the same length, got %zd and %zd",
                     n, vb.shape[0]);
        goto done;
    }
    events = PyList_New(0);
    if (events == NULL)
        goto done;
    const double *r = rb.buf, *v = vb.buf;
    for (Py_ssize_t i = 0; i < n; i++) {
        Ev ev;
        Row row;
        int kind = step(self, r[i], v[i], &ev, &row);
        if (kind == EV_ERROR) {
            Py_CLEAR(events);
            goto done;
        }
        if (kind != EV_NONE && append_event(self, kind, &ev, events) < 0) {
            Py_CLEAR(events);
            goto done;
        }
    }
done:
    PyBuffer_Release(&rb);
    PyBuffer_Release(&vb);
    return events;
}

/* run(ranges, variances, D, lower, upper, d_minus, d_plus, s_minus, s_plus, phase):
 * feed the samples and write each one's trace row; return the events. */
static PyObject *Kernel_run(Kernel *self, PyObject *args)
{
    PyObject *objs[10];
    if (check_ready(self) < 0)
        return NULL;
    if (!PyArg_ParseTuple(args, "OOOOOOOOOO:run", &objs[0], &objs[1], &objs[2], &objs[3], &objs[4], &objs[5],
                          &objs[6], &objs[7], &objs[8], &objs[9]))
        return NULL;
    static const char *names[10] = {"ranges", "variances", "D", "lower", "upper", "d_minus", "d_plus",
                                    "s_minus", "s_plus", "phase"};
    Py_buffer b[10];
    int got = 0;
    PyObject *events = NULL;
    for (; got < 10; got++) {
        int is_phase = got == 9;
        if (get_vector(objs[got], &b[got], is_phase ? 'b' : 'd', is_phase ? 1 : 8, got >= 2, names[got]) < 0)
            goto done;
    }
    Py_ssize_t n = b[0].shape[0];
    for (int j = 1; j < 10; j++) {
        if (b[j].shape[0] != n) {
            PyErr_Format(PyExc_ValueError, "%s must have length %zd, got %zd", names[j], n, b[j].shape[0]);
            goto done;
        }
    }
    events = PyList_New(0);
    if (events == NULL)
        goto done;
    const double *r = b[0].buf, *v = b[1].buf;
    double *out[7];
    for (int j = 0; j < 7; j++) out[j] = b[j + 2].buf;
    signed char *phase = b[9].buf;
    for (Py_ssize_t i = 0; i < n; i++) {
        Ev ev;
        Row row;
        int kind = step(self, r[i], v[i], &ev, &row);
        if (kind == EV_ERROR) {
            Py_CLEAR(events);
            goto done;
        }
        for (int j = 0; j < 7; j++) out[j][i] = row.v[j];
        phase[i] = (signed char)row.phase;
        if (kind != EV_NONE && append_event(self, kind, &ev, events) < 0) {
            Py_CLEAR(events);
            goto done;
        }
    }
done:
    for (int j = 0; j < got; j++)
        PyBuffer_Release(&b[j]);
    return events;
}

static PyObject *Kernel_reset(Kernel *self, PyObject *Py_UNUSED(ignored))
{
    reset_stream(self);
    Py_RETURN_NONE;
}

static PyObject *Kernel_samples_seen(Kernel *self, void *Py_UNUSED(closure))
{
    return PyLong_FromLongLong(self->k);
}

static PyMethodDef Kernel_methods[] = {
    {"update", (PyCFunction)(void (*)(void))Kernel_update, METH_FASTCALL | METH_KEYWORDS,
     "update(range, variance) -> Event or None: take one sample."},
    {"feed", (PyCFunction)Kernel_feed, METH_VARARGS,
     "feed(ranges, variances) -> list of Event: take a chunk of float64 samples."},
    {"run", (PyCFunction)Kernel_run, METH_VARARGS,
     "run(ranges, variances, D, lower, upper, d_minus, d_plus, s_minus, s_plus, phase) -> list of Event:\n"
     "take the samples and write each one's trace into the float64 arrays and the int8 phase."},
    {"reset", (PyCFunction)Kernel_reset, METH_NOARGS, "reset(): forget the stream; the next sample is index 0."},
    {NULL, NULL, 0, NULL},
};

static PyGetSetDef Kernel_getset[] = {
    {"samples_seen", (getter)Kernel_samples_seen, NULL, "samples taken since the last reset", NULL},
    {NULL, NULL, NULL, NULL, NULL},
};

static PyTypeObject KernelType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "gradedge._kernel.Kernel",
    .tp_basicsize = sizeof(Kernel),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Kernel(kind, c1, c2, gate, sqrt_gate, range_min, range_max, update='both', predict=None):\n"
              "the state of one gradient ('gradient'), unscented ('unscented', with predict the Python\n"
              "_predict(which, x, P) for the cases it leaves to Python) or planar ('planar') detector stream.",
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)Kernel_init,
    .tp_dealloc = (destructor)Kernel_dealloc,
    .tp_methods = Kernel_methods,
    .tp_getset = Kernel_getset,
};

static struct PyModuleDef kernel_module = {
    PyModuleDef_HEAD_INIT,
    .m_name = "gradedge._kernel",
    .m_doc = "Compiled on-line kernel of GradientEdgeDetector and PlanarEdgeDetector (exact port).",
    .m_size = -1,
};

PyMODINIT_FUNC PyInit__kernel(void)
{
    PyObject *events = PyImport_ImportModule("gradedge.events");
    if (events == NULL)
        return NULL;
    EventType = PyObject_GetAttrString(events, "Event");
    Py_DECREF(events);
    if (EventType == NULL)
        return NULL;
    KIND_GRADIENT = PyUnicode_InternFromString("gradient");
    KIND_GAP = PyUnicode_InternFromString("gap");
    KIND_RESUME = PyUnicode_InternFromString("resume");
    if (!KIND_GRADIENT || !KIND_GAP || !KIND_RESUME)
        return NULL;
    EMPTY_TUPLE = PyTuple_New(0);
    if (EMPTY_TUPLE == NULL)
        return NULL;
    for (int j = 0; j < 9; j++)
        if ((FIELDS[j] = PyUnicode_InternFromString(FIELD_NAMES[j])) == NULL)
            return NULL;
    /* The direct construction holds while Event is a frozen dataclass whose fields are
     * exactly FIELDS, in order, with a __dict__ and no __post_init__. */
    event_direct = 0;
    PyObject *fields = PyObject_GetAttrString(EventType, "__dataclass_fields__");
    PyObject *params = PyObject_GetAttrString(EventType, "__dataclass_params__");
    PyObject *frozen = params ? PyObject_GetAttrString(params, "frozen") : NULL;
    PyErr_Clear();
    if (fields && PyDict_Check(fields) && PyDict_GET_SIZE(fields) == 9 && frozen == Py_True
        && ((PyTypeObject *)EventType)->tp_dictoffset != 0 && !PyObject_HasAttrString(EventType, "__post_init__")) {
        Py_ssize_t pos = 0, j = 0;
        PyObject *key, *value;
        event_direct = 1;
        while (PyDict_Next(fields, &pos, &key, &value)) {
            if (PyUnicode_Compare(key, FIELDS[j++]) != 0) event_direct = 0;
        }
        PyErr_Clear();
    }
    Py_XDECREF(fields);
    Py_XDECREF(params);
    Py_XDECREF(frozen);
    if (PyType_Ready(&KernelType) < 0)
        return NULL;
    PyObject *m = PyModule_Create(&kernel_module);
    if (m == NULL)
        return NULL;
    Py_INCREF(&KernelType);
    if (PyModule_AddObject(m, "Kernel", (PyObject *)&KernelType) < 0) {
        Py_DECREF(&KernelType);
        Py_DECREF(m);
        return NULL;
    }
    if (PyModule_AddIntConstant(m, "EVENT_DIRECT", event_direct) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
