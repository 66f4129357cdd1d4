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
 * block of M (symmetric by construction instead of 0.5 (M + M^T)), tan(theta) (as sin / cos) and
 * the rigid-body terms (M_b, h_b and G_b by plant.c's uvms_body_terms: CRBA and RNEA in the
 * vehicle frame, one pass) differ from nominal.py in rounding.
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
    uvms_plant_consts_build(p, &nm->chain, &nm->k);
    return UVMS_OK;
}

/* NominalModel.body_sum: M_b = blockdiag(Mv, Mq) (Mv: 6 x 6, Mq: m x m, row stride
 * UVMS_MAX_JOINTS), h = C_b zeta + D_b zeta + G_b + F_b, G_b (with want_G).
 * body_sum's terms are the plant's (plant.c uvms_body_terms, the vehicle-frame CRBA and RNEA) with
 * weight and buoyancy, the vehicle's damping and added mass and the joint friction, without link
 * drag and without a current: M_b is the diagonal blocks of that M(q) + M_A (+ armature), h is
 * rnea(nu, qd, f_ext = hydrostatics) + cross_force(nu, M_A nu) + (D_l + D_q |nu|) nu (+ friction
 * qd), and G_b the same evaluation with only the hydrostatics at rest (rnea(0, 0, w): the forces
 * of the wrenches alone); equal to rigidbody.py's crba and rnea up to rounding. */
static void body_sum(const uvms_nominal *nm, const uvms_attitude *att, const double *q, const double *nu,
                     const double *qd, double (*Mv)[6], double (*Mq)[UVMS_MAX_JOINTS], double *h, double *G_b,
                     int want_G)
{
    static const double zero[UVMS_MAX_N] = {0.0};
    const uvms_chain *ch = &nm->chain;
    int m = ch->m;
    double cq[UVMS_MAX_JOINTS], sq[UVMS_MAX_JOINTS], M[UVMS_MAX_N][UVMS_MAX_N];
    for (int j = 0; j < m; j++) {
        cq[j] = cos(q[j]);
        sq[j] = sin(q[j]);
    }
    uvms_body_terms(&nm->p, ch, &nm->k, UVMS_TERM_HYDROSTATICS | UVMS_TERM_DAMPING | UVMS_TERM_ADDED_MASS,
                    UVMS_C3(att->R), cq, sq, nu, qd, zero, M, h);
    for (int i = 0; i < 6; i++) /* (M: lower triangle) */
        for (int j = 0; j <= i; j++) Mv[i][j] = Mv[j][i] = M[i][j];
    for (int i = 0; i < m; i++)
        for (int j = 0; j <= i; j++) Mq[i][j] = Mq[j][i] = M[6 + i][6 + j];
    if (want_G)
        uvms_body_terms(&nm->p, ch, &nm->k, UVMS_TERM_HYDROSTATICS, UVMS_C3(att->R), cq, sq, zero, zero, zero,
                        NULL, G_b);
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
