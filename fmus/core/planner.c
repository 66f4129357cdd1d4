/*
 * planner.c - port of uvms_fmu/planner.py: TrajectoryPlanner (per-axis quintic moves and sines
 * with analytic derivatives) and EndEffectorPlanner (experiment 2: the end effector along a
 * minimum-jerk line by weighted, damped closed-loop inverse kinematics, with a joint-rate cap and
 * a hard joint-limit stop; it integrates its own xi_d).
 */
#include <math.h>
#include <string.h>

#include "uvms_internal.h"

/* ------------------------------------------------------------------ profiles */
static void quintic(double t, double t0, double T, double a, double b, double *x, double *xd, double *xdd)
{
    double d = b - a;
    double s = uvms_clip((t - t0) / T, 0.0, 1.0);
    double s2 = s * s, s3 = s2 * s;
    *x = a + d * (s3 * (10.0 + s * (-15.0 + 6.0 * s)));
    *xd = d * (30.0 * s2 * (1.0 - s) * (1.0 - s)) / T;
    *xdd = d * (60.0 * s * (1.0 - s) * (1.0 - 2.0 * s)) / (T * T);
}

static double smoothstep(double x)
{
    x = uvms_clip(x, 0.0, 1.0);
    return x * x * (3.0 - 2.0 * x);
}

void uvms_ee_position_ned(const uvms_chain *ch, const double *xi, double p[3])
{
    uvms_mat3 Ree, R;
    double r[3], Rr[3];
    uvms_end_effector(ch, xi + 6, Ree, r);
    uvms_rot_rpy(xi + 3, R);
    uvms_mat3_vec(R, r, Rr);
    for (int k = 0; k < 3; k++) p[k] = xi[k] + Rr[k];
}

/* ------------------------------------------------------------------ TrajectoryPlanner */
static const char *kind_name(int kind)
{
    return kind == UVMS_SEG_QUINTIC ? "quintic" : kind == UVMS_SEG_SINE ? "sine" : "hold";
}

