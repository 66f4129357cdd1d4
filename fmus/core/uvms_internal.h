/*
 * uvms_internal.h - helpers shared by the core's translation units (not part of the API).
 * Small dense linear algebra (linalg.c), kinematics (kinematics.c), rigid-body internals
 * (rigidbody.c) and message formatting. Every function here is hidden (no UVMS_API).
 */
#ifndef UVMS_INTERNAL_H
#define UVMS_INTERNAL_H

#include "uvms_core.h"

#define UVMS_PI 3.14159265358979323846
/* |pitch| beyond which J_k is treated as singular: radians(89) as Python computes it */
#define UVMS_PITCH_LIMIT (89.0 * (UVMS_PI / 180.0))
/* thrusters.py PINV_RTOL and LIMIT_TOL */
#define UVMS_PINV_RTOL 1e-10
#define UVMS_LIMIT_TOL 1e-9

typedef double uvms_mat3[3][3];

/* ISO C before C2x does not convert double (*)[N] to const double (*)[N] implicitly (-Wpedantic),
 * so functions with const matrix parameters are called through these casting macros. */
#define UVMS_C3(x) ((const double (*)[3])(x))
#define UVMS_C6(x) ((const double (*)[6])(x))
#define UVMS_CN(x) ((const double (*)[UVMS_MAX_N])(x))
#define UVMS_CT(x) ((const double (*)[UVMS_MAX_THRUSTERS])(x))

/* ------------------------------------------------------------------ messages (params.c) */
/* snprintf into msg (if not NULL); returns code so that `return uvms_fail(...)` reads well */
int uvms_fail(int code, char *msg, size_t msg_len, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;
void uvms_msg_ok(char *msg, size_t msg_len);
/* UVMS_E_NONFINITE naming `name[i]` if one of x[0..n) is NaN or inf, else 0 */
int uvms_check_finite(const char *name, const double *x, int n, char *msg, size_t msg_len);
int uvms_check_pitch(double theta, char *msg, size_t msg_len);
static inline double uvms_clip(double x, double lo, double hi) /* np.clip: min(max(x, lo), hi) */
{
    double v = (x < lo) ? lo : x;
    return (v > hi) ? hi : v;
}
/* 0 if x[0..n) are all finite, else NaN (or, if the sum overflows, also NaN: the detailed check
 * (uvms_check_finite) that follows a nonzero probe then finds nothing); one add per value */
static inline double uvms_finite_probe(const double *x, int n)
{
    double s0 = 0.0, s1 = 0.0;
    int i = 0;
    for (; i + 1 < n; i += 2) {
        s0 += x[i];
        s1 += x[i + 1];
    }
    if (i < n) s0 += x[i];
    return (s0 + s1) * 0.0;
}

/* ------------------------------------------------------------------ linalg.c */
/* LU with partial pivoting in place (stride UVMS_MAX_N), as LAPACK dgetrf */
int uvms_lu_factor(int n, double (*A)[UVMS_MAX_N], int *piv);
void uvms_lu_solve_(int n, const double (*LU)[UVMS_MAX_N], const int *piv, double *b);
#define uvms_lu_solve(n, LU, piv, b) uvms_lu_solve_((n), UVMS_CN(LU), (piv), (b))
/* the same on a row-major n x n matrix with row stride lda (A[i][j] = A[i * lda + j]) */
int uvms_lu_factor_s(int n, double *A, int lda, int *piv);
void uvms_lu_solve_s(int n, const double *LU, int lda, const int *piv, double *b);
/* Cholesky A = L L^T in place (lower triangle, row stride lda) and the solve with it */
int uvms_chol_factor_s(int n, double *A, int lda);
void uvms_chol_solve2_s(int n, const double *L, int lda, double *b1, double *b2);
/* x = A^-1 b by Cholesky for a symmetric positive definite A (lower triangle read, stride
 * UVMS_MAX_N; A, b unchanged, x may be b); UVMS_E_SINGULAR if A does not factor */
int uvms_chol_solve_lower(int n, const double (*A)[UVMS_MAX_N], const double *b, double *x);

/* The Cholesky factor of a 6 x 6 block, A = L L^T, written out (no loops: -O2 does not unroll
 * the small triangular loops, and their overhead is most of the cost at this size). */
typedef struct {
    double L[6][6];  /* lower triangle below the diagonal (the diagonal is not stored) */
    double inv[6];   /* 1 / L[i][i] */
} uvms_chol6;
/* A: lower triangle of the 6 x 6 block at A[i * lda + j]; UVMS_E_SINGULAR if a pivot is not > 0 */
int uvms_chol6_factor(const double *A, int lda, uvms_chol6 *c);

/* a[0..k) . b[0..k) summed in order, k = 0..5 (a constant k folds the switch away) */
static inline double uvms_dot_k(const double *a, const double *b, int k)
{
    switch (k) {
    case 1: return a[0] * b[0];
    case 2: return a[0] * b[0] + a[1] * b[1];
    case 3: return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    case 4: return a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3];
    case 5: return a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] + a[4] * b[4];
    default: return 0.0;
    }
}

