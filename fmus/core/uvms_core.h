/*
 * uvms_core.h - the pure numerical core of the UVMS FMUs. It knows nothing of FMI.
 *
 * A C port of the numpy reference in uvms_fmu/ (the readable specification and this code's test
 * oracle): same names, same argument order, same algorithms.
 *   rigidbody.py  -> uvms_chain_build, uvms_crba, uvms_rnea, hydrostatics
 *   plant.py      -> uvms_plant_*            (coupled dynamics, thrusters, RK4)
 *   nominal.py    -> uvms_nominal_task       (the controller's M_b, C_b, D_b, G_b, F_b, J_k)
 *   controllers.py-> uvms_ctrl_*             (dob, no_observer, smc, smc_bl, pid)
 *   thrusters.py  -> uvms_allocate, uvms_force_from_command, uvms_command_from_force
 *   planner.py    -> uvms_planner_*          (quintic / sine segments, CLIK end-effector planner)
 *
 * Rules: pure functions over (const parameters, workspace/state, inputs, outputs); no heap
 * allocation, no printing, no global mutable state. Sizes are fixed by the UVMS_MAX_* bounds; the
 * actual sizes (m joints, n_thr thrusters) are fields of the parameter structs. Functions that can
 * fail return 0 on success and a nonzero UVMS_E_* code, writing a message (that names the variable,
 * the value and the rule) into msg[msg_len] when msg is not NULL.
 * Units SI, angles in rad. Spatial vectors [linear; angular], Fossen's conventions.
 */
#ifndef UVMS_CORE_H
#define UVMS_CORE_H

#include <stddef.h>

#define UVMS_MAX_JOINTS 8
#define UVMS_MAX_N (6 + UVMS_MAX_JOINTS)
#define UVMS_MAX_THRUSTERS 12
#define UVMS_MAX_CURVE 16
#define UVMS_MAX_SEGMENTS 16

enum { UVMS_OK = 0, UVMS_E_PARAM = 1, UVMS_E_STATE = 2, UVMS_E_NONFINITE = 3, UVMS_E_SINGULAR = 4 };
enum { UVMS_CTRL_DOB = 0, UVMS_CTRL_NO_OBSERVER = 1, UVMS_CTRL_SMC = 2, UVMS_CTRL_SMC_BL = 3,
       UVMS_CTRL_PID = 4 };

/* ---------------------------------------------------------------- parameters (preset.py) */
typedef struct {
    double mass, com[3], inertia[3][3]; /* kg, m, kg m^2 about the COM */
    double volume, cob[3];              /* m^3, m */
    double seg_a[3], seg_b[3];          /* Morison drag segment, m */
    double diameter, drag_cd;
} uvms_body;

typedef struct {
    double axis[3], xyz[3], rpy[3];
    double lower, upper, effort, velocity, armature, friction;
    uvms_body link;
} uvms_joint;

typedef struct {
    /* vehicle (VehicleParams) */
    double mass, volume, r_g[3], r_b[3], inertia[3][3];
    double added_mass[6], linear_damping[6], quadratic_damping[6];
    int n_thr;
    double thr_position[UVMS_MAX_THRUSTERS][3], thr_direction[UVMS_MAX_THRUSTERS][3];
    double thruster_lag;
    int n_curve;
    double curve_pwm[UVMS_MAX_CURVE], curve_force[UVMS_MAX_CURVE];
    /* arm (ArmParams) */
    int m;
    double mount_xyz[3], mount_rpy[3], ee_xyz[3], ee_rpy[3], home[UVMS_MAX_JOINTS];
    uvms_body base;
    uvms_joint joint[UVMS_MAX_JOINTS];
    /* environment and payload */
    double rho, g, payload_mass;
} uvms_params;

/* Checks every rule of preset.py's loader that applies to numbers (positive masses, positive
 * definite inertias, unit directions, monotone curve, rank-6 allocation, home within limits). */
int uvms_params_check(const uvms_params *p, char *msg, size_t msg_len);

/* ---------------------------------------------------------------- rigid-body chain (rigidbody.py) */
typedef struct {
    double mass, com[3], volume, cob[3];
} uvms_hydro;

typedef struct {
    int m;
    double inertia[UVMS_MAX_JOINTS + 1][6][6];
    double fixed_R[UVMS_MAX_JOINTS][3][3], fixed_p[UVMS_MAX_JOINTS][3], axis[UVMS_MAX_JOINTS][3];
    double armature[UVMS_MAX_JOINTS], friction[UVMS_MAX_JOINTS];
    int n_hydro[UVMS_MAX_JOINTS + 1];
    uvms_hydro hydro[UVMS_MAX_JOINTS + 1][2];
    uvms_body drag[UVMS_MAX_JOINTS + 1]; /* drag[0] unused (vehicle) */
    double ee_R[3][3], ee_p[3];
} uvms_chain;

void uvms_chain_build(const uvms_params *p, uvms_chain *ch);
void uvms_crba(const uvms_chain *ch, const double *q, double *M /* (6+m)^2 row-major */);
/* f_ext: (m+1) x 6 wrenches (body frames) or NULL; tau: 6+m */
void uvms_rnea(const uvms_chain *ch, const double *q, const double *nu, const double *qd,
               const double *a0, const double *qdd, const double (*f_ext)[6], double *tau);
void uvms_end_effector(const uvms_chain *ch, const double *q, double R[3][3], double p[3]);

/* ---------------------------------------------------------------- thrusters (thrusters.py) */
void uvms_allocation_matrix(const uvms_params *p, double B[6][UVMS_MAX_THRUSTERS]);
double uvms_force_from_command(const uvms_params *p, double c);
double uvms_command_from_force(const uvms_params *p, double f);
/* enabled: n_thr flags (nonzero = enabled) or NULL; weights or NULL; u: n_thr forces out */
void uvms_allocate(const double B[6][UVMS_MAX_THRUSTERS], int n_thr, const double tau[6],
                   double f_min, double f_max, const int *enabled, const double *weights, double *u);

