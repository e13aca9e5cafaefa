/* gradedge._kernel: what its source files share.
 *
 * The extension is one module built from eight files (setup.py's KERNEL_SOURCES):
 *   _kernel.c            the module, the Kernel type and the stream (gradedge.stream.
 *                        Detector's sample index, validity, gap/resume), events, traces;
 *   _kernel_gradient.c   GradientEdgeDetector: prediction (Eqs. 2-7), the gate
 *                        (Eqs. 8-11, footnote 4), the EKF update and the track start;
 *   _kernel_unscented.c  UnscentedGradientDetector._predict: the principal axes and
 *                        the sigma-point moments;
 *   _kernel_eigen3.c     gradedge.eigen3.closed_form: the symmetric 3x3 eigen-
 *                        decomposition in closed form (of two matrices interleaved);
 *   _kernel_eigen3_ql.c  gradedge.eigen3.tridiagonal_ql: LAPACK dsyevd's path, where
 *                        the closed form declines;
 *   _kernel_planar.c     PlanarEdgeDetector: Eq. 1 as a two-state EKF;
 *   _kernel_block.c      feed_block and Block: every ring of a multi-beam block
 *                        (gradedge.multiring) in one call without the GIL, on one
 *                        thread or shared among several;
 *   _kernel_sample.c     a sample of Kernel.update read as the Python path reads it.
 * This header holds the state (Kernel), the plain-number event and trace row, the
 * helpers more than one file needs (gradedge.model.plane_and_gradient among them),
 * and the functions one file calls in another.
 *
 * Every floating-point expression is the Python one with the same operands in the
 * same order (C and Python both evaluate a * b * c as (a * b) * c), so that the
 * events and the per-sample traces are bit-identical to the Python path.  That needs
 * IEEE double arithmetic without reassociation or fused multiply-add: build with
 * -ffp-contract=off and never with -ffast-math (setup.py does; each file includes the
 * check below).  Python's max(x, 0.0) is (0.0 > x ? 0.0 : x) — it keeps a NaN x,
 * unlike fmax.
 */
#ifndef GRADEDGE_KERNEL_H
#define GRADEDGE_KERNEL_H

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
    int nearer;              /* update rule "nearer" (else "both") */
    double c1, c2, gate, sqrt_gate, range_min, range_max;
    PyObject *gate_obj;      /* the float the events carry */
    int busy;                /* in a feed_block call that released the GIL: every other call
                                on this state is refused until it ends (a data race else) */
    /* gradedge.stream.Detector */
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

/* ---- across the files ------------------------------------------------------------ */

/* Not exported from the shared object: the module's one public symbol stays
 * PyInit__kernel, as when the kernel was one file. */
#if defined(__GNUC__) && !defined(_WIN32)
#define KERNEL_INTERNAL __attribute__((visibility("hidden")))
#else
#define KERNEL_INTERNAL
#endif

/* _kernel_gradient.c: GradientEdgeDetector._reset_track and _track (the unscented kind
 * too); the track returns EV_NONE, EV_GRADIENT or EV_ERROR (a Python error set). */
KERNEL_INTERNAL void reset_gradient_track(Kernel *s);
KERNEL_INTERNAL int gradient_track(Kernel *s, long long k, double z, double var, Ev *ev, Row *row);

/* _kernel_unscented.c: UnscentedGradientDetector._predict of one bound and of both
 * (see there), and the module functions eigh3, eigh3_pair, unscented_predict and
 * unscented_predict_both (for the tests). */
KERNEL_INTERNAL int unscented_predict(const Kernel *s, int plus, const Est *e, Est *out, double ax[3][3], int *have);
KERNEL_INTERNAL void unscented_predict_both(const Kernel *s, const Est *em, const Est *ep, Est *m, Est *p, int h[2]);
KERNEL_INTERNAL PyObject *kernel_eigh3(PyObject *self, PyObject *args);
KERNEL_INTERNAL PyObject *kernel_unscented_predict(PyObject *self, PyObject *args);
KERNEL_INTERNAL PyObject *kernel_eigh3_pair(PyObject *self, PyObject *args);
KERNEL_INTERNAL PyObject *kernel_unscented_predict_both(PyObject *self, PyObject *args);

/* _kernel_eigen3.c: gradedge.eigen3.closed_form, of one matrix and of two (interleaved:
 * ok[l] as the one's result for a[l]); _kernel_eigen3_ql.c: tridiagonal_ql.  1 with
 * w[i] and the unit eigenvector v[i], ascending in w; 0 where Python returns None. */
KERNEL_INTERNAL int eigen3_closed_form(double a00, double a01, double a02, double a11, double a12, double a22,
                                       double w[3], double v[3][3]);
KERNEL_INTERNAL void eigen3_closed_form2(const double a[2][6], double w[2][3], double v[2][3][3], int ok[2]);
KERNEL_INTERNAL int eigen3_tridiagonal_ql(double a00, double a01, double a02, double a11, double a12, double a22,
                                          double w[3], double v[3][3]);

/* _kernel_planar.c: PlanarEdgeDetector._reset_track and _track. */
KERNEL_INTERNAL void reset_planar_track(Kernel *s);
KERNEL_INTERNAL int planar_track(Kernel *s, long long k, double z, double var, Ev *ev, Row *row);

/* _kernel.c, for _kernel_block.c: kernel_usable, 0 if o is a Kernel that can take samples
 * now, else -1 with an exception set (not a Kernel, not initialised, or busy);
 * kernel_stream, the stream over n samples at byte strides rs, vs with no Python call (it
 * runs without the GIL), its events written to out (room for n) and their number returned
 * (-1 on EV_ERROR, which no kind returns today); kernel_event, the Event of one of them. */
KERNEL_INTERNAL int kernel_usable(PyObject *o);
KERNEL_INTERNAL Py_ssize_t kernel_stream(Kernel *s, const char *r, Py_ssize_t rs, const char *v, Py_ssize_t vs,
                                         Py_ssize_t n, Ev *out);
KERNEL_INTERNAL PyObject *kernel_event(Kernel *s, const Ev *ev);

/* _kernel_sample.c: kernel_sample_init, at the module's init (-1 with an exception set);
 * kernel_as_double, one sample as Python's float() of it once gradedge.arrays.check_real
 * has passed it: 0, or -1 with an exception set. */
KERNEL_INTERNAL int kernel_sample_init(void);
KERNEL_INTERNAL int kernel_as_double(PyObject *o, double *out);

/* _kernel_block.c: the module function feed_block(kernels, ranges, variances) and the
 * type Block (the same work shared among threads). */
KERNEL_INTERNAL PyObject *kernel_feed_block(PyObject *self, PyObject *args);
KERNEL_INTERNAL extern PyTypeObject BlockType;
KERNEL_INTERNAL extern const int kernel_block_shared;  /* 0: share() does nothing (no atomics) */

#endif
