/*
 * model.c - UVMSPlant: the numpy Plant (uvms_fmu/plant.py) behind FMI, via the C core's
 * uvms_plant_*: RK4 at dt_internal with the inputs held over a communication step (a step that is
 * not a multiple of dt_internal ends with one shorter RK4 step of the remainder), the bounded
 * Gauss-Markov current advanced after every internal step (as uvms_fmu/simulate.py does), failed
 * thrusters forced to 0, white sensor noise on the measured outputs.
 *
 * Random numbers: xoshiro256** seeded through splitmix64, normals by Box-Muller. Seeded and
 * reproducible, saved with the FMU state, but NOT numpy's PCG64 stream (the numpy reference and the
 * FMU agree on the current only when given the same draws).
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fmu_model.h"

#define PI 3.14159265358979323846

static uint64_t rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }

static uint64_t splitmix64(uint64_t *x)
{
    uint64_t z = (*x += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
}

static void rng_seed(plant_rng *r, uint64_t seed)
{
    for (int i = 0; i < 4; i++) r->s[i] = splitmix64(&seed);
    r->has_spare = 0;
    r->spare = 0.0;
}

static uint64_t rng_next(plant_rng *r)
{
    uint64_t *s = r->s;
    uint64_t result = rotl(s[1] * 5, 7) * 9, t = s[1] << 17;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = rotl(s[3], 45);
    return result;
}

static double rng_normal(plant_rng *r)
{
    if (r->has_spare) {
        r->has_spare = 0;
        return r->spare;
    }
    double u1 = 1.0 - (double)(rng_next(r) >> 11) * (1.0 / 9007199254740992.0); /* (0, 1] */
    double u2 = (double)(rng_next(r) >> 11) * (1.0 / 9007199254740992.0);
    double rad = sqrt(-2.0 * log(u1)), th = 2.0 * PI * u2;
    r->spare = rad * sin(th);
    r->has_spare = 1;
    return rad * cos(th);
}

static void current_bounds(const plant_current *p, double mean[3], double lo[3], double hi[3])
{
    mean[0] = p->mean_speed, mean[1] = p->mean_alpha, mean[2] = p->mean_beta;
    lo[0] = p->speed_min, lo[1] = -p->angle_bound, lo[2] = -p->angle_bound;
    hi[0] = p->speed_max, hi[1] = p->angle_bound, hi[2] = p->angle_bound;
}

/* every output from the true state at the current time, except those computed when read
 * (model_refresh): the accelerations nudot, qddot (a full evaluation of the dynamics), the thrusts
 * and their wrench (thrust, tau_thr: eight thrust-curve lookups), the current v_c and the
 * end-effector position ee (forward kinematics). A master that does not read them does not pay. */
static FmuStatus outputs(ModelData *d, ModelCore *c, char *msg, size_t msg_len)
{
    const int m = MODEL_M;
    plant_outputs *y = &d->y;
    (void)msg, (void)msg_len;
    for (int k = 0; k < 6; k++) {
        y->eta_true[k] = c->x.eta[k];
        y->nu_true[k] = c->x.nu[k];
    }
    for (int j = 0; j < m; j++) {
        y->q_true[j] = c->x.q[j];
        y->qdot_true[j] = c->x.qd[j];
    }
    /* measurement noise: always the same number of draws, in the order eta, nu, q, qdot (none at
     * all when every standard deviation is 0: the stream is then never used) */
    int noisy = d->noise.q != 0.0 || d->noise.qdot != 0.0;
    for (int k = 0; k < 6; k++) noisy |= d->noise.eta[k] != 0.0 || d->noise.nu[k] != 0.0;
    if (!noisy) {
        memcpy(y->eta, y->eta_true, sizeof y->eta);
        memcpy(y->nu, y->nu_true, sizeof y->nu);
        memcpy(y->q, y->q_true, sizeof y->q);
        memcpy(y->qdot, y->qdot_true, sizeof y->qdot);
    } else {
        for (int k = 0; k < 6; k++) y->eta[k] = y->eta_true[k] + d->noise.eta[k] * rng_normal(&c->rng_noise);
        for (int k = 0; k < 6; k++) y->nu[k] = y->nu_true[k] + d->noise.nu[k] * rng_normal(&c->rng_noise);
        for (int j = 0; j < m; j++) y->q[j] = y->q_true[j] + d->noise.q * rng_normal(&c->rng_noise);
        for (int j = 0; j < m; j++) y->qdot[j] = y->qdot_true[j] + d->noise.qdot * rng_normal(&c->rng_noise);
    }
    memcpy(c->tau_q_held, d->u.tau_q, sizeof c->tau_q_held);
    c->stale = PLANT_STALE_ALL;
    return FMU_OK;
}

