/*
 * thrusters.c - port of uvms_fmu/thrusters.py: thrust configuration matrix, the T200 force curve
 * and its inverse (numpy.interp semantics), and thrust allocation with saturation handled by
 * redistribution (the eigen-decomposition pseudo-inverse of _sym_pinv, by cyclic Jacobi).
 */
#include <math.h>

#include "uvms_internal.h"

#define PWM_CENTER UVMS_PWM_CENTER
#define PWM_SPAN UVMS_PWM_SPAN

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

/* uvms_interp with the segment slopes precomputed, slope[j] = (fp[j + 1] - fp[j]) / (xp[j + 1] -
 * xp[j]) (the very quotient uvms_interp computes, so the result is bitwise uvms_interp's), and the
 * search for the largest j with xp[j] <= x started at *seg (the previous call's segment, updated):
 * for a slowly varying x (the RK4 stages of one thruster) it ends after one comparison each way */
double uvms_interp_seg(double x, const double *xp, const double *fp, const double *slope, int n, int *seg)
{
    if (isnan(x)) return x;
    if (x > xp[n - 1]) return fp[n - 1];
    if (x < xp[0]) return fp[0];
    int j = (*seg >= 0 && *seg < n) ? *seg : 0;
    while (j + 1 < n && xp[j + 1] <= x) j++;
    while (j > 0 && xp[j] > x) j--; /* (xp strictly increasing: j is then the largest) */
    *seg = j;
    if (j == n - 1) return fp[n - 1];
    if (xp[j] == x) return fp[j];
    double r = slope[j] * (x - xp[j]) + fp[j];
    if (isnan(r)) {
        r = slope[j] * (x - xp[j + 1]) + fp[j + 1];
        if (isnan(r) && fp[j] == fp[j + 1]) r = fp[j];
    }
    return r;
}

void uvms_curve_slopes(const uvms_params *p, double *slope)
{
    for (int j = 0; j + 1 < p->n_curve; j++)
        slope[j] = (p->curve_force[j + 1] - p->curve_force[j]) / (p->curve_pwm[j + 1] - p->curve_pwm[j]);
}

double uvms_force_from_command_seg(const uvms_params *p, const double *slope, double c, int *seg)
{
    double cc = uvms_clip(c, -1.0, 1.0);
    double pwm = PWM_CENTER + PWM_SPAN * cc;
    return uvms_interp_seg(pwm, p->curve_pwm, p->curve_force, slope, p->n_curve, seg);
}

double uvms_force_from_command(const uvms_params *p, double c)
{
    double cc = uvms_clip(c, -1.0, 1.0);
    double pwm = PWM_CENTER + PWM_SPAN * cc;
    return uvms_interp(pwm, p->curve_pwm, p->curve_force, p->n_curve);
}

/* thrusters.F_ZERO: |f| <= F_ZERO is no thrust (c = 0), so round-off around 0 N picks no deadband edge */
#define F_ZERO 1e-9

/* thrusters.command_from_force with the branch ends i_lo, i_up of _branches */
static double command_from_force_(const uvms_params *p, int i_lo, int i_up, double f)
{
    const double *pwm = p->curve_pwm, *force = p->curve_force;
    int n = p->n_curve;
    double c;
    if (f > F_ZERO)
        c = (uvms_interp(f, force + i_up, pwm + i_up, n - i_up) - PWM_CENTER) / PWM_SPAN;
    else if (f < -F_ZERO)
        c = (uvms_interp(f, force, pwm, i_lo + 1) - PWM_CENTER) / PWM_SPAN;
    else
        c = 0.0;
    if (f >= force[n - 1]) c = 1.0;
    if (f <= force[0]) c = -1.0;
    return uvms_clip(c, -1.0, 1.0);
}

/* thrusters._branches: i_lo = first index with force >= 0, i_up = last with force <= 0 */
static void branches(const uvms_params *p, int *i_lo, int *i_up)
{
    const double *force = p->curve_force;
    int n = p->n_curve, lo = 0, up = n - 1;
    while (lo < n - 1 && !(force[lo] >= 0.0)) lo++;
    while (up > 0 && !(force[up] <= 0.0)) up--;
    *i_lo = lo;
    *i_up = up;
}

