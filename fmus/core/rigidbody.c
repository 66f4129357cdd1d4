/*
 * rigidbody.c - port of uvms_fmu/rigidbody.py: the constant chain of vehicle + arm, Featherstone's
 * CRBA and RNEA (floating base), poses, the arm's Jacobian and the hydrostatic wrenches.
 * Spatial vectors [linear; angular] in each body's own frame at its origin.
 */
#include <string.h>

#include "uvms_internal.h"

typedef double uvms_mat6[6][6];

#define spatial_inertia(mass, com, I3, I) spatial_inertia_((mass), (com), UVMS_C3(I3), (I))
#define plucker(R, p, X) plucker_(UVMS_C3(R), (p), (X))
#define add_congruence(X, Ic, I) add_congruence_(UVMS_C6(X), UVMS_C6(Ic), (I))
#define mat6_vec(A, x, y) mat6_vec_(UVMS_C6(A), (x), (y))
#define mat6_tvec(A, x, y) mat6_tvec_(UVMS_C6(A), (x), (y))

static void spatial_inertia_(double mass, const double com[3], const double (*inertia_com)[3], uvms_mat6 I)
{
    uvms_mat3 S, SS;
    uvms_skew(com, S);
    uvms_mat3_mul(S, S, SS);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            I[i][j] = (i == j) ? mass : 0.0;
            I[i][3 + j] = -mass * S[i][j];
            I[3 + i][j] = mass * S[i][j];
            I[3 + i][3 + j] = inertia_com[i][j] - mass * SS[i][j];
        }
}

/* Motion transform child <- parent: [[E, -E S(p)], [0, E]], E = R^T */
static void plucker_(const double (*R)[3], const double p[3], uvms_mat6 X)
{
    uvms_mat3 E, S, ES;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) E[i][j] = R[j][i];
    uvms_skew(p, S);
    uvms_mat3_mul(E, S, ES);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            X[i][j] = E[i][j];
            X[i][3 + j] = -ES[i][j];
            X[3 + i][j] = 0.0;
            X[3 + i][3 + j] = E[i][j];
        }
}

/* I += X^T Ic X */
static void add_congruence_(const double (*X)[6], const double (*Ic)[6], uvms_mat6 I)
{
    uvms_mat6 T, R;
    for (int i = 0; i < 6; i++)
        for (int j = 0; j < 6; j++) {
            double s = 0.0;
            for (int k = 0; k < 6; k++) s += X[k][i] * Ic[k][j];
            T[i][j] = s;
        }
    for (int i = 0; i < 6; i++)
        for (int j = 0; j < 6; j++) {
            double s = 0.0;
            for (int k = 0; k < 6; k++) s += T[i][k] * X[k][j];
            R[i][j] = s;
        }
    for (int i = 0; i < 6; i++)
        for (int j = 0; j < 6; j++) I[i][j] = I[i][j] + R[i][j];
}

static void mat6_vec_(const double (*A)[6], const double x[6], double y[6])
{
    double t[6];
    for (int i = 0; i < 6; i++) {
        double s = 0.0;
        for (int k = 0; k < 6; k++) s += A[i][k] * x[k];
        t[i] = s;
    }
    memcpy(y, t, sizeof t);
}

static void mat6_tvec_(const double (*A)[6], const double x[6], double y[6])
{
    double t[6];
    for (int i = 0; i < 6; i++) {
        double s = 0.0;
        for (int k = 0; k < 6; k++) s += A[k][i] * x[k];
        t[i] = s;
    }
    memcpy(y, t, sizeof t);
}

static void set_hydro(uvms_hydro *h, double mass, const double com[3], double volume, const double cob[3])
{
    h->mass = mass;
    h->volume = volume;
    for (int k = 0; k < 3; k++) {
        h->com[k] = com[k];
        h->cob[k] = cob[k];
    }
}

