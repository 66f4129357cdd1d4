/*
 * model.c - UVMSController: the numpy Controller.step (uvms_fmu/controllers.py) behind FMI, via the
 * C core's uvms_ctrl_*. One doStep(t, dt) = one Controller.step(ref, meas, dt): the outputs are
 * computed from the inputs held at t, then the observer / integrators advance over dt in steps of
 * h (dt must be a multiple of h).
 */
#include <math.h>
#include <stdio.h>

#include "fmu_model.h"

static const char *const TYPE_NAMES[] = {"dob", "no_observer", "smc", "smc_bl", "pid"};

FmuStatus model_initialize(ModelData *d, ModelCore *c, char *msg, size_t msg_len)
{
    if (d->controller_type < UVMS_CTRL_DOB || d->controller_type > UVMS_CTRL_PID) {
        snprintf(msg, msg_len, "parameter 'controller_type' = %d: expected one of 0 (dob), "
                 "1 (no_observer), 2 (smc), 3 (smc_bl), 4 (pid)", d->controller_type);
        return FMU_ERROR;
    }
    for (int k = 0; k < MODEL_N; k++)
        if (d->gains.sigma_min[k] > d->gains.sigma_max[k]) {
            snprintf(msg, msg_len, "parameter 'sigma_min[%d]' = %g: expected <= sigma_max[%d] = %g",
                     k + 1, d->gains.sigma_min[k], k + 1, d->gains.sigma_max[k]);
            return FMU_ERROR;
        }
    int rc = uvms_ctrl_init(&d->nominal, &d->gains, d->controller_type, d->h, &c->ctrl, &c->state,
                            msg, msg_len);
    if (rc != UVMS_OK) return FMU_ERROR;
    snprintf(msg, msg_len, "%s controller ready", TYPE_NAMES[d->controller_type]);
    return FMU_OK;
}

FmuStatus model_step(ModelData *d, ModelCore *c, double t, double dt, char *msg, size_t msg_len)
{
    (void)t;
    double n_sub = round(dt / d->h);
    if (n_sub < 1 || fabs(n_sub * d->h - dt) > 1e-9 * (dt > 1.0 ? dt : 1.0)) {
        snprintf(msg, msg_len, "communicationStepSize = %.17g s: expected a multiple of the internal "
                 "step h = %.17g s (parameter 'h')", dt, d->h);
        return FMU_ERROR;
    }
    for (int i = 0; i < MODEL_N_THR; i++) c->state.enabled[i] = d->thruster_enabled[i] != 0;
    int rc = uvms_ctrl_step(&c->ctrl, &c->state, &d->in, dt, &d->out, msg, msg_len);
    return rc == UVMS_OK ? FMU_OK : FMU_ERROR;
}
