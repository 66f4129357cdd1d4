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
 *   currents.py   -> uvms_gauss_markov_*, uvms_current_ned (the normal draws are an input)
 *   preset.py     -> uvms_params_check       (the loaders' numeric rules)
 * uvms_fmu/cparams.py mirrors these structs in ctypes and converts the Python presets and gains;
 * tests/test_core_c.py checks the port against numpy (1e-12 absolute for CRBA/RNEA, 1e-9
 * relative elsewhere; the errors measured are ~1e-13 or less).
 *
 * Rules: pure functions over (const parameters, workspace/state, inputs, outputs); no heap
 * allocation, no printing, no global mutable state. Sizes are fixed by the UVMS_MAX_* bounds; the
 * actual sizes (m joints, n_thr thrusters) are fields of the parameter structs. Functions that can
 * fail return 0 on success and a nonzero UVMS_E_* code, writing a message (that names the variable,
 * the value and the rule) into msg[msg_len] when msg is not NULL (formatted with vsnprintf; libc
 * use is that, memcpy/memset/strcmp and libm). Sources: every .c file in fmus/core except
 * bench_core.c (a timing harness with a main()); C99/C11, link -lm. -ffp-contract=off keeps the
 * results closest to numpy's (the tests also pass with FMA contraction, e.g. -O3 -march=native).
 * Units SI, angles in rad. Spatial vectors [linear; angular], Fossen's conventions.
 */
#ifndef UVMS_CORE_H
#define UVMS_CORE_H

#include <stddef.h>

/* Exported symbols: the core is compiled with -fvisibility=hidden; a shared library that exposes
 * the core itself (the test library, UVMS_BUILD_TEST, or UVMS_BUILD_SHARED) marks its API
 * visible. Inside an FMU the core stays hidden and only the FMI functions are exported. */
#ifndef UVMS_API
#if (defined(UVMS_BUILD_TEST) || defined(UVMS_BUILD_SHARED)) && defined(__GNUC__)
#define UVMS_API __attribute__((visibility("default")))
#else
#define UVMS_API
#endif
#endif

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
 * definite inertias, unit directions, monotone curve, rank-6 allocation, home within limits), plus
 * the sizes (1 <= n_thr <= UVMS_MAX_THRUSTERS, 1 <= m <= UVMS_MAX_JOINTS, 2 <= n_curve <=
 * UVMS_MAX_CURVE), finiteness of every used field and rho, g, payload_mass >= 0. The message names
 * the field path, the value and the rule, e.g. "mass = -1: must be > 0". */
UVMS_API int uvms_params_check(const uvms_params *p, char *msg, size_t msg_len);

/* sizeof of a core struct by its type name ("uvms_params", "uvms_ctrl", ...), 0 if unknown: lets a
 * binding (uvms_fmu/cparams.py) check that its mirror has the C layout. */
UVMS_API size_t uvms_sizeof(const char *type_name);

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

/* p must pass uvms_params_check (not re-checked here). uvms_crba and uvms_rnea rely on the links'
 * inertia[1..m] having a rigid body's structure [[m 1, S(m c)^T], [S(m c), I_o]] (exact zeros
 * where spatial_inertia puts them), as built here. */
UVMS_API void uvms_chain_build(const uvms_params *p, uvms_chain *ch);
UVMS_API void uvms_crba(const uvms_chain *ch, const double *q, double *M /* (6+m)^2 row-major */);
/* f_ext: (m+1) x 6 wrenches (body frames) or NULL; tau: 6+m.
 * (ISO C before C2x: a non-const double (*)[6] argument needs a cast to const double (*)[6].) */
UVMS_API void uvms_rnea(const uvms_chain *ch, const double *q, const double *nu, const double *qd,
                        const double *a0, const double *qdd, const double (*f_ext)[6], double *tau);
