/*
 * plant.c - port of uvms_fmu/plant.py: the coupled vehicle + arm "truth" dynamics in
 * zeta = [nu; qdot] (CRBA + RNEA with hydrostatics, Morison link drag, added mass relative to the
 * current, vehicle damping, joint friction, thrusters with a first-order lag) and its RK4 step.
 *
 * For speed (the plant's RK4 step is the costliest call of a closed-loop co-simulation) one
 * evaluation of the dynamics is a single pass in the vehicle frame (uvms_body_terms, described at
 * "one evaluation" below) over constants prepared at init (uvms_plant_consts), M(q) is solved by a
 * blocked Cholesky (linalg.c uvms_chol_solve_lower), the thrust curve is looked up from the
 * previous RK4 stage's segment, and the RK4 stages' sines and cosines come from the first stage's
 * by the angle sum (angles_near). All equal to plant.py up to rounding (tests/test_core_c.py). The
 * nominal model (nominal.c) uses the same uvms_body_terms.
 */
#include <math.h>
#include <string.h>

#include "uvms_internal.h"

int uvms_plant_init(const uvms_params *p, uvms_plant_switches sw, uvms_plant_model *pm, char *msg,
                    size_t msg_len)
{
    int rc = uvms_params_check(p, msg, msg_len);
    if (rc) return rc;
    memset(pm, 0, sizeof *pm);
    pm->p = *p;
    pm->sw = sw;
    uvms_chain_build(p, &pm->chain);
    uvms_allocation_matrix(p, pm->B);
    uvms_plant_consts_build(p, &pm->chain, &pm->k);
    return UVMS_OK;
}

/* ------------------------------------------------------------------ constants of the evaluation */
/* A right-handed orthonormal P with P e_z = a / |a| (Gram-Schmidt on the coordinate axis least
 * along a: for a = +-e_x, +-e_y, +-e_z every entry is 0 or +-1, exactly) */
static void joint_frame(const double a_in[3], uvms_mat3 P)
{
    double n = uvms_norm3(a_in), a[3], e[3] = {0.0, 0.0, 0.0}, x[3], y[3];
    uvms_scale3(1.0 / n, a_in, a); /* (the loader's axes are unit: preset._unit) */
    if (n == 1.0) memcpy(a, a_in, sizeof a);
    e[(fabs(a[0]) < 0.9) ? 0 : 1] = 1.0;
    uvms_axpy3(-uvms_dot3(e, a), a, e, x);
    uvms_scale3(1.0 / uvms_norm3(x), x, x);
    uvms_cross(a, x, y);
    for (int r = 0; r < 3; r++) {
        P[r][0] = x[r];
        P[r][1] = y[r];
        P[r][2] = a[r];
    }
}

void uvms_plant_consts_build(const uvms_params *p, const uvms_chain *ch, uvms_plant_consts *k)
{
    int m = ch->m;
    double g = p->g, rho = p->rho;
    uvms_mat3 P[UVMS_MAX_JOINTS + 1], FP; /* P[b]: link b's joint frame in its frame (P[0] = 1) */
    memset(P[0], 0, sizeof P[0]);
    P[0][0][0] = P[0][1][1] = P[0][2][2] = 1.0;
    for (int i = 0; i < m; i++) joint_frame(ch->axis[i], P[i + 1]);
    for (int i = 0; i < m; i++) { /* fixed_R rot_axis(axis, q) = fixed_R P Rz(q) P^T */
        uvms_mat3_mul(ch->fixed_R[i], P[i + 1], FP);
        uvms_mat3_mul_tn(P[i], FP, k->Fd[i]);
        uvms_mat3_tvec(P[i], ch->fixed_p[i], k->pd[i]);
    }
    for (int b = 0; b <= m; b++) {
        /* inertia[b] = [[m 1, S(h)^T], [S(h), I]]: for the links by construction (spatial_inertia);
         * for the vehicle (body 0) up to rounding: the vehicle's plus the congruence X^T I X of the
         * arm's base, both rigid-body inertias at the vehicle origin */
        const double (*S6)[6] = UVMS_C6(ch->inertia[b]);
        const double (*Pb)[3] = UVMS_C3(P[b]);
        double h[3];
        uvms_mat3 I, IP;
        k->lm[b] = S6[0][0];
        h[0] = S6[5][1]; /* S(h) = S6[3:6, 0:3] */
        h[1] = S6[3][2];
        h[2] = S6[4][0];
        for (int r = 0; r < 3; r++)
            for (int c = 0; c < 3; c++) I[r][c] = S6[3 + r][3 + c];
        uvms_mat3_tvec(Pb, h, k->lh[b]);
        uvms_mat3_mul(I, Pb, IP);
        uvms_mat3_mul_tn(Pb, IP, k->lI[b]);
    }
    for (int b = 1; b <= m; b++) {
        const double (*Pb)[3] = UVMS_C3(P[b]);
        const uvms_body *L = &ch->drag[b];
        double seg[3], mid[3], u[3];
        /* PlantModel._link_drag's constants: mid, u = seg / |seg| and the factor of |v_perp| */
        for (int c = 0; c < 3; c++) {
            mid[c] = 0.5 * (L->seg_a[c] + L->seg_b[c]);
            seg[c] = L->seg_b[c] - L->seg_a[c];
        }
        double length = uvms_norm3(seg);
        for (int c = 0; c < 3; c++) u[c] = seg[c] / length;
        uvms_mat3_tvec(Pb, mid, k->mid[b]);
        uvms_mat3_tvec(Pb, u, k->u[b]);
        k->kd[b] = -0.5 * rho * L->drag_cd * L->diameter * length;
    }
    for (int b = 0; b <= m; b++) { /* hydrostatic_wrench: sum of [Fw + Fb; com x Fw + cob x Fb] */
        double kf = 0.0, rh[3] = {0.0, 0.0, 0.0};
        for (int j = 0; j < ch->n_hydro[b]; j++) {
            const uvms_hydro *hy = &ch->hydro[b][j];
            double w = hy->mass * g, bu = -rho * g * hy->volume; /* Fw = w down, Fb = bu down */
            kf = kf + (w + bu);
            for (int c = 0; c < 3; c++) rh[c] = rh[c] + (hy->com[c] * w + hy->cob[c] * bu);
        }
        k->kf[b] = kf;
        uvms_mat3_tvec(P[b], rh, k->rh[b]);
    }
    uvms_curve_slopes(p, k->slope);
}

