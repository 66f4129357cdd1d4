/*
 * params.c - uvms_params_check (the numeric rules of uvms_fmu/preset.py's loaders), the message
 * helpers of the core and uvms_sizeof.
 *
 * Messages name the variable (the uvms_params field path, e.g. "joint[2].link.mass"), the value and
 * the rule: "mass = -1: must be > 0". They are formatted with vsnprintf into the caller's buffer
 * (no output, no allocation).
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "uvms_internal.h"

int uvms_fail(int code, char *msg, size_t msg_len, const char *fmt, ...)
{
    if (msg && msg_len > 0) {
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(msg, msg_len, fmt, ap);
        va_end(ap);
    }
    return code;
}

void uvms_msg_ok(char *msg, size_t msg_len)
{
    if (msg && msg_len > 0) msg[0] = '\0';
}

int uvms_check_finite(const char *name, const double *x, int n, char *msg, size_t msg_len)
{
    for (int i = 0; i < n; i++)
        if (!isfinite(x[i])) {
            if (n == 1) return uvms_fail(UVMS_E_NONFINITE, msg, msg_len, "%s = %g: must be finite", name, x[i]);
            return uvms_fail(UVMS_E_NONFINITE, msg, msg_len, "%s[%d] = %g: must be finite", name, i, x[i]);
        }
    return UVMS_OK;
}

int uvms_check_pitch(double theta, char *msg, size_t msg_len)
{
    if (!(fabs(theta) < UVMS_PITCH_LIMIT))
        return uvms_fail(UVMS_E_STATE, msg, msg_len,
                         "pitch theta = %.3f deg: expected |theta| < 89 deg (J_k is singular at +-90 deg)",
                         theta * (180.0 / UVMS_PI));
    return UVMS_OK;
}


/* ------------------------------------------------------------------ checks */
#define FAIL(...) return uvms_fail(UVMS_E_PARAM, msg, msg_len, __VA_ARGS__)
#define FINITE(name, ptr, n)                                                    \
    do {                                                                        \
        int rc_ = uvms_check_finite((name), (ptr), (n), msg, msg_len);          \
        if (rc_) return rc_;                                                    \
    } while (0)

static int check_inertia(const char *name, const double (*I)[3], char *msg, size_t msg_len)
{
    /* np.allclose(I, I.T) and eigvalsh(0.5 (I + I^T)).min() > 0 */
    double S[6][6] = {{0}}, w[6], V[6][6];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            if (!(fabs(I[i][j] - I[j][i]) <= 1e-8 + 1e-5 * fabs(I[j][i])))
                FAIL("%s: [%d][%d] = %g but [%d][%d] = %g: must be symmetric positive definite", name, i,
                     j, I[i][j], j, i, I[j][i]);
            S[i][j] = 0.5 * (I[i][j] + I[j][i]);
        }
    uvms_jacobi_eig(3, S, w, V);
    double wmin = fmin(w[0], fmin(w[1], w[2]));
    if (!(wmin > 0.0))
        FAIL("%s = [[%g, %g, %g], [%g, %g, %g], [%g, %g, %g]] (smallest eigenvalue %g): must be "
             "symmetric positive definite",
             name, I[0][0], I[0][1], I[0][2], I[1][0], I[1][1], I[1][2], I[2][0], I[2][1], I[2][2], wmin);
    return UVMS_OK;
}

static int check_unit(const char *name, const double v[3], char *msg, size_t msg_len)
{
    double nrm = uvms_norm3(v);
    if (!(fabs(nrm - 1.0) <= 1e-6))
        FAIL("%s = [%g, %g, %g] (norm %.9g): must be a unit vector (norm 1 within 1e-6)", name, v[0], v[1],
             v[2], nrm);
    return UVMS_OK;
}