/* end-effector orientation and position in the vehicle frame (end_effector_pose) */
UVMS_API void uvms_end_effector(const uvms_chain *ch, const double *q, double R[3][3], double p[3]);
/* planner.ee_position_ned: eta[0:3] + R_nb(Theta) p_ee(q), xi = [eta; q] (6 + m) */
UVMS_API void uvms_ee_position_ned(const uvms_chain *ch, const double *xi, double p[3]);

/* ---------------------------------------------------------------- thrusters (thrusters.py) */
/* columns >= n_thr are zero */
UVMS_API void uvms_allocation_matrix(const uvms_params *p, double B[6][UVMS_MAX_THRUSTERS]);
UVMS_API double uvms_force_from_command(const uvms_params *p, double c);
UVMS_API double uvms_command_from_force(const uvms_params *p, double f);
/* enabled: n_thr flags (nonzero = enabled) or NULL; weights or NULL; u: n_thr forces out.
 * The pseudo-inverse is the eigen-decomposition one of thrusters._sym_pinv (cyclic Jacobi, same
 * PINV_RTOL = 1e-10 relative threshold). */
UVMS_API void uvms_allocate(const double B[6][UVMS_MAX_THRUSTERS], int n_thr, const double tau[6],
                            double f_min, double f_max, const int *enabled, const double *weights,
                            double *u);

/* ---------------------------------------------------------------- plant (plant.py) */
typedef struct {
    int damping, hydrostatics, added_mass; /* PlantSwitches, 1 = on */
} uvms_plant_switches;

/* The link constants of uvms_plant_consts (below) for links b = 2j + 1 and 2j + 2 side by side,
 * [..][0] and [..][1] (the evaluation takes the two links' wrenches together, plant.c): lm, lh,
 * ru[0], rb[0], ru[1], rb[1], ra, kf, rh, mid, u, kd of the two */
typedef struct {
    double m[2], h[3][2], u1[3][2], b1[2], u2[3][2], b2[2], ra[2], kf[2], rh[3][2], mid[3][2], u[3][2],
        kd[2];
} uvms_link_pair;

/* Constants of every evaluation of the plant's dynamics, derived from p and the chain by
 * uvms_plant_init (plant.c uses them; nothing else needs to fill them). Link b = 1..m is the child of
 * joint i = b - 1; body 0 is the vehicle with the arm's base. The link quantities are expressed in
 * the link's joint frame: the link frame turned by P_i (orthonormal, P_i e_z = axis[i]) so that
 * the joint turns about its z axis (for the coordinate axes P_i is a signed permutation: exact). */
typedef struct {
    /* joint i in the parent's joint frame: the child's joint frame is at Fd[i] Rz(q), pd[i]
     * (Fd = P_(i-1)^T fixed_R P_i, pd = P_(i-1)^T fixed_p, P_(-1) = 1) */
    double Fd[UVMS_MAX_JOINTS][3][3], pd[UVMS_MAX_JOINTS][3];
    /* link b's spatial inertia at its origin (payload included), chain.inertia[b] =
     * [[lm 1, S(h)^T], [S(h), I]] with h = P lh, I = P lI P^T: mass, first moment m c, rotational
     * inertia about the origin */
    double lm[UVMS_MAX_JOINTS + 1], lh[UVMS_MAX_JOINTS + 1][3], lI[UVMS_MAX_JOINTS + 1][3][3];
    /* link b's Morison drag: segment midpoint, unit direction, -0.5 rho cd diameter length */
    double mid[UVMS_MAX_JOINTS + 1][3], u[UVMS_MAX_JOINTS + 1][3], kd[UVMS_MAX_JOINTS + 1];
    /* body b's weight and buoyancy for the unit vector d (NED down in its frame): [kf d; rh x d],
     * kf = sum g (mass - rho volume), rh = sum g (mass com - rho volume cob) */
    double kf[UVMS_MAX_JOINTS + 1], rh[UVMS_MAX_JOINTS + 1][3];
    /* thrust curve: slope of segment j, (force[j + 1] - force[j]) / (pwm[j + 1] - pwm[j]) */
    double slope[UVMS_MAX_CURVE];
    /* link b's lI (b >= 1) as ra 1 + sum_(t < rn) rb[t] ru[t] ru[t]^T: ra its middle eigenvalue, ru[t]
     * the unit eigenvectors of the other two, rb[t] their eigenvalues' differences from ra (a term
     * of at most rounding size, as for a body symmetric about an axis, is dropped: rn = 1) */
    double ra[UVMS_MAX_JOINTS + 1], rb[UVMS_MAX_JOINTS + 1][2], ru[UVMS_MAX_JOINTS + 1][2][3];
    uvms_link_pair lp[UVMS_MAX_JOINTS / 2]; /* links 2j + 1, 2j + 2 (j < m / 2) side by side */
    int rn[UVMS_MAX_JOINTS + 1];
    int rn2[UVMS_MAX_JOINTS / 2]; /* max(rn) of the pair lp[j] */
    double ee_e[3]; /* the tool point in the last joint's frame, P_m^T ee_p (uvms_plant_ee_position_ned) */
} uvms_plant_consts;