/* b = L^-1 b (forward substitution) */
static inline void uvms_chol6_fwd(const uvms_chol6 *c, double b[6])
{
    const double (*L)[6] = UVMS_C6(c->L);
    const double *inv = c->inv;
    double x0 = b[0] * inv[0];
    double x1 = (b[1] - L[1][0] * x0) * inv[1];
    double x2 = (b[2] - (L[2][0] * x0 + L[2][1] * x1)) * inv[2];
    double x3 = (b[3] - (L[3][0] * x0 + L[3][1] * x1 + L[3][2] * x2)) * inv[3];
    double x4 = (b[4] - (L[4][0] * x0 + L[4][1] * x1 + L[4][2] * x2 + L[4][3] * x3)) * inv[4];
    double x5 = (b[5] - (L[5][0] * x0 + L[5][1] * x1 + L[5][2] * x2 + L[5][3] * x3 + L[5][4] * x4)) * inv[5];
    b[0] = x0; b[1] = x1; b[2] = x2; b[3] = x3; b[4] = x4; b[5] = x5;
}

/* b = L^-T b (back substitution) */
static inline void uvms_chol6_bwd(const uvms_chol6 *c, double b[6])
{
    const double (*L)[6] = UVMS_C6(c->L);
    const double *inv = c->inv;
    double x5 = b[5] * inv[5];
    double x4 = (b[4] - L[5][4] * x5) * inv[4];
    double x3 = (b[3] - (L[4][3] * x4 + L[5][3] * x5)) * inv[3];
    double x2 = (b[2] - (L[3][2] * x3 + L[4][2] * x4 + L[5][2] * x5)) * inv[2];
    double x1 = (b[1] - (L[2][1] * x2 + L[3][1] * x3 + L[4][1] * x4 + L[5][1] * x5)) * inv[1];
    double x0 = (b[0] - (L[1][0] * x1 + L[2][0] * x2 + L[3][0] * x3 + L[4][0] * x4 + L[5][0] * x5)) * inv[0];
    b[0] = x0; b[1] = x1; b[2] = x2; b[3] = x3; b[4] = x4; b[5] = x5;
}
/* Eigen-decomposition of a symmetric n x n (n <= 6) matrix by cyclic Jacobi: A = V diag(w) V^T.
 * Only the upper triangle of A is read. */
void uvms_jacobi_eig_(int n, const double (*A)[6], double *w, double (*V)[6]);
#define uvms_jacobi_eig(n, A, w, V) uvms_jacobi_eig_((n), UVMS_C6(A), (w), (V))
/* pinv of a symmetric PSD n x n matrix (n <= 6, stored 6 x 6): eigenvalues <= PINV_RTOL *
 * max(w_max, 0) dropped */
