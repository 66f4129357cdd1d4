/*
 * nominal.c - port of uvms_fmu/nominal.py: the controller's own model, in the task space
 * xi = [eta; q]: M = J^-T M_b J^-1, f = J^-T (h_b - M_b J^-1 Jdot zeta), G = J^-T G_b, with
 * (M_b, h_b, G_b) from NominalModel.body_sum (two RNEA passes).
 *
 * Structure used: J^-1 = blockdiag(R^T, T_Theta^-1, I_m) and M_b = blockdiag(M_v, M_q) (body_sum
 * drops the vehicle-arm inertia coupling), so M = blockdiag(Jv^-T M_v Jv^-1, M_q) with
 * Jv^-1 = blockdiag(R^T, T_Theta^-1): the 6 x 6 vehicle block takes 3 x 3 block products, the arm
 * block is M_q itself, and the products with J, J^-1 are 3 x 3 blocks (uvms_J_k_vec etc.: the
 * dense (6+m)^2 products' sums without their exact-zero terms, bitwise the same). Only the vehicle
 * block of M (symmetric by construction instead of 0.5 (M + M^T)), the CRBA (rigidbody.c) and the
 * hydrostatics (down vector carried along the chain) differ from nominal.py in rounding.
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

/* NominalModel.body_sum: M_b = blockdiag(Mv, Mq) (Mv: 6 x 6, Mq: m x m, row stride
 * UVMS_MAX_JOINTS), h = C_b zeta + D_b zeta + G_b + F_b, G_b */
static void body_sum(const uvms_nominal *nm, const uvms_attitude *att, const double *q, const double *nu,
                     const double *qd, double (*Mv)[6], double (*Mq)[UVMS_MAX_JOINTS], double *h, double *G_b,
                     int want_G)
{
    const uvms_chain *ch = &nm->chain;
    const uvms_params *p = &nm->p;
    int m = ch->m;
    uvms_tf tf;
    double w[UVMS_MAX_JOINTS + 1][6];
    uvms_joint_transforms(ch, q, &tf);
    /* M_rb = crba(ch, q, tf); M_b[0:6, 0:6] = M_rb[0:6, 0:6] + M_A; M_b[6:, 6:] = M_rb[6:, 6:] + diag(armature) */
    uvms_crba_blocks(ch, &tf, Mv, Mq);
    for (int i = 0; i < 6; i++) Mv[i][i] = Mv[i][i] + p->added_mass[i];
    for (int i = 0; i < m; i++) Mq[i][i] = Mq[i][i] + ch->armature[i];
    /* w = hydrostatic_wrenches(ch, rot_rpy(eta[3:6]), body_poses(ch, q, tf), g, rho) */
    uvms_hydrostatic_wrenches_tf(ch, att->R, &tf, p->g, p->rho, w);
    if (want_G) {
        /* G_b = rnea(ch, q, 0, 0, 0, 0, w, tf) */
        uvms_rnea_static(ch, &tf, w, G_b);
        /* h = rnea(ch, q, nu, qd, 0, 0, None, tf) + G_b */
        uvms_rnea_bias(ch, &tf, nu, qd, NULL, h);
        for (int i = 0; i < 6 + m; i++) h[i] = h[i] + G_b[i];
    } else {
        /* the same sum in one pass: rnea(ch, q, nu, qd, 0, 0, w, tf) */
        uvms_rnea_bias(ch, &tf, nu, qd, w, h);
    }
    /* h[0:6] += cross_force(nu, M_A @ nu) + (D_l + D_q |nu|) nu; h[6:] += friction qd */
    double a[6], cf[6];
    for (int k = 0; k < 6; k++) a[k] = p->added_mass[k] * nu[k];
    uvms_cross_force(nu, a, cf);
    for (int k = 0; k < 6; k++)
        h[k] = h[k] + (cf[k] + (p->linear_damping[k] + p->quadratic_damping[k] * fabs(nu[k])) * nu[k]);
    for (int j = 0; j < m; j++) h[6 + j] = h[6 + j] + ch->friction[j] * qd[j];
}