void uvms_chain_build(const uvms_params *p, uvms_chain *ch)
{
    uvms_mat3 R_mount, R;
    uvms_mat6 Ib, Xm;
    double tmp[3], com[3], cob[3];
    int m = p->m;
    memset(ch, 0, sizeof *ch);
    ch->m = m;
    uvms_rot_rpy(p->mount_rpy, R_mount);
    spatial_inertia(p->mass, p->r_g, p->inertia, ch->inertia[0]);
    plucker(R_mount, p->mount_xyz, Xm);
    spatial_inertia(p->base.mass, p->base.com, p->base.inertia, Ib);
    add_congruence(Xm, Ib, ch->inertia[0]);
    ch->n_hydro[0] = 2;
    set_hydro(&ch->hydro[0][0], p->mass, p->r_g, p->volume, p->r_b);
    uvms_mat3_vec(R_mount, p->base.com, tmp);
    for (int k = 0; k < 3; k++) com[k] = p->mount_xyz[k] + tmp[k];
    uvms_mat3_vec(R_mount, p->base.cob, tmp);
    for (int k = 0; k < 3; k++) cob[k] = p->mount_xyz[k] + tmp[k];
    set_hydro(&ch->hydro[0][1], p->base.mass, com, p->base.volume, cob);
    for (int i = 0; i < m; i++) {
        const uvms_joint *j = &p->joint[i];
        uvms_rot_rpy(j->rpy, R);
        if (i == 0) {
            uvms_mat3_mul(R_mount, R, ch->fixed_R[i]);
            uvms_mat3_vec(R_mount, j->xyz, tmp);
            for (int k = 0; k < 3; k++) ch->fixed_p[i][k] = p->mount_xyz[k] + tmp[k];
        } else {
            memcpy(ch->fixed_R[i], R, sizeof R);
            for (int k = 0; k < 3; k++) ch->fixed_p[i][k] = j->xyz[k];
        }
        spatial_inertia(j->link.mass, j->link.com, j->link.inertia, ch->inertia[i + 1]);
        ch->n_hydro[i + 1] = 1;
        set_hydro(&ch->hydro[i + 1][0], j->link.mass, j->link.com, j->link.volume, j->link.cob);
        ch->drag[i + 1] = j->link;
        for (int k = 0; k < 3; k++) ch->axis[i][k] = j->axis[k];
        ch->armature[i] = j->armature;
        ch->friction[i] = j->friction;
    }
    uvms_rot_rpy(p->ee_rpy, ch->ee_R);
    for (int k = 0; k < 3; k++) ch->ee_p[k] = p->ee_xyz[k];
    if (p->payload_mass > 0) {
        uvms_mat3 zero = {{0.0, 0.0, 0.0}, {0.0, 0.0, 0.0}, {0.0, 0.0, 0.0}};
        uvms_mat6 Ip;
        spatial_inertia(p->payload_mass, ch->ee_p, zero, Ip);
        for (int a = 0; a < 6; a++)
            for (int b = 0; b < 6; b++) ch->inertia[m][a][b] = ch->inertia[m][a][b] + Ip[a][b];
        set_hydro(&ch->hydro[m][ch->n_hydro[m]], p->payload_mass, ch->ee_p, 0.0, ch->ee_p);
        ch->n_hydro[m] += 1;
    }
}

void uvms_joint_transforms(const uvms_chain *ch, const double *q, uvms_tf *tf)
{
    uvms_mat3 Ra;
    for (int i = 0; i < ch->m; i++) {
        uvms_rot_axis(ch->axis[i], q[i], Ra);
        uvms_mat3_mul(ch->fixed_R[i], Ra, tf->R[i]);
        for (int k = 0; k < 3; k++) tf->p[i][k] = ch->fixed_p[i][k];
    }
}

void uvms_body_poses(const uvms_chain *ch, const uvms_tf *tf, uvms_poses *ps)
{
    double tmp[3];
    for (int a = 0; a < 3; a++) {
        for (int b = 0; b < 3; b++) ps->R[0][a][b] = (a == b) ? 1.0 : 0.0;
        ps->p[0][a] = 0.0;
    }
    for (int i = 0; i < ch->m; i++) {
        uvms_mat3_mul(ps->R[i], tf->R[i], ps->R[i + 1]);
        uvms_mat3_vec(ps->R[i], tf->p[i], tmp);
        for (int k = 0; k < 3; k++) ps->p[i + 1][k] = ps->p[i][k] + tmp[k];
    }
}

void uvms_ee_pose(const uvms_chain *ch, const uvms_poses *ps, uvms_mat3 R, double p[3])
{
    double tmp[3];
    const double (*Rl)[3] = ps->R[ch->m];
    uvms_mat3_mul(Rl, ch->ee_R, R);
    uvms_mat3_vec(Rl, ch->ee_p, tmp);
    for (int k = 0; k < 3; k++) p[k] = ps->p[ch->m][k] + tmp[k];
}

