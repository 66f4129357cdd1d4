/*
 * plant.c - port of uvms_fmu/plant.py: the coupled vehicle + arm "truth" dynamics in
 * zeta = [nu; qdot] (CRBA + RNEA with hydrostatics, Morison link drag, added mass relative to the
 * current, vehicle damping, joint friction, thrusters with a first-order lag) and its RK4 step.
 */
#include <math.h>
#include <string.h>

#include "uvms_internal.h"

int uvms_plant_init(const uvms_params *p, uvms_plant_switches sw, uvms_plant_model *pm, char *msg,
                    size_t msg_len)
{
    int rc = uvms_params_check(p, msg, msg_len);
    if (rc) return rc;
    memset(pm, 0, sizeof *pm);
    pm->p = *p;
    pm->sw = sw;
    uvms_chain_build(p, &pm->chain);
    uvms_allocation_matrix(p, pm->B);
    return UVMS_OK;
}

/* PlantModel.mass_matrix */
static void mass_matrix(const uvms_plant_model *pm, const uvms_tf *tf, double (*M)[UVMS_MAX_N])
{
    uvms_crba_tf(&pm->chain, tf, M);
    if (pm->sw.added_mass)
        for (int i = 0; i < 6; i++) M[i][i] = M[i][i] + pm->p.added_mass[i];
    for (int j = 0; j < pm->chain.m; j++) M[6 + j][6 + j] = M[6 + j][6 + j] + pm->chain.armature[j];
}

/* PlantModel._link_drag: Morison drag on each link's segment, at its midpoint */
static void link_drag(const uvms_plant_model *pm, const double (*vs)[6], const double (*R_nb)[3],
                      const uvms_poses *ps, const double v_c[3], double (*out)[6])
{
    double rho = pm->p.rho;
    for (int k = 0; k < 6; k++) out[0][k] = 0.0;
    for (int b = 1; b <= pm->chain.m; b++) {
        const uvms_body *L = &pm->chain.drag[b];
        double mid[3], seg[3], u[3], c[3], vcb[3], vp[3], vperp[3], F[3], mF[3];
        uvms_mat3 Rb;
        for (int k = 0; k < 3; k++) {
            mid[k] = 0.5 * (L->seg_a[k] + L->seg_b[k]);
            seg[k] = L->seg_b[k] - L->seg_a[k];
        }
        double length = uvms_norm3(seg);
        for (int k = 0; k < 3; k++) u[k] = seg[k] / length;
        uvms_mat3_mul(R_nb, ps->R[b], Rb);
        uvms_cross(vs[b] + 3, mid, c);
        uvms_mat3_tvec(Rb, v_c, vcb);
        for (int k = 0; k < 3; k++) vp[k] = vs[b][k] + c[k] - vcb[k];
        double vu = uvms_dot3(vp, u);
        for (int k = 0; k < 3; k++) vperp[k] = vp[k] - vu * u[k];
        double s = -0.5 * rho * L->drag_cd * L->diameter * length * uvms_norm3(vperp);
        for (int k = 0; k < 3; k++) F[k] = s * vperp[k];
        uvms_cross(mid, F, mF);
        for (int k = 0; k < 3; k++) {
            out[b][k] = F[k];
            out[b][3 + k] = mF[k];
        }
    }
}