static int check_body(const char *pre, const uvms_body *b, char *msg, size_t msg_len)
{
    char name[64];
#define NAME(field) (snprintf(name, sizeof name, "%s.%s", pre, field), name)
    FINITE(NAME("mass"), &b->mass, 1);
    FINITE(NAME("com"), b->com, 3);
    FINITE(NAME("inertia"), &b->inertia[0][0], 9);
    FINITE(NAME("volume"), &b->volume, 1);
    FINITE(NAME("cob"), b->cob, 3);
    FINITE(NAME("seg_a"), b->seg_a, 3);
    FINITE(NAME("seg_b"), b->seg_b, 3);
    FINITE(NAME("diameter"), &b->diameter, 1);
    FINITE(NAME("drag_cd"), &b->drag_cd, 1);
    if (!(b->mass > 0)) FAIL("%s = %g: must be > 0", NAME("mass"), b->mass);
    if (!(b->diameter > 0)) FAIL("%s = %g: must be > 0", NAME("diameter"), b->diameter);
    if (!(b->drag_cd >= 0)) FAIL("%s = %g: must be >= 0", NAME("drag_cd"), b->drag_cd);
    if (!(b->volume >= 0)) FAIL("%s = %g: must be >= 0", NAME("volume"), b->volume);
    double d[3] = {b->seg_b[0] - b->seg_a[0], b->seg_b[1] - b->seg_a[1], b->seg_b[2] - b->seg_a[2]};
    if (!(uvms_norm3(d) > 0))
        FAIL("%s = [%g, %g, %g] and %s.seg_b: must be two distinct points", NAME("seg_a"), b->seg_a[0],
             b->seg_a[1], b->seg_a[2], pre);
    int rc = check_inertia(NAME("inertia"), UVMS_C3(b->inertia), msg, msg_len);
#undef NAME
    return rc;
}