void uvms_sym_pinv_(int n, const double (*A)[6], double (*P)[6]);
#define uvms_sym_pinv(n, A, P) uvms_sym_pinv_((n), UVMS_C6(A), (P))

/* 3-vector and 3 x 3 helpers, inline (they sit in every inner loop of the rigid-body code) */
static inline void uvms_cross(const double a[3], const double b[3], double out[3])
{
    double x = a[1] * b[2] - a[2] * b[1];
    double y = a[2] * b[0] - a[0] * b[2];
    double z = a[0] * b[1] - a[1] * b[0];
    out[0] = x;
    out[1] = y;
    out[2] = z;
}

static inline double uvms_dot3(const double a[3], const double b[3]) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

/* out = a + b, a - b, s a, y + s x (elementwise; out may alias an input) */
static inline void uvms_add3(const double a[3], const double b[3], double out[3])
{
    double x = a[0] + b[0], y = a[1] + b[1], z = a[2] + b[2];
    out[0] = x;
    out[1] = y;
    out[2] = z;
}

static inline void uvms_sub3(const double a[3], const double b[3], double out[3])
{
    double x = a[0] - b[0], y = a[1] - b[1], z = a[2] - b[2];
    out[0] = x;
    out[1] = y;
    out[2] = z;
}

static inline void uvms_scale3(double s, const double a[3], double out[3])
{
    double x = a[0] * s, y = a[1] * s, z = a[2] * s;
    out[0] = x;
    out[1] = y;
    out[2] = z;
}

static inline void uvms_axpy3(double s, const double x[3], const double y[3], double out[3])
{
    double u = y[0] + x[0] * s, v = y[1] + x[1] * s, w = y[2] + x[2] * s;
    out[0] = u;
    out[1] = v;
    out[2] = w;
}

double uvms_norm3(const double a[3]);

/* sum_j a[j] b[j], j = 0..n-1 summed in order (the plain loop's value), unrolled by four */
static inline double uvms_dotn(const double *a, const double *b, int n)
{
    double s = 0.0;
    int j = 0;
    for (; j + 4 <= n; j += 4) {
        s += a[j] * b[j];
        s += a[j + 1] * b[j + 1];
        s += a[j + 2] * b[j + 2];
        s += a[j + 3] * b[j + 3];
    }
    for (; j < n; j++) s += a[j] * b[j];
    return s;
}

static inline void uvms_mat3_mul_(const double (*A)[3], const double (*B)[3], double (*C)[3]) /* C = A B */
{
    /* written out (the loop form is not unrolled at -O2); C may alias A or B */
    double c00 = A[0][0] * B[0][0] + A[0][1] * B[1][0] + A[0][2] * B[2][0];
    double c01 = A[0][0] * B[0][1] + A[0][1] * B[1][1] + A[0][2] * B[2][1];
    double c02 = A[0][0] * B[0][2] + A[0][1] * B[1][2] + A[0][2] * B[2][2];
    double c10 = A[1][0] * B[0][0] + A[1][1] * B[1][0] + A[1][2] * B[2][0];
    double c11 = A[1][0] * B[0][1] + A[1][1] * B[1][1] + A[1][2] * B[2][1];
    double c12 = A[1][0] * B[0][2] + A[1][1] * B[1][2] + A[1][2] * B[2][2];
    double c20 = A[2][0] * B[0][0] + A[2][1] * B[1][0] + A[2][2] * B[2][0];
    double c21 = A[2][0] * B[0][1] + A[2][1] * B[1][1] + A[2][2] * B[2][1];
    double c22 = A[2][0] * B[0][2] + A[2][1] * B[1][2] + A[2][2] * B[2][2];
    C[0][0] = c00; C[0][1] = c01; C[0][2] = c02;
    C[1][0] = c10; C[1][1] = c11; C[1][2] = c12;
    C[2][0] = c20; C[2][1] = c21; C[2][2] = c22;
}