double uvms_command_from_force(const uvms_params *p, double f)
{
    int i_lo, i_up;
    branches(p, &i_lo, &i_up);
    return command_from_force_(p, i_lo, i_up, f);
}

void uvms_commands_from_forces(const uvms_params *p, int n, const double *f, double *c)
{
    int i_lo, i_up;
    branches(p, &i_lo, &i_up);
    for (int i = 0; i < n; i++) c[i] = command_from_force_(p, i_lo, i_up, f[i]);
}

/* ------------------------------------------------------------------ allocation
 * One pass of allocate_report: uf = W^-1 Bf^T pinv(A) tau_r with A = Bf W^-1 Bf^T (6 x 6, PSD),
 * pinv by _sym_pinv (eigenvalues <= PINV_RTOL w_max dropped). With nf >= 6 free thrusters, a
 * positive definite and certainly well-conditioned A has pinv(A) = A^-1: a Cholesky solve gives
 * the same vector (up to rounding) without the eigen-decomposition. The certificate: A = L L^T
 * with cond(A) <= trace(A) trace(A^-1) = trace(A) |L^-1|_F^2 <= SPD_COND_MAX, far below
 * 1 / PINV_RTOL, so _sym_pinv keeps every eigenvalue. The deviation from the eigen-decomposition
 * is ~1e-16 cond(A) relative (cond(A) <= 116 for the BlueROV2 Heavy with up to two failed
 * thrusters, the bound <= 398). Otherwise (rank deficient or ill-conditioned A, e.g. the passes
 * after a saturation, nf < 6) the eigen-decomposition (cyclic Jacobi) runs as before: those
 * passes are sensitive to rounding (a least-squares problem with a large residual, compounded
 * over the passes), and another solver there would move the forces by up to ~1e-12. */
#define SPD_COND_MAX 1e3

/* Li = L^-1 for the symmetric n x n S = L L^T (n <= 6, upper triangle read) if S passes the
 * certificate; returns 0 otherwise */
static int spd_inverse_factor_certified(int n, const double (*S)[6], double (*Li)[6])
{
    double L[6][6], tr = 0.0, tr_inv = 0.0;
    for (int j = 0; j < n; j++) { /* S = L L^T (lower triangle of L) */
        double d = S[j][j];
        for (int k = 0; k < j; k++) d -= L[j][k] * L[j][k];
        if (!(d > 0.0)) return 0;
        L[j][j] = sqrt(d);
        Li[j][j] = 1.0 / L[j][j];
        for (int i = j + 1; i < n; i++) {
            double s = S[j][i];
            for (int k = 0; k < j; k++) s -= L[i][k] * L[j][k];
            L[i][j] = s * Li[j][j];
        }
        tr += S[j][j];
    }
    for (int j = 0; j < n; j++) { /* L^-1 (lower), column by column */
        for (int i = j + 1; i < n; i++) {
            double s = 0.0;
            for (int k = j; k < i; k++) s += L[i][k] * Li[k][j];
            Li[i][j] = -s * Li[i][i];
        }
    }
    for (int i = 0; i < n; i++) /* trace(S^-1) = |L^-1|_F^2 */
        for (int k = 0; k <= i; k++) tr_inv += Li[i][k] * Li[i][k];
    return tr * tr_inv <= SPD_COND_MAX;
}

/* y = S^-1 b = L^-T (L^-1 b) from spd_inverse_factor_certified's Li */
static void spd_apply(int n, const double (*Li)[6], const double *b, double *y)
{
    double z[6];
    for (int i = 0; i < n; i++) { /* z = L^-1 b */
        double s = 0.0;
        for (int k = 0; k <= i; k++) s += Li[i][k] * b[k];
        z[i] = s;
    }
    for (int i = 0; i < n; i++) { /* y = L^-T z */
        double s = 0.0;
        for (int k = i; k < n; k++) s += Li[k][i] * z[k];
        y[i] = s;
    }
}