void uvms_end_effector(const uvms_chain *ch, const double *q, double R[3][3], double p[3])
{
    uvms_tf tf;
    uvms_poses ps;
    uvms_joint_transforms(ch, q, &tf);
    uvms_body_poses(ch, &tf, &ps);
    uvms_ee_pose(ch, &ps, R, p);
}

void uvms_arm_jacobian(const uvms_chain *ch, const uvms_poses *ps, double J[3][UVMS_MAX_JOINTS])
{
    uvms_mat3 Ree;
    double p_ee[3], ax[3], d[3], col[3];
    uvms_ee_pose(ch, ps, Ree, p_ee);
    for (int i = 0; i < ch->m; i++) {
        uvms_mat3_vec(ps->R[i + 1], ch->axis[i], ax);
        for (int k = 0; k < 3; k++) d[k] = p_ee[k] - ps->p[i + 1][k];
        uvms_cross(ax, d, col);
        for (int k = 0; k < 3; k++) J[k][i] = col[k];
    }
}

void uvms_velocities(const uvms_chain *ch, const uvms_tf *tf, const double nu[6], const double *qd,
                     double (*vs)[6])
{
    double c[3], d[3];
    memcpy(vs[0], nu, 6 * sizeof(double));
    for (int i = 0; i < ch->m; i++) {
        const double *vp = vs[i];
        double *vi = vs[i + 1];
        double w[3];
        uvms_mat3_tvec(tf->R[i], vp + 3, w);
        uvms_cross(tf->p[i], vp + 3, c);
        for (int k = 0; k < 3; k++) d[k] = vp[k] - c[k];
        uvms_mat3_tvec(tf->R[i], d, vi);
        for (int k = 0; k < 3; k++) vi[3 + k] = w[k] + ch->axis[i][k] * qd[i];
    }
}

void uvms_cross_force(const double v[6], const double f[6], double out[6])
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

void uvms_rnea_tf_(const uvms_chain *ch, const uvms_tf *tf, const double *nu, const double *qd,
                  const double *a0, const double *qdd, const double (*f_ext)[6], double *tau)
{
    int m = ch->m;
    double v[UVMS_MAX_JOINTS + 1][6], a[UVMS_MAX_JOINTS + 1][6], f[UVMS_MAX_JOINTS + 1][6];
    memcpy(v[0], nu, sizeof v[0]);
    memcpy(a[0], a0, sizeof a[0]);
    for (int i = 0; i < m; i++) {
        const double *vp = v[i], *ap = a[i], *ax = ch->axis[i];
        const double (*R)[3] = tf->R[i];
        const double *p = tf->p[i];
        double w[3], c[3], d[3], sqd[3], t1[3], t2[3];
        uvms_mat3_tvec(R, vp + 3, w);
        for (int k = 0; k < 3; k++) w[k] = w[k] + ax[k] * qd[i];
        uvms_cross(p, vp + 3, c);
        for (int k = 0; k < 3; k++) d[k] = vp[k] - c[k];
        uvms_mat3_tvec(R, d, v[i + 1]);
        for (int k = 0; k < 3; k++) v[i + 1][3 + k] = w[k];
        for (int k = 0; k < 3; k++) sqd[k] = ax[k] * qd[i];
        uvms_cross(p, ap + 3, c);
        for (int k = 0; k < 3; k++) d[k] = ap[k] - c[k];
        uvms_mat3_tvec(R, d, t1);
        uvms_cross(v[i + 1], sqd, t2);
        for (int k = 0; k < 3; k++) a[i + 1][k] = t1[k] + t2[k];
        uvms_mat3_tvec(R, ap + 3, t1);
        uvms_cross(w, sqd, t2);
        for (int k = 0; k < 3; k++) a[i + 1][3 + k] = t1[k] + ax[k] * qdd[i] + t2[k];
    }
    for (int b = 0; b <= m; b++) {
        double Ia[6], Iv[6], cf[6];
        mat6_vec(ch->inertia[b], a[b], Ia);
        mat6_vec(ch->inertia[b], v[b], Iv);
        uvms_cross_force(v[b], Iv, cf);
        for (int k = 0; k < 6; k++) {
            f[b][k] = Ia[k] + cf[k];
            if (f_ext) f[b][k] = f[b][k] - f_ext[b][k];
        }
    }
    for (int i = m; i > 0; i--) {
        const double (*R)[3] = tf->R[i - 1];
        const double *p = tf->p[i - 1];
        double fl[3], ft[3], c[3];
        tau[6 + i - 1] = uvms_dot3(ch->axis[i - 1], f[i] + 3);
        uvms_mat3_vec(R, f[i], fl);
        uvms_mat3_vec(R, f[i] + 3, ft);
        uvms_cross(p, fl, c);
        for (int k = 0; k < 3; k++) {
            f[i - 1][k] = f[i - 1][k] + fl[k];
            f[i - 1][3 + k] = f[i - 1][3 + k] + (ft[k] + c[k]);
        }
    }
    for (int k = 0; k < 6; k++) tau[k] = f[0][k];
}

