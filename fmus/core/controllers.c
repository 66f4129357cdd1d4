/*
 * controllers.c - port of uvms_fmu/controllers.py: the paper's law with its disturbance observer
 * (dob), the ablation without observer, sliding-mode control (smc, smc_bl) and task-space PID,
 * with the allocator (failed thrusters = the state's enabled flags) and joint-torque clipping.
 *
 *   e = xi_d - xi (angles wrapped), edot = xidot_d - xidot, U = edot + C1 e + C2 int(e)
 *   tau = M (xiddot_d + C1 edot + C2 e + Kp U + sigma s(U)) + f - d_hat,  s(U) = sat(U / phi)
 *   d_hat = rho + K xidot,  rhodot = -K M^-1 (tau_applied + d_hat - f) - gamma M^-1 U
 */
#include <math.h>
#include <string.h>

#include "uvms_internal.h"

void uvms_gains_default(int n, uvms_gains *g)
{
    memset(g, 0, sizeof *g);
    if (n > UVMS_MAX_N) n = UVMS_MAX_N;
    for (int i = 0; i < n; i++) {
        g->C1[i] = 1.0;
        g->C2[i] = 0.25;
        g->Kp[i] = 1.0;
        g->sigma[i] = 0.02;
        g->phi[i] = 0.05;
        g->K_bw[i] = 4.0;
        g->int_limit[i] = 1.0;
        g->gamma[i] = 0.5;
        g->lam[i] = 0.1;
        g->sigma_min[i] = 0.0;
        g->sigma_max[i] = 1.0;
        g->smc_lambda[i] = 1.0;
        g->smc_Ks[i] = 0.3;
        g->smc_phi[i] = 0.0;
        g->pid_wn[i] = 1.0;
    }
    g->obs_cross = 1e-3;
    g->adaptive = 0;
}