typedef struct {
    uvms_params p;
    uvms_plant_switches sw;
    uvms_chain chain;
    double B[6][UVMS_MAX_THRUSTERS];
    uvms_plant_consts k; /* derived from p and chain */
} uvms_plant_model;

typedef struct {
    double eta[6], q[UVMS_MAX_JOINTS], nu[6], qd[UVMS_MAX_JOINTS], c_act[UVMS_MAX_THRUSTERS];
    /* each thruster's thrust-curve segment at the end of the last uvms_plant_step, where the next
     * step's search starts: a hint only (any value gives the same results; 0 is fine) */
    int seg[UVMS_MAX_THRUSTERS];
} uvms_plant_state;

/* checks p (uvms_params_check); a payload change = a new init with p.payload_mass changed */
UVMS_API int uvms_plant_init(const uvms_params *p, uvms_plant_switches sw, uvms_plant_model *pm,
                             char *msg, size_t msg_len);
/* zetadot (6+m) at a state, as PlantModel.dynamics; v_c_ned: current (m/s); thrust (n_thr, N) or
 * NULL. UVMS_E_NONFINITE for a NaN/inf input or result, UVMS_E_SINGULAR if M(q) is singular. */
UVMS_API int uvms_plant_dynamics(const uvms_plant_model *pm, const uvms_plant_state *x,
                                 const double *tau_q, const double v_c_ned[3], double *zetadot,
                                 double *thrust, char *msg, size_t msg_len);
/* One RK4 step of dt with c_cmd (n_thr) and tau_q (m) held, as Plant.step. UVMS_E_STATE when
 * |pitch| >= 89 deg at any stage (Plant.derivative's J_k); x is left unchanged on error. */
UVMS_API int uvms_plant_step(const uvms_plant_model *pm, uvms_plant_state *x, double dt,
                             const double *c_cmd, const double *tau_q, const double v_c_ned[3],
                             char *msg, size_t msg_len);

/* simulate.trim_commands: the ESC commands (n_thr) that hold weight, buoyancy and the current's
 * drag at rest at (eta, q) (the plant's own bias, allocated on its own thrusters); the closed-loop
 * runs start the plant's c_act there */
UVMS_API int uvms_plant_trim(const uvms_plant_model *pm, const double eta[6], const double *q,
                             const double v_c_ned[3], double *c_out, char *msg, size_t msg_len);
/* uvms_ee_position_ned(&pm->chain, xi, p) (planner.ee_position_ned) up to rounding, cheaper: through
 * the plant's joint frames (pm->k), the joints' rotations about z. xi = [eta; q] (6 + m). UVMS_OK, or
 * UVMS_E_NONFINITE if p is not finite (xi had a NaN or inf) */
UVMS_API int uvms_plant_ee_position_ned(const uvms_plant_model *pm, const double *xi, double p[3]);