/* ------------------------------------------------------------------ one evaluation
 * PlantModel.mass_matrix and PlantModel.bias computed with every spatial quantity in the vehicle
 * frame at the current instant instead of in each body's own frame. The reference (rigidbody.crba,
 * rnea) works in body frames and moves velocities, accelerations and forces between parent and
 * child with the Pluecker transforms X of the joints; Featherstone's recursions are frame
 * independent, so applying X_(vehicle <- body) to every quantity of body b gives the same values
 * up to rounding, and in one common frame the transforms drop out of the recursions:
 *   V_b = V_(b-1) + S_b qd_b,  a_b = a_(b-1) + V_b x (S_b qd_b)  (a_0 = 0: the bias),
 *   f_b = I_b a_b + V_b x* (I_b V_b) - f_ext_b,  tau_(b-1) = S_b . sum_(k >= b) f_k,
 *   base wrench = f_0 + sum_(k >= 1) f_k,
 * with S_b = [p_b x z_b; z_b] the joint's motion axis (z_b its direction, p_b its point, in the
 * vehicle frame) and I_b the link's inertia at the vehicle origin. The CRBA's composite inertias
 * are plain sums, Ic_b = sum_(k >= b) I_k, so M[6 + j, 6 + i] = S_j . (Ic_i S_i) (j <= i) and the
 * coupling M[0:6, 6 + i] = Ic_i S_i need no force transported down the chain, and the link poses
 * (R_b, p_b) are those the drag and the hydrostatics need anyway (the reference's body_poses).
 * Spatial vectors [linear; angular] at the vehicle origin, as everywhere in the core. */

/* a rigid body's spatial inertia at the vehicle origin, [[m 1, S(h)^T], [S(h), Ib]] (h: first
 * moment; Ib: rotational inertia about the origin, symmetric: xx, xy, xz, yy, yz, zz) */
typedef struct {
    double m, h[3], I[6];
} vrbi;

/* y = I x = [m x_l - h x x_a; h x x_l + Ib x_a] (the 6 x 6 product without its structural zeros) */
static inline void vrbi_vec(const vrbi *I, const double x[6], double y[6])
{
    const double *h = I->h, *J = I->I, m = I->m;
    double y0 = m * x[0] - (h[1] * x[5] - h[2] * x[4]);
    double y1 = m * x[1] - (h[2] * x[3] - h[0] * x[5]);
    double y2 = m * x[2] - (h[0] * x[4] - h[1] * x[3]);
    double y3 = (h[1] * x[2] - h[2] * x[1]) + (J[0] * x[3] + J[1] * x[4] + J[2] * x[5]);
    double y4 = (h[2] * x[0] - h[0] * x[2]) + (J[1] * x[3] + J[3] * x[4] + J[4] * x[5]);
    double y5 = (h[0] * x[1] - h[1] * x[0]) + (J[2] * x[3] + J[4] * x[4] + J[5] * x[5]);
    y[0] = y0; y[1] = y1; y[2] = y2; y[3] = y3; y[4] = y4; y[5] = y5;
}

/* The link's inertia (mass m, first moment h, rotational inertia Ib at its origin, in its frame)
 * at the vehicle origin for the link frame at (R, p): with a = R h (RBDA eq. 2.66, as rigidbody.c's
 * rbi_add_transformed) h' = a + m p and
 *   Ib' = R Ib R^T - (p a^T + a p^T) + (2 a.p + m p.p) 1 - m p p^T
 *       = R Ib R^T - (p g^T + g p^T) + 2 (g.p) 1,  g = a + (m / 2) p  (equal up to rounding) */