static inline void uvms_mat3_vec_(const double (*A)[3], const double x[3], double y[3]) /* y = A x */
{
    double t0 = A[0][0] * x[0] + A[0][1] * x[1] + A[0][2] * x[2];
    double t1 = A[1][0] * x[0] + A[1][1] * x[1] + A[1][2] * x[2];
    double t2 = A[2][0] * x[0] + A[2][1] * x[1] + A[2][2] * x[2];
    y[0] = t0;
    y[1] = t1;
    y[2] = t2;
}

static inline void uvms_mat3_tvec_(const double (*A)[3], const double x[3], double y[3]) /* y = A^T x */
{
    double t0 = A[0][0] * x[0] + A[1][0] * x[1] + A[2][0] * x[2];
    double t1 = A[0][1] * x[0] + A[1][1] * x[1] + A[2][1] * x[2];
    double t2 = A[0][2] * x[0] + A[1][2] * x[1] + A[2][2] * x[2];
    y[0] = t0;
    y[1] = t1;
    y[2] = t2;
}

void uvms_mat3_mul_tn_(const double (*A)[3], const double (*B)[3], double (*C)[3]); /* A^T B */
#define uvms_mat3_mul(A, B, C) uvms_mat3_mul_(UVMS_C3(A), UVMS_C3(B), (C))
#define uvms_mat3_mul_tn(A, B, C) uvms_mat3_mul_tn_(UVMS_C3(A), UVMS_C3(B), (C))
#define uvms_mat3_vec(A, x, y) uvms_mat3_vec_(UVMS_C3(A), (x), (y))
#define uvms_mat3_tvec(A, x, y) uvms_mat3_tvec_(UVMS_C3(A), (x), (y))
void uvms_skew(const double v[3], uvms_mat3 S);

/* ------------------------------------------------------------------ kinematics.c */
void uvms_rot_x(double a, uvms_mat3 R);
void uvms_rot_y(double a, uvms_mat3 R);
void uvms_rot_z(double a, uvms_mat3 R);
void uvms_rot_rpy(const double rpy[3], uvms_mat3 R);
void uvms_rot_axis(const double axis[3], double angle, uvms_mat3 R);
void uvms_T_theta(double phi, double theta, uvms_mat3 T);
/* R = uvms_rot_rpy(rpy) (bitwise) and T = uvms_T_theta(rpy[0], rpy[1]) (up to rounding: tan as
 * sin / cos) from c = cos(rpy), s = sin(rpy) */
void uvms_rot_rpy_T_sc(const double c[3], const double s[3], uvms_mat3 R, uvms_mat3 T);
void uvms_T_theta_inv(double phi, double theta, uvms_mat3 T);
void uvms_T_theta_dot(double phi, double theta, double phidot, double thetadot, uvms_mat3 T);
/* blockdiag(R_nb, T_Theta, I_m) etc. into n x n (stride UVMS_MAX_N); no pitch check here */
void uvms_J_k(const double eta[6], int m, double (*J)[UVMS_MAX_N]);
void uvms_J_k_inv(const double eta[6], int m, double (*J)[UVMS_MAX_N]);
void uvms_J_k_dot(const double eta[6], const double *zeta, int m, double (*J)[UVMS_MAX_N]);
double uvms_wrap_angle(double a); /* (a + pi) % (2 pi) - pi with numpy's float remainder */
/* The attitude's trigonometry, computed once per state: R_nb = rot_rpy(Theta), T_Theta and its
 * inverse, i.e. J_k = blockdiag(R, T, I_m) and J_k^-1 = blockdiag(R^T, Ti, I_m) (R and Ti bitwise
 * the values uvms_rot_rpy and uvms_T_theta_inv give; T uvms_T_theta's up to rounding: tan(theta)
 * as sin(theta) / cos(theta)) */
