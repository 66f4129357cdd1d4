/*
 * model_types.h - UVMSPlant: the glue structs of the plant FMU. The generated ModelData embeds
 * the plant's uvms_params, uvms_plant_switches and an initial uvms_plant_state (x0) directly, plus
 * the structs below for the inputs, outputs, current and sensor-noise parameters.
 */
#ifndef UVMS_PLANT_MODEL_TYPES_H
#define UVMS_PLANT_MODEL_TYPES_H

#include <stdint.h>

#include "uvms_core.h"

typedef struct {
    double esc[UVMS_MAX_THRUSTERS];  /* normalised ESC commands */
    double tau_q[UVMS_MAX_JOINTS];   /* N m */
    int failed[UVMS_MAX_THRUSTERS];  /* 1: command and actuator state forced to 0 */
} plant_inputs;

typedef struct {
    double eta[6], nu[6], q[UVMS_MAX_JOINTS], qdot[UVMS_MAX_JOINTS];  /* measured */
    double eta_true[6], nu_true[6], q_true[UVMS_MAX_JOINTS], qdot_true[UVMS_MAX_JOINTS];
    double thrust[UVMS_MAX_THRUSTERS], tau_thr[6];
    double nudot[6], qddot[UVMS_MAX_JOINTS];
    double v_c[3], ee[3];
} plant_outputs;

typedef struct { /* uvms_fmu.currents.CurrentParams, component order (speed, alpha, beta) */
    double mean_speed, mean_alpha, mean_beta, mu[3], q[3];
    double speed_min, speed_max, angle_bound;
    int seed;
} plant_current;

typedef struct { /* white sensor noise, standard deviations */
    double eta[6], nu[6], q, qdot;
    int seed;
} plant_noise;

typedef struct { /* xoshiro256** with a cached Box-Muller normal: plain data, saved with the state */
    uint64_t s[4];
    int has_spare;
    double spare;
} plant_rng;

typedef struct {
    uvms_plant_model pm; /* built at ExitInitializationMode */
    uvms_plant_state x;  /* the true state */
    double cur[3];       /* current state (Vc m/s, alpha_c rad, beta_c rad) */
    plant_rng rng_current, rng_noise;
    unsigned stale;      /* PLANT_STALE_* groups not yet computed at the current time (model_refresh) */
    double tau_q_held[UVMS_MAX_JOINTS]; /* the joint torques of the last step, for model_refresh */
} ModelCore;

/* the outputs computed when read, by group (model.c: model_refresh) */
#define PLANT_STALE_ACCEL 1u   /* nudot, qddot */
#define PLANT_STALE_THRUST 2u  /* thrust, tau_thr */
#define PLANT_STALE_CURRENT 4u /* v_c */
#define PLANT_STALE_EE 8u      /* ee */
#define PLANT_STALE_ALL 15u

#define MODEL_LAZY_OUTPUTS 1
/* the value references model_output_stale() may answer 1 for (a cheap test before the call; a
 * superset would only cost calls): the groups above are the outputs thrust .. ee, in table order */
#define MODEL_LAZY_VR(vr) ((vr) >= VR_thrust_FIRST && (vr) < VR_ee_FIRST + N_ee)

#endif
