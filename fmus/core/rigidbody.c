/*
 * rigidbody.c - port of uvms_fmu/rigidbody.py: the constant chain of vehicle + arm, Featherstone's
 * CRBA and RNEA (floating base), poses and the arm's Jacobian (the plant's one-pass evaluation of
 * the dynamics with the hydrostatics is uvms_body_terms in plant.c).
 * Spatial vectors [linear; angular] in each body's own frame at its origin.
 */
#include <string.h>

#include "uvms_internal.h"

typedef double uvms_mat6[6][6];

#define spatial_inertia(mass, com, I3, I) spatial_inertia_((mass), (com), UVMS_C3(I3), (I))
#define plucker(R, p, X) plucker_(UVMS_C3(R), (p), (X))
#define add_congruence(X, Ic, I) add_congruence_(UVMS_C6(X), UVMS_C6(Ic), (I))
#define mat6_vec(A, x, y) mat6_vec_(UVMS_C6(A), (x), (y))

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

/* y = I x for a link's spatial inertia [[m 1, S(h)^T], [S(h), Ib]] (spatial_inertia, plus the
 * payload's): the dense sums with the structural zeros (the off-diagonal of m 1 and the diagonal
 * of S(h)) dropped, i.e. the same value as mat6_vec */
static void link_inertia_vec(const double (*I)[6], const double x[6], double y[6])
{
    y[0] = I[0][0] * x[0] + I[0][4] * x[4] + I[0][5] * x[5];
    y[1] = I[1][1] * x[1] + I[1][3] * x[3] + I[1][5] * x[5];
    y[2] = I[2][2] * x[2] + I[2][3] * x[3] + I[2][4] * x[4];
    y[3] = I[3][1] * x[1] + I[3][2] * x[2] + I[3][3] * x[3] + I[3][4] * x[4] + I[3][5] * x[5];
    y[4] = I[4][0] * x[0] + I[4][2] * x[2] + I[4][3] * x[3] + I[4][4] * x[4] + I[4][5] * x[5];
    y[5] = I[5][0] * x[0] + I[5][1] * x[1] + I[5][3] * x[3] + I[5][4] * x[4] + I[5][5] * x[5];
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

/* rnea: fb = I @ a[b] + cross_force(v[b], I @ v[b]) (- f_ext[b]) for every body */
static void body_wrenches(const uvms_chain *ch, const double (*v)[6], const double (*a)[6],
                          const double (*f_ext)[6], double (*f)[6])
{
    for (int b = 0; b <= ch->m; b++) {
        double Ia[6], Iv[6], cf[6];
        if (b == 0) { /* the vehicle with the arm's base: a general 6 x 6 */
            mat6_vec(ch->inertia[0], a[0], Ia);
            mat6_vec(ch->inertia[0], v[0], Iv);
        } else {
            link_inertia_vec(UVMS_C6(ch->inertia[b]), a[b], Ia);
            link_inertia_vec(UVMS_C6(ch->inertia[b]), v[b], Iv);
        }
        uvms_cross_force(v[b], Iv, cf);
        uvms_add3(Ia, cf, f[b]);
        uvms_add3(Ia + 3, cf + 3, f[b] + 3);
        if (f_ext) {
            uvms_sub3(f[b], f_ext[b], f[b]);
            uvms_sub3(f[b] + 3, f_ext[b] + 3, f[b] + 3);
        }
    }
}

/* rnea's backward pass: tau[6 + i - 1] = axis . f_i[3:], f_parent += X^T f_i (f is overwritten) */
static void rnea_backward(const uvms_chain *ch, const uvms_tf *tf, double (*f)[6], double *tau)
{
    for (int i = ch->m; i > 0; i--) {
        const double (*R)[3] = tf->R[i - 1];
        const double *p = tf->p[i - 1];
        double fl[3], ft[3], c[3];
        tau[6 + i - 1] = uvms_dot3(ch->axis[i - 1], f[i] + 3);
        /* fl = R @ f_i[:3]; f_parent += [fl, R @ f_i[3:] + p x fl] */
        uvms_mat3_vec(R, f[i], fl);
        uvms_mat3_vec(R, f[i] + 3, ft);
        uvms_cross(p, fl, c);
        uvms_add3(ft, c, ft);
        uvms_add3(f[i - 1], fl, f[i - 1]);
        uvms_add3(f[i - 1] + 3, ft, f[i - 1] + 3);
    }
    for (int k = 0; k < 6; k++) tau[k] = f[0][k];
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
    body_wrenches(ch, UVMS_C6(v), UVMS_C6(a), f_ext, f);
    rnea_backward(ch, tf, f, tau);
}

void uvms_rnea(const uvms_chain *ch, const double *q, const double *nu, const double *qd,
               const double *a0, const double *qdd, const double (*f_ext)[6], double *tau)
{
    uvms_tf tf;
    uvms_joint_transforms(ch, q, &tf);
    uvms_rnea_tf(ch, &tf, nu, qd, a0, qdd, f_ext, tau);
}

/* ------------------------------------------------------------------ CRBA
 * A rigid body's spatial inertia at a frame origin, [linear; angular] ordering, is
 * [[m 1, S(h)^T], [S(h), Ib]] with h = m c (first moment) and Ib the rotational inertia about the
 * origin (spatial_inertia builds exactly that for every link; the payload adds another). The CRBA
 * keeps the composite inertias of the links in this form: X^T I X for the motion transform
 * X = [[E, -E S(p)], [0, E]] (E = R^T, plucker) is, with a = R h (RBDA eq. 2.66),
 *   m' = m,  h' = a + m p,  Ib' = R Ib R^T - S(a) S(p) - S(p) S(a) - m S(p) S(p)
 *      = R Ib R^T - (p a^T + a p^T) + 2 (a . p) 1 - m (p p^T - (p . p) 1),
 * about 90 flops instead of the two 6 x 6 products of Ic[i - 1] += X[i].T @ Ic[i] @ X[i]
 * (rigidbody.crba), the same matrix up to rounding. The vehicle's inertia (with the arm's base
 * attached by a 6 x 6 congruence in uvms_chain_build) stays a general 6 x 6 matrix; the links'
 * composite is added to it in 6 x 6 form. */
typedef struct {
    double m, h[3], I[3][3];
} rb_inertia;

static void rbi_of_link(const double (*S6)[6], rb_inertia *r)
{
    r->m = S6[0][0];
    r->h[0] = S6[5][1]; /* S(h) = S6[3:6, 0:3] */
    r->h[1] = S6[3][2];
    r->h[2] = S6[4][0];
    memcpy(r->I[0], S6[3] + 3, sizeof r->I[0]);
    memcpy(r->I[1], S6[4] + 3, sizeof r->I[1]);
    memcpy(r->I[2], S6[5] + 3, sizeof r->I[2]);
}

/* parent += X^T child X for the child frame at (R, p) in the parent */
static void rbi_add_transformed(const rb_inertia *c, const double (*R)[3], const double p[3], rb_inertia *parent)
{
    double a[3], hp[3], RI[3][3];
    uvms_mat3_vec(R, c->h, a);
    uvms_mat3_mul(R, c->I, RI);
    double m = c->m, d = 2.0 * uvms_dot3(a, p) + m * uvms_dot3(p, p);
    parent->m = parent->m + m;
    uvms_axpy3(m, p, a, hp); /* h' = a + m p */
    uvms_add3(parent->h, hp, parent->h);
    /* Ib' = (R Ib) R^T - (p a^T + a p^T) - m p p^T + d 1, upper triangle (symmetric) */
#define IB(i, j)                                                                  \
    (RI[i][0] * R[j][0] + RI[i][1] * R[j][1] + RI[i][2] * R[j][2] - (p[i] * a[j] + a[i] * p[j]) - \
     m * (p[i] * p[j]))
    double i00 = IB(0, 0) + d, i01 = IB(0, 1), i02 = IB(0, 2);
    double i11 = IB(1, 1) + d, i12 = IB(1, 2), i22 = IB(2, 2) + d;
#undef IB
    parent->I[0][0] = parent->I[0][0] + i00;
    parent->I[0][1] = parent->I[1][0] = parent->I[0][1] + i01;
    parent->I[0][2] = parent->I[2][0] = parent->I[0][2] + i02;
    parent->I[1][1] = parent->I[1][1] + i11;
    parent->I[1][2] = parent->I[2][1] = parent->I[1][2] + i12;
    parent->I[2][2] = parent->I[2][2] + i22;
}

/* F = X^T F (a force through the joint to the parent: [R fl; R fa + p x (R fl)]) */
static void force_to_parent(const double (*R)[3], const double p[3], double F[6])
{
    double fl[3], fa[3], c[3];
    uvms_mat3_vec(R, F, fl);
    uvms_mat3_vec(R, F + 3, fa);
    uvms_cross(p, fl, c);
    for (int k = 0; k < 3; k++) {
        F[k] = fl[k];
        F[3 + k] = fa[k] + c[k];
    }
}

/* rigidbody.crba; Mv = M[0:6, 0:6] (stride 6 or UVMS_MAX_N via ldv), Mq = M[6:, 6:] (stride ldq),
 * coupling = M[0:6, 6:] as coupling[k * ldc + i] (NULL: not computed) */
static void crba_(const uvms_chain *ch, const uvms_tf *tf, double *Mv, int ldv, double *Mq, int ldq,
                  double *coupling, int ldc)
{
    int m = ch->m;
    rb_inertia Ic[UVMS_MAX_JOINTS + 1];
    /* Ic[i - 1] += X[i].T @ Ic[i] @ X[i], i = m .. 1 (Ic[0] starts at zero: the links' part) */
    memset(&Ic[0], 0, sizeof Ic[0]);
    for (int i = 1; i <= m; i++) rbi_of_link(UVMS_C6(ch->inertia[i]), &Ic[i]);
    for (int i = m; i > 0; i--) rbi_add_transformed(&Ic[i], tf->R[i - 1], tf->p[i - 1], &Ic[i - 1]);
    /* M[0:6, 0:6] = Ic[0] = chain.inertia[0] + the links' composite, [[m 1, S(h)^T], [S(h), Ib]] */
    {
        const rb_inertia *c = &Ic[0];
        const double (*I0)[6] = UVMS_C6(ch->inertia[0]);
        uvms_mat3 S;
        uvms_skew(c->h, S);
        for (int i = 0; i < 3; i++) {
            double *top = Mv + i * ldv, *bot = Mv + (3 + i) * ldv;
            uvms_sub3(I0[i] + 3, S[i], top + 3);
            uvms_add3(I0[3 + i], S[i], bot);
            uvms_add3(I0[3 + i] + 3, c->I[i], bot + 3);
            top[0] = I0[i][0];
            top[1] = I0[i][1];
            top[2] = I0[i][2];
            top[i] = top[i] + c->m;
        }
    }
    for (int i = 1; i <= m; i++) {
        /* F = Ic[i][:, 3:6] @ axis = [axis x h; Ib axis]; M[5 + i, 5 + i] = axis . F[3:] */
        const double *ax = ch->axis[i - 1];
        const rb_inertia *c = &Ic[i];
        double F[6];
        uvms_cross(ax, c->h, F);
        uvms_mat3_vec(c->I, ax, F + 3);
        Mq[(i - 1) * ldq + (i - 1)] = uvms_dot3(ax, F + 3);
        /* while j > 0: F = X[j].T @ F; j -= 1; M[5 + j, 5 + i] = M[5 + i, 5 + j] = axis[j - 1] @ F[3:]
         * (j = 0: the vehicle-arm coupling M[0:6, 5 + i] = F) */
        for (int j = i; j > 1; j--) {
            force_to_parent(tf->R[j - 1], tf->p[j - 1], F);
            double v = uvms_dot3(ch->axis[j - 2], F + 3);
            Mq[(j - 2) * ldq + (i - 1)] = v;
            Mq[(i - 1) * ldq + (j - 2)] = v;
        }
        if (coupling) {
            force_to_parent(tf->R[0], tf->p[0], F);
            for (int k = 0; k < 6; k++) coupling[k * ldc + (i - 1)] = F[k];
        }
    }
}

void uvms_crba_tf(const uvms_chain *ch, const uvms_tf *tf, double (*M)[UVMS_MAX_N])
{
    int m = ch->m;
    crba_(ch, tf, &M[0][0], UVMS_MAX_N, &M[6][6], UVMS_MAX_N, &M[0][6], UVMS_MAX_N);
    for (int k = 0; k < 6; k++)
        for (int i = 0; i < m; i++) M[6 + i][k] = M[k][6 + i];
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

