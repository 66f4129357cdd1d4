/*
 * nominal.c - port of uvms_fmu/nominal.py: the controller's own model, in the task space
 * xi = [eta; q]: M = J^-T M_b J^-1, f = J^-T (h_b - M_b J^-1 Jdot zeta), G = J^-T G_b, with
 * (M_b, h_b, G_b) from NominalModel.body_sum (two RNEA passes).
 */
#include <math.h>
#include <string.h>

#include "uvms_internal.h"

int uvms_nominal_init(const uvms_params *p, uvms_nominal *nm, char *msg, size_t msg_len)
{
    int rc = uvms_params_check(p, msg, msg_len);
    if (rc) return rc;
    memset(nm, 0, sizeof *nm);
    nm->p = *p;
    uvms_chain_build(p, &nm->chain);
    return UVMS_OK;
}

/* NominalModel.body_sum */
static void body_sum(const uvms_nominal *nm, const double *eta, const double *q, const double *nu,
                     const double *qd, double (*M_b)[UVMS_MAX_N], double *h, double *G_b)
{
    const uvms_chain *ch = &nm->chain;
    const uvms_params *p = &nm->p;
    int m = ch->m, n = 6 + m;
    uvms_tf tf;
    uvms_poses ps;
    uvms_mat3 R_nb;
    double M_rb[UVMS_MAX_N][UVMS_MAX_N], w[UVMS_MAX_JOINTS + 1][6];
    double zero6[6] = {0, 0, 0, 0, 0, 0}, zerom[UVMS_MAX_JOINTS] = {0};
    uvms_joint_transforms(ch, q, &tf);
    uvms_crba_tf(ch, &tf, M_rb);
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) M_b[i][j] = 0.0;
    for (int i = 0; i < 6; i++)
        for (int j = 0; j < 6; j++) M_b[i][j] = M_rb[i][j] + ((i == j) ? p->added_mass[i] : 0.0);
    for (int i = 6; i < n; i++)
        for (int j = 6; j < n; j++) M_b[i][j] = M_rb[i][j] + ((i == j) ? ch->armature[i - 6] : 0.0);
    uvms_rot_rpy(eta + 3, R_nb);
    uvms_body_poses(ch, &tf, &ps);
    uvms_hydrostatic_wrenches(ch, R_nb, &ps, p->g, p->rho, w);
    uvms_rnea_tf(ch, &tf, zero6, zerom, zero6, zerom, w, G_b);
    uvms_rnea_tf(ch, &tf, nu, qd, zero6, zerom, NULL, h);
    for (int i = 0; i < n; i++) h[i] = h[i] + G_b[i];
    double a[6], cf[6];
    for (int k = 0; k < 6; k++) a[k] = p->added_mass[k] * nu[k];
    uvms_cross_force(nu, a, cf);
    for (int k = 0; k < 6; k++)
        h[k] = h[k] + (cf[k] + (p->linear_damping[k] + p->quadratic_damping[k] * fabs(nu[k])) * nu[k]);
    for (int j = 0; j < m; j++) h[6 + j] = h[6 + j] + ch->friction[j] * qd[j];
}

int uvms_nominal_task(const uvms_nominal *nm, const double *xi, const double *xidot, uvms_task *t,
                      char *msg, size_t msg_len)
{
    int rc, m = nm->chain.m, n = 6 + m;
    double zeta[UVMS_MAX_N], h_b[UVMS_MAX_N], G_b[UVMS_MAX_N], v1[UVMS_MAX_N], v2[UVMS_MAX_N];
    double M_b[UVMS_MAX_N][UVMS_MAX_N], Jd[UVMS_MAX_N][UVMS_MAX_N], A[UVMS_MAX_N][UVMS_MAX_N];
    uvms_msg_ok(msg, msg_len);
    if ((rc = uvms_check_finite("xi", xi, n, msg, msg_len))) return rc;
    if ((rc = uvms_check_finite("xidot", xidot, n, msg, msg_len))) return rc;
    if ((rc = uvms_check_pitch(xi[4], msg, msg_len))) return rc;
    uvms_J_k(xi, m, t->J);
    uvms_J_k_inv(xi, m, t->J_inv);
    const double (*Ji)[UVMS_MAX_N] = UVMS_CN(t->J_inv);
    for (int i = 0; i < n; i++) {
        double s = 0.0;
        for (int k = 0; k < n; k++) s += Ji[i][k] * xidot[k];
        zeta[i] = s;
    }
    body_sum(nm, xi, xi + 6, zeta, zeta + 6, M_b, h_b, G_b);
    uvms_J_k_dot(xi, zeta, m, Jd);
    /* A = J^-T M_b, M = A J^-1 */
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) {
            double s = 0.0;
            for (int k = 0; k < n; k++) s += Ji[k][i] * M_b[k][j];
            A[i][j] = s;
        }
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) {
            double s = 0.0;
            for (int k = 0; k < n; k++) s += A[i][k] * Ji[k][j];
            t->M[i][j] = s;
        }
    for (int i = 0; i < n; i++)
        for (int j = i; j < n; j++) {
            double s = 0.5 * (t->M[i][j] + t->M[j][i]);
            t->M[i][j] = s;
            t->M[j][i] = s;
        }
    /* f = J^-T (h_b - M_b (J^-1 (Jd zeta))) */
    for (int i = 0; i < n; i++) {
        double s = 0.0;
        for (int k = 0; k < n; k++) s += Jd[i][k] * zeta[k];
        v1[i] = s;
    }
    for (int i = 0; i < n; i++) {
        double s = 0.0;
        for (int k = 0; k < n; k++) s += Ji[i][k] * v1[k];
        v2[i] = s;
    }
    for (int i = 0; i < n; i++) {
        double s = 0.0;
        for (int k = 0; k < n; k++) s += M_b[i][k] * v2[k];
        v1[i] = h_b[i] - s;
    }
    for (int i = 0; i < n; i++) {
        double s = 0.0, g = 0.0;
        for (int k = 0; k < n; k++) {
            s += Ji[k][i] * v1[k];
            g += Ji[k][i] * G_b[k];
        }
        t->f[i] = s;
        t->G[i] = g;
    }
    return uvms_check_finite("task model (M, f)", t->f, n, msg, msg_len);
}