int uvms_planner_traj_init(int n, const double *xi0, int n_seg, const uvms_segment *seg,
                           uvms_traj_planner *tp, char *msg, size_t msg_len)
{
    int rc;
    uvms_msg_ok(msg, msg_len);
    if (!(n >= 1 && n <= UVMS_MAX_N))
        return uvms_fail(UVMS_E_PARAM, msg, msg_len, "n = %d: must be in 1..%d (UVMS_MAX_N)", n, UVMS_MAX_N);
    if (!(n_seg >= 0 && n_seg <= UVMS_MAX_SEGMENTS))
        return uvms_fail(UVMS_E_PARAM, msg, msg_len, "n_seg = %d: must be in 0..%d (UVMS_MAX_SEGMENTS)",
                         n_seg, UVMS_MAX_SEGMENTS);
    if ((rc = uvms_check_finite("xi0", xi0, n, msg, msg_len))) return rc;
    for (int k = 0; k < n_seg; k++) {
        const uvms_segment *s = &seg[k];
        if (!(s->axis >= 0 && s->axis < n))
            return uvms_fail(UVMS_E_PARAM, msg, msg_len, "segment[%d].axis = %d: must be in 0..%d", k,
                             s->axis, n - 1);
        if (s->kind != UVMS_SEG_HOLD && s->kind != UVMS_SEG_QUINTIC && s->kind != UVMS_SEG_SINE)
            return uvms_fail(UVMS_E_PARAM, msg, msg_len,
                             "segment[%d].kind = %d: must be 0 (hold), 1 (quintic) or 2 (sine)", k, s->kind);
        double vals[5] = {s->t0, s->target, s->amplitude, s->omega, s->phase};
        static const char *names[5] = {"t0", "target", "amplitude", "omega", "phase"};
        for (int i = 0; i < 5; i++)
            if (!isfinite(vals[i]))
                return uvms_fail(UVMS_E_NONFINITE, msg, msg_len, "segment[%d].%s = %g: must be finite", k,
                                 names[i], vals[i]);
        if (!(s->T > 0))
            return uvms_fail(UVMS_E_PARAM, msg, msg_len, "segment[%d].T = %g (%s on axis %d at t0 = %g): must be > 0",
                             k, s->T, kind_name(s->kind), s->axis, s->t0);
        if (s->kind == UVMS_SEG_QUINTIC && !isfinite(s->T))
            return uvms_fail(UVMS_E_PARAM, msg, msg_len,
                             "segment[%d].T = %g (quintic on axis %d at t0 = %g): must be finite", k, s->T,
                             s->axis, s->t0);
    }
    memset(tp, 0, sizeof *tp);
    tp->n = n;
    tp->n_seg = n_seg;
    for (int i = 0; i < n; i++) tp->xi0[i] = xi0[i];
    for (int k = 0; k < n_seg; k++) {
        tp->seg[k] = seg[k];
        tp->order[k] = k;
    }
    /* stable insertion sort by t0 (Python's sorted) */
    for (int a = 1; a < n_seg; a++) {
        int v = tp->order[a], b = a - 1;
        while (b >= 0 && tp->seg[tp->order[b]].t0 > tp->seg[v].t0) {
            tp->order[b + 1] = tp->order[b];
            b--;
        }
        tp->order[b + 1] = v;
    }
    /* per axis: chained quintics may not overlap; start value = xi0, then the previous target */
    for (int i = 0; i < n; i++) {
        double start = xi0[i];
        const uvms_segment *prev = NULL;
        for (int a = 0; a < n_seg; a++) {
            int k = tp->order[a];
            const uvms_segment *s = &tp->seg[k];
            if (s->axis != i || s->kind != UVMS_SEG_QUINTIC) continue;
            if (prev && s->t0 < prev->t0 + prev->T - 1e-12)
                return uvms_fail(UVMS_E_PARAM, msg, msg_len,
                                 "segment[%d]: quintics on axis %d overlap: one starts at %g s, before the "
                                 "previous one ends at %g s", k, i, s->t0, prev->t0 + prev->T);
            tp->start[k] = start;
            start = s->target;
            prev = s;
        }
    }
    return UVMS_OK;
}

int uvms_planner_traj_reference(const uvms_traj_planner *tp, double t, double *xi_d, double *xidot_d,
                                double *xiddot_d, char *msg, size_t msg_len)
{
    int rc;
    uvms_msg_ok(msg, msg_len);
    if ((rc = uvms_check_finite("t", &t, 1, msg, msg_len))) return rc;
    /* one pass over the segments instead of one per axis: each axis still sees its own segments
     * in the same order (the quintics by start time, the sines as given), so every value is the
     * one of the per-axis loops */
    for (int i = 0; i < tp->n; i++) {
        xi_d[i] = tp->xi0[i];
        xidot_d[i] = 0.0;
        xiddot_d[i] = 0.0;
    }
    for (int a = 0; a < tp->n_seg; a++) { /* the last quintic that has started decides */
        int k = tp->order[a];
        const uvms_segment *s = &tp->seg[k];
        const int i = s->axis;
        if (i >= 0 && i < tp->n && s->kind == UVMS_SEG_QUINTIC && t >= s->t0)
            quintic(t, s->t0, s->T, tp->start[k], s->target, &xi_d[i], &xidot_d[i], &xiddot_d[i]);
    }
    for (int k = 0; k < tp->n_seg; k++) { /* sines add, in the order given */
        const uvms_segment *s = &tp->seg[k];
        const int i = s->axis;
        if (i >= 0 && i < tp->n && s->kind == UVMS_SEG_SINE && s->t0 <= t && t <= s->t0 + s->T) {
            double arg = s->omega * (t - s->t0) + s->phase;
            double sn = sin(arg), cs = cos(arg);
            xi_d[i] = xi_d[i] + (0.0 + s->amplitude * sn);
            xidot_d[i] = xidot_d[i] + s->amplitude * s->omega * cs;
            xiddot_d[i] = xiddot_d[i] + -s->amplitude * s->omega * s->omega * sn;
        }
    }
    return UVMS_OK;
}