/* PlantModel.bias with nudot_c = None (current constant in NED) */
static void bias(const uvms_plant_model *pm, const uvms_tf *tf, const double (*R_nb)[3], const double *nu,
                 const double *qd, const double v_c[3], double *h)
{
    const uvms_chain *ch = &pm->chain;
    const uvms_plant_switches *sw = &pm->sw;
    int m = ch->m;
    uvms_poses ps;
    double f_ext[UVMS_MAX_JOINTS + 1][6], w[UVMS_MAX_JOINTS + 1][6];
    uvms_body_poses(ch, tf, &ps);
    memset(f_ext, 0, sizeof f_ext);
    if (sw->hydrostatics) {
        uvms_hydrostatic_wrenches(ch, R_nb, &ps, pm->p.g, pm->p.rho, w);
        for (int b = 0; b <= m; b++)
            for (int k = 0; k < 6; k++) f_ext[b][k] = f_ext[b][k] + w[b][k];
    }
    if (sw->damping) {
        double vs[UVMS_MAX_JOINTS + 1][6];
        uvms_velocities(ch, tf, nu, qd, vs);
        link_drag(pm, UVMS_C6(vs), R_nb, &ps, v_c, w);
        for (int b = 0; b <= m; b++)
            for (int k = 0; k < 6; k++) f_ext[b][k] = f_ext[b][k] + w[b][k];
    }
    uvms_rnea_bias(ch, tf, nu, qd, f_ext, h); /* rnea(ch, q, nu, qd, 0, 0, f_ext, tf) */
    double nu_c[6], nu_r[6];
    uvms_mat3_tvec(R_nb, v_c, nu_c);
    nu_c[3] = nu_c[4] = nu_c[5] = 0.0;
    for (int k = 0; k < 6; k++) nu_r[k] = nu[k] - nu_c[k];
    if (sw->added_mass) {
        const double *MA = pm->p.added_mass;
        double a[6], c1[3], c2[3], c3[3], nd[3];
        for (int k = 0; k < 6; k++) a[k] = MA[k] * nu_r[k];
        uvms_cross(nu_r + 3, a, c1);
        uvms_cross(nu_r + 3, a + 3, c2);
        uvms_cross(nu_r, a, c3);
        for (int k = 0; k < 3; k++) {
            h[k] = h[k] + c1[k];
            h[3 + k] = h[3 + k] + (c2[k] + c3[k]);
        }
        uvms_cross(nu + 3, nu_c, nd); /* nudot_c = [-omega x nu_c; 0] */
        for (int k = 0; k < 3; k++) h[k] = h[k] - MA[k] * (-nd[k]);
        for (int k = 3; k < 6; k++) h[k] = h[k] - MA[k] * 0.0;
    }
    if (sw->damping) {
        const double *Dl = pm->p.linear_damping, *Dq = pm->p.quadratic_damping;
        for (int k = 0; k < 6; k++) h[k] = h[k] + (Dl[k] + Dq[k] * fabs(nu_r[k])) * nu_r[k];
        for (int j = 0; j < m; j++) h[6 + j] = h[6 + j] + ch->friction[j] * qd[j];
    }
}

/* PlantModel.dynamics without input checks */
static int dynamics(const uvms_plant_model *pm, const double (*R_nb)[3], const double *q, const double *nu,
                    const double *qd, const double *c_act, const double *tau_q, const double v_c[3],
                    double *zetadot, double *thrust)
{
    int m = pm->chain.m, n = 6 + m, nt = pm->p.n_thr, piv[UVMS_MAX_N];
    double f[UVMS_MAX_THRUSTERS], rhs[UVMS_MAX_N], hb[UVMS_MAX_N], M[UVMS_MAX_N][UVMS_MAX_N];
    uvms_tf tf;
    for (int i = 0; i < nt; i++) f[i] = uvms_force_from_command(&pm->p, c_act[i]);
    for (int r = 0; r < 6; r++) {
        double s = 0.0;
        for (int i = 0; i < nt; i++) s += pm->B[r][i] * f[i];
        rhs[r] = s;
    }
    for (int j = 0; j < m; j++) {
        double e = pm->p.joint[j].effort;
        rhs[6 + j] = uvms_clip(tau_q[j], -e, e);
    }
    uvms_joint_transforms(&pm->chain, q, &tf);
    mass_matrix(pm, &tf, M);
    bias(pm, &tf, R_nb, nu, qd, v_c, hb);
    for (int i = 0; i < n; i++) rhs[i] = rhs[i] - hb[i];
    /* zetadot = M^-1 rhs (np.linalg.solve): M is symmetric positive definite, so by its Cholesky
     * factor; by LU (as LAPACK's dgesv) should it not factor numerically */
    double L[UVMS_MAX_N][UVMS_MAX_N];
    memcpy(L, M, sizeof L);
    if (uvms_chol_factor_s(n, &L[0][0], UVMS_MAX_N) == UVMS_OK) {
        uvms_chol_solve_s(n, &L[0][0], UVMS_MAX_N, rhs);
    } else {
        if (uvms_lu_factor(n, M, piv)) return UVMS_E_SINGULAR;
        uvms_lu_solve(n, M, piv, rhs);
    }
    for (int i = 0; i < n; i++) zetadot[i] = rhs[i];
    if (thrust)
        for (int i = 0; i < nt; i++) thrust[i] = f[i];
    return UVMS_OK;
}

