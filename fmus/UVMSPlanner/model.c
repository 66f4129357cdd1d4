/*
 * model.c - UVMSPlanner: uvms_fmu/planner.py behind FMI via the core's uvms_planner_*.
 *
 * mode 0 (TrajectoryPlanner): the outputs are the analytic reference at the FMU's time (at the
 * start time after initialisation, at t + dt after doStep(t, dt)).
 * mode 1 (EndEffectorPlanner): the planner is stepped at t0, t0 + h, t0 + 2h, ... as
 * EndEffectorPlanner.step(t, h); after doStep(t, dt) the outputs are its reference at t + dt
 * (dt must be a multiple of h). With h = dt this is what uvms_fmu.simulate feeds the controller.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fmu_model.h"

/* ee_d (the end-effector position of xi_d) is computed when an importer reads it (model_refresh):
 * a master that does not log it does not pay for the forward kinematics */
static void set_ee_d(ModelData *d, ModelCore *c)
{
    (void)d;
    c->ee_stale = 1;
}

int model_output_stale(const ModelCore *c, unsigned vr)
{
    return c->ee_stale && vr >= VR_ee_d_FIRST && vr < VR_ee_d_FIRST + N_ee_d;
}

FmuStatus model_refresh(ModelData *d, ModelCore *c, unsigned vr, char *msg, size_t msg_len)
{
    (void)vr, (void)msg, (void)msg_len;
    uvms_ee_position_ned(&c->chain, d->y.xi_d, d->y.ee_d);
    c->ee_stale = 0;
    return FMU_OK;
}

static FmuStatus ee_step(ModelData *d, ModelCore *c, double t, char *msg, size_t msg_len)
{
    if (uvms_planner_ee_step(&c->ee, &c->ee_state, t, d->h, d->y.xi_d, d->y.xidot_d, d->y.xiddot_d,
                             msg, msg_len))
        return FMU_ERROR;
    d->y.distance = c->ee_state.distance;
    d->y.alpha = c->ee_state.alpha;
    set_ee_d(d, c);
    return FMU_OK;
}

static FmuStatus traj_at(ModelData *d, ModelCore *c, double t, char *msg, size_t msg_len)
{
    if (uvms_planner_traj_reference(&c->traj, t, d->y.xi_d, d->y.xidot_d, d->y.xiddot_d, msg, msg_len))
        return FMU_ERROR;
    set_ee_d(d, c);
    return FMU_OK;
}

FmuStatus model_initialize(ModelData *d, ModelCore *c, char *msg, size_t msg_len)
{
    const int n = MODEL_N;
    if (d->mode != 0 && d->mode != 1) {
        snprintf(msg, msg_len, "parameter 'mode' = %d: expected 0 (trajectory) or 1 (end effector)",
                 d->mode);
        return FMU_ERROR;
    }
    if (uvms_params_check(&d->model, msg, msg_len)) return FMU_ERROR;
    uvms_chain_build(&d->model, &c->chain);
    if (d->mode == 0) {
        if (d->n_segments < 0 || d->n_segments > UVMS_MAX_SEGMENTS) {
            snprintf(msg, msg_len, "parameter 'n_segments' = %d: expected 0..%d", d->n_segments,
                     UVMS_MAX_SEGMENTS);
            return FMU_ERROR;
        }
        uvms_segment seg[UVMS_MAX_SEGMENTS];
        for (int k = 0; k < d->n_segments; k++) {
            seg[k] = d->seg[k];
            if (seg[k].axis < 1 || seg[k].axis > n) {
                snprintf(msg, msg_len, "parameter 'segment[%d].axis' = %d: expected a task axis 1..%d",
                         k + 1, seg[k].axis, n);
                return FMU_ERROR;
            }
            if (seg[k].kind < UVMS_SEG_HOLD || seg[k].kind > UVMS_SEG_SINE) {
                snprintf(msg, msg_len, "parameter 'segment[%d].kind' = %d: expected 0 (hold), "
                         "1 (quintic) or 2 (sine)", k + 1, seg[k].kind);
                return FMU_ERROR;
            }
            if (seg[k].kind == UVMS_SEG_QUINTIC && !(seg[k].T > 0)) {
                snprintf(msg, msg_len, "parameter 'segment[%d].T' = %g: expected > 0 for a quintic",
                         k + 1, seg[k].T);
                return FMU_ERROR;
            }
            seg[k].axis -= 1; /* FMI: 1-based like xi_d[i]; core: 0-based */
            if (seg[k].kind != UVMS_SEG_QUINTIC && seg[k].T == 0.0) seg[k].T = INFINITY;
        }
        if (uvms_planner_traj_init(n, d->xi0, d->n_segments, seg, &c->traj, msg, msg_len))
            return FMU_ERROR;
        d->y.distance = d->y.alpha = 0.0;
        return traj_at(d, c, d->time, msg, msg_len);
    }
    double goal[3];
    memcpy(goal, d->ee.goal, sizeof goal);
    if (d->ee.goal_relative) {
        double p0[3];
        uvms_ee_position_ned(&c->chain, d->xi0, p0);
        for (int i = 0; i < 3; i++) goal[i] += p0[i];
    }
    if (uvms_planner_ee_init(&d->model, d->xi0, goal, d->ee.t0, d->ee.T, &d->ee_opt, &c->ee,
                             &c->ee_state, msg, msg_len))
        return FMU_ERROR;
    return ee_step(d, c, d->time, msg, msg_len);
}

FmuStatus model_step(ModelData *d, ModelCore *c, double t, double dt, char *msg, size_t msg_len)
{
    if (d->mode == 0) return traj_at(d, c, t + dt, msg, msg_len);
    double n_sub = round(dt / d->h);
    if (n_sub < 1 || fabs(n_sub * d->h - dt) > 1e-9 * (dt > 1.0 ? dt : 1.0)) {
        snprintf(msg, msg_len, "communicationStepSize = %.17g s: expected a multiple of the planner "
                 "step h = %.17g s (parameter 'h')", dt, d->h);
        return FMU_ERROR;
    }
    const uvms_ee_state saved = c->ee_state;
    for (long k = 1; k <= (long)n_sub; k++) {
        if (ee_step(d, c, t + (double)k * d->h, msg, msg_len) != FMU_OK) {
            c->ee_state = saved;
            return FMU_ERROR;
        }
    }
    return FMU_OK;
}