int uvms_params_check(const uvms_params *p, char *msg, size_t msg_len)
{
    char name[64];
    int rc;
    uvms_msg_ok(msg, msg_len);
    /* sizes */
    if (!(p->n_thr >= 1 && p->n_thr <= UVMS_MAX_THRUSTERS))
        FAIL("n_thr = %d: must be in 1..%d (UVMS_MAX_THRUSTERS)", p->n_thr, UVMS_MAX_THRUSTERS);
    if (!(p->m >= 1 && p->m <= UVMS_MAX_JOINTS))
        FAIL("m = %d: must be in 1..%d (UVMS_MAX_JOINTS)", p->m, UVMS_MAX_JOINTS);
    if (!(p->n_curve >= 2 && p->n_curve <= UVMS_MAX_CURVE))
        FAIL("n_curve = %d: must be in 2..%d (UVMS_MAX_CURVE)", p->n_curve, UVMS_MAX_CURVE);
    /* vehicle */
    FINITE("mass", &p->mass, 1);
    FINITE("volume", &p->volume, 1);
    FINITE("r_g", p->r_g, 3);
    FINITE("r_b", p->r_b, 3);
    FINITE("inertia", &p->inertia[0][0], 9);
    FINITE("added_mass", p->added_mass, 6);
    FINITE("linear_damping", p->linear_damping, 6);
    FINITE("quadratic_damping", p->quadratic_damping, 6);
    FINITE("thruster_lag", &p->thruster_lag, 1);
    FINITE("curve_pwm", p->curve_pwm, p->n_curve);
    FINITE("curve_force", p->curve_force, p->n_curve);
    for (int i = 0; i < p->n_thr; i++) {
        snprintf(name, sizeof name, "thr_position[%d]", i);
        FINITE(name, p->thr_position[i], 3);
        snprintf(name, sizeof name, "thr_direction[%d]", i);
        FINITE(name, p->thr_direction[i], 3);
    }
    if (!(p->mass > 0)) FAIL("mass = %g: must be > 0", p->mass);
    if (!(p->volume > 0)) FAIL("volume = %g: must be > 0", p->volume);
    if ((rc = check_inertia("inertia", UVMS_C3(p->inertia), msg, msg_len))) return rc;
    for (int i = 0; i < 6; i++) {
        if (!(p->added_mass[i] >= 0)) FAIL("added_mass[%d] = %g: must be >= 0", i, p->added_mass[i]);
        if (!(p->linear_damping[i] >= 0))
            FAIL("linear_damping[%d] = %g: must be >= 0", i, p->linear_damping[i]);
        if (!(p->quadratic_damping[i] >= 0))
            FAIL("quadratic_damping[%d] = %g: must be >= 0", i, p->quadratic_damping[i]);
    }
    if (!(p->thruster_lag > 0)) FAIL("thruster_lag = %g: must be > 0", p->thruster_lag);
    for (int i = 0; i < p->n_thr; i++) {
        snprintf(name, sizeof name, "thr_direction[%d]", i);
        if ((rc = check_unit(name, p->thr_direction[i], msg, msg_len))) return rc;
    }
    int nc = p->n_curve;
    for (int i = 1; i < nc; i++)
        if (!(p->curve_pwm[i] > p->curve_pwm[i - 1]))
            FAIL("curve_pwm[%d] = %g after %g: must be strictly increasing", i, p->curve_pwm[i],
                 p->curve_pwm[i - 1]);
    for (int i = 1; i < nc; i++)
        if (p->curve_force[i] < p->curve_force[i - 1])
            FAIL("curve_force[%d] = %g after %g: must be non-decreasing from negative to positive", i,
                 p->curve_force[i], p->curve_force[i - 1]);
    if (!(p->curve_force[0] < 0 && p->curve_force[nc - 1] > 0))
        FAIL("curve_force = [%g .. %g]: must be non-decreasing from negative to positive", p->curve_force[0],
             p->curve_force[nc - 1]);
    if (p->curve_pwm[0] < 1100.0 - 1e-9 || p->curve_pwm[nc - 1] > 1900.0 + 1e-9)
        FAIL("curve_pwm = [%g .. %g]: must be within 1100..1900 us", p->curve_pwm[0], p->curve_pwm[nc - 1]);
    {
        /* rank 6: eigenvalues of B B^T above PINV_RTOL * the largest (the allocator's threshold) */
        double B[6][UVMS_MAX_THRUSTERS], A[6][6], w[6], V[6][6], wmax = 0.0;
        int rank = 0;
        uvms_allocation_matrix(p, B);
        for (int r = 0; r < 6; r++)
            for (int c = 0; c < 6; c++) {
                double s = 0.0;
                for (int j = 0; j < p->n_thr; j++) s += B[r][j] * B[c][j];
                A[r][c] = s;
            }
        uvms_jacobi_eig(6, A, w, V);
        for (int i = 0; i < 6; i++) wmax = fmax(wmax, w[i]);
        for (int i = 0; i < 6; i++) rank += (w[i] > UVMS_PINV_RTOL * wmax && wmax > 0);
        if (rank != 6)
            FAIL("thr_position/thr_direction: the allocation matrix has rank %d: must actuate all 6 "
                 "degrees of freedom (rank 6)", rank);
    }
    /* arm */
    FINITE("mount_xyz", p->mount_xyz, 3);
    FINITE("mount_rpy", p->mount_rpy, 3);
    FINITE("ee_xyz", p->ee_xyz, 3);
    FINITE("ee_rpy", p->ee_rpy, 3);
    FINITE("home", p->home, p->m);
    if ((rc = check_body("base", &p->base, msg, msg_len))) return rc;
    for (int i = 0; i < p->m; i++) {
        const uvms_joint *j = &p->joint[i];
        char pre[32];
        snprintf(pre, sizeof pre, "joint[%d]", i);
#define JN(field) (snprintf(name, sizeof name, "%s.%s", pre, field), name)
        FINITE(JN("axis"), j->axis, 3);
        FINITE(JN("xyz"), j->xyz, 3);
        FINITE(JN("rpy"), j->rpy, 3);
        FINITE(JN("lower"), &j->lower, 1);
        FINITE(JN("upper"), &j->upper, 1);
        FINITE(JN("effort"), &j->effort, 1);
        FINITE(JN("velocity"), &j->velocity, 1);
        FINITE(JN("armature"), &j->armature, 1);
        FINITE(JN("friction"), &j->friction, 1);
        if ((rc = check_unit(JN("axis"), j->axis, msg, msg_len))) return rc;
        if (!(j->upper > j->lower))
            FAIL("%s = %g: must be > %s.lower (%g)", JN("upper"), j->upper, pre, j->lower);
        if (!(j->effort > 0)) FAIL("%s = %g: must be > 0", JN("effort"), j->effort);
        if (!(j->velocity > 0)) FAIL("%s = %g: must be > 0", JN("velocity"), j->velocity);
        if (!(j->armature >= 0)) FAIL("%s = %g: must be >= 0", JN("armature"), j->armature);
        if (!(j->friction >= 0)) FAIL("%s = %g: must be >= 0", JN("friction"), j->friction);
#undef JN
        char lpre[40];
        snprintf(lpre, sizeof lpre, "%s.link", pre);
        if ((rc = check_body(lpre, &j->link, msg, msg_len))) return rc;
    }
    for (int i = 0; i < p->m; i++)
        if (!(p->home[i] >= p->joint[i].lower && p->home[i] <= p->joint[i].upper))
            FAIL("home[%d] = %g: must be within joint[%d]'s limits [%g, %g]", i, p->home[i], i,
                 p->joint[i].lower, p->joint[i].upper);
    /* environment and payload */
    FINITE("rho", &p->rho, 1);
    FINITE("g", &p->g, 1);
    FINITE("payload_mass", &p->payload_mass, 1);
    if (!(p->rho >= 0)) FAIL("rho = %g: must be >= 0", p->rho);
    if (!(p->g >= 0)) FAIL("g = %g: must be >= 0", p->g);
    if (!(p->payload_mass >= 0)) FAIL("payload_mass = %g: must be >= 0", p->payload_mass);
    return UVMS_OK;
}