typedef struct {
    double cphi, sphi, cth, sth, tth, cpsi, spsi;
    uvms_mat3 R, T, Ti;
} uvms_attitude;
void uvms_attitude_of(const double eta[6], uvms_attitude *a);
/* J_k_dot's blocks R S(omega) and T_Theta_dot (omega = nu[3:6]) */
void uvms_attitude_dot(const uvms_attitude *a, const double omega[3], uvms_mat3 RS, uvms_mat3 Td);
/* y = J_k x, J_k^-1 x, J_k^T x, J_k^-T x (6 + m values; y must not alias x) */
void uvms_J_k_vec(const uvms_attitude *a, int m, const double *x, double *y);
void uvms_J_k_inv_vec(const uvms_attitude *a, int m, const double *x, double *y);
void uvms_J_k_tvec(const uvms_attitude *a, int m, const double *x, double *y);
void uvms_J_k_inv_tvec(const uvms_attitude *a, int m, const double *x, double *y);

/* ------------------------------------------------------------------ rigidbody.c */
typedef struct {
    uvms_mat3 R[UVMS_MAX_JOINTS]; /* link i's frame in its parent's frame */
    double p[UVMS_MAX_JOINTS][3];
} uvms_tf;

typedef struct {
    uvms_mat3 R[UVMS_MAX_JOINTS + 1]; /* body poses in the vehicle frame (body 0 = identity) */
    double p[UVMS_MAX_JOINTS + 1][3];
} uvms_poses;

void uvms_joint_transforms(const uvms_chain *ch, const double *q, uvms_tf *tf);
void uvms_body_poses(const uvms_chain *ch, const uvms_tf *tf, uvms_poses *ps);
void uvms_ee_pose(const uvms_chain *ch, const uvms_poses *ps, uvms_mat3 R, double p[3]);
/* d p_ee / d q (3 x m), column i in J[.][i] */
void uvms_arm_jacobian(const uvms_chain *ch, const uvms_poses *ps, double J[3][UVMS_MAX_JOINTS]);
/* spatial velocity of every body in its own frame */
/* M (stride UVMS_MAX_N), tau: as uvms_crba / uvms_rnea with precomputed joint transforms */
void uvms_crba_tf(const uvms_chain *ch, const uvms_tf *tf, double (*M)[UVMS_MAX_N]);
void uvms_rnea_tf_(const uvms_chain *ch, const uvms_tf *tf, const double *nu, const double *qd,
                   const double *a0, const double *qdd, const double (*f_ext)[6], double *tau);
#define uvms_rnea_tf(ch, tf, nu, qd, a0, qdd, f_ext, tau) \
    uvms_rnea_tf_((ch), (tf), (nu), (qd), (a0), (qdd), UVMS_C6(f_ext), (tau))
/* out = v x* f = [w x f_l; w x f_a + v_l x f_l] for v = [v_l; w] (spatial force cross product) */
static inline void uvms_cross_force(const double v[6], const double f[6], double out[6])
{
    double a[3], b[3], c[3];
    uvms_cross(v + 3, f, a);
    uvms_cross(v + 3, f + 3, b);
    uvms_cross(v, f, c);
    out[0] = a[0];
    out[1] = a[1];
    out[2] = a[2];
    out[3] = b[0] + c[0];
    out[4] = b[1] + c[1];
    out[5] = b[2] + c[2];
}
/* the two diagonal blocks of uvms_crba_tf's M: Mv = M[0:6, 0:6], Mq = M[6:, 6:] (row stride
 * UVMS_MAX_JOINTS); the vehicle-arm coupling M[0:6, 6:] is not computed */
/* uvms_rnea_tf with nu = qd = a0 = qdd = 0 (the generalised forces of the wrenches f_ext alone) */
/* uvms_rnea_tf with a0 = qdd = 0 (the velocity bias, minus the wrenches f_ext, which may be NULL) */

/* ------------------------------------------------------------------ plant.c */
/* the constants of uvms_body_terms (uvms_plant_model.k) from p and its chain */
void uvms_plant_consts_build(const uvms_params *p, const uvms_chain *ch, uvms_plant_consts *k);
/* uvms_body_terms' terms: weight and buoyancy, the links' Morison drag, the vehicle's damping and
 * the joints' friction, the vehicle's added mass (Coriolis and current terms; M_A in M) */
