/* gradedge._kernel: gradedge/eigen3.py's closed_form, the eigen-decomposition of a
 * symmetric 3x3 matrix that the unscented kind spreads its sigma points along, an exact
 * port: Smith's trigonometric solution with refined axes; it declines (0) where two
 * eigenvalues (nearly) coincide, and the caller then runs tridiagonal_ql
 * (_kernel_eigen3_ql.c).  It writes w[i] and the unit eigenvector v[i][0..2], ascending
 * in w.  Every floating-point operation is the Python one, in its order (see
 * _kernel.h).
 *
 * Why it is written in stages: the solver is one chain of dependent operations (a
 * division or square root every few steps, acos, cos, atan2, sincos), so a core runs
 * it at the latency of that chain, with most of its units idle, and one call is too
 * long for the core to reach the next call's instructions while it waits.  The
 * "both" rule decomposes two independent matrices per sample (one per bound):
 * eigen3_closed_form2 runs the two chains stage by stage, interleaved, so that each
 * stage of one overlaps the same stage of the other.  Each lane performs exactly the
 * operations of eigen3_closed_form, so the results are the same bits.
 */
#include "_kernel.h"

#define E3_REPEATED 1e-6
static const double TURN3 = 2.0 * 3.141592653589793 / 3.0;  /* 2.0 * math.pi / 3.0 */

/* A stage's verdict: go on, declined (Python's None), or done (w, v written). */
enum { CF_GO = 0, CF_DECLINE = 1, CF_DONE = 2 };

/* One decomposition in progress: the matrix and what the later stages need. */
typedef struct {
    double a00, a01, a02, a11, a12, a22;
    double q, p, r, phi;         /* stage 1: the cubic; acos */
    double hi, lo, ww;           /* stage 2: the well-separated eigenvalue */
    double vv[3];                /* stages 3-4: its axis */
    double u[3], t[3], d00, d01, d11, scale;  /* stage 5: the plane normal to it */
    double theta, cs, sn;        /* atan2; cos, sin: the rotation in that plane */
} Cf;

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

/* Stage 1: a diagonal matrix (done), else q, p and r of the characteristic cubic. */
static inline int cf_cubic(Cf *c, double w[3], double v[3][3])
{
    double a00 = c->a00, a01 = c->a01, a02 = c->a02, a11 = c->a11, a12 = c->a12, a22 = c->a22;
    double p1 = a01 * a01 + a02 * a02 + a12 * a12;
    if (p1 == 0.0) {
        w[0] = a00; w[1] = a11; w[2] = a22;
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++) v[i][j] = i == j ? 1.0 : 0.0;
        return CF_DONE;
    }
    double q = (a00 + a11 + a22) / 3.0;
    double b00 = a00 - q, b11 = a11 - q, b22 = a22 - q;
    double p = sqrt((b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * p1) / 6.0);
    if (!(0.0 < p && p < INFINITY))
        return CF_DECLINE;
    double c00 = b00 / p, c11 = b11 / p, c22 = b22 / p, c01 = a01 / p, c02 = a02 / p, c12 = a12 / p;
    double r = 0.5 * (c00 * (c11 * c22 - c12 * c12) - c01 * (c01 * c22 - c12 * c02) + c02 * (c01 * c12 - c11 * c02));
    if (!(-1.0 < r && r < 1.0))
        return CF_DECLINE;
    c->q = q; c->p = p; c->r = r;
    return CF_GO;
}

/* The C library calls are steps of their own, so that two lanes' calls come one after
 * the other and overlap (the calls clobber every register: a lane's work between two
 * of the other's calls would wait for them). */
static inline void cf_acos(Cf *c)
{
    c->phi = acos(c->r) / 3.0;
}

/* Stage 2: the trigonometric roots; the one farther from the other two. */
static inline int cf_roots(Cf *c)
{
    double q = c->q, p = c->p;
    double phi = c->phi;
    double hi = q + 2.0 * p * cos(phi);
    double lo = q + 2.0 * p * cos(phi + TURN3);
    double mid = 3.0 * q - hi - lo;
    c->hi = hi; c->lo = lo;
    c->ww = hi - mid > mid - lo ? hi : lo;
    return CF_GO;
}

/* Stage 3 (refine 0) and 4 (refine 1): its axis from the null space of A - w I, then
 * again through the Rayleigh quotient. */
static inline int cf_axis(Cf *c, int refine)
{
    double a00 = c->a00, a01 = c->a01, a02 = c->a02, a11 = c->a11, a12 = c->a12, a22 = c->a22;
    double w = refine ? rayleigh(a00, a01, a02, a11, a12, a22, c->vv[0], c->vv[1], c->vv[2]) : c->ww;
    if (!null_vector(a00, a01, a02, a11, a12, a22, w, c->vv))
        return CF_DECLINE;
    if (refine)
        c->ww = rayleigh(a00, a01, a02, a11, a12, a22, c->vv[0], c->vv[1], c->vv[2]);
    return CF_GO;
}

/* Stage 5: the orthonormal pair (u, t) normal to v and the 2x2 problem on it. */
static inline int cf_plane(Cf *c)
{
    double a00 = c->a00, a01 = c->a01, a02 = c->a02, a11 = c->a11, a12 = c->a12, a22 = c->a22;
    double v0 = c->vv[0], v1 = c->vv[1], v2 = c->vv[2];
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
    double fhi = fabs(c->hi), flo = fabs(c->lo);
    double scale = flo > fhi ? flo : fhi;  /* max(abs(hi), abs(lo)) */
    double dd = d00 - d11, d2 = 2.0 * d01;
    if (!(sqrt(dd * dd + d2 * d2) > E3_REPEATED * scale))
        return CF_DECLINE;
    c->u[0] = u0; c->u[1] = u1; c->u[2] = u2;
    c->t[0] = t0; c->t[1] = t1; c->t[2] = t2;
    c->d00 = d00; c->d01 = d01; c->d11 = d11; c->scale = scale;
    return CF_GO;
}

