/* gradedge._kernel: GradientEdgeDetector (gradedge/detector.py), an exact port.
 *
 * gradedge.model.bound_parts (Eqs. 2-3 and their gradients), the prediction of each
 * bound (Eqs. 6-7, footnote 4's singular bounds), the gate (Eqs. 8-11), both update
 * rules of the EKF cycle, the carry of a singular bound and the start of a track
 * (the Eq. 1 check of its third sample).  The unscented kind predicts through
 * _kernel_unscented.c instead.  Arithmetic: see _kernel.h.
 */
#include "_kernel.h"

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

void reset_gradient_track(Kernel *s)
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

int gradient_track(Kernel *s, long long k, double z, double var, Ev *ev, Row *row)
{
    if (!s->have_track)
        return start_track(s, k, z, var, ev, row);
    Est m, p;
    int hm, hp;
    if (s->unscented) {
        int h[2];
        unscented_predict_both(s, &s->minus, &s->plus, &m, &p, h);
        hm = h[0];
        hp = h[1];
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
