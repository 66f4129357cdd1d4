/*
 * thrusters.c - port of uvms_fmu/thrusters.py: thrust configuration matrix, the T200 force curve
 * and its inverse (numpy.interp semantics), and thrust allocation with saturation handled by
 * redistribution (the eigen-decomposition pseudo-inverse of _sym_pinv, by cyclic Jacobi).
 */
#include <math.h>

#include "uvms_internal.h"

#define PWM_CENTER 1500.0
#define PWM_SPAN 400.0

void uvms_allocation_matrix(const uvms_params *p, double B[6][UVMS_MAX_THRUSTERS])
{
    for (int r = 0; r < 6; r++)
        for (int i = 0; i < UVMS_MAX_THRUSTERS; i++) B[r][i] = 0.0;
    for (int i = 0; i < p->n_thr && i < UVMS_MAX_THRUSTERS; i++) {
        double rd[3];
        uvms_cross(p->thr_position[i], p->thr_direction[i], rd);
        for (int k = 0; k < 3; k++) {
            B[k][i] = p->thr_direction[i][k];
            B[3 + k][i] = rd[k];
        }
    }
}

/* numpy.interp for increasing xp: the ends outside, fp[j] at a node, else the slope form */
double uvms_interp(double x, const double *xp, const double *fp, int n)
{
    if (isnan(x)) return x;
    if (x > xp[n - 1]) return fp[n - 1];
    if (x < xp[0]) return fp[0];
    int j = 0;
    while (j + 1 < n && xp[j + 1] <= x) j++; /* largest j with xp[j] <= x */
    if (j == n - 1) return fp[n - 1];
    if (xp[j] == x) return fp[j];
    double slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j]);
    double r = slope * (x - xp[j]) + fp[j];
    if (isnan(r)) {
        r = slope * (x - xp[j + 1]) + fp[j + 1];
        if (isnan(r) && fp[j] == fp[j + 1]) r = fp[j];
    }
    return r;
}

double uvms_force_from_command(const uvms_params *p, double c)
{
    double cc = uvms_clip(c, -1.0, 1.0);
    double pwm = PWM_CENTER + PWM_SPAN * cc;
    return uvms_interp(pwm, p->curve_pwm, p->curve_force, p->n_curve);
}

double uvms_command_from_force(const uvms_params *p, double f)
{
    const double *pwm = p->curve_pwm, *force = p->curve_force;
    int n = p->n_curve, i_lo = 0, i_up = n - 1;
    while (i_lo < n - 1 && !(force[i_lo] >= 0.0)) i_lo++; /* first with force >= 0 */
    while (i_up > 0 && !(force[i_up] <= 0.0)) i_up--;     /* last with force <= 0 */
    double c;
    if (f > 0.0)
        c = (uvms_interp(f, force + i_up, pwm + i_up, n - i_up) - PWM_CENTER) / PWM_SPAN;
    else if (f < 0.0)
        c = (uvms_interp(f, force, pwm, i_lo + 1) - PWM_CENTER) / PWM_SPAN;
    else
        c = 0.0;
    if (f >= force[n - 1]) c = 1.0;
    if (f <= force[0]) c = -1.0;
    return uvms_clip(c, -1.0, 1.0);
}

void uvms_allocate(const double B[6][UVMS_MAX_THRUSTERS], int n, const double tau[6], double f_min,
                   double f_max, const int *enabled, const double *weights, double *u)
{
    int free_[UVMS_MAX_THRUSTERS], idx[UVMS_MAX_THRUSTERS];
    double tau_r[6], w_inv[UVMS_MAX_THRUSTERS], uf[UVMS_MAX_THRUSTERS], excess[UVMS_MAX_THRUSTERS];
    if (n > UVMS_MAX_THRUSTERS) n = UVMS_MAX_THRUSTERS;
    for (int i = 0; i < n; i++) {
        u[i] = 0.0;
        free_[i] = enabled ? (enabled[i] != 0) : 1;
    }
    for (int r = 0; r < 6; r++) tau_r[r] = tau[r];
    for (int pass = 0; pass < n; pass++) {
        int nf = 0;
        for (int i = 0; i < n; i++)
            if (free_[i]) idx[nf++] = i;
        if (nf == 0) break;
        for (int j = 0; j < nf; j++) w_inv[j] = 1.0 / (weights ? weights[idx[j]] : 1.0);
        double A[6][6], P[6][6], y[6];
        for (int r = 0; r < 6; r++)
            for (int c = 0; c < 6; c++) {
                double s = 0.0;
                for (int j = 0; j < nf; j++) s += B[r][idx[j]] * w_inv[j] * B[c][idx[j]];
                A[r][c] = s;
            }
        uvms_sym_pinv6(A, P);
        for (int r = 0; r < 6; r++) {
            double s = 0.0;
            for (int c = 0; c < 6; c++) s += P[r][c] * tau_r[c];
            y[r] = s;
        }
        double worst = -INFINITY;
        for (int j = 0; j < nf; j++) {
            double s = 0.0;
            for (int r = 0; r < 6; r++) s += B[r][idx[j]] * y[r];
            uf[j] = w_inv[j] * s;
            double e1 = uf[j] - f_max, e2 = f_min - uf[j];
            excess[j] = (e1 > e2 || isnan(e1)) ? e1 : e2;
            if (excess[j] > worst || isnan(excess[j])) worst = excess[j];
        }
        if (worst <= UVMS_LIMIT_TOL) {
            for (int j = 0; j < nf; j++) u[idx[j]] = uf[j];
            break;
        }
        for (int j = 0; j < nf; j++) {
            if (excess[j] >= worst - UVMS_LIMIT_TOL) {
                int k = idx[j];
                u[k] = (uf[j] > f_max) ? f_max : f_min;
                for (int r = 0; r < 6; r++) tau_r[r] = tau_r[r] - B[r][k] * u[k];
                free_[k] = 0;
            }
        }
        if (isnan(worst)) break; /* non-finite demand: nothing to redistribute */
    }
    for (int i = 0; i < n; i++) {
        int en = enabled ? (enabled[i] != 0) : 1;
        u[i] = en ? uvms_clip(u[i], f_min, f_max) : 0.0;
    }
}