/* the group of lazy outputs vr belongs to (0: not a lazy output) */
static unsigned lazy_group(unsigned vr)
{
    if (vr >= VR_nudot_FIRST && vr < VR_nudot_FIRST + N_nudot) return PLANT_STALE_ACCEL;
    if (vr >= VR_qddot_FIRST && vr < VR_qddot_FIRST + N_qddot) return PLANT_STALE_ACCEL;
    if (vr >= VR_thrust_FIRST && vr < VR_thrust_FIRST + N_thrust) return PLANT_STALE_THRUST;
    if (vr >= VR_tau_thr_FIRST && vr < VR_tau_thr_FIRST + N_tau_thr) return PLANT_STALE_THRUST;
    if (vr >= VR_v_c_FIRST && vr < VR_v_c_FIRST + N_v_c) return PLANT_STALE_CURRENT;
    if (vr >= VR_ee_FIRST && vr < VR_ee_FIRST + N_ee) return PLANT_STALE_EE;
    return 0;
}

int model_output_stale(const ModelCore *c, unsigned vr)
{
    return (c->stale & lazy_group(vr)) != 0;
}

/* the lazy outputs of vr's group at the current state: nudot, qddot are the dynamics with the
 * inputs of the last step held (as if computed at the end of that step: inputs set since do not
 * change them); thrust, tau_thr those of the actuator state; v_c the current's state in NED; ee the
 * forward kinematics of the true pose */
FmuStatus model_refresh(ModelData *d, ModelCore *c, unsigned vr, char *msg, size_t msg_len)
{
    const int m = MODEL_M, nt = MODEL_N_THR;
    plant_outputs *y = &d->y;
    unsigned g = lazy_group(vr);
    if (g == PLANT_STALE_ACCEL) {
        double zetadot[UVMS_MAX_N], thrust[UVMS_MAX_THRUSTERS], v_c[3];
        uvms_current_ned(c->cur[0], c->cur[1], c->cur[2], v_c);
        if (uvms_plant_dynamics(&c->pm, &c->x, c->tau_q_held, v_c, zetadot, thrust, msg, msg_len))
            return FMU_ERROR;
        for (int k = 0; k < 6; k++) y->nudot[k] = zetadot[k];
        for (int j = 0; j < m; j++) y->qddot[j] = zetadot[6 + j];
    } else if (g == PLANT_STALE_THRUST) {
        for (int i = 0; i < nt; i++) y->thrust[i] = uvms_force_from_command(&c->pm.p, c->x.c_act[i]);
        for (int k = 0; k < 6; k++) {
            y->tau_thr[k] = 0.0;
            for (int i = 0; i < nt; i++) y->tau_thr[k] += c->pm.B[k][i] * y->thrust[i];
        }
    } else if (g == PLANT_STALE_CURRENT) {
        uvms_current_ned(c->cur[0], c->cur[1], c->cur[2], y->v_c);
    } else if (g == PLANT_STALE_EE) {
        double xi[UVMS_MAX_N];
        for (int k = 0; k < 6; k++) xi[k] = c->x.eta[k];
        for (int j = 0; j < m; j++) xi[6 + j] = c->x.q[j];
        if (uvms_plant_ee_position_ned(&c->pm, xi, y->ee)) {
            snprintf(msg, msg_len, "end-effector position at t = %.17g: not finite", d->time);
            return FMU_ERROR;
        }
    }
    c->stale &= ~g;
    return FMU_OK;
}

FmuStatus model_initialize(ModelData *d, ModelCore *c, char *msg, size_t msg_len)
{
    const plant_current *cp = &d->current;
    if (cp->seed < 0 || d->noise.seed < 0) {
        snprintf(msg, msg_len, "parameter '%s' = %d: expected >= 0",
                 cp->seed < 0 ? "current.seed" : "noise.seed", cp->seed < 0 ? cp->seed : d->noise.seed);
        return FMU_ERROR;
    }
    if (!(cp->speed_min <= cp->mean_speed && cp->mean_speed <= cp->speed_max)) {
        snprintf(msg, msg_len, "parameter 'current.mean_speed' = %g: expected within "
                 "[current.speed_min, current.speed_max] = [%g, %g]", cp->mean_speed,
                 cp->speed_min, cp->speed_max);
        return FMU_ERROR;
    }
    if (cp->angle_bound > PI) {
        snprintf(msg, msg_len, "parameter 'current.angle_bound' = %g: expected <= pi", cp->angle_bound);
        return FMU_ERROR;
    }
    if (fabs(cp->mean_alpha) > cp->angle_bound || fabs(cp->mean_beta) > cp->angle_bound) {
        int a = fabs(cp->mean_alpha) > cp->angle_bound;
        snprintf(msg, msg_len, "parameter '%s' = %g: expected within +-current.angle_bound = %g",
                 a ? "current.mean_alpha" : "current.mean_beta", a ? cp->mean_alpha : cp->mean_beta,
                 cp->angle_bound);
        return FMU_ERROR;
    }
    for (int i = 0; i < MODEL_N_THR; i++)
        if (fabs(d->x0.c_act[i]) > 1.0) {
            snprintf(msg, msg_len, "parameter 'c_act0[%d]' = %g: expected within [-1, 1]", i + 1,
                     d->x0.c_act[i]);
            return FMU_ERROR;
        }
    if (uvms_plant_init(&d->params, d->sw, &c->pm, msg, msg_len)) return FMU_ERROR;
    c->x = d->x0;
    for (int i = 0; i < MODEL_N_THR; i++)
        if (d->u.failed[i]) c->x.c_act[i] = 0.0;
    c->cur[0] = cp->mean_speed, c->cur[1] = cp->mean_alpha, c->cur[2] = cp->mean_beta;
    rng_seed(&c->rng_current, (uint64_t)cp->seed);
    rng_seed(&c->rng_noise, (uint64_t)d->noise.seed);
    return outputs(d, c, msg, msg_len);
}