/* ------------------------------------------------------------------ EndEffectorPlanner */
void uvms_ee_options_default(uvms_ee_options *o)
{
    o->near_radius = 0.2;
    o->band = 0.1;
    o->K_clik = 2.0;
    o->damping = 0.01;
    o->arm_weight_far = 100.0;
    o->arm_weight_near = 1.0;
    o->vehicle_weight_far = 1.0;
    o->vehicle_weight_near = 100.0;
    o->limit_margin = 0.2;
    o->limit_gain = 1000.0;
}

void uvms_planner_ee_reset(const uvms_ee_planner *pl, uvms_ee_state *s)
{
    int n = 6 + pl->m;
    double d[3];
    memset(s, 0, sizeof *s);
    for (int i = 0; i < n; i++) s->xi_d[i] = pl->xi0[i];
    s->t_last = -HUGE_VAL;
    s->started = 0;
    s->alpha = 0.0;
    for (int k = 0; k < 3; k++) d[k] = pl->goal[k] - pl->p0[k];
    s->distance = uvms_norm3(d);
}

int uvms_planner_ee_init(const uvms_params *p, const double *xi0, const double goal_ned[3], double t0,
                         double T, const uvms_ee_options *opt, uvms_ee_planner *pl, uvms_ee_state *s,
                         char *msg, size_t msg_len)
{
    int rc;
    uvms_ee_options o;
    if ((rc = uvms_params_check(p, msg, msg_len))) return rc;
    int m = p->m, n = 6 + m;
    if ((rc = uvms_check_finite("xi0", xi0, n, msg, msg_len))) return rc;
    if ((rc = uvms_check_finite("goal_ned", goal_ned, 3, msg, msg_len))) return rc;
    if ((rc = uvms_check_finite("t0", &t0, 1, msg, msg_len))) return rc;
    if ((rc = uvms_check_finite("T", &T, 1, msg, msg_len))) return rc;
    if (opt)
        o = *opt;
    else
        uvms_ee_options_default(&o);
    const double pos[9] = {T, o.near_radius, o.band, o.K_clik, o.arm_weight_far, o.arm_weight_near,
                           o.vehicle_weight_far, o.vehicle_weight_near, o.limit_margin};
    static const char *pos_names[9] = {"T", "near_radius", "band", "K_clik", "arm_weight_far",
                                       "arm_weight_near", "vehicle_weight_far", "vehicle_weight_near",
                                       "limit_margin"};
    for (int i = 0; i < 9; i++)
        if (!(pos[i] > 0) || !isfinite(pos[i]))
            return uvms_fail(UVMS_E_PARAM, msg, msg_len, "EndEffectorPlanner %s = %g: must be finite and > 0",
                             pos_names[i], pos[i]);
    if (!(o.damping >= 0) || !isfinite(o.damping))
        return uvms_fail(UVMS_E_PARAM, msg, msg_len, "EndEffectorPlanner damping = %g: must be finite and >= 0",
                         o.damping);
    if (!(o.limit_gain >= 0) || !isfinite(o.limit_gain))
        return uvms_fail(UVMS_E_PARAM, msg, msg_len,
                         "EndEffectorPlanner limit_gain = %g: must be finite and >= 0", o.limit_gain);
    for (int j = 0; j < m; j++) {
        double q = xi0[6 + j];
        if (q < p->joint[j].lower || q > p->joint[j].upper)
            return uvms_fail(UVMS_E_PARAM, msg, msg_len, "xi0[%d] = %g (joint %d): must be within [%g, %g]",
                             6 + j, q, j, p->joint[j].lower, p->joint[j].upper);
    }
    memset(pl, 0, sizeof *pl);
    pl->m = m;
    uvms_chain_build(p, &pl->chain);
    pl->opt = o;
    for (int i = 0; i < n; i++) pl->xi0[i] = xi0[i];
    for (int k = 0; k < 3; k++) pl->goal[k] = goal_ned[k];
    pl->t0 = t0;
    pl->T = T;
    for (int j = 0; j < m; j++) {
        pl->lower[j] = p->joint[j].lower;
        pl->upper[j] = p->joint[j].upper;
        pl->vmax[j] = p->joint[j].velocity;
    }
    uvms_ee_position_ned(&pl->chain, xi0, pl->p0);
    for (int k = 0; k < 3; k++) pl->attitude0[k] = xi0[3 + k];
    uvms_planner_ee_reset(pl, s);
    uvms_msg_ok(msg, msg_len);
    return UVMS_OK;
}