void uvms_nominal_task_blocks(const uvms_nominal *nm, const double *xi, const double *xidot,
                              const uvms_attitude *att, int want_G, uvms_task_blocks *t)
{
    int m = nm->chain.m;
    const double (*R)[3] = UVMS_C3(att->R), (*Ti)[3] = UVMS_C3(att->Ti);
    double zeta[UVMS_MAX_N], h_b[UVMS_MAX_N], G_b[UVMS_MAX_N], v1[6], v2[6], r[UVMS_MAX_N];
    double Mv[6][6];
    /* zeta = J_inv @ xidot */
    uvms_J_k_inv_vec(att, m, xidot, zeta);
    body_sum(nm, att, xi + 6, zeta, zeta + 6, Mv, t->Mq, h_b, G_b, want_G);
    /* M = J_inv.T @ M_b @ J_inv; vehicle block with Jv^-1 = blockdiag(R^T, Ti) and
     * Mv = [[A, B], [B^T, D]] (3 x 3 blocks): [[R A R^T, R B Ti], [., Ti^T D Ti]], symmetric
     * by construction (the 0.5 (M + M.T) of nominal.py changes nothing but rounding) */
    {
        uvms_mat3 A, B, D, RA, RB, DT;
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++) {
                A[i][j] = Mv[i][j];
                B[i][j] = Mv[i][3 + j];
                D[i][j] = Mv[3 + i][3 + j];
            }
        uvms_mat3_mul(R, A, RA);
        uvms_mat3_mul(R, B, RB);
        uvms_mat3_mul(D, Ti, DT);
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++) {
                if (j >= i) {
                    double a = RA[i][0] * R[j][0] + RA[i][1] * R[j][1] + RA[i][2] * R[j][2];
                    double d = Ti[0][i] * DT[0][j] + Ti[1][i] * DT[1][j] + Ti[2][i] * DT[2][j];
                    t->Mv[i][j] = t->Mv[j][i] = a;
                    t->Mv[3 + i][3 + j] = t->Mv[3 + j][3 + i] = d;
                }
                double b = RB[i][0] * Ti[0][j] + RB[i][1] * Ti[1][j] + RB[i][2] * Ti[2][j];
                t->Mv[i][3 + j] = t->Mv[3 + j][i] = b;
            }
    }
    /* the arm block M_q is M_b's own (J^-1 is the identity there) */
    /* f = JiT @ (h_b - M_b @ (J_inv @ (Jd @ zeta))): Jd zeta and J_inv of it vanish on the joints */
    {
        uvms_mat3 RS, Td;
        uvms_attitude_dot(att, zeta + 3, RS, Td);
        uvms_mat3_vec(RS, zeta, v1);
        uvms_mat3_vec(Td, zeta + 3, v1 + 3);
        uvms_mat3_tvec(att->R, v1, v2);
        uvms_mat3_vec(att->Ti, v1 + 3, v2 + 3);
    }
    for (int i = 0; i < 6; i++) {
        double s = 0.0;
        for (int k = 0; k < 6; k++) s += Mv[i][k] * v2[k];
        r[i] = h_b[i] - s;
    }
    for (int j = 0; j < m; j++) r[6 + j] = h_b[6 + j];
    uvms_J_k_inv_tvec(att, m, r, t->f);
    /* G = JiT @ G_b */
    if (want_G) uvms_J_k_inv_tvec(att, m, G_b, t->G);
}

int uvms_nominal_task(const uvms_nominal *nm, const double *xi, const double *xidot, uvms_task *t,
                      char *msg, size_t msg_len)
{
    int rc, m = nm->chain.m, n = 6 + m;
    uvms_attitude att;
    uvms_task_blocks tb;
    uvms_msg_ok(msg, msg_len);
    if ((rc = uvms_check_finite("xi", xi, n, msg, msg_len))) return rc;
    if ((rc = uvms_check_finite("xidot", xidot, n, msg, msg_len))) return rc;
    if ((rc = uvms_check_pitch(xi[4], msg, msg_len))) return rc;
    uvms_attitude_of(xi, &att);
    uvms_nominal_task_blocks(nm, xi, xidot, &att, 1, &tb);
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) {
            t->M[i][j] = 0.0;
            t->J[i][j] = t->J_inv[i][j] = (i == j) ? 1.0 : 0.0;
        }
    for (int i = 0; i < 6; i++)
        for (int j = 0; j < 6; j++) t->M[i][j] = tb.Mv[i][j];
    for (int i = 0; i < m; i++)
        for (int j = 0; j < m; j++) t->M[6 + i][6 + j] = tb.Mq[i][j];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            t->J[i][j] = att.R[i][j];
            t->J[3 + i][3 + j] = att.T[i][j];
            t->J_inv[i][j] = att.R[j][i];
            t->J_inv[3 + i][3 + j] = att.Ti[i][j];
        }
    for (int i = 0; i < n; i++) {
        t->f[i] = tb.f[i];
        t->G[i] = tb.G[i];
    }
    return uvms_check_finite("task model (M, f)", t->f, n, msg, msg_len);
}