static void vrbi_of_link(double m, const double h[3], const double (*Ib)[3], const double (*R)[3],
                         const double p[3], vrbi *o)
{
    double a[3], g[3], RI[3][3];
    uvms_mat3_vec(R, h, a);
    uvms_mat3_mul(R, Ib, RI);
    uvms_axpy3(0.5 * m, p, a, g);
    uvms_axpy3(m, p, a, o->h);
    double d = 2.0 * uvms_dot3(g, p);
    o->m = m;
#define IB(i, j) (RI[i][0] * R[j][0] + RI[i][1] * R[j][1] + RI[i][2] * R[j][2] - (p[i] * g[j] + g[i] * p[j]))
    o->I[0] = IB(0, 0) + d;
    o->I[1] = IB(0, 1);
    o->I[2] = IB(0, 2);
    o->I[3] = IB(1, 1) + d;
    o->I[4] = IB(1, 2);
    o->I[5] = IB(2, 2) + d;
#undef IB
}

/* out = V x w = [V_w x w_l + V_l x w_w; V_w x w_w] (motion cross product; rnea's v x (S qd)) */
static inline void cross_motion(const double V[6], const double w[6], double out[6])
{
    double a[3], b[3], c[3];
    uvms_cross(V + 3, w, a);
    uvms_cross(V, w + 3, b);
    uvms_cross(V + 3, w + 3, c);
    out[0] = a[0] + b[0];
    out[1] = a[1] + b[1];
    out[2] = a[2] + b[2];
    out[3] = c[0];
    out[4] = c[1];
    out[5] = c[2];
}

static inline double dot6(const double a[6], const double b[6])
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] + a[4] * b[4] + a[5] * b[5];
}

static inline void add6(double a[6], const double b[6]) /* a += b */
{
    a[0] = a[0] + b[0];
    a[1] = a[1] + b[1];
    a[2] = a[2] + b[2];
    a[3] = a[3] + b[3];
    a[4] = a[4] + b[4];
    a[5] = a[5] + b[5];
}

/* f -= [F; r x F] (an external force F at the point r) */
static inline void sub_force_at(const double r[3], const double F[3], double f[6])
{
    double c[3];
    uvms_cross(r, F, c);
    uvms_sub3(f, F, f);
    uvms_sub3(f + 3, c, f + 3);
}

/* R = G Rz(q) for c = cos q, s = sin q: R's columns [c G_0 + s G_1, c G_1 - s G_0, G_2] */
static inline void turn_z(const double (*G)[3], double c, double s, double (*R)[3])
{
    double r00 = G[0][0] * c + G[0][1] * s, r01 = G[0][1] * c - G[0][0] * s;
    double r10 = G[1][0] * c + G[1][1] * s, r11 = G[1][1] * c - G[1][0] * s;
    double r20 = G[2][0] * c + G[2][1] * s, r21 = G[2][1] * c - G[2][0] * s;
    R[0][2] = G[0][2];
    R[1][2] = G[1][2];
    R[2][2] = G[2][2];
    R[0][0] = r00; R[0][1] = r01;
    R[1][0] = r10; R[1][1] = r11;
    R[2][0] = r20; R[2][1] = r21;
}