/* planner.task_and_jacobian: x (6) and J (6 x n) */
static int task_and_jacobian(const uvms_chain *ch, const double *xi, double x[6], double (*J)[UVMS_MAX_N],
                             char *msg, size_t msg_len)
{
    int m = ch->m, n = 6 + m, rc;
    uvms_tf tf;
    uvms_poses ps;
    uvms_mat3 Ree, R, nR, S, Ti, A, B;
    double r[3], Rr[3], Ja[3][UVMS_MAX_JOINTS];
    if ((rc = uvms_check_pitch(xi[4], msg, msg_len))) return rc;
    uvms_joint_transforms(ch, xi + 6, &tf);
    uvms_body_poses(ch, &tf, &ps);
    uvms_ee_pose(ch, &ps, Ree, r);
    uvms_rot_rpy(xi + 3, R);
    uvms_mat3_vec(R, r, Rr);
    for (int k = 0; k < 3; k++) {
        x[k] = xi[k] + Rr[k];
        x[3 + k] = xi[3 + k];
    }
    for (int i = 0; i < 6; i++)
        for (int j = 0; j < n; j++) J[i][j] = 0.0;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) nR[i][j] = -R[i][j];
    uvms_skew(r, S);
    uvms_T_theta_inv(xi[3], xi[4], Ti);
    uvms_mat3_mul(nR, S, A);
    uvms_mat3_mul(A, Ti, B);
    uvms_arm_jacobian(ch, &ps, Ja);
    for (int i = 0; i < 3; i++) {
        J[i][i] = 1.0;
        J[3 + i][3 + i] = 1.0;
        for (int j = 0; j < 3; j++) J[i][3 + j] = B[i][j];
        for (int j = 0; j < m; j++) J[i][6 + j] = R[i][0] * Ja[0][j] + R[i][1] * Ja[1][j] + R[i][2] * Ja[2][j];
    }
    return UVMS_OK;
}