enum { UVMS_TERM_HYDROSTATICS = 1, UVMS_TERM_DRAG = 2, UVMS_TERM_DAMPING = 4, UVMS_TERM_ADDED_MASS = 8 };
/* The plant's bias h (6 + m; PlantModel.bias with the terms chosen, the current v_c constant in NED)
 * and, with M not NULL, its mass matrix M(q) (+ M_A with UVMS_TERM_ADDED_MASS, + diag(armature)),
 * lower triangle only (stride UVMS_MAX_N), in one pass with every spatial quantity in the vehicle
 * frame; R_nb = rot_rpy(Theta), cq, sq: cos and sin of the joint angles */
void uvms_body_terms(const uvms_params *p, const uvms_chain *ch, const uvms_plant_consts *k, int terms,
                     const double (*R_nb)[3], const double *cq, const double *sq, const double *nu, const double *qd,
                     const double v_c[3], double (*M)[UVMS_MAX_N], double *h);

/* ------------------------------------------------------------------ nominal.c */
/* NominalModel.task in blocks: M = blockdiag(Mv, Mq) (exactly: M_b and J_k are block diagonal) */
typedef struct {
    double Mv[6][6];                                  /* M[0:6, 0:6] */
    double Mq[UVMS_MAX_JOINTS][UVMS_MAX_JOINTS];      /* M[6:, 6:] */
    double f[UVMS_MAX_N], G[UVMS_MAX_N]; /* G: only with want_G */
} uvms_task_blocks;
/* uvms_nominal_task without the input checks and without J, J_inv; att = uvms_attitude_of(xi).
 * want_G = 0: G is not computed (the observer laws do not use it) and h_b takes one RNEA pass
 * with the hydrostatic wrenches as external forces instead of two (equal up to rounding). */
void uvms_nominal_task_blocks(const uvms_nominal *nm, const double *xi, const double *xidot,
                              const uvms_attitude *att, int want_G, uvms_task_blocks *t);

/* ------------------------------------------------------------------ thrusters.c */
/* the ESC command's PWM: PWM_CENTER + PWM_SPAN clip(c, -1, 1) (thrusters.py) */
#define UVMS_PWM_CENTER 1500.0
#define UVMS_PWM_SPAN 400.0
double uvms_interp(double x, const double *xp, const double *fp, int n); /* np.interp */
/* uvms_interp with precomputed segment slopes and the search started at *seg (updated; bitwise
 * uvms_interp's value) */
double uvms_interp_seg(double x, const double *xp, const double *fp, const double *slope, int n, int *seg);
/* slope[j] of p's thrust curve, j < n_curve - 1 (uvms_plant_consts.slope) */
void uvms_curve_slopes(const uvms_params *p, double *slope);
/* uvms_force_from_command by uvms_interp_seg (bitwise the same force) */
double uvms_force_from_command_seg(const uvms_params *p, const double *slope, double c, int *seg);
/* The allocator's first pass with every one of the n thrusters free and unit weights has
 * A = B B^T: Li = L^-1 of its Cholesky factor, and 1 if A passes the certificate that lets the
 * pass use it (0: the pass takes the eigen-decomposition; Li unusable) */
int uvms_alloc_factor(const double B[6][UVMS_MAX_THRUSTERS], int n, double Li[6][6]);
/* uvms_allocate with Li = uvms_alloc_factor(B, n) for that pass (NULL: computed in the pass, as
 * uvms_allocate does); bitwise uvms_allocate's result */
void uvms_allocate_f(const double B[6][UVMS_MAX_THRUSTERS], int n, const double tau[6], double f_min,
                     double f_max, const int *enabled, const double *weights, const double (*Li)[6], double *u);
/* c[i] = uvms_command_from_force(p, f[i]), i < n */
void uvms_commands_from_forces(const uvms_params *p, int n, const double *f, double *c);

#endif