/* ---------------------------------------------------------------- controller model (nominal.py) */
typedef struct {
    double M[UVMS_MAX_N][UVMS_MAX_N], f[UVMS_MAX_N], J[UVMS_MAX_N][UVMS_MAX_N],
        J_inv[UVMS_MAX_N][UVMS_MAX_N], G[UVMS_MAX_N];
} uvms_task;

typedef struct {
    uvms_params p;
    uvms_chain chain;
    uvms_plant_consts k; /* derived from p and chain (the model's terms are the plant's) */
} uvms_nominal;

UVMS_API int uvms_nominal_init(const uvms_params *p, uvms_nominal *nm, char *msg, size_t msg_len);
/* NominalModel.task (the fast body_sum path); returns UVMS_E_STATE at |pitch| >= 89 deg */
UVMS_API int uvms_nominal_task(const uvms_nominal *nm, const double *xi, const double *xidot,
                               uvms_task *t, char *msg, size_t msg_len);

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
    double weights[UVMS_MAX_THRUSTERS]; /* allocator cost weights (Allocator.weights), init: 1 */
    /* derived from B at init: the allocator's factor for every thruster enabled with unit weights
     * (thrusters.c uvms_alloc_factor; alloc_ok = 0: not usable) */
    int alloc_ok;
    double alloc_Li[6][6];
} uvms_ctrl;