void uvms_body_terms(const uvms_params *p, const uvms_chain *ch, const uvms_plant_consts *k, int terms,
                     const double (*R_nb)[3], const double *cq, const double *sq, const double *nu, const double *qd,
                     const double v_c[3], double (*M)[UVMS_MAX_N], double *h)
{
    const int m = ch->m, hydro = (terms & UVMS_TERM_HYDROSTATICS) != 0, damp = (terms & UVMS_TERM_DRAG) != 0;
    const int added = (terms & UVMS_TERM_ADDED_MASS) != 0, vdamp = (terms & UVMS_TERM_DAMPING) != 0;
    double S[UVMS_MAX_JOINTS][6];     /* joint i's motion axis S_(i+1) */
    double f[UVMS_MAX_JOINTS + 1][6]; /* body wrenches f_b */
    vrbi I[UVMS_MAX_JOINTS + 1];      /* link inertias I_b (b >= 1) */
    /* nu_c = R_nb^T v_c (the current in the vehicle frame); down = R_nb^T e_z, the last row of R_nb */
    double nu_c[3], down[3] = {R_nb[2][0], R_nb[2][1], R_nb[2][2]};
    uvms_mat3_tvec(R_nb, v_c, nu_c);
    /* body 0, the vehicle with the arm's base: I_0 = [[lm 1, S(lh)^T], [S(lh), lI]] (uvms_plant_consts) */
    const double (*J0)[3] = UVMS_C3(k->lI[0]);
    const vrbi I0 = {k->lm[0], {k->lh[0][0], k->lh[0][1], k->lh[0][2]},
                     {J0[0][0], J0[0][1], J0[0][2], J0[1][1], J0[1][2], J0[2][2]}};
    {   /* f_0 = nu x* (I_0 nu) */
        double Iv[6];
        vrbi_vec(&I0, nu, Iv);
        uvms_cross_force(nu, Iv, f[0]);
        if (hydro) { /* - [kf down; rh x down] (hydrostatic_wrench) */
            double F[3];
            uvms_scale3(k->kf[0], down, F);
            uvms_sub3(f[0], F, f[0]);
            uvms_cross(k->rh[0], down, F);
            uvms_sub3(f[0] + 3, F, f[0] + 3);
        }
    }
    /* forward along the chain: link b = i + 1's joint frame at (Rw, pw) in the vehicle frame (its
     * z axis is the joint's: z = Rw e_z), velocity V, bias acceleration A */
    /* (Rw, pw, A: initialised for the compilers' flow analysis; link 1 sets them) */
    double Rw[3][3] = {{0.0}}, pw[3] = {0.0, 0.0, 0.0}, V[6], A[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
    memcpy(V, nu, sizeof V);
    for (int i = 0; i < m; i++) {
        const int b = i + 1;
        double w[6], cb[6], *Si = S[i], *fb = f[b];
        if (i == 0) { /* the first joint's parent is the vehicle */
            turn_z(UVMS_C3(k->Fd[0]), cq[0], sq[0], Rw);
            memcpy(pw, k->pd[0], sizeof pw);
        } else { /* body_poses: R_b = R_(b-1) Fd Rz(q), p_b = p_(b-1) + R_(b-1) pd */
            double dp[3], G[3][3];
            uvms_mat3_vec(Rw, k->pd[i], dp);
            uvms_mat3_mul(Rw, k->Fd[i], G);
            turn_z(UVMS_C3(G), cq[i], sq[i], Rw);
            uvms_add3(pw, dp, pw);
        }
        Si[3] = Rw[0][2];
        Si[4] = Rw[1][2];
        Si[5] = Rw[2][2];
        uvms_cross(pw, Si + 3, Si); /* S = [p x z; z] */
        uvms_scale3(qd[i], Si, w); /* w = S qd */
        uvms_scale3(qd[i], Si + 3, w + 3);
        add6(V, w);
        cross_motion(V, w, cb); /* A += V x (S qd) */
        add6(A, cb);
        /* f_b = I_b A + V x* (I_b V) - f_ext_b */
        vrbi *Ib = &I[b];
        double IV[6], cf[6];
        vrbi_of_link(k->lm[b], k->lh[b], UVMS_C3(k->lI[b]), UVMS_C3(Rw), pw, Ib);
        vrbi_vec(Ib, A, fb);
        vrbi_vec(Ib, V, IV);
        uvms_cross_force(V, IV, cf);
        add6(fb, cf);
        if (hydro) { /* - [kf down; (R rh + kf p) x down]: the body-frame wrench moved to the vehicle origin */
            double r[3], F[3];
            uvms_mat3_vec(Rw, k->rh[b], r);
            uvms_axpy3(k->kf[b], pw, r, r);
            uvms_scale3(k->kf[b], down, F);
            uvms_sub3(fb, F, fb);
            uvms_cross(r, down, F);
            uvms_sub3(fb + 3, F, fb + 3);
        }
        if (damp) { /* - _link_drag: F on v_perp at the midpoint mid0 = p + R mid, u0 = R u */
            double mid0[3], u0[3], vp[3], c[3], F[3];
            uvms_mat3_vec(Rw, k->mid[b], mid0);
            uvms_add3(pw, mid0, mid0);
            uvms_mat3_vec(Rw, k->u[b], u0);
            uvms_cross(V + 3, mid0, c);
            vp[0] = V[0] + c[0] - nu_c[0]; /* v_point, relative to the water */
            vp[1] = V[1] + c[1] - nu_c[1];
            vp[2] = V[2] + c[2] - nu_c[2];
            uvms_axpy3(-uvms_dot3(vp, u0), u0, vp, vp); /* v_perp = v_point - (v_point . u) u */
            uvms_scale3(k->kd[b] * sqrt(uvms_dot3(vp, vp)), vp, F);
            sub_force_at(mid0, F, fb);
        }
    }
    /* backward: Ft = sum_(k >= b) f_k, tau; Ic = sum_(k >= b) I_k, the mass matrix's columns */
    double Ft[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
    vrbi Ic = {0.0, {0.0, 0.0, 0.0}, {0.0, 0.0, 0.0, 0.0, 0.0, 0.0}};
    for (int i = m - 1; i >= 0; i--) {
        const int b = i + 1;
        add6(Ft, f[b]);
        h[6 + i] = dot6(S[i], Ft);
        if (M) {
            double *Mi = M[6 + i]; /* row 6 + i: the coupling Ic S_i, then S_j . Ic S_i, j <= i */
            Ic.m = Ic.m + I[b].m;
            uvms_add3(Ic.h, I[b].h, Ic.h);
            add6(Ic.I, I[b].I);
            vrbi_vec(&Ic, S[i], Mi);
            for (int j = 0; j < i; j++) Mi[6 + j] = dot6(S[j], Mi);
            Mi[6 + i] = dot6(S[i], Mi) + ch->armature[i];
        }
    }
    for (int r = 0; r < 6; r++) h[r] = f[0][r] + Ft[r];
    if (M) { /* M[0:6, 0:6] = I_0 + Ic_1 (+ M_A) = [[m 1, S(h)^T], [S(h), Ib]], lower triangle */
        const double mt = I0.m + Ic.m;
        double e[3], J[6];
        uvms_add3(I0.h, Ic.h, e);
        for (int r = 0; r < 6; r++) J[r] = I0.I[r] + Ic.I[r];
        for (int r = 0; r < 6; r++) memset(M[r], 0, 6 * sizeof(double));
        M[0][0] = M[1][1] = M[2][2] = mt;
        M[3][1] = -e[2]; /* S(h) = [[0, -h2, h1], [h2, 0, -h0], [-h1, h0, 0]] */
        M[3][2] = e[1];
        M[4][0] = e[2];
        M[4][2] = -e[0];
        M[5][0] = -e[1];
        M[5][1] = e[0];
        M[3][3] = J[0];
        M[4][3] = J[1];
        M[4][4] = J[3];
        M[5][3] = J[2];
        M[5][4] = J[4];
        M[5][5] = J[5];
        if (added)
            for (int r = 0; r < 6; r++) M[r][r] = M[r][r] + p->added_mass[r];
    }
    /* the vehicle's hydrodynamics on nu_r = nu - [nu_c; 0], joint friction */
    double nu_r[6] = {nu[0] - nu_c[0], nu[1] - nu_c[1], nu[2] - nu_c[2], nu[3], nu[4], nu[5]};
    if (added) {
        const double *MA = p->added_mass;
        double a[6], c1[3], c2[3], c3[3], nd[3];
        for (int r = 0; r < 6; r++) a[r] = MA[r] * nu_r[r];
        uvms_cross(nu_r + 3, a, c1);
        uvms_cross(nu_r + 3, a + 3, c2);
        uvms_cross(nu_r, a, c3);
        uvms_cross(nu + 3, nu_c, nd); /* nudot_c = [-omega x nu_c; 0] */
        for (int r = 0; r < 3; r++) {
            h[r] = h[r] + c1[r] - MA[r] * (-nd[r]);
            h[3 + r] = h[3 + r] + (c2[r] + c3[r]);
        }
    }
    if (vdamp) {
        const double *Dl = p->linear_damping, *Dq = p->quadratic_damping;
        for (int r = 0; r < 6; r++) h[r] = h[r] + (Dl[r] + Dq[r] * fabs(nu_r[r])) * nu_r[r];
        for (int j = 0; j < m; j++) h[6 + j] = h[6 + j] + ch->friction[j] * qd[j];
    }
}

/* PlantModel.bias (nudot_c = None: the current constant in NED) into h (6 + m) at the joint
 * angles whose cosines and sines are cq, sq; with M not NULL also PlantModel.mass_matrix, its lower
 * triangle (row stride UVMS_MAX_N; the upper is not set) */
static void plant_terms(const uvms_plant_model *pm, const double (*R_nb)[3], const double *cq, const double *sq,
                        const double *nu, const double *qd, const double v_c[3], double (*M)[UVMS_MAX_N],
                        double *h)
{
    const uvms_plant_switches *sw = &pm->sw;
    int terms = (sw->hydrostatics ? UVMS_TERM_HYDROSTATICS : 0) |
                (sw->damping ? UVMS_TERM_DAMPING | UVMS_TERM_DRAG : 0) | (sw->added_mass ? UVMS_TERM_ADDED_MASS : 0);
    uvms_body_terms(&pm->p, &pm->chain, &pm->k, terms, R_nb, cq, sq, nu, qd, v_c, M, h);
}

/* uvms_force_from_command starting from the thruster's curve segment of the previous stage (*seg,
 * updated): a PWM strictly inside a segment [pwm[j], pwm[j + 1]] is uvms_interp's slope branch,
 * bitwise; anything else (a node, the ends, NaN) takes uvms_force_from_command_seg */
static inline double thrust_of(const uvms_plant_model *pm, double c, int *seg)
{
    const double *xp = pm->p.curve_pwm;
    const int n = pm->p.n_curve;
    double x = UVMS_PWM_CENTER + UVMS_PWM_SPAN * uvms_clip(c, -1.0, 1.0);
    int j = (*seg < n - 1) ? *seg : n - 2; /* (uvms_interp_seg may leave n - 1) */
    if (!(xp[j] < x && x < xp[j + 1])) { /* another segment: the nearest strictly containing x, if any */
        while (j + 2 < n && xp[j + 1] <= x) j++;
        while (j > 0 && xp[j] >= x) j--;
        if (!(xp[j] < x && x < xp[j + 1])) return uvms_force_from_command_seg(&pm->p, pm->k.slope, c, seg);
        *seg = j;
    }
    return pm->k.slope[j] * (x - xp[j]) + pm->p.curve_force[j];
}

/* PlantModel.dynamics without input checks; seg: each thruster's curve segment (updated) */
static int dynamics(const uvms_plant_model *pm, const double (*R_nb)[3], const double *cq, const double *sq,
                    const double *nu, const double *qd, const double *c_act, const double *tau_q,
                    const double v_c[3], int *seg, double *zetadot, double *thrust)
{
    int m = pm->chain.m, n = 6 + m, nt = pm->p.n_thr;
    double rhs[UVMS_MAX_N], hb[UVMS_MAX_N], M[UVMS_MAX_N][UVMS_MAX_N];
    double t0 = 0.0, t1 = 0.0, t2 = 0.0, t3 = 0.0, t4 = 0.0, t5 = 0.0;
    const double (*B)[UVMS_MAX_THRUSTERS] = UVMS_CT(pm->B);
    plant_terms(pm, R_nb, cq, sq, nu, qd, v_c, M, hb);
    for (int i = 0; i < nt; i++) { /* tau_v = B f, summed over the thrusters in order */
        double fi = thrust_of(pm, c_act[i], &seg[i]);
        if (thrust) thrust[i] = fi;
        t0 += B[0][i] * fi;
        t1 += B[1][i] * fi;
        t2 += B[2][i] * fi;
        t3 += B[3][i] * fi;
        t4 += B[4][i] * fi;
        t5 += B[5][i] * fi;
    }
    rhs[0] = t0 - hb[0];
    rhs[1] = t1 - hb[1];
    rhs[2] = t2 - hb[2];
    rhs[3] = t3 - hb[3];
    rhs[4] = t4 - hb[4];
    rhs[5] = t5 - hb[5];
    for (int j = 0; j < m; j++) {
        double e = pm->p.joint[j].effort;
        rhs[6 + j] = uvms_clip(tau_q[j], -e, e) - hb[6 + j];
    }
    /* zetadot = M^-1 rhs (np.linalg.solve): M is symmetric positive definite, so by its Cholesky
     * factor; by LU (as LAPACK's dgesv) should it not factor numerically */
    if (uvms_chol_solve_lower(n, UVMS_CN(M), rhs, zetadot) != UVMS_OK) {
        int piv[UVMS_MAX_N];
        for (int i = 0; i < n; i++)
            for (int j = i + 1; j < n; j++) M[i][j] = M[j][i];
        if (uvms_lu_factor(n, M, piv)) return UVMS_E_SINGULAR;
        uvms_lu_solve(n, M, piv, rhs);
        for (int i = 0; i < n; i++) zetadot[i] = rhs[i];
    }
    return UVMS_OK;
}

static int check_state(const uvms_plant_model *pm, const uvms_plant_state *x, char *msg, size_t msg_len)
{
    int rc, m = pm->chain.m;
    if ((rc = uvms_check_finite("eta", x->eta, 6, msg, msg_len))) return rc;
    if ((rc = uvms_check_finite("q", x->q, m, msg, msg_len))) return rc;
    if ((rc = uvms_check_finite("nu", x->nu, 6, msg, msg_len))) return rc;
    if ((rc = uvms_check_finite("qd", x->qd, m, msg, msg_len))) return rc;
    if ((rc = uvms_check_finite("c_act", x->c_act, pm->p.n_thr, msg, msg_len))) return rc;
    return UVMS_OK;
}

static const double zero3[3] = {0.0, 0.0, 0.0};

/* The cosines and sines of one evaluation's angles: roll, pitch, yaw, then the m joints */
#define UVMS_N_ANGLES (3 + UVMS_MAX_JOINTS)
typedef struct {
    double c[UVMS_N_ANGLES], s[UVMS_N_ANGLES];
} angles_sc;

static void angles_of(const double *rpy, const double *q, int m, angles_sc *t)
{
    for (int k = 0; k < 3; k++) {
        t->c[k] = cos(rpy[k]);
        t->s[k] = sin(rpy[k]);
    }
    for (int j = 0; j < m; j++) {
        t->c[3 + j] = cos(q[j]);
        t->s[3 + j] = sin(q[j]);
    }
}

/* The RK4 stages' angles a + d from the first stage's a (cosines and sines in t0): for |d| <= 1/64
 * by the angle sum, cos(a + d) = cos a cos d - sin a sin d, sin(a + d) = sin a cos d + cos a sin d,
 * with cos d and sin d from their Taylor series to d^8 and d^7 (the first omitted terms, d^10/10!
 * and d^9/9!, are below 2^-82 and 2^-66 |d|): equal to cos and sin of the stage's angle up to
 * rounding (a few units in the last place of the sums' terms; d = a_stage - a is the fp
 * difference, within half an ulp of the step the stage took). One call of sincos for each angle
 * per RK4 step instead of four; larger steps of an angle call cos and sin themselves. */
#define UVMS_SMALL_ANGLE 0.015625
static inline void angle_near(double c0, double s0, double a0, double a, double *c, double *s)
{
    double d = a - a0;
    if (fabs(d) <= UVMS_SMALL_ANGLE) {
        double d2 = d * d;
        double sd = d + d * d2 * (-1.0 / 6.0 + d2 * (1.0 / 120.0 + d2 * (-1.0 / 5040.0)));
        double cd = 1.0 + d2 * (-0.5 + d2 * (1.0 / 24.0 + d2 * (-1.0 / 720.0 + d2 * (1.0 / 40320.0))));
        *c = c0 * cd - s0 * sd;
        *s = s0 * cd + c0 * sd;
    } else {
        *c = cos(a);
        *s = sin(a);
    }
}

static void angles_near(const angles_sc *t0, const double *rpy0, const double *q0, const double *rpy,
                        const double *q, int m, angles_sc *t)
{
    for (int k = 0; k < 3; k++) angle_near(t0->c[k], t0->s[k], rpy0[k], rpy[k], &t->c[k], &t->s[k]);
    for (int j = 0; j < m; j++)
        angle_near(t0->c[3 + j], t0->s[3 + j], q0[j], q[j], &t->c[3 + j], &t->s[3 + j]);
}

int uvms_plant_dynamics(const uvms_plant_model *pm, const uvms_plant_state *x, const double *tau_q,
                        const double v_c_ned[3], double *zetadot, double *thrust, char *msg,
                        size_t msg_len)
{
    int rc, m = pm->chain.m, n = 6 + m;
    const double *vc = v_c_ned ? v_c_ned : zero3;
    uvms_msg_ok(msg, msg_len);
    if ((rc = check_state(pm, x, msg, msg_len))) return rc;
    if ((rc = uvms_check_finite("tau_q", tau_q, m, msg, msg_len))) return rc;
    if ((rc = uvms_check_finite("v_c_ned", vc, 3, msg, msg_len))) return rc;
    uvms_mat3 R_nb;
    angles_sc t;
    int seg[UVMS_MAX_THRUSTERS] = {0};
    uvms_rot_rpy(x->eta + 3, R_nb);
    angles_of(x->eta + 3, x->q, m, &t);
    if (dynamics(pm, UVMS_C3(R_nb), t.c + 3, t.s + 3, x->nu, x->qd, x->c_act, tau_q, vc, seg, zetadot, thrust))
        return uvms_fail(UVMS_E_SINGULAR, msg, msg_len, "plant mass matrix M(q): singular");
    return uvms_check_finite("zetadot", zetadot, n, msg, msg_len);
}

#define UVMS_PLANT_NX (12 + 2 * UVMS_MAX_JOINTS + UVMS_MAX_THRUSTERS)

/* Plant.derivative on the packed state X = [eta, q, nu, qd, c_act] with the cosines and sines of
 * its angles in t; seg: the thrusters' curve segments (carried over the RK4 stages) */
static int derivative(const uvms_plant_model *pm, const double *X, const angles_sc *t, const double *c_cmd,
                      const double *tau_q, const double v_c[3], int *seg, double *Xd, char *msg, size_t msg_len)
{
    int m = pm->chain.m, nt = pm->p.n_thr;
    const double *eta = X, *nu = X + 6 + m, *qd = X + 12 + m, *c_act = X + 12 + 2 * m;
    uvms_mat3 R, T;
    int rc = uvms_check_pitch(eta[4], msg, msg_len);
    if (rc) return rc;
    uvms_rot_rpy_T_sc(t->c, t->s, R, T);
    if (dynamics(pm, UVMS_C3(R), t->c + 3, t->s + 3, nu, qd, c_act, tau_q, v_c, seg, Xd + 6 + m, NULL))
        return uvms_fail(UVMS_E_SINGULAR, msg, msg_len, "plant mass matrix M(q): singular");
    uvms_mat3_vec(R, nu, Xd);
    uvms_mat3_vec(T, nu + 3, Xd + 3);
    for (int j = 0; j < m; j++) Xd[6 + j] = qd[j];
    double lag = pm->p.thruster_lag;
    for (int i = 0; i < nt; i++) Xd[12 + 2 * m + i] = (uvms_clip(c_cmd[i], -1.0, 1.0) - c_act[i]) / lag;
    return UVMS_OK;
}

int uvms_plant_step(const uvms_plant_model *pm, uvms_plant_state *x, double dt, const double *c_cmd,
                    const double *tau_q, const double v_c_ned[3], char *msg, size_t msg_len)
{
    int rc, m = pm->chain.m, nt = pm->p.n_thr, nx = 12 + 2 * m + nt;
    const double *vc = v_c_ned ? v_c_ned : zero3;
    double X[UVMS_PLANT_NX], Xs[UVMS_PLANT_NX], k1[UVMS_PLANT_NX], k2[UVMS_PLANT_NX],
        k3[UVMS_PLANT_NX], k4[UVMS_PLANT_NX];
    int seg[UVMS_MAX_THRUSTERS] = {0};
    angles_sc t0, t;
    uvms_msg_ok(msg, msg_len);
    /* one pass over all inputs; the checks that name the variable run only if something is not
     * finite */
    double nf = dt * 0.0 + uvms_finite_probe(x->eta, 6) + uvms_finite_probe(x->q, m) +
                uvms_finite_probe(x->nu, 6) + uvms_finite_probe(x->qd, m) + uvms_finite_probe(x->c_act, nt) +
                uvms_finite_probe(c_cmd, nt) + uvms_finite_probe(tau_q, m) + uvms_finite_probe(vc, 3);
    if (nf != 0.0) {
        if ((rc = uvms_check_finite("dt", &dt, 1, msg, msg_len))) return rc;
        if ((rc = check_state(pm, x, msg, msg_len))) return rc;
        if ((rc = uvms_check_finite("c_cmd", c_cmd, nt, msg, msg_len))) return rc;
        if ((rc = uvms_check_finite("tau_q", tau_q, m, msg, msg_len))) return rc;
        if ((rc = uvms_check_finite("v_c_ned", vc, 3, msg, msg_len))) return rc;
    }
    if (!(dt > 0.0)) return uvms_fail(UVMS_E_PARAM, msg, msg_len, "dt = %g: must be > 0", dt);
    memcpy(X, x->eta, 6 * sizeof(double));
    memcpy(X + 6, x->q, (size_t)m * sizeof(double));
    memcpy(X + 6 + m, x->nu, 6 * sizeof(double));
    memcpy(X + 12 + m, x->qd, (size_t)m * sizeof(double));
    memcpy(X + 12 + 2 * m, x->c_act, (size_t)nt * sizeof(double));
    double h2 = 0.5 * dt, h6 = dt / 6.0;
    angles_of(X + 3, X + 6, m, &t0);
    if ((rc = derivative(pm, X, &t0, c_cmd, tau_q, vc, seg, k1, msg, msg_len))) return rc;
    for (int i = 0; i < nx; i++) Xs[i] = X[i] + h2 * k1[i];
    angles_near(&t0, X + 3, X + 6, Xs + 3, Xs + 6, m, &t);
    if ((rc = derivative(pm, Xs, &t, c_cmd, tau_q, vc, seg, k2, msg, msg_len))) return rc;
    for (int i = 0; i < nx; i++) Xs[i] = X[i] + h2 * k2[i];
    angles_near(&t0, X + 3, X + 6, Xs + 3, Xs + 6, m, &t);
    if ((rc = derivative(pm, Xs, &t, c_cmd, tau_q, vc, seg, k3, msg, msg_len))) return rc;
    for (int i = 0; i < nx; i++) Xs[i] = X[i] + dt * k3[i];
    angles_near(&t0, X + 3, X + 6, Xs + 3, Xs + 6, m, &t);
    if ((rc = derivative(pm, Xs, &t, c_cmd, tau_q, vc, seg, k4, msg, msg_len))) return rc;
    for (int i = 0; i < nx; i++) Xs[i] = X[i] + h6 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    if (uvms_finite_probe(Xs, nx) != 0.0 &&
        (rc = uvms_check_finite("plant state after the step", Xs, nx, msg, msg_len)))
        return rc;
    memcpy(x->eta, Xs, 6 * sizeof(double));
    memcpy(x->q, Xs + 6, (size_t)m * sizeof(double));
    memcpy(x->nu, Xs + 6 + m, 6 * sizeof(double));
    memcpy(x->qd, Xs + 12 + m, (size_t)m * sizeof(double));
    memcpy(x->c_act, Xs + 12 + 2 * m, (size_t)nt * sizeof(double));
    return UVMS_OK;
}

int uvms_plant_trim(const uvms_plant_model *pm, const double eta[6], const double *q, const double v_c_ned[3],
                    double *c_out, char *msg, size_t msg_len)
{
    int rc, m = pm->chain.m, nt = pm->p.n_thr;
    const double *vc = v_c_ned ? v_c_ned : zero3;
    double zero6[6] = {0, 0, 0, 0, 0, 0}, zerom[UVMS_MAX_JOINTS] = {0}, h[UVMS_MAX_N], f[UVMS_MAX_THRUSTERS];
    uvms_msg_ok(msg, msg_len);
    if ((rc = uvms_check_finite("eta", eta, 6, msg, msg_len))) return rc;
    if ((rc = uvms_check_finite("q", q, m, msg, msg_len))) return rc;
    if ((rc = uvms_check_finite("v_c_ned", vc, 3, msg, msg_len))) return rc;
    uvms_mat3 R_nb;
    angles_sc t;
    uvms_rot_rpy(eta + 3, R_nb);
    angles_of(eta + 3, q, m, &t);
    plant_terms(pm, UVMS_C3(R_nb), t.c + 3, t.s + 3, zero6, zerom, vc, NULL, h); /* bias at rest */
    uvms_allocate(UVMS_CT(pm->B), nt, h, pm->p.curve_force[0], pm->p.curve_force[pm->p.n_curve - 1], NULL,
                  NULL, f);
    for (int i = 0; i < nt; i++) c_out[i] = uvms_command_from_force(&pm->p, f[i]);
    return UVMS_OK;
}