static int check_gains(const uvms_gains *g, int n, char *msg, size_t msg_len)
{
    int rc;
#define GF(field)                                                                       \
    if ((rc = uvms_check_finite("gains." #field, g->field, n, msg, msg_len))) return rc
    GF(C1); GF(C2); GF(Kp); GF(sigma); GF(phi); GF(K_bw); GF(int_limit); GF(gamma); GF(lam);
    GF(sigma_min); GF(sigma_max); GF(smc_lambda); GF(smc_Ks); GF(smc_phi); GF(pid_wn);
#undef GF
    return uvms_check_finite("gains.obs_cross", &g->obs_cross, 1, msg, msg_len);
}

void uvms_ctrl_reset(const uvms_ctrl *c, uvms_ctrl_state *s)
{
    memset(s, 0, sizeof *s);
    s->started = 0;
    for (int i = 0; i < UVMS_MAX_THRUSTERS; i++) s->enabled[i] = 1;
    for (int i = 0; i < UVMS_MAX_N; i++) s->sigma[i] = c->gains.sigma[i];
}

int uvms_ctrl_init(const uvms_params *nominal, const uvms_gains *g, int type, double h, uvms_ctrl *c,
                   uvms_ctrl_state *s, char *msg, size_t msg_len)
{
    int rc;
    if (type < UVMS_CTRL_DOB || type > UVMS_CTRL_PID)
        return uvms_fail(UVMS_E_PARAM, msg, msg_len,
                         "controller type = %d: must be one of 0 (dob), 1 (no_observer), 2 (smc), "
                         "3 (smc_bl), 4 (pid)", type);
    if (!(h > 0.0) || !isfinite(h))
        return uvms_fail(UVMS_E_PARAM, msg, msg_len, "internal step h = %g: must be finite and > 0", h);
    memset(c, 0, sizeof *c);
    if ((rc = uvms_nominal_init(nominal, &c->nominal, msg, msg_len))) return rc;
    if ((rc = check_gains(g, 6 + nominal->m, msg, msg_len))) return rc;
    c->type = type;
    c->h = h;
    c->gains = *g;
    uvms_allocation_matrix(nominal, c->B);
    c->f_min = nominal->curve_force[0];
    c->f_max = nominal->curve_force[nominal->n_curve - 1];
    for (int i = 0; i < UVMS_MAX_THRUSTERS; i++) c->weights[i] = 1.0;
    c->alloc_ok = uvms_alloc_factor(UVMS_CT(c->B), nominal->n_thr, c->alloc_Li);
    uvms_ctrl_reset(c, s);
    uvms_msg_ok(msg, msg_len);
    return UVMS_OK;
}

static double sign_(double x) { return (x > 0.0) ? 1.0 : ((x < 0.0) ? -1.0 : x); }

/* controllers.sat: sat(x / phi) for phi > 0, sign(x) for phi = 0 */
static double sat(double x, double phi) { return (phi > 0.0) ? uvms_clip(x / phi, -1.0, 1.0) : sign_(x); }

#define finite_probe uvms_finite_probe

/* y = M x for M = blockdiag(Mv, Mq): the sums of the dense product, without its zero terms */
static void task_M_vec(const uvms_task_blocks *t, int m, const double *x, double *y)
{
    for (int i = 0; i < 6; i++) {
        double s = 0.0;
        for (int k = 0; k < 6; k++) s += t->Mv[i][k] * x[k];
        y[i] = s;
    }
    for (int i = 0; i < m; i++) {
        double s = 0.0;
        for (int k = 0; k < m; k++) s += t->Mq[i][k] * x[6 + k];
        y[6 + i] = s;
    }
}

/* x1 = M^-1 x1, x2 = M^-1 x2 from the factors of M = blockdiag(Mv, Mq): Cholesky (Mv's written out
 * in cv, Mq's in Lq), or LU with pivots piv (Mv's in Lv) */
static void solve_M(int use_lu, const uvms_chol6 *cv, double (*Lv)[6], double (*Lq)[UVMS_MAX_JOINTS], const int *piv,
                    int m, double *x1, double *x2)
{
    if (use_lu) {
        uvms_lu_solve_s(6, &Lv[0][0], 6, piv, x1);
        uvms_lu_solve_s(m, &Lq[0][0], UVMS_MAX_JOINTS, piv + 6, x1 + 6);
        uvms_lu_solve_s(6, &Lv[0][0], 6, piv, x2);
        uvms_lu_solve_s(m, &Lq[0][0], UVMS_MAX_JOINTS, piv + 6, x2 + 6);
    } else {
        uvms_chol6_fwd(cv, x1);
        uvms_chol6_bwd(cv, x1);
        uvms_chol6_fwd(cv, x2);
        uvms_chol6_bwd(cv, x2);
        uvms_chol_solve2_s(m, &Lq[0][0], UVMS_MAX_JOINTS, x1 + 6, x2 + 6);
    }
}

int uvms_ctrl_step(const uvms_ctrl *c, uvms_ctrl_state *s, const uvms_ctrl_input *in, double dt,
                   uvms_ctrl_output *out, char *msg, size_t msg_len)
{
    const uvms_params *p = &c->nominal.p;
    const uvms_gains *g = &c->gains;
    int rc, m = p->m, n = 6 + m, nt = p->n_thr;
    uvms_msg_ok(msg, msg_len);
    /* one pass over all inputs; the checks that name the variable run only if something is not
     * finite */
    double nf = dt * 0.0 + finite_probe(in->xi_d, n) + finite_probe(in->xidot_d, n) +
                finite_probe(in->xiddot_d, n) + finite_probe(in->eta, 6) + finite_probe(in->nu, 6) +
                finite_probe(in->q, m) + finite_probe(in->qdot, m);
    if (nf != 0.0) {
        if ((rc = uvms_check_finite("dt", &dt, 1, msg, msg_len))) return rc;
        if ((rc = uvms_check_finite("xi_d", in->xi_d, n, msg, msg_len))) return rc;
        if ((rc = uvms_check_finite("xidot_d", in->xidot_d, n, msg, msg_len))) return rc;
        if ((rc = uvms_check_finite("xiddot_d", in->xiddot_d, n, msg, msg_len))) return rc;
        if ((rc = uvms_check_finite("eta", in->eta, 6, msg, msg_len))) return rc;
        if ((rc = uvms_check_finite("nu", in->nu, 6, msg, msg_len))) return rc;
        if ((rc = uvms_check_finite("q", in->q, m, msg, msg_len))) return rc;
        if ((rc = uvms_check_finite("qdot", in->qdot, m, msg, msg_len))) return rc;
    }
    double r = nearbyint(dt / c->h); /* Python's round(): half to even in the default mode */
    if (!(r >= 1.0) || r > 1e6 || fabs(r * c->h - dt) > 1e-9 * fmax(dt, 1.0))
        return uvms_fail(UVMS_E_PARAM, msg, msg_len,
                         "communication step dt = %g s: must be a multiple (1 to 10^6 times) of the internal "
                         "step h = %g s",
                         dt, c->h);
    long n_sub = (long)r;
    if ((rc = uvms_check_pitch(in->eta[4], msg, msg_len))) return rc;

    double xi[UVMS_MAX_N], zeta[UVMS_MAX_N], xidot[UVMS_MAX_N];
    uvms_attitude att; /* J_k = blockdiag(att.R, att.T, I), J_k^-1 = blockdiag(att.R^T, att.Ti, I) */
    uvms_task_blocks task; /* M = blockdiag(task.Mv, task.Mq) */
    for (int k = 0; k < 6; k++) {
        xi[k] = in->eta[k];
        zeta[k] = in->nu[k];
    }
    for (int j = 0; j < m; j++) {
        xi[6 + j] = in->q[j];
        zeta[6 + j] = in->qdot[j];
    }
    /* xidot = J @ zeta; task = self.model.task(xi, xidot) */
    uvms_attitude_of(in->eta, &att);
    uvms_J_k_vec(&att, m, zeta, xidot);
    if (finite_probe(xidot, n) != 0.0 && (rc = uvms_check_finite("xidot", xidot, n, msg, msg_len)))
        return rc; /* (overflow) */
    uvms_nominal_task_blocks(&c->nominal, xi, xidot, &att, c->type == UVMS_CTRL_PID, &task);
    if (finite_probe(task.f, n) != 0.0 && (rc = uvms_check_finite("task model (M, f)", task.f, n, msg, msg_len)))
        return rc;

    /* what the step evolves, in locals committed to *s at the end (on an error *s is left
     * unchanged, without copying the whole state in and out): int_e, rho, sigma, and on the first
     * step K and the PID gains (Controller._first) */
    const int first = !s->started;
    double int_e[UVMS_MAX_N], rho[UVMS_MAX_N], sigma[UVMS_MAX_N];
    double K1[UVMS_MAX_N], Kp1[UVMS_MAX_N], Ki1[UVMS_MAX_N], Kd1[UVMS_MAX_N];
    const double *K = s->K, *pid_Kp = s->pid_Kp, *pid_Ki = s->pid_Ki, *pid_Kd = s->pid_Kd;
    memcpy(int_e, s->int_e, sizeof int_e);
    memcpy(rho, s->rho, sizeof rho);
    memcpy(sigma, s->sigma, sizeof sigma);
    if (first) {
        for (int i = 0; i < n; i++) {
            double Md = (i < 6) ? task.Mv[i][i] : task.Mq[i - 6][i - 6], wn = g->pid_wn[i];
            K1[i] = g->K_bw[i] * Md;
            rho[i] = -K1[i] * xidot[i];
            Kp1[i] = 3.0 * (wn * wn) * Md;
            Ki1[i] = pow(wn, 3.0) * Md;
            Kd1[i] = 3.0 * wn * Md;
        }
        K = K1;
        pid_Kp = Kp1;
        pid_Ki = Ki1;
        pid_Kd = Kd1;
    }
    double e[UVMS_MAX_N], edot[UVMS_MAX_N], tau[UVMS_MAX_N], U[UVMS_MAX_N], d_hat[UVMS_MAX_N];
    double v[UVMS_MAX_N] = {0.0}, Mv_[UVMS_MAX_N]; /* (v: quiets maybe-uninitialized) */
    for (int i = 0; i < n; i++) {
        e[i] = in->xi_d[i] - xi[i];
        edot[i] = in->xidot_d[i] - xidot[i];
        d_hat[i] = 0.0;
    }
    for (int i = 3; i < 6; i++) e[i] = uvms_wrap_angle(e[i]);
    int observer = (c->type == UVMS_CTRL_DOB);
    switch (c->type) {
    case UVMS_CTRL_DOB:
    case UVMS_CTRL_NO_OBSERVER: /* dob_law */
        for (int i = 0; i < n; i++) {
            if (observer) d_hat[i] = rho[i] + K[i] * xidot[i];
            U[i] = edot[i] + g->C1[i] * e[i] + g->C2[i] * int_e[i];
            v[i] = in->xiddot_d[i] + g->C1[i] * edot[i] + g->C2[i] * e[i] + g->Kp[i] * U[i] +
                   sigma[i] * sat(U[i], g->phi[i]);
        }
        task_M_vec(&task, m, v, Mv_); /* task.M @ v */
        for (int i = 0; i < n; i++) tau[i] = Mv_[i] + task.f[i] - d_hat[i];
        break;
    case UVMS_CTRL_SMC:
    case UVMS_CTRL_SMC_BL: /* smc_law */
        for (int i = 0; i < n; i++) {
            double phi = (c->type == UVMS_CTRL_SMC) ? g->smc_phi[i] : g->phi[i];
            U[i] = edot[i] + g->smc_lambda[i] * e[i];
            v[i] = in->xiddot_d[i] + g->smc_lambda[i] * edot[i] + g->smc_Ks[i] * sat(U[i], phi);
        }
        task_M_vec(&task, m, v, Mv_);
        for (int i = 0; i < n; i++) tau[i] = Mv_[i] + task.f[i];
        break;
    default: /* UVMS_CTRL_PID: pid_law */
        for (int i = 0; i < n; i++) {
            tau[i] = pid_Kp[i] * e[i] + pid_Ki[i] * int_e[i] + pid_Kd[i] * edot[i] + task.G[i];
            U[i] = edot[i] + e[i];
        }
        break;
    }
    /* body wrench, joint torques, allocation */
    double tau_b[UVMS_MAX_N], tau_ba[UVMS_MAX_N], tau_app[UVMS_MAX_N];
    double thrust[UVMS_MAX_THRUSTERS], esc[UVMS_MAX_THRUSTERS];
    uvms_J_k_tvec(&att, m, tau, tau_b); /* tau_b = task.J.T @ tau */
    for (int j = 0; j < m; j++) {
        double eff = p->joint[j].effort;
        tau_ba[6 + j] = uvms_clip(tau_b[6 + j], -eff, eff);
    }
    uvms_allocate_f(UVMS_CT(c->B), nt, tau_b, c->f_min, c->f_max, s->enabled, c->weights,
                    c->alloc_ok ? UVMS_C6(c->alloc_Li) : NULL, thrust);
    uvms_commands_from_forces(p, nt, thrust, esc); /* thr.command_from_force(vehicle, f) */
    for (int r6 = 0; r6 < 6; r6++) tau_ba[r6] = uvms_dotn(c->B[r6], thrust, nt); /* alloc.B @ thrust */
    uvms_J_k_inv_tvec(&att, m, tau_ba, tau_app); /* tau_applied = task.J_inv.T @ tau_b_applied */
    /* internal steps. M^-1 (np.linalg.solve(task.M, ...)) by the Cholesky factors of M's two
     * diagonal blocks (M is symmetric positive definite: J^-T M_b J^-1); should a block not
     * factor (not positive definite numerically), by LU as LAPACK's dgesv */
    double Lv[6][6], Lq[UVMS_MAX_JOINTS][UVMS_MAX_JOINTS];
    uvms_chol6 cv;
    int piv[UVMS_MAX_N], use_lu = 0;
    if (observer) {
        for (int i = 0; i < m; i++) memcpy(Lq[i], task.Mq[i], (size_t)m * sizeof(double));
        if (uvms_chol6_factor(&task.Mv[0][0], 6, &cv) || uvms_chol_factor_s(m, &Lq[0][0], UVMS_MAX_JOINTS)) {
            use_lu = 1;
            memcpy(Lv, task.Mv, sizeof Lv);
            memcpy(Lq, task.Mq, sizeof Lq);
            if (uvms_lu_factor_s(6, &Lv[0][0], 6, piv) || uvms_lu_factor_s(m, &Lq[0][0], UVMS_MAX_JOINTS, piv + 6))
                return uvms_fail(UVMS_E_SINGULAR, msg, msg_len, "task-space mass matrix M: singular");
        }
    }
    int dob_family = (c->type == UVMS_CTRL_DOB || c->type == UVMS_CTRL_NO_OBSERVER);
    for (long k = 0; k < n_sub; k++) {
        for (int i = 0; i < n; i++)
            int_e[i] = uvms_clip(int_e[i] + c->h * e[i], -g->int_limit[i], g->int_limit[i]);
        if (observer) { /* rho += h dob_rho_rate(task, tau_applied, d_hat, U, K, obs_cross) */
            double x1[UVMS_MAX_N], x2[UVMS_MAX_N];
            for (int i = 0; i < n; i++) {
                double dh = rho[i] + K[i] * xidot[i];
                x1[i] = tau_app[i] + dh - task.f[i];
                x2[i] = U[i];
            }
            solve_M(use_lu, &cv, Lv, Lq, piv, m, x1, x2);
            for (int i = 0; i < n; i++)
                rho[i] = rho[i] + c->h * (-K[i] * x1[i] - g->obs_cross * x2[i]);
        }
        if (dob_family && g->adaptive) {
            for (int i = 0; i < n; i++) {
                double rate = g->gamma[i] * fabs(U[i]) - g->lam[i] * (sigma[i] - g->sigma[i]);
                sigma[i] = uvms_clip(sigma[i] + c->h * rate, g->sigma_min[i], g->sigma_max[i]);
            }
        }
    }
    /* outputs */
    if (finite_probe(tau, n) + finite_probe(thrust, nt) + finite_probe(rho, n) != 0.0) {
        if ((rc = uvms_check_finite("controller output tau", tau, n, msg, msg_len))) return rc;
        if ((rc = uvms_check_finite("controller output thrust", thrust, nt, msg, msg_len))) return rc;
        if ((rc = uvms_check_finite("controller state rho", rho, n, msg, msg_len))) return rc;
    }
    memset(out, 0, sizeof *out);
    for (int i = 0; i < n; i++) {
        out->tau[i] = tau[i];
        out->tau_b[i] = tau_ba[i];
        out->d_hat[i] = d_hat[i];
        out->e[i] = e[i];
        out->U[i] = U[i];
    }
    for (int i = 0; i < nt; i++) {
        out->thrust[i] = thrust[i];
        out->esc[i] = esc[i];
    }
    for (int j = 0; j < m; j++) out->tau_q[j] = tau_ba[6 + j];
    memcpy(s->int_e, int_e, sizeof int_e);
    memcpy(s->rho, rho, sizeof rho);
    memcpy(s->sigma, sigma, sizeof sigma);
    if (first) {
        memcpy(s->K, K1, (size_t)n * sizeof(double));
        memcpy(s->pid_Kp, Kp1, (size_t)n * sizeof(double));
        memcpy(s->pid_Ki, Ki1, (size_t)n * sizeof(double));
        memcpy(s->pid_Kd, Kd1, (size_t)n * sizeof(double));
        s->started = 1;
    }
    return UVMS_OK;
}
