/* gradedge._kernel: PlanarEdgeDetector (gradedge/planar.py), an exact port: Eq. 1
 * as a two-state EKF (Eqs. 7, 10, 11 and the update), footnote 4's open gate.
 * Arithmetic: see _kernel.h.
 */
#include "_kernel.h"

/* ---- PlanarEdgeDetector -------------------------------------------------------- */

void reset_planar_track(Kernel *s)
{
    s->p_have = 0;
    s->p_has_start = 0;
}

int planar_track(Kernel *s, long long k, double z, double var, Ev *ev, Row *row)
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