static int check_state(const uvms_plant_model *pm, const uvms_plant_state *x, char *msg, size_t msg_len)
{
    int rc, m = pm->chain.m;
    if ((rc = uvms_check_finite("eta", x->eta, 6, msg, msg_len))) return rc;
    if ((rc = uvms_check_finite("q", x->q, m, msg, msg_len))) return rc;
    if ((rc = uvms_check_finite("nu", x->nu, 6, msg, msg_len))) return rc;
    if ((rc = uvms_check_finite("qd", x->qd, m, msg, msg_len))) return rc;
    if ((rc = uvms_check_finite("c_act", x->c_act, pm->p.n_thr, msg, msg_len))) return rc;
    return UVMS_OK;
}

static const double zero3[3] = {0.0, 0.0, 0.0};

int uvms_plant_dynamics(const uvms_plant_model *pm, const uvms_plant_state *x, const double *tau_q,
                        const double v_c_ned[3], double *zetadot, double *thrust, char *msg,
                        size_t msg_len)
{
    int rc, n = 6 + pm->chain.m;
    const double *vc = v_c_ned ? v_c_ned : zero3;
    uvms_msg_ok(msg, msg_len);
    if ((rc = check_state(pm, x, msg, msg_len))) return rc;
    if ((rc = uvms_check_finite("tau_q", tau_q, pm->chain.m, msg, msg_len))) return rc;
    if ((rc = uvms_check_finite("v_c_ned", vc, 3, msg, msg_len))) return rc;
    uvms_mat3 R_nb;
    uvms_rot_rpy(x->eta + 3, R_nb);
    if (dynamics(pm, UVMS_C3(R_nb), x->q, x->nu, x->qd, x->c_act, tau_q, vc, zetadot, thrust))
        return uvms_fail(UVMS_E_SINGULAR, msg, msg_len, "plant mass matrix M(q): singular");
    return uvms_check_finite("zetadot", zetadot, n, msg, msg_len);
}

#define UVMS_PLANT_NX (12 + 2 * UVMS_MAX_JOINTS + UVMS_MAX_THRUSTERS)

/* Plant.derivative on the packed state X = [eta, q, nu, qd, c_act] */
static int derivative(const uvms_plant_model *pm, const double *X, const double *c_cmd,
                      const double *tau_q, const double v_c[3], double *Xd, char *msg, size_t msg_len)
{
    int m = pm->chain.m, nt = pm->p.n_thr;
    const double *eta = X, *q = X + 6, *nu = X + 6 + m, *qd = X + 12 + m, *c_act = X + 12 + 2 * m;
    uvms_mat3 R, T;
    int rc = uvms_check_pitch(eta[4], msg, msg_len);
    if (rc) return rc;
    uvms_rot_rpy(eta + 3, R);
    if (dynamics(pm, UVMS_C3(R), q, nu, qd, c_act, tau_q, v_c, Xd + 6 + m, NULL))
        return uvms_fail(UVMS_E_SINGULAR, msg, msg_len, "plant mass matrix M(q): singular");
    uvms_T_theta(eta[3], eta[4], T);
    uvms_mat3_vec(R, nu, Xd);
    uvms_mat3_vec(T, nu + 3, Xd + 3);
    for (int j = 0; j < m; j++) Xd[6 + j] = qd[j];
    double lag = pm->p.thruster_lag;
    for (int i = 0; i < nt; i++) Xd[12 + 2 * m + i] = (uvms_clip(c_cmd[i], -1.0, 1.0) - c_act[i]) / lag;
    return UVMS_OK;
}