FmuStatus model_step(ModelData *d, ModelCore *c, double t, double dt, char *msg, size_t msg_len)
{
    const double h = d->dt_internal;
    /* dt = n_sub RK4 steps of dt_internal (a multiple within 1e-9 s relative, as Plant.step
     * sequences take it), else n_sub = floor(dt / h) steps and a last, shorter one of the remainder
     * h_last (a communication step shortened to the stop time or to an input event) */
    double r = round(dt / h), h_last = 0.0, n_sub = r;
    if (!(r >= 1 && fabs(r * h - dt) <= 1e-9 * (dt > 1.0 ? dt : 1.0))) {
        n_sub = floor(dt / h);
        h_last = dt - n_sub * h;
        if (!(h_last > 0.0) || !isfinite(h_last)) {
            snprintf(msg, msg_len, "communicationStepSize = %.17g s: expected > 0 (dt_internal = %.17g s)",
                     dt, h);
            return FMU_ERROR;
        }
    }
    int payload_changed = d->params.payload_mass != c->pm.p.payload_mass;
    if (payload_changed) { /* tunable: a pick-up or a release */
        if (!(d->params.payload_mass >= 0.0) || !isfinite(d->params.payload_mass)) {
            snprintf(msg, msg_len, "parameter 'payload_mass' = %g: expected a finite number >= 0",
                     d->params.payload_mass);
            d->params.payload_mass = c->pm.p.payload_mass;
            return FMU_ERROR;
        }
        if (uvms_plant_init(&d->params, d->sw, &c->pm, msg, msg_len)) return FMU_ERROR;
    }
    double c_cmd[UVMS_MAX_THRUSTERS] = {0}, mean[3], lo[3], hi[3], v_c[3];
    for (int i = 0; i < MODEL_N_THR; i++) c_cmd[i] = d->u.failed[i] ? 0.0 : d->u.esc[i];
    current_bounds(&d->current, mean, lo, hi);
    const uvms_plant_state x_saved = c->x; /* restored if a step fails */
    const plant_rng rng_saved = c->rng_current;
    double cur_saved[3];
    memcpy(cur_saved, c->cur, sizeof cur_saved);
    long n_steps = (long)n_sub + (h_last > 0.0);
    for (long k = 0; k < n_steps; k++) {
        double hk = (k < (long)n_sub) ? h : h_last;
        uvms_current_ned(c->cur[0], c->cur[1], c->cur[2], v_c);
        int rc = uvms_plant_step(&c->pm, &c->x, hk, c_cmd, d->u.tau_q, v_c, msg, msg_len);
        if (rc == UVMS_OK) {
            double noise[3], next[3];
            for (int i = 0; i < 3; i++) noise[i] = rng_normal(&c->rng_current);
            rc = uvms_gauss_markov_step(3, c->cur, mean, d->current.mu, d->current.q, lo, hi, hk,
                                        noise, next, msg, msg_len);
            memcpy(c->cur, next, sizeof next);
        }
        if (rc != UVMS_OK) { /* leave the state as it was before this doStep */
            c->x = x_saved;
            memcpy(c->cur, cur_saved, sizeof c->cur);
            c->rng_current = rng_saved;
            return FMU_ERROR;
        }
        for (int i = 0; i < MODEL_N_THR; i++)
            if (d->u.failed[i]) c->x.c_act[i] = 0.0;
    }
    FmuStatus st = outputs(d, c, msg, msg_len);
    if (st == FMU_OK && payload_changed)
        snprintf(msg, msg_len, "payload_mass = %g kg from t = %.17g s", d->params.payload_mass, t);
    return st;
}