size_t uvms_sizeof(const char *type_name)
{
    static const struct {
        const char *name;
        size_t size;
    } table[] = {
        {"uvms_body", sizeof(uvms_body)},
        {"uvms_joint", sizeof(uvms_joint)},
        {"uvms_params", sizeof(uvms_params)},
        {"uvms_hydro", sizeof(uvms_hydro)},
        {"uvms_chain", sizeof(uvms_chain)},
        {"uvms_plant_switches", sizeof(uvms_plant_switches)},
        {"uvms_plant_consts", sizeof(uvms_plant_consts)},
        {"uvms_plant_model", sizeof(uvms_plant_model)},
        {"uvms_plant_state", sizeof(uvms_plant_state)},
        {"uvms_task", sizeof(uvms_task)},
        {"uvms_nominal", sizeof(uvms_nominal)},
        {"uvms_gains", sizeof(uvms_gains)},
        {"uvms_ctrl", sizeof(uvms_ctrl)},
        {"uvms_ctrl_state", sizeof(uvms_ctrl_state)},
        {"uvms_ctrl_input", sizeof(uvms_ctrl_input)},
        {"uvms_ctrl_output", sizeof(uvms_ctrl_output)},
        {"uvms_segment", sizeof(uvms_segment)},
        {"uvms_traj_planner", sizeof(uvms_traj_planner)},
        {"uvms_ee_options", sizeof(uvms_ee_options)},
        {"uvms_ee_planner", sizeof(uvms_ee_planner)},
        {"uvms_ee_state", sizeof(uvms_ee_state)},
    };
    if (!type_name) return 0;
    for (size_t i = 0; i < sizeof table / sizeof table[0]; i++)
        if (strcmp(table[i].name, type_name) == 0) return table[i].size;
    return 0;
}