/* EndEffectorPlanner.rates: xidot_d at s->xi_d and time t; updates the diagnostics in s */
static int rates(const uvms_ee_planner *pl, uvms_ee_state *s, double t, double h, double *xidot, char *msg,
                 size_t msg_len)
{
    const uvms_ee_options *o = &pl->opt;
    int m = pl->m, n = 6 + m, rc;
    const double *xi = s->xi_d;
    double x_d[6], xdot_d[6], x[6], e[6], J[6][UVMS_MAX_N], JW[6][UVMS_MAX_N], winv[UVMS_MAX_N];
    double A[UVMS_MAX_N][UVMS_MAX_N], y[UVMS_MAX_N], d[3];
    int piv[UVMS_MAX_N];
    for (int k = 0; k < 3; k++) {
        quintic(t, pl->t0, pl->T, pl->p0[k], pl->goal[k], &x_d[k], &xdot_d[k], &y[0]);
        x_d[3 + k] = pl->attitude0[k];
        xdot_d[3 + k] = 0.0;
    }
    if ((rc = task_and_jacobian(&pl->chain, xi, x, J, msg, msg_len))) return rc;
    for (int k = 0; k < 6; k++) e[k] = x_d[k] - x[k];
    for (int k = 3; k < 6; k++) e[k] = uvms_wrap_angle(e[k]);
    for (int k = 0; k < 6; k++) s->task_error[k] = e[k];
    for (int k = 0; k < 3; k++) d[k] = pl->goal[k] - x[k];
    s->distance = uvms_norm3(d);
    s->alpha = smoothstep((o->near_radius + 0.5 * o->band - s->distance) / o->band);
    /* weights */
    double wa = o->arm_weight_far + (o->arm_weight_near - o->arm_weight_far) * s->alpha;
    double wv = o->vehicle_weight_far + (o->vehicle_weight_near - o->vehicle_weight_far) * s->alpha;
    for (int i = 0; i < 6; i++) winv[i] = 1.0 / wv;
    for (int j = 0; j < m; j++) {
        double q = xi[6 + j], dl = q - pl->lower[j], du = pl->upper[j] - q;
        double delta = (du < dl) ? du : dl;
        winv[6 + j] = 1.0 / (wa * (1.0 + o->limit_gain * smoothstep(1.0 - delta / o->limit_margin)));
    }
    /* xidot = W^-1 J^T (J W^-1 J^T + damping^2 I)^-1 (xdot_d + K_clik e) */
    for (int r = 0; r < 6; r++)
        for (int c = 0; c < n; c++) JW[r][c] = J[r][c] * winv[c];
    double d2 = o->damping * o->damping;
    for (int r = 0; r < 6; r++)
        for (int c = 0; c < 6; c++) {
            double sum = 0.0;
            for (int k = 0; k < n; k++) sum += JW[r][k] * J[c][k];
            A[r][c] = sum + ((r == c) ? d2 : 0.0);
        }
    for (int r = 0; r < 6; r++) y[r] = xdot_d[r] + o->K_clik * e[r];
    if (uvms_lu_factor(6, A, piv))
        return uvms_fail(UVMS_E_SINGULAR, msg, msg_len, "CLIK matrix J W^-1 J^T + damping^2 I: singular");
    uvms_lu_solve(6, A, piv, y);
    for (int c = 0; c < n; c++) {
        double sum = 0.0;
        for (int r = 0; r < 6; r++) sum += JW[r][c] * y[r];
        xidot[c] = sum;
    }
    /* joint-rate cap (direction kept), then the hard joint-limit stop */
    double scale = 1.0;
    for (int j = 0; j < m; j++) {
        double qd = fabs(xidot[6 + j]);
        if (qd > pl->vmax[j]) {
            double r = pl->vmax[j] / qd;
            if (r < scale) scale = r;
        }
    }
    for (int i = 0; i < n; i++) xidot[i] = scale * xidot[i];
    for (int j = 0; j < m; j++) {
        double q = xi[6 + j];
        xidot[6 + j] = uvms_clip(xidot[6 + j], (pl->lower[j] - q) / h, (pl->upper[j] - q) / h);
    }
    return UVMS_OK;
}

int uvms_planner_ee_step(const uvms_ee_planner *pl, uvms_ee_state *s, double t, double h, double *xi_d,
                         double *xidot_d, double *xiddot_d, char *msg, size_t msg_len)
{
    int rc, n = 6 + pl->m;
    double xidot[UVMS_MAX_N];
    uvms_ee_state st = *s;
    uvms_msg_ok(msg, msg_len);
    if ((rc = uvms_check_finite("t", &t, 1, msg, msg_len))) return rc;
    if ((rc = uvms_check_finite("h", &h, 1, msg, msg_len))) return rc;
    if (!(h > 0)) return uvms_fail(UVMS_E_PARAM, msg, msg_len, "planner step h = %g: must be > 0", h);
    if (t < st.t_last)
        return uvms_fail(UVMS_E_PARAM, msg, msg_len,
                         "planner time t = %g s: must be >= the previous call's %g s", t, st.t_last);
    if ((rc = rates(pl, &st, t, h, xidot, msg, msg_len))) return rc;
    if ((rc = uvms_check_finite("planner rates xidot_d", xidot, n, msg, msg_len))) return rc;
    for (int i = 0; i < n; i++) {
        xi_d[i] = st.xi_d[i];
        xidot_d[i] = xidot[i];
        xiddot_d[i] = st.started ? (xidot[i] - st.xidot_prev[i]) / h : 0.0;
    }
    for (int i = 0; i < n; i++) {
        st.xi_d[i] = st.xi_d[i] + h * xidot[i];
        st.xidot_prev[i] = xidot[i];
    }
    st.t_last = t;
    st.started = 1;
    *s = st;
    return UVMS_OK;
}