/* The Jacobi rotation's angle, then its cosine and sine. */
static inline void cf_atan2(Cf *c)
{
    c->theta = 0.5 * atan2(2.0 * c->d01, c->d00 - c->d11);
}

static inline void cf_sincos(Cf *c)
{
    c->cs = cos(c->theta);
    c->sn = sin(c->theta);
}

/* Stage 6: the Jacobi rotation of the pair, the checks, the three sorted by w. */
static inline int cf_pair(const Cf *c, double w[3], double v[3][3])
{
    double a00 = c->a00, a01 = c->a01, a02 = c->a02, a11 = c->a11, a12 = c->a12, a22 = c->a22;
    double u0 = c->u[0], u1 = c->u[1], u2 = c->u[2], t0 = c->t[0], t1 = c->t[1], t2 = c->t[2];
    double ww = c->ww, scale = c->scale;
    double cs = c->cs, sn = c->sn;
    double e[3] = {cs * u0 + sn * t0, cs * u1 + sn * t1, cs * u2 + sn * t2};
    double f[3] = {cs * t0 - sn * u0, cs * t1 - sn * u1, cs * t2 - sn * u2};
    double we = rayleigh(a00, a01, a02, a11, a12, a22, e[0], e[1], e[2]);
    double wf = rayleigh(a00, a01, a02, a11, a12, a22, f[0], f[1], f[2]);
    if (fabs(ww - we) <= E3_REPEATED * scale || fabs(ww - wf) <= E3_REPEATED * scale)
        return CF_DECLINE;
    if (isnan(ww) || isnan(we) || isnan(wf))
        return CF_DECLINE;
    /* sorted(((w, v), (we, e), (wf, f)), key=w): a stable sort of three */
    double ws[3] = {ww, we, wf};
    const double *vs[3] = {c->vv, e, f};
    int order[3] = {0, 1, 2};
    for (int i = 1; i < 3; i++)
        for (int j = i; j > 0 && ws[order[j]] < ws[order[j - 1]]; j--) {
            int t = order[j]; order[j] = order[j - 1]; order[j - 1] = t;
        }
    for (int i = 0; i < 3; i++) {
        w[i] = ws[order[i]];
        for (int j = 0; j < 3; j++) v[i][j] = vs[order[i]][j];
    }
    return CF_DONE;
}

static inline void cf_init(Cf *c, const double a[6])
{
    c->a00 = a[0]; c->a01 = a[1]; c->a02 = a[2]; c->a11 = a[3]; c->a12 = a[4]; c->a22 = a[5];
}

int eigen3_closed_form(double a00, double a01, double a02, double a11, double a12, double a22, double w[3],
                       double v[3][3])
{
    Cf c;
    const double a[6] = {a00, a01, a02, a11, a12, a22};
    cf_init(&c, a);
    int st = cf_cubic(&c, w, v);
    if (st == CF_GO) {
        cf_acos(&c);
        st = cf_roots(&c);
    }
    if (st == CF_GO) st = cf_axis(&c, 0);
    if (st == CF_GO) st = cf_axis(&c, 1);
    if (st == CF_GO) st = cf_plane(&c);
    if (st == CF_GO) {
        cf_atan2(&c);
        cf_sincos(&c);
        st = cf_pair(&c, w, v);
    }
    return st == CF_DONE;
}

/* Two decompositions, stage by stage in turn (see the top of this file): ok[l] as
 * eigen3_closed_form's result for a[l]. */
void eigen3_closed_form2(const double a[2][6], double w[2][3], double v[2][3][3], int ok[2])
{
    Cf c[2];
    int st[2];
    cf_init(&c[0], a[0]);
    cf_init(&c[1], a[1]);
    st[0] = cf_cubic(&c[0], w[0], v[0]);
    st[1] = cf_cubic(&c[1], w[1], v[1]);
    if (st[0] == CF_GO) cf_acos(&c[0]);
    if (st[1] == CF_GO) cf_acos(&c[1]);
    if (st[0] == CF_GO) st[0] = cf_roots(&c[0]);
    if (st[1] == CF_GO) st[1] = cf_roots(&c[1]);
    if (st[0] == CF_GO) st[0] = cf_axis(&c[0], 0);
    if (st[1] == CF_GO) st[1] = cf_axis(&c[1], 0);
    if (st[0] == CF_GO) st[0] = cf_axis(&c[0], 1);
    if (st[1] == CF_GO) st[1] = cf_axis(&c[1], 1);
    if (st[0] == CF_GO) st[0] = cf_plane(&c[0]);
    if (st[1] == CF_GO) st[1] = cf_plane(&c[1]);
    if (st[0] == CF_GO) cf_atan2(&c[0]);
    if (st[1] == CF_GO) cf_atan2(&c[1]);
    if (st[0] == CF_GO) cf_sincos(&c[0]);
    if (st[1] == CF_GO) cf_sincos(&c[1]);
    if (st[0] == CF_GO) st[0] = cf_pair(&c[0], w[0], v[0]);
    if (st[1] == CF_GO) st[1] = cf_pair(&c[1], w[1], v[1]);
    ok[0] = st[0] == CF_DONE;
    ok[1] = st[1] == CF_DONE;
}