/* ---------------------------------------------------------------- plant (plant.py) */
typedef struct {
    int damping, hydrostatics, added_mass; /* PlantSwitches, 1 = on */
} uvms_plant_switches;

typedef struct {
    uvms_params p;
    uvms_plant_switches sw;
    uvms_chain chain;
    double B[6][UVMS_MAX_THRUSTERS];
} uvms_plant_model;

typedef struct {
    double eta[6], q[UVMS_MAX_JOINTS], nu[6], qd[UVMS_MAX_JOINTS], c_act[UVMS_MAX_THRUSTERS];
} uvms_plant_state;

int uvms_plant_init(const uvms_params *p, uvms_plant_switches sw, uvms_plant_model *pm, char *msg,
                    size_t msg_len);
/* zetadot (6+m) at a state, as PlantModel.dynamics; v_c_ned: current (m/s) */
int uvms_plant_dynamics(const uvms_plant_model *pm, const uvms_plant_state *x, const double *tau_q,
                        const double v_c_ned[3], double *zetadot, double *thrust, char *msg,
                        size_t msg_len);
/* One RK4 step of dt with c_cmd (n_thr) and tau_q (m) held, as Plant.step */
int uvms_plant_step(const uvms_plant_model *pm, uvms_plant_state *x, double dt, const double *c_cmd,
                    const double *tau_q, const double v_c_ned[3], char *msg, size_t msg_len);

/* ---------------------------------------------------------------- controller model (nominal.py) */
typedef struct {
    double M[UVMS_MAX_N][UVMS_MAX_N], f[UVMS_MAX_N], J[UVMS_MAX_N][UVMS_MAX_N],
        J_inv[UVMS_MAX_N][UVMS_MAX_N], G[UVMS_MAX_N];
} uvms_task;

typedef struct {
    uvms_params p;
    uvms_chain chain;
} uvms_nominal;

int uvms_nominal_init(const uvms_params *p, uvms_nominal *nm, char *msg, size_t msg_len);
/* NominalModel.task; returns UVMS_E_STATE at |pitch| >= 89 deg */
int uvms_nominal_task(const uvms_nominal *nm, const double *xi, const double *xidot, uvms_task *t,
                      char *msg, size_t msg_len);

/* ---------------------------------------------------------------- controllers (controllers.py) */
typedef struct { /* Gains, per task axis (n = 6 + m values each) */
    double C1[UVMS_MAX_N], C2[UVMS_MAX_N], Kp[UVMS_MAX_N], sigma[UVMS_MAX_N], phi[UVMS_MAX_N];
    double K_bw[UVMS_MAX_N], int_limit[UVMS_MAX_N];
    double obs_cross;
    int adaptive;
    double gamma[UVMS_MAX_N], lam[UVMS_MAX_N], sigma_min[UVMS_MAX_N], sigma_max[UVMS_MAX_N];
    double smc_lambda[UVMS_MAX_N], smc_Ks[UVMS_MAX_N], smc_phi[UVMS_MAX_N];
    double pid_wn[UVMS_MAX_N];
} uvms_gains;

typedef struct {
    int type; /* UVMS_CTRL_* */
    double h; /* internal step, s */
    uvms_nominal nominal;
    uvms_gains gains;
    double B[6][UVMS_MAX_THRUSTERS];
    double f_min, f_max;
} uvms_ctrl;

typedef struct { /* everything that evolves: copying it saves the controller's state */
    int started;
    int enabled[UVMS_MAX_THRUSTERS];
    double int_e[UVMS_MAX_N], rho[UVMS_MAX_N], sigma[UVMS_MAX_N], K[UVMS_MAX_N];
    double pid_Kp[UVMS_MAX_N], pid_Ki[UVMS_MAX_N], pid_Kd[UVMS_MAX_N];
} uvms_ctrl_state;

typedef struct {
    double xi_d[UVMS_MAX_N], xidot_d[UVMS_MAX_N], xiddot_d[UVMS_MAX_N];
    double eta[6], nu[6], q[UVMS_MAX_JOINTS], qdot[UVMS_MAX_JOINTS];
} uvms_ctrl_input;

typedef struct {
    double tau[UVMS_MAX_N], tau_b[UVMS_MAX_N], thrust[UVMS_MAX_THRUSTERS], esc[UVMS_MAX_THRUSTERS];
    double tau_q[UVMS_MAX_JOINTS], d_hat[UVMS_MAX_N], e[UVMS_MAX_N], U[UVMS_MAX_N];
} uvms_ctrl_output;

/* The defaults of uvms_fmu.controllers.Gains (scalars broadcast to n axes) */
void uvms_gains_default(int n, uvms_gains *g);
int uvms_ctrl_init(const uvms_params *nominal, const uvms_gains *g, int type, double h,
                   uvms_ctrl *c, uvms_ctrl_state *s, char *msg, size_t msg_len);
void uvms_ctrl_reset(const uvms_ctrl *c, uvms_ctrl_state *s);
/* Controller.step: dt must be a multiple of h */
int uvms_ctrl_step(const uvms_ctrl *c, uvms_ctrl_state *s, const uvms_ctrl_input *in, double dt,
                   uvms_ctrl_output *out, char *msg, size_t msg_len);

/* ---------------------------------------------------------------- planner (planner.py)
 * uvms_planner_*: TrajectoryPlanner (quintic / sine segments) and EndEffectorPlanner (CLIK),
 * declared here by whoever ports planner.py, with the same structure as above. */

#endif