int uvms_plant_step(const uvms_plant_model *pm, uvms_plant_state *x, double dt, const double *c_cmd,
                    const double *tau_q, const double v_c_ned[3], char *msg, size_t msg_len)
{
    int rc, m = pm->chain.m, nt = pm->p.n_thr, nx = 12 + 2 * m + nt;
    const double *vc = v_c_ned ? v_c_ned : zero3;
    double X[UVMS_PLANT_NX], Xs[UVMS_PLANT_NX], k1[UVMS_PLANT_NX], k2[UVMS_PLANT_NX],
        k3[UVMS_PLANT_NX], k4[UVMS_PLANT_NX];
    uvms_msg_ok(msg, msg_len);
    if ((rc = uvms_check_finite("dt", &dt, 1, msg, msg_len))) return rc;
    if (!(dt > 0.0)) return uvms_fail(UVMS_E_PARAM, msg, msg_len, "dt = %g: must be > 0", dt);
    if ((rc = check_state(pm, x, msg, msg_len))) return rc;
    if ((rc = uvms_check_finite("c_cmd", c_cmd, nt, msg, msg_len))) return rc;
    if ((rc = uvms_check_finite("tau_q", tau_q, m, msg, msg_len))) return rc;
    if ((rc = uvms_check_finite("v_c_ned", vc, 3, msg, msg_len))) return rc;
    memcpy(X, x->eta, 6 * sizeof(double));
    memcpy(X + 6, x->q, (size_t)m * sizeof(double));
    memcpy(X + 6 + m, x->nu, 6 * sizeof(double));
    memcpy(X + 12 + m, x->qd, (size_t)m * sizeof(double));
    memcpy(X + 12 + 2 * m, x->c_act, (size_t)nt * sizeof(double));
    double h2 = 0.5 * dt, h6 = dt / 6.0;
    if ((rc = derivative(pm, X, c_cmd, tau_q, vc, k1, msg, msg_len))) return rc;
    for (int i = 0; i < nx; i++) Xs[i] = X[i] + h2 * k1[i];
    if ((rc = derivative(pm, Xs, c_cmd, tau_q, vc, k2, msg, msg_len))) return rc;
    for (int i = 0; i < nx; i++) Xs[i] = X[i] + h2 * k2[i];
    if ((rc = derivative(pm, Xs, c_cmd, tau_q, vc, k3, msg, msg_len))) return rc;
    for (int i = 0; i < nx; i++) Xs[i] = X[i] + dt * k3[i];
    if ((rc = derivative(pm, Xs, c_cmd, tau_q, vc, k4, msg, msg_len))) return rc;
    for (int i = 0; i < nx; i++) Xs[i] = X[i] + h6 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    if ((rc = uvms_check_finite("plant state after the step", Xs, nx, msg, msg_len))) return rc;
    memcpy(x->eta, Xs, 6 * sizeof(double));
    memcpy(x->q, Xs + 6, (size_t)m * sizeof(double));
    memcpy(x->nu, Xs + 6 + m, 6 * sizeof(double));
    memcpy(x->qd, Xs + 12 + m, (size_t)m * sizeof(double));
    memcpy(x->c_act, Xs + 12 + 2 * m, (size_t)nt * sizeof(double));
    return UVMS_OK;
}

int uvms_plant_trim(const uvms_plant_model *pm, const double eta[6], const double *q, const double v_c_ned[3],
                    double *c_out, char *msg, size_t msg_len)
{
    int rc, m = pm->chain.m, nt = pm->p.n_thr;
    const double *vc = v_c_ned ? v_c_ned : zero3;
    double zero6[6] = {0, 0, 0, 0, 0, 0}, zerom[UVMS_MAX_JOINTS] = {0}, h[UVMS_MAX_N], f[UVMS_MAX_THRUSTERS];
    uvms_tf tf;
    uvms_msg_ok(msg, msg_len);
    if ((rc = uvms_check_finite("eta", eta, 6, msg, msg_len))) return rc;
    if ((rc = uvms_check_finite("q", q, m, msg, msg_len))) return rc;
    if ((rc = uvms_check_finite("v_c_ned", vc, 3, msg, msg_len))) return rc;
    uvms_joint_transforms(&pm->chain, q, &tf);
    uvms_mat3 R_nb;
    uvms_rot_rpy(eta + 3, R_nb);
    bias(pm, &tf, UVMS_C3(R_nb), zero6, zerom, vc, h);
    uvms_allocate(UVMS_CT(pm->B), nt, h, pm->p.curve_force[0], pm->p.curve_force[pm->p.n_curve - 1], NULL,
                  NULL, f);
    for (int i = 0; i < nt; i++) c_out[i] = uvms_command_from_force(&pm->p, f[i]);
    return UVMS_OK;
}