/* A = (Bf * w_inv) @ Bf.T: the upper triangle (all that is read), mirrored */
static void alloc_gram(const double (*Bf)[UVMS_MAX_THRUSTERS], int nf, const double *w_inv, int unit, double (*A)[6])
{
    double Bw[6][UVMS_MAX_THRUSTERS];
    const double (*Bl)[UVMS_MAX_THRUSTERS] = Bf;
    if (!unit) {
        for (int r = 0; r < 6; r++)
            for (int j = 0; j < nf; j++) Bw[r][j] = Bf[r][j] * w_inv[j];
        Bl = UVMS_CT(Bw);
    }
    for (int r = 0; r < 6; r++)
        for (int c = r; c < 6; c++) A[r][c] = A[c][r] = uvms_dotn(Bl[r], Bf[c], nf);
}

int uvms_alloc_factor(const double B[6][UVMS_MAX_THRUSTERS], int n, double Li[6][6])
{
    double A[6][6];
    if (n < 6) return 0;
    alloc_gram(B, n, NULL, 1, A);
    return spd_inverse_factor_certified(6, UVMS_C6(A), Li);
}

/* uf (nf) of one pass; Bf: B's free columns (6 x nf), w_inv their inverse weights (unit: all 1);
 * Li: NULL, or the certified factor of this pass's A (uvms_alloc_factor) */
static void allocate_pass(const double (*Bf)[UVMS_MAX_THRUSTERS], int nf, const double *w_inv, int unit,
                          const double (*Li)[6], const double tau_r[6], double *uf)
{
    double A[6][6], y[6], Lf[6][6];
    if (Li) {
        spd_apply(6, Li, tau_r, y);
    } else {
        alloc_gram(Bf, nf, w_inv, unit, A);
        /* y = _sym_pinv(A) @ tau_r */
        if (nf >= 6 && spd_inverse_factor_certified(6, UVMS_C6(A), Lf)) {
            spd_apply(6, UVMS_C6(Lf), tau_r, y);
        } else {
            double P[6][6];
            uvms_sym_pinv(6, A, P);
            for (int r = 0; r < 6; r++) {
                double s = 0.0;
                for (int c = 0; c < 6; c++) s += P[r][c] * tau_r[c];
                y[r] = s;
            }
        }
    }
    /* uf = w_inv * (Bf.T @ y) */
    for (int j = 0; j < nf; j++) {
        double s = 0.0;
        for (int r = 0; r < 6; r++) s += Bf[r][j] * y[r];
        uf[j] = unit ? s : w_inv[j] * s;
    }
}

void uvms_allocate(const double B[6][UVMS_MAX_THRUSTERS], int n, const double tau[6], double f_min,
                   double f_max, const int *enabled, const double *weights, double *u)
{
    uvms_allocate_f(B, n, tau, f_min, f_max, enabled, weights, NULL, u);
}

void uvms_allocate_f(const double B[6][UVMS_MAX_THRUSTERS], int n, const double tau[6], double f_min,
                     double f_max, const int *enabled, const double *weights, const double (*Li)[6], double *u)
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
        /* uf = w_inv * (Bf.T @ (_sym_pinv(A) @ tau_r)); unit weights (NULL or all 1: w_inv = 1
         * exactly) skip the products with w_inv */
        int unit = 1;
        for (int j = 0; j < nf; j++) {
            w_inv[j] = 1.0 / (weights ? weights[idx[j]] : 1.0);
            unit = unit && (w_inv[j] == 1.0);
        }
        double Bs[6][UVMS_MAX_THRUSTERS];
        const double (*Bf)[UVMS_MAX_THRUSTERS] = B; /* B[:, idx]: B itself when every thruster is free */
        if (nf < n) {
            for (int r = 0; r < 6; r++)
                for (int j = 0; j < nf; j++) Bs[r][j] = B[r][idx[j]];
            Bf = UVMS_CT(Bs);
        }
        /* every thruster free with unit weights: A = B B^T, whose factor Li may be given */
        allocate_pass(Bf, nf, w_inv, unit, (Li && nf == n && unit) ? Li : NULL, tau_r, uf);
        double worst = -INFINITY;
        for (int j = 0; j < nf; j++) {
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