void uvms_rnea(const uvms_chain *ch, const double *q, const double *nu, const double *qd,
               const double *a0, const double *qdd, const double (*f_ext)[6], double *tau)
{
    uvms_tf tf;
    uvms_joint_transforms(ch, q, &tf);
    uvms_rnea_tf(ch, &tf, nu, qd, a0, qdd, f_ext, tau);
}

void uvms_crba_tf(const uvms_chain *ch, const uvms_tf *tf, double (*M)[UVMS_MAX_N])
{
    int m = ch->m;
    uvms_mat6 X[UVMS_MAX_JOINTS + 1], Ic[UVMS_MAX_JOINTS + 1];
    memcpy(Ic, ch->inertia, sizeof(uvms_mat6) * (size_t)(m + 1));
    for (int i = 1; i <= m; i++) plucker(tf->R[i - 1], tf->p[i - 1], X[i]);
    for (int i = m; i > 0; i--) add_congruence(X[i], Ic[i], Ic[i - 1]);
    for (int i = 0; i < 6 + m; i++)
        for (int j = 0; j < 6 + m; j++) M[i][j] = 0.0;
    for (int i = 0; i < 6; i++)
        for (int j = 0; j < 6; j++) M[i][j] = Ic[0][i][j];
    for (int i = 1; i <= m; i++) {
        const double *ax = ch->axis[i - 1];
        double F[6];
        for (int k = 0; k < 6; k++) F[k] = Ic[i][k][3] * ax[0] + Ic[i][k][4] * ax[1] + Ic[i][k][5] * ax[2];
        M[5 + i][5 + i] = uvms_dot3(ax, F + 3);
        int j = i;
        while (j > 0) {
            mat6_tvec(X[j], F, F);
            j--;
            if (j == 0) {
                for (int k = 0; k < 6; k++) {
                    M[k][5 + i] = F[k];
                    M[5 + i][k] = F[k];
                }
            } else {
                double v = uvms_dot3(ch->axis[j - 1], F + 3);
                M[5 + j][5 + i] = v;
                M[5 + i][5 + j] = v;
            }
        }
    }
}

void uvms_crba(const uvms_chain *ch, const double *q, double *M)
{
    uvms_tf tf;
    memset(&tf, 0, sizeof tf); /* (m rows are set; quiets -O3's maybe-uninitialized) */
    double Ms[UVMS_MAX_N][UVMS_MAX_N];
    int n = 6 + ch->m;
    uvms_joint_transforms(ch, q, &tf);
    uvms_crba_tf(ch, &tf, Ms);
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) M[i * n + j] = Ms[i][j];
}

void uvms_hydrostatic_wrenches_(const uvms_chain *ch, const double (*R_nb)[3], const uvms_poses *ps,
                               double g, double rho, double (*w)[6])
{
    for (int b = 0; b <= ch->m; b++) {
        uvms_mat3 A;
        double down[3];
        uvms_mat3_mul(R_nb, ps->R[b], A);
        for (int k = 0; k < 3; k++) down[k] = A[2][k]; /* (R_nb Rv)^T e_z */
        for (int k = 0; k < 6; k++) w[b][k] = 0.0;
        for (int h = 0; h < ch->n_hydro[b]; h++) {
            const uvms_hydro *hy = &ch->hydro[b][h];
            double Fw[3], Fb[3], c1[3], c2[3];
            double sw = hy->mass * g, sb = -rho * g * hy->volume;
            for (int k = 0; k < 3; k++) {
                Fw[k] = sw * down[k];
                Fb[k] = sb * down[k];
            }
            uvms_cross(hy->com, Fw, c1);
            uvms_cross(hy->cob, Fb, c2);
            for (int k = 0; k < 3; k++) {
                w[b][k] = w[b][k] + (Fw[k] + Fb[k]);
                w[b][3 + k] = w[b][3 + k] + (c1[k] + c2[k]);
            }
        }
    }
}