typedef struct { /* everything that evolves: copying it saves the controller's state */
    int started;
    int enabled[UVMS_MAX_THRUSTERS]; /* 0 = failed thruster (Allocator.set_failed) */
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
UVMS_API void uvms_gains_default(int n, uvms_gains *g);
/* Checks the nominal params, type, h > 0 and that the gains are finite; the allocator uses the
 * nominal vehicle (B, thrust limits = the curve's end forces, weights 1). */
UVMS_API int uvms_ctrl_init(const uvms_params *nominal, const uvms_gains *g, int type, double h,
                            uvms_ctrl *c, uvms_ctrl_state *s, char *msg, size_t msg_len);
/* Controller.reset, and every thruster enabled again: the state right after uvms_ctrl_init */
UVMS_API void uvms_ctrl_reset(const uvms_ctrl *c, uvms_ctrl_state *s);
/* Controller.step: dt must be a multiple of h (at most 10^6 internal steps per call). On error (UVMS_E_PARAM for dt, UVMS_E_NONFINITE,
 * UVMS_E_STATE for |pitch| >= 89 deg, UVMS_E_SINGULAR) s is left unchanged. */
UVMS_API int uvms_ctrl_step(const uvms_ctrl *c, uvms_ctrl_state *s, const uvms_ctrl_input *in,
                            double dt, uvms_ctrl_output *out, char *msg, size_t msg_len);

/* ---------------------------------------------------------------- planner (planner.py) */
enum { UVMS_SEG_HOLD = 0, UVMS_SEG_QUINTIC = 1, UVMS_SEG_SINE = 2 };

typedef struct { /* planner.Segment; T = INFINITY allowed for sine and hold */
    int axis, kind; /* kind: UVMS_SEG_* */
    double t0, T, target, amplitude, omega, phase;
} uvms_segment;

typedef struct { /* TrajectoryPlanner: constant after init (the plan is analytic) */
    int n, n_seg;
    double xi0[UVMS_MAX_N];
    uvms_segment seg[UVMS_MAX_SEGMENTS]; /* as given */
    int order[UVMS_MAX_SEGMENTS];        /* indices of seg, stably sorted by t0 */
    double start[UVMS_MAX_SEGMENTS];     /* start value of each quintic seg[k] */
} uvms_traj_planner;

/* TrajectoryPlanner(xi0 (n values), segments): UVMS_E_PARAM naming the segment on a bad axis or
 * kind, T <= 0, an infinite quintic or overlapping quintics on one axis */
UVMS_API int uvms_planner_traj_init(int n, const double *xi0, int n_seg, const uvms_segment *seg,
                                    uvms_traj_planner *tp, char *msg, size_t msg_len);
/* TrajectoryPlanner.reference(t): xi_d, xidot_d, xiddot_d (n each) */
UVMS_API int uvms_planner_traj_reference(const uvms_traj_planner *tp, double t, double *xi_d,
                                         double *xidot_d, double *xiddot_d, char *msg,
                                         size_t msg_len);

typedef struct { /* EndEffectorPlanner's keyword arguments */
    double near_radius, band, K_clik, damping;
    double arm_weight_far, arm_weight_near, vehicle_weight_far, vehicle_weight_near;
    double limit_margin, limit_gain;
} uvms_ee_options;

typedef struct { /* EndEffectorPlanner: constant after init */
    int m;
    uvms_chain chain;
    uvms_ee_options opt;
    double xi0[UVMS_MAX_N], goal[3], t0, T;
    double lower[UVMS_MAX_JOINTS], upper[UVMS_MAX_JOINTS], vmax[UVMS_MAX_JOINTS];
    double p0[3], attitude0[3];
} uvms_ee_planner;

typedef struct { /* EndEffectorPlanner.reset(): everything the planner keeps */
    int started;
    double t_last; /* -HUGE_VAL before the first step */
    double xi_d[UVMS_MAX_N], xidot_prev[UVMS_MAX_N];
    double alpha, distance, task_error[6]; /* diagnostics of the last step */
} uvms_ee_state;

/* The defaults of EndEffectorPlanner's keyword arguments */
UVMS_API void uvms_ee_options_default(uvms_ee_options *o);
/* EndEffectorPlanner(params, xi0 (6 + m), goal_ned, t0, T, **opt); opt NULL = defaults. Checks p,
 * the options' signs and that xi0's joints are within their limits; then uvms_planner_ee_reset. */
UVMS_API int uvms_planner_ee_init(const uvms_params *p, const double *xi0, const double goal_ned[3],
                                  double t0, double T, const uvms_ee_options *opt,
                                  uvms_ee_planner *pl, uvms_ee_state *s, char *msg, size_t msg_len);
UVMS_API void uvms_planner_ee_reset(const uvms_ee_planner *pl, uvms_ee_state *s);
/* EndEffectorPlanner.step(t, h): the reference at t (6 + m values each), then xi_d += h xidot.
 * Call in time order; UVMS_E_PARAM for h <= 0 or t before the previous call, UVMS_E_STATE at
 * |pitch(xi_d)| >= 89 deg; s is left unchanged on error. */
UVMS_API int uvms_planner_ee_step(const uvms_ee_planner *pl, uvms_ee_state *s, double t, double h,
                                  double *xi_d, double *xidot_d, double *xiddot_d, char *msg,
                                  size_t msg_len);

/* ---------------------------------------------------------------- current (currents.py)
 * The pure step of the bounded Gauss-Markov current. The standard-normal draws are an input: the
 * FMU uses its own seeded generator, which is NOT bit-compatible with numpy's PCG64 stream, so a C
 * run reproduces a numpy run's current only when given the same draws. */
/* sqrt(q (1 - exp(-2 mu h)) / (2 mu)), sqrt(q h) for mu = 0 */
UVMS_API double uvms_gauss_markov_std(double mu, double q, double h);
/* out[i] = clip(mean + exp(-mu h) (x - mean) + std(mu, q, h) noise, lower, upper), i < n;
 * UVMS_E_NONFINITE for a non-finite input, UVMS_E_PARAM for h <= 0 */
UVMS_API int uvms_gauss_markov_step(int n, const double *x, const double *mean, const double *mu,
                                    const double *q, const double *lower, const double *upper,
                                    double h, const double *noise, double *out, char *msg,
                                    size_t msg_len);
/* Vc [cos a cos b, sin b, sin a cos b] (m/s, NED) */
UVMS_API void uvms_current_ned(double Vc, double alpha, double beta, double v[3]);

#endif
