/*
 * plant.c - port of uvms_fmu/plant.py: the coupled vehicle + arm "truth" dynamics in
 * zeta = [nu; qdot] (CRBA + RNEA with hydrostatics, Morison link drag, added mass relative to the
 * current, vehicle damping, joint friction, thrusters with a first-order lag) and its RK4 step.
 *
 * For speed (the plant's RK4 step is the costliest call of a closed-loop co-simulation) one
 * evaluation of the dynamics is a single pass in the vehicle frame (uvms_body_terms, described at
 * "one evaluation" below) over constants prepared at init (uvms_plant_consts) that gives the bias h;
 * M(q) zetadot = tau - h is solved by the articulated-body recursion in the same frame, without
 * forming M (aba_solve, at "the plant's solve"; M and its Cholesky factor only as the fallback), the
 * thrust curve is looked up from the previous RK4 stage's (or step's) segment, the links' wrenches
 * are taken two links at a time (link_wrench2), and the RK4 stages' sines and
 * cosines come from the first stage's by the angle sum (angles_near). The end-effector position
 * (uvms_plant_ee_position_ned) goes through the same joint frames. All equal to
 * plant.py up to rounding (tests/test_core_c.py). The nominal model (nominal.c) uses the same
 * uvms_body_terms, with M.
 */
#include <float.h>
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

/* A symmetric I (3 x 3) as ra 1 + sum_(t < rn) rb[t] ru[t] ru[t]^T (uvms_plant_consts): with I's
 * eigenvalues l_lo <= l_mid <= l_hi and unit eigenvectors v (Jacobi, linalg.c),
 *   I = sum l v v^T = l_mid 1 + (l_lo - l_mid) v_lo v_lo^T + (l_hi - l_mid) v_hi v_hi^T
 * (sum v v^T = 1), equal to I up to the decomposition's rounding (a few ulp of |I|). A term with
 * |l - l_mid| <= 16 eps max |l| is rounding (a body symmetric about an axis: two equal eigenvalues)
 * and is dropped, the other one first: rn = 1 (rn = 0 with rb[0] = 0: I isotropic). */
static void inertia_axes(const double (*I)[3], double *ra, double rb[2], double (*ru)[3], int *rn)
{
    double A[6][6], w[6], V[6][6];
    memset(A, 0, sizeof A);
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 3; c++) A[r][c] = I[r][c];
    uvms_jacobi_eig(3, A, w, V);
    int o[3] = {0, 1, 2}; /* the eigenvalues' order */
    for (int i = 0; i < 2; i++)
        for (int j = 0; j < 2 - i; j++)
            if (w[o[j + 1]] < w[o[j]]) {
                int t = o[j];
                o[j] = o[j + 1];
                o[j + 1] = t;
            }
    double big = fmax(fabs(w[o[0]]), fabs(w[o[2]])), tol = 16.0 * DBL_EPSILON * big;
    int n = 0;
    *ra = w[o[1]];
    rb[0] = rb[1] = 0.0;
    memset(ru, 0, 2 * sizeof *ru);
    ru[0][0] = ru[1][0] = 1.0;
    for (int e = 0; e < 3; e += 2) {
        double d = w[o[e]] - w[o[1]];
        if (!(fabs(d) > tol)) continue;
        rb[n] = d;
        for (int c = 0; c < 3; c++) ru[n][c] = V[c][o[e]];
        n++;
    }
    *rn = n;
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
        if (b > 0) inertia_axes(UVMS_C3(k->lI[b]), &k->ra[b], k->rb[b], k->ru[b], &k->rn[b]);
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
    if (m > 0)
        uvms_mat3_tvec(P[m], ch->ee_p, k->ee_e);
    else
        memcpy(k->ee_e, ch->ee_p, sizeof k->ee_e);
    memset(k->lp, 0, sizeof k->lp);
    memset(k->rn2, 0, sizeof k->rn2);
    for (int j = 0; 2 * j + 1 <= m; j++) { /* the pairs of links, side by side (link m + 1: zeros) */
        uvms_link_pair *lp = &k->lp[j];
        for (int l = 0; l < 2 && 2 * j + 1 + l <= m; l++) {
            const int b = 2 * j + 1 + l;
            lp->m[l] = k->lm[b];
            lp->b1[l] = k->rb[b][0];
            lp->b2[l] = k->rb[b][1];
            lp->ra[l] = k->ra[b];
            lp->kf[l] = k->kf[b];
            lp->kd[l] = k->kd[b];
            for (int c = 0; c < 3; c++) {
                lp->h[c][l] = k->lh[b][c];
                lp->u1[c][l] = k->ru[b][0][c];
                lp->u2[c][l] = k->ru[b][1][c];
                lp->rh[c][l] = k->rh[b][c];
                lp->mid[c][l] = k->mid[b][c];
                lp->u[c][l] = k->u[b][c];
            }
            if (k->rn[b] > k->rn2[j]) k->rn2[j] = k->rn[b];
        }
    }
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

#define UVMS_C2(x) ((const double (*)[2])(x)) /* as UVMS_C3: pairs {A[j], V[j]} */
#define UVMS_CC(x) ((const double (*)[3][2])(x)) /* as UVMS_C2: 3 x 3 pairs */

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

/* A link's inertia (mass m, first moment h, rotational inertia Ib at its origin, in its frame)
 * at the vehicle origin for the link frame at (R, p) (link_wrench2, below): with a = R h (RBDA
 * eq. 2.66, as rigidbody.c's rbi_add_transformed) h' = a + m p and
 *   Ib' = R Ib R^T - (p a^T + a p^T) + (2 a.p + m p.p) 1 - m p p^T
 *       = R Ib R^T - (p g^T + g p^T) + 2 (g.p) 1,  g = a + (m / 2) p  (equal up to rounding) */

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

/* Links b = 2j + 1, 2j + 2 (k = their constants side by side, uvms_link_pair; an odd chain's last
 * link pairs with a zero link) at once, each quantity x as x[l], l = 0, 1 the two links, with the
 * same operations on both (the compiler can take each pair as one two-wide operation): each link's
 * inertia I_b at the vehicle origin (into o[l], as above) and its wrench
 * f_b = I_b A + V x* (I_b V) - f_ext_b (into f[l]), for the link's joint frame at (R, p) in the
 * vehicle frame, its velocity V and bias acceleration A (R[r][c][l], p[r][l], A[r][l], V[r][l]);
 * with hydro the weight and buoyancy, - [kf down; (R rh + kf p) x down] (the body-frame wrench
 * moved to the vehicle origin), with damp PlantModel._link_drag, F on v_perp at the midpoint
 * mid0 = p + R mid (u0 = R u), - [F; mid0 x F]. The inertia's R Ib R^T is
 * ra 1 + sum_t rb[t] (R ru[t]) (R ru[t])^T (Ib's axes, uvms_plant_consts: equal to R Ib R^T up to
 * rounding, for 9 + 9 products per term instead of R Ib's 27 and 18 more; one term for the presets'
 * links, symmetric about an axis; the second term, when only one of the two has it, adds the
 * other's rb = 0 products: exact zeros); past it every sum is the one of the separate helpers
 * (vrbi_vec, uvms_cross_force, uvms_mat3_vec, uvms_cross), in their order. One function, so that
 * R, p and the inertias' values are loaded once for all the products. */
static inline void link_wrench2(const uvms_link_pair *restrict k, int rn2, const double (*restrict R)[3][2],
                                const double (*restrict p)[2], const double (*restrict A)[2],
                                const double (*restrict V)[2], int hydro, int damp, const double *restrict down,
                                const double *restrict nu_c, vrbi *restrict o, double (*restrict f)[6])
{
    double a[3][2], w[3][2], c[6][2], g[3][2], h[3][2], d[2], J[6][2], y[6][2], z[6][2], F[6][2];
    for (int r = 0; r < 3; r++)
        for (int l = 0; l < 2; l++) {
            a[r][l] = R[r][0][l] * k->h[0][l] + R[r][1][l] * k->h[1][l] + R[r][2][l] * k->h[2][l];
            w[r][l] = R[r][0][l] * k->u1[0][l] + R[r][1][l] * k->u1[1][l] + R[r][2][l] * k->u1[2][l];
        }
    for (int l = 0; l < 2; l++) {
        const double v0 = k->b1[l] * w[0][l], v1 = k->b1[l] * w[1][l], v2 = k->b1[l] * w[2][l];
        c[0][l] = v0 * w[0][l];
        c[1][l] = v0 * w[1][l];
        c[2][l] = v0 * w[2][l];
        c[3][l] = v1 * w[1][l];
        c[4][l] = v1 * w[2][l];
        c[5][l] = v2 * w[2][l];
    }
    if (rn2 > 1) {
        double t[3][2];
        for (int r = 0; r < 3; r++)
            for (int l = 0; l < 2; l++)
                t[r][l] = R[r][0][l] * k->u2[0][l] + R[r][1][l] * k->u2[1][l] + R[r][2][l] * k->u2[2][l];
        for (int l = 0; l < 2; l++) {
            const double s0 = k->b2[l] * t[0][l], s1 = k->b2[l] * t[1][l], s2 = k->b2[l] * t[2][l];
            c[0][l] = c[0][l] + s0 * t[0][l];
            c[1][l] = c[1][l] + s0 * t[1][l];
            c[2][l] = c[2][l] + s0 * t[2][l];
            c[3][l] = c[3][l] + s1 * t[1][l];
            c[4][l] = c[4][l] + s1 * t[2][l];
            c[5][l] = c[5][l] + s2 * t[2][l];
        }
    }
    for (int r = 0; r < 3; r++)
        for (int l = 0; l < 2; l++) {
            g[r][l] = a[r][l] + p[r][l] * (0.5 * k->m[l]);
            h[r][l] = a[r][l] + p[r][l] * k->m[l];
        }
    for (int l = 0; l < 2; l++) {
        d[l] = 2.0 * (g[0][l] * p[0][l] + g[1][l] * p[1][l] + g[2][l] * p[2][l]) + k->ra[l];
        J[0][l] = (c[0][l] - (p[0][l] * g[0][l] + g[0][l] * p[0][l])) + d[l];
        J[1][l] = c[1][l] - (p[0][l] * g[1][l] + g[0][l] * p[1][l]);
        J[2][l] = c[2][l] - (p[0][l] * g[2][l] + g[0][l] * p[2][l]);
        J[3][l] = (c[3][l] - (p[1][l] * g[1][l] + g[1][l] * p[1][l])) + d[l];
        J[4][l] = c[4][l] - (p[1][l] * g[2][l] + g[1][l] * p[2][l]);
        J[5][l] = (c[5][l] - (p[2][l] * g[2][l] + g[2][l] * p[2][l])) + d[l];
    }
    for (int l = 0; l < 2; l++) { /* y = I A, z = I V (vrbi_vec's sums; in one loop, sharing the loads of m, h, J:
                                   * a helper called for each costs ~400 instructions per plant step) */
        const double m = k->m[l];
        y[0][l] = m * A[0][l] - (h[1][l] * A[5][l] - h[2][l] * A[4][l]);
        y[1][l] = m * A[1][l] - (h[2][l] * A[3][l] - h[0][l] * A[5][l]);
        y[2][l] = m * A[2][l] - (h[0][l] * A[4][l] - h[1][l] * A[3][l]);
        y[3][l] = (h[1][l] * A[2][l] - h[2][l] * A[1][l]) + (J[0][l] * A[3][l] + J[1][l] * A[4][l] + J[2][l] * A[5][l]);
        y[4][l] = (h[2][l] * A[0][l] - h[0][l] * A[2][l]) + (J[1][l] * A[3][l] + J[3][l] * A[4][l] + J[4][l] * A[5][l]);
        y[5][l] = (h[0][l] * A[1][l] - h[1][l] * A[0][l]) + (J[2][l] * A[3][l] + J[4][l] * A[4][l] + J[5][l] * A[5][l]);
        z[0][l] = m * V[0][l] - (h[1][l] * V[5][l] - h[2][l] * V[4][l]);
        z[1][l] = m * V[1][l] - (h[2][l] * V[3][l] - h[0][l] * V[5][l]);
        z[2][l] = m * V[2][l] - (h[0][l] * V[4][l] - h[1][l] * V[3][l]);
        z[3][l] = (h[1][l] * V[2][l] - h[2][l] * V[1][l]) + (J[0][l] * V[3][l] + J[1][l] * V[4][l] + J[2][l] * V[5][l]);
        z[4][l] = (h[2][l] * V[0][l] - h[0][l] * V[2][l]) + (J[1][l] * V[3][l] + J[3][l] * V[4][l] + J[4][l] * V[5][l]);
        z[5][l] = (h[0][l] * V[1][l] - h[1][l] * V[0][l]) + (J[2][l] * V[3][l] + J[4][l] * V[4][l] + J[5][l] * V[5][l]);
    }
    for (int l = 0; l < 2; l++) { /* f = y + V x* z (uvms_cross_force) */
        F[0][l] = y[0][l] + (V[4][l] * z[2][l] - V[5][l] * z[1][l]);
        F[1][l] = y[1][l] + (V[5][l] * z[0][l] - V[3][l] * z[2][l]);
        F[2][l] = y[2][l] + (V[3][l] * z[1][l] - V[4][l] * z[0][l]);
        F[3][l] = y[3][l] + ((V[4][l] * z[5][l] - V[5][l] * z[4][l]) + (V[1][l] * z[2][l] - V[2][l] * z[1][l]));
        F[4][l] = y[4][l] + ((V[5][l] * z[3][l] - V[3][l] * z[5][l]) + (V[2][l] * z[0][l] - V[0][l] * z[2][l]));
        F[5][l] = y[5][l] + ((V[3][l] * z[4][l] - V[4][l] * z[3][l]) + (V[0][l] * z[1][l] - V[1][l] * z[0][l]));
    }
    if (hydro) {
        const double d0 = down[0], d1 = down[1], d2 = down[2];
        double rr[3][2];
        for (int r = 0; r < 3; r++)
            for (int l = 0; l < 2; l++)
                rr[r][l] = (R[r][0][l] * k->rh[0][l] + R[r][1][l] * k->rh[1][l] + R[r][2][l] * k->rh[2][l]) +
                           p[r][l] * k->kf[l];
        for (int l = 0; l < 2; l++) {
            F[0][l] = F[0][l] - d0 * k->kf[l];
            F[1][l] = F[1][l] - d1 * k->kf[l];
            F[2][l] = F[2][l] - d2 * k->kf[l];
            F[3][l] = F[3][l] - (rr[1][l] * d2 - rr[2][l] * d1);
            F[4][l] = F[4][l] - (rr[2][l] * d0 - rr[0][l] * d2);
            F[5][l] = F[5][l] - (rr[0][l] * d1 - rr[1][l] * d0);
        }
    }
    if (damp) {
        double mm[3][2], uu[3][2], v[3][2], s[2];
        for (int r = 0; r < 3; r++)
            for (int l = 0; l < 2; l++) {
                mm[r][l] = p[r][l] + (R[r][0][l] * k->mid[0][l] + R[r][1][l] * k->mid[1][l] + R[r][2][l] * k->mid[2][l]);
                uu[r][l] = R[r][0][l] * k->u[0][l] + R[r][1][l] * k->u[1][l] + R[r][2][l] * k->u[2][l];
            }
        for (int l = 0; l < 2; l++) { /* v_point = V_l + w x mid0 - nu_c; v_perp = v_point - (v_point . u) u */
            v[0][l] = V[0][l] + (V[4][l] * mm[2][l] - V[5][l] * mm[1][l]) - nu_c[0];
            v[1][l] = V[1][l] + (V[5][l] * mm[0][l] - V[3][l] * mm[2][l]) - nu_c[1];
            v[2][l] = V[2][l] + (V[3][l] * mm[1][l] - V[4][l] * mm[0][l]) - nu_c[2];
        }
        for (int l = 0; l < 2; l++) {
            const double vu = -(v[0][l] * uu[0][l] + v[1][l] * uu[1][l] + v[2][l] * uu[2][l]);
            v[0][l] = v[0][l] + uu[0][l] * vu;
            v[1][l] = v[1][l] + uu[1][l] * vu;
            v[2][l] = v[2][l] + uu[2][l] * vu;
        }
        for (int l = 0; l < 2; l++)
            s[l] = k->kd[l] * sqrt(v[0][l] * v[0][l] + v[1][l] * v[1][l] + v[2][l] * v[2][l]);
        for (int l = 0; l < 2; l++) {
            const double F0 = v[0][l] * s[l], F1 = v[1][l] * s[l], F2 = v[2][l] * s[l];
            F[0][l] = F[0][l] - F0;
            F[1][l] = F[1][l] - F1;
            F[2][l] = F[2][l] - F2;
            F[3][l] = F[3][l] - (mm[1][l] * F2 - mm[2][l] * F1);
            F[4][l] = F[4][l] - (mm[2][l] * F0 - mm[0][l] * F2);
            F[5][l] = F[5][l] - (mm[0][l] * F1 - mm[1][l] * F0);
        }
    }
    for (int l = 0; l < 2; l++) {
        vrbi *ol = &o[l];
        ol->m = k->m[l];
        for (int r = 0; r < 3; r++) ol->h[r] = h[r][l];
        for (int r = 0; r < 6; r++) ol->I[r] = J[r][l];
        for (int r = 0; r < 6; r++) f[l][r] = F[r][l];
    }
}

/* uvms_body_terms, also handing out the joints' motion axes S[i] = S_(i+1) and the links' inertias
 * I[b] (b >= 1) in the vehicle frame (the plant's articulated-body solve, below, needs them) */
static void body_pass(const uvms_params *p, const uvms_chain *ch, const uvms_plant_consts *k, int terms,
                      const double (*R_nb)[3], const double *cq, const double *sq, const double *nu,
                      const double *qd, const double v_c[3], double (*M)[UVMS_MAX_N], double *h,
                      double (*S)[6], vrbi *I)
{
    const int m = ch->m, hydro = (terms & UVMS_TERM_HYDROSTATICS) != 0, damp = (terms & UVMS_TERM_DRAG) != 0;
    const int added = (terms & UVMS_TERM_ADDED_MASS) != 0, vdamp = (terms & UVMS_TERM_DAMPING) != 0;
    double f[UVMS_MAX_JOINTS + 1][6]; /* body wrenches f_b */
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
    /* forward along the chain: link b = i + 1's joint frame at (R, p) in the vehicle frame (its z
     * axis is the joint's: z = R e_z), its velocity V and bias acceleration A (AV[j] = {A[j], V[j]},
     * as they run down the chain), kept two links side by side for link_wrench2: link i + 1 at
     * [i / 2][..][i % 2] (a last link without a partner pairs with zeros) */
    double Rp[(UVMS_MAX_JOINTS + 1) / 2][3][3][2], pp[(UVMS_MAX_JOINTS + 1) / 2][3][2];
    double Ap[(UVMS_MAX_JOINTS + 1) / 2][6][2], Vp[(UVMS_MAX_JOINTS + 1) / 2][6][2];
    double AV[6][2] = {{0.0, nu[0]}, {0.0, nu[1]}, {0.0, nu[2]}, {0.0, nu[3]}, {0.0, nu[4]}, {0.0, nu[5]}};
    for (int i = 0; i < m; i++) {
        const int j = i / 2, l = i % 2;
        double (*R)[3][2] = Rp[j], (*pl)[2] = pp[j], *Si = S[i];
        const double c = cq[i], sn = sq[i];
        double G[3][3];
        if (i == 0) { /* the first joint's parent is the vehicle: R = Fd Rz(q), p = pd */
            memcpy(G, k->Fd[0], sizeof G);
            for (int r = 0; r < 3; r++) pl[r][l] = k->pd[0][r];
        } else { /* body_poses: R_b = R_(b-1) Fd Rz(q), p_b = p_(b-1) + R_(b-1) pd (G = R_(b-1) Fd and
                  * R_(b-1) pd: uvms_mat3_mul's and uvms_mat3_vec's sums) */
            const int jq = (i - 1) / 2, lq = (i - 1) % 2;
            const double (*Q)[3][2] = UVMS_CC(Rp[jq]), *pd = k->pd[i];
            const double (*F)[3] = UVMS_C3(k->Fd[i]);
            for (int r = 0; r < 3; r++) {
                const double q0 = Q[r][0][lq], q1 = Q[r][1][lq], q2 = Q[r][2][lq];
                G[r][0] = q0 * F[0][0] + q1 * F[1][0] + q2 * F[2][0];
                G[r][1] = q0 * F[0][1] + q1 * F[1][1] + q2 * F[2][1];
                G[r][2] = q0 * F[0][2] + q1 * F[1][2] + q2 * F[2][2];
                pl[r][l] = pp[jq][r][lq] + (q0 * pd[0] + q1 * pd[1] + q2 * pd[2]);
            }
        }
        for (int r = 0; r < 3; r++) { /* R = G Rz(q): columns c G_0 + s G_1, c G_1 - s G_0, G_2 */
            R[r][0][l] = G[r][0] * c + G[r][1] * sn;
            R[r][1][l] = G[r][1] * c - G[r][0] * sn;
            R[r][2][l] = G[r][2];
        }
        const double p0 = pl[0][l], p1 = pl[1][l], p2 = pl[2][l];
        double w[6], cb[6], V[6];
        Si[3] = G[0][2];
        Si[4] = G[1][2];
        Si[5] = G[2][2];
        Si[0] = p1 * Si[5] - p2 * Si[4]; /* S = [p x z; z] */
        Si[1] = p2 * Si[3] - p0 * Si[5];
        Si[2] = p0 * Si[4] - p1 * Si[3];
        uvms_scale3(qd[i], Si, w); /* w = S qd */
        uvms_scale3(qd[i], Si + 3, w + 3);
        /* V += S qd; A += V x (S qd) (written out: -O2 does not unroll these loops) */
        V[0] = AV[0][1] + w[0]; V[1] = AV[1][1] + w[1]; V[2] = AV[2][1] + w[2];
        V[3] = AV[3][1] + w[3]; V[4] = AV[4][1] + w[4]; V[5] = AV[5][1] + w[5];
        AV[0][1] = V[0]; AV[1][1] = V[1]; AV[2][1] = V[2]; AV[3][1] = V[3]; AV[4][1] = V[4]; AV[5][1] = V[5];
        cross_motion(V, w, cb);
        AV[0][0] = AV[0][0] + cb[0]; AV[1][0] = AV[1][0] + cb[1]; AV[2][0] = AV[2][0] + cb[2];
        AV[3][0] = AV[3][0] + cb[3]; AV[4][0] = AV[4][0] + cb[4]; AV[5][0] = AV[5][0] + cb[5];
        for (int r = 0; r < 6; r++) {
            Ap[j][r][l] = AV[r][0];
            Vp[j][r][l] = AV[r][1];
        }
    }
    if (m % 2) { /* the last pair's zero link (its f and I land in f[m + 1], I[m + 1], unused) */
        const int j = m / 2;
        for (int r = 0; r < 3; r++) {
            for (int cc = 0; cc < 3; cc++) Rp[j][r][cc][1] = 0.0;
            pp[j][r][1] = 0.0;
        }
        for (int r = 0; r < 6; r++) Ap[j][r][1] = Vp[j][r][1] = 0.0;
    }
    for (int j = 0; 2 * j + 1 <= m; j++) /* f_b = I_b A + V x* (I_b V) - f_ext_b and I_b, by pairs */
        link_wrench2(&k->lp[j], k->rn2[j], UVMS_CC(Rp[j]), UVMS_C2(pp[j]), UVMS_C2(Ap[j]), UVMS_C2(Vp[j]), hydro,
                     damp, down, nu_c, &I[2 * j + 1], f + 2 * j + 1);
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
    /* h[0:6] in hv, stored at the end (h may alias the parameters, as far as the compiler knows;
     * the sums written out, in pairs: -O2 does not unroll these loops) */
    double hv[6] = {f[0][0] + Ft[0], f[0][1] + Ft[1], f[0][2] + Ft[2], f[0][3] + Ft[3], f[0][4] + Ft[4],
                    f[0][5] + Ft[5]};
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
        a[0] = MA[0] * nu_r[0]; a[1] = MA[1] * nu_r[1]; a[2] = MA[2] * nu_r[2];
        a[3] = MA[3] * nu_r[3]; a[4] = MA[4] * nu_r[4]; a[5] = MA[5] * nu_r[5];
        uvms_cross(nu_r + 3, a, c1);
        uvms_cross(nu_r + 3, a + 3, c2);
        uvms_cross(nu_r, a, c3);
        uvms_cross(nu + 3, nu_c, nd); /* nudot_c = [-omega x nu_c; 0] */
        hv[0] = hv[0] + c1[0] - MA[0] * (-nd[0]);
        hv[1] = hv[1] + c1[1] - MA[1] * (-nd[1]);
        hv[2] = hv[2] + c1[2] - MA[2] * (-nd[2]);
        hv[3] = hv[3] + (c2[0] + c3[0]);
        hv[4] = hv[4] + (c2[1] + c3[1]);
        hv[5] = hv[5] + (c2[2] + c3[2]);
    }
    if (vdamp) {
        const double *Dl = p->linear_damping, *Dq = p->quadratic_damping;
#define DAMP(r) hv[r] = hv[r] + (Dl[r] + Dq[r] * fabs(nu_r[r])) * nu_r[r]
        DAMP(0); DAMP(1); DAMP(2); DAMP(3); DAMP(4); DAMP(5);
#undef DAMP
    }
    h[0] = hv[0]; h[1] = hv[1]; h[2] = hv[2]; h[3] = hv[3]; h[4] = hv[4]; h[5] = hv[5];
    if (vdamp)
        for (int j = 0; j < m; j++) h[6 + j] = h[6 + j] + ch->friction[j] * qd[j];
}

void uvms_body_terms(const uvms_params *p, const uvms_chain *ch, const uvms_plant_consts *k, int terms,
                     const double (*R_nb)[3], const double *cq, const double *sq, const double *nu, const double *qd,
                     const double v_c[3], double (*M)[UVMS_MAX_N], double *h)
{
    double S[UVMS_MAX_JOINTS][6]; /* joint i's motion axis S_(i+1) */
    vrbi I[UVMS_MAX_JOINTS + 1];  /* link inertias I_b (b >= 1) */
    body_pass(p, ch, k, terms, R_nb, cq, sq, nu, qd, v_c, M, h, S, I);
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

/* ------------------------------------------------------------------ the plant's solve
 * The RK4 stages need only zetadot = M^-1 (tau - h), not M. Featherstone's articulated-body
 * algorithm (RBDA ch. 7, floating base) solves M zdd = x in O(n) without forming M; with every
 * quantity in the vehicle frame (as uvms_body_terms has them) its transforms between the links drop
 * out, as they do from the CRBA and the RNEA there. Its inputs are the joint axes S_i, the link
 * inertias I_b (b = i + 1) and the base's I_0 (+ M_A), the same as the CRBA's, with the bias h
 * already in x (so every velocity and external term is uvms_body_terms', and the algorithm's
 * velocity products are zero):
 *   backward, i = m-1 .. 0: IA = I_b + P_(b+1) (P_(m+1) = 0), U_i = IA S_i,
 *     D_i = S_i . U_i + armature_i, u_i = x_(6+i) - S_i . pa_(b+1),
 *     P_b = IA - U_i U_i^T / D_i, pa_b = pa_(b+1) + U_i u_i / D_i  (pa_(m+1) = 0);
 *   base: (I_0 + M_A + P_1) a_0 = x[0:6] - pa_1  (6 x 6 Cholesky, uvms_chol6_factor);
 *   forward, i = 0 .. m-1: zdd_(6+i) = (u_i - U_i . a_(b-1)) / D_i, a_b = a_(b-1) + S_i zdd_(6+i).
 * (Joint i's row of M zdd = x reads S_i . (IA a_b + pa_(b+1)) + armature_i zdd_(6+i) = x_(6+i):
 * IA a_b + pa_(b+1) is the force across joint i, that of the subtree from body b on, which moves
 * with a_b = a_(b-1) + S_i zdd_(6+i); this gives zdd_(6+i), and the force becomes P_b a_(b-1) + pa_b,
 * the subtree's load on its parent: the recursion. I_0 + M_A + P_1 is the Schur complement of M's
 * joint block, M[0:6, 0:6] - M[0:6, 6:] M[6:, 6:]^-1 M[6:, 0:6].) Mathematically M^-1 x, a block
 * LDL^T of M from the tip: equal to the Cholesky solve up to rounding. IA and P are symmetric
 * 6 x 6, stored packed by rows of the lower triangle. */
#define SYM(r, c) ((r) * ((r) + 1) / 2 + (c)) /* r >= c */

/* A = I + P for a link inertia I = [[m 1, S(h)^T], [S(h), Ib]] (the zeros of I: P's entries) */
static inline void sym6_add_vrbi(const vrbi *I, const double *P, double *A)
{
    const double m = I->m, *h = I->h, *J = I->I;
    A[0] = P[0] + m;
    A[1] = P[1];
    A[2] = P[2] + m;
    A[3] = P[3];
    A[4] = P[4];
    A[5] = P[5] + m;
    A[6] = P[6];
    A[7] = P[7] - h[2];
    A[8] = P[8] + h[1];
    A[9] = P[9] + J[0];
    A[10] = P[10] + h[2];
    A[11] = P[11];
    A[12] = P[12] - h[0];
    A[13] = P[13] + J[1];
    A[14] = P[14] + J[3];
    A[15] = P[15] - h[1];
    A[16] = P[16] + h[0];
    A[17] = P[17];
    A[18] = P[18] + J[2];
    A[19] = P[19] + J[4];
    A[20] = P[20] + J[5];
}

/* A = I (packed) */
static inline void sym6_of_vrbi(const vrbi *I, double *A)
{
    const double m = I->m, *h = I->h, *J = I->I;
    A[0] = m; A[1] = 0.0; A[2] = m; A[3] = 0.0; A[4] = 0.0; A[5] = m;
    A[6] = 0.0; A[7] = -h[2]; A[8] = h[1]; A[9] = J[0];
    A[10] = h[2]; A[11] = 0.0; A[12] = -h[0]; A[13] = J[1]; A[14] = J[3];
    A[15] = -h[1]; A[16] = h[0]; A[17] = 0.0; A[18] = J[2]; A[19] = J[4]; A[20] = J[5];
}

/* y = A x for a packed symmetric 6 x 6 A */
static inline void sym6_vec(const double *A, const double x[6], double y[6])
{
    double y0 = A[0] * x[0] + A[1] * x[1] + A[3] * x[2] + A[6] * x[3] + A[10] * x[4] + A[15] * x[5];
    double y1 = A[1] * x[0] + A[2] * x[1] + A[4] * x[2] + A[7] * x[3] + A[11] * x[4] + A[16] * x[5];
    double y2 = A[3] * x[0] + A[4] * x[1] + A[5] * x[2] + A[8] * x[3] + A[12] * x[4] + A[17] * x[5];
    double y3 = A[6] * x[0] + A[7] * x[1] + A[8] * x[2] + A[9] * x[3] + A[13] * x[4] + A[18] * x[5];
    double y4 = A[10] * x[0] + A[11] * x[1] + A[12] * x[2] + A[13] * x[3] + A[14] * x[4] + A[19] * x[5];
    double y5 = A[15] * x[0] + A[16] * x[1] + A[17] * x[2] + A[18] * x[3] + A[19] * x[4] + A[20] * x[5];
    y[0] = y0; y[1] = y1; y[2] = y2; y[3] = y3; y[4] = y4; y[5] = y5;
}

/* P = A - W U^T (packed; W U^T is symmetric here: W = U / D), by rows, two entries at a time */
static inline void sym6_downdate(const double *A, const double W[6], const double U[6], double *P)
{
    for (int r = 0; r < 6; r++) {
        const int o = SYM(r, 0);
        const double w = W[r];
        int c = 0;
        for (; c + 1 <= r; c += 2)
            for (int l = 0; l < 2; l++) P[o + c + l] = A[o + c + l] - w * U[c + l];
        if (c <= r) P[o + c] = A[o + c] - w * U[c];
    }
}

/* zdd = M^-1 x by the articulated-body recursion above; M is the one uvms_body_terms builds from
 * S, I (links), the vehicle's constants and, with added, diag(M_A). UVMS_E_SINGULAR if a D_i or a
 * pivot of the base's system is not > 0 (the caller then takes the M path). */
static int aba_solve(const uvms_plant_model *pm, int added, const double (*S)[6], const vrbi *I, const double *x,
                     double *zdd)
{
    const int m = pm->chain.m;
    double P[21] = {0.0}, pa[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0}, A[21]; /* P_(m+1) = 0, pa_(m+1) = 0 */
    double W[UVMS_MAX_JOINTS][6], s[UVMS_MAX_JOINTS]; /* W_i = U_i / D_i, s_i = u_i / D_i */
    for (int i = m - 1; i >= 0; i--) {
        const double *Si = S[i];
        double U[6], *Wi = W[i];
        if (i == m - 1) { /* the tip: IA = I_m */
            sym6_of_vrbi(&I[i + 1], A);
            vrbi_vec(&I[i + 1], Si, U);
        } else {
            sym6_add_vrbi(&I[i + 1], P, A);
            sym6_vec(A, Si, U);
        }
        double D = dot6(Si, U) + pm->chain.armature[i];
        if (!(D > 0.0)) return UVMS_E_SINGULAR;
        double iD = 1.0 / D, si = (x[6 + i] - dot6(Si, pa)) * iD;
        for (int r = 0; r < 6; r++) Wi[r] = U[r] * iD;
        s[i] = si;
        sym6_downdate(A, Wi, U, P);
        for (int r = 0; r < 6; r++) pa[r] = pa[r] + U[r] * si;
    }
    /* the base: I_0 (+ M_A) + P_1, into a 6 x 6's lower triangle */
    const uvms_plant_consts *k = &pm->k;
    const double (*J0)[3] = UVMS_C3(k->lI[0]);
    const vrbi I0 = {k->lm[0], {k->lh[0][0], k->lh[0][1], k->lh[0][2]},
                     {J0[0][0], J0[0][1], J0[0][2], J0[1][1], J0[1][2], J0[2][2]}};
    double A6[6][6];
    uvms_chol6 c;
    sym6_add_vrbi(&I0, P, A);
    if (added) {
        const double *MA = pm->p.added_mass;
        A[0] = A[0] + MA[0]; A[2] = A[2] + MA[1]; A[5] = A[5] + MA[2];
        A[9] = A[9] + MA[3]; A[14] = A[14] + MA[4]; A[20] = A[20] + MA[5];
    }
    A6[0][0] = A[0];
    A6[1][0] = A[1]; A6[1][1] = A[2];
    A6[2][0] = A[3]; A6[2][1] = A[4]; A6[2][2] = A[5];
    A6[3][0] = A[6]; A6[3][1] = A[7]; A6[3][2] = A[8]; A6[3][3] = A[9];
    A6[4][0] = A[10]; A6[4][1] = A[11]; A6[4][2] = A[12]; A6[4][3] = A[13]; A6[4][4] = A[14];
    A6[5][0] = A[15]; A6[5][1] = A[16]; A6[5][2] = A[17]; A6[5][3] = A[18]; A6[5][4] = A[19]; A6[5][5] = A[20];
    if (uvms_chol6_factor(&A6[0][0], 6, &c)) return UVMS_E_SINGULAR;
    double a[6] = {x[0] - pa[0], x[1] - pa[1], x[2] - pa[2], x[3] - pa[3], x[4] - pa[4], x[5] - pa[5]};
    uvms_chol6_fwd(&c, a);
    uvms_chol6_bwd(&c, a);
    memcpy(zdd, a, sizeof a);
    for (int i = 0; i < m; i++) {
        const double *Si = S[i];
        double q = s[i] - dot6(W[i], a);
        zdd[6 + i] = q;
        for (int r = 0; r < 6; r++) a[r] = a[r] + Si[r] * q;
    }
    return UVMS_OK;
}
#undef SYM

/* uvms_force_from_command starting from the thruster's curve segment of the previous stage (*seg,
 * updated): a PWM strictly inside a segment [pwm[j], pwm[j + 1]] is uvms_interp's slope branch,
 * bitwise; anything else (a node, the ends, NaN) takes uvms_force_from_command_seg */
static inline double thrust_of(const uvms_plant_model *pm, double c, int *seg)
{
    const double *xp = pm->p.curve_pwm;
    const int n = pm->p.n_curve;
    double x = UVMS_PWM_CENTER + UVMS_PWM_SPAN * uvms_clip(c, -1.0, 1.0);
    int j = (*seg < n - 1) ? *seg : n - 2; /* (uvms_interp_seg may leave n - 1) */
    if (j < 0) j = 0; /* (a hint from the caller's state: any value) */
    if (!(xp[j] < x && x < xp[j + 1])) { /* another segment: the nearest strictly containing x, if any */
        while (j + 2 < n && xp[j + 1] <= x) j++;
        while (j > 0 && xp[j] >= x) j--;
        if (!(xp[j] < x && x < xp[j + 1])) return uvms_force_from_command_seg(&pm->p, pm->k.slope, c, seg);
        *seg = j;
    }
    return pm->k.slope[j] * (x - xp[j]) + pm->p.curve_force[j];
}

/* tau_c = clip(tau_q, -effort, effort), the joint torques the plant applies */
static void clip_tau(const uvms_plant_model *pm, const double *tau_q, double *tau_c)
{
    for (int j = 0; j < pm->chain.m; j++) {
        double e = pm->p.joint[j].effort;
        tau_c[j] = uvms_clip(tau_q[j], -e, e);
    }
}

/* PlantModel.dynamics without input checks, with the joint torques clipped to their efforts
 * (tau_c = clip_tau(tau_q)); seg: each thruster's curve segment (updated) */
static int dynamics(const uvms_plant_model *pm, const double (*R_nb)[3], const double *cq, const double *sq,
                    const double *nu, const double *qd, const double *c_act, const double *tau_c,
                    const double v_c[3], int *seg, double *zetadot, double *thrust)
{
    int m = pm->chain.m, n = 6 + m, nt = pm->p.n_thr;
    const uvms_plant_switches *sw = &pm->sw;
    const int terms = (sw->hydrostatics ? UVMS_TERM_HYDROSTATICS : 0) |
                      (sw->damping ? UVMS_TERM_DAMPING | UVMS_TERM_DRAG : 0) |
                      (sw->added_mass ? UVMS_TERM_ADDED_MASS : 0);
    double rhs[UVMS_MAX_N], hb[UVMS_MAX_N], S[UVMS_MAX_JOINTS][6];
    vrbi I[UVMS_MAX_JOINTS + 1];
    double t0 = 0.0, t1 = 0.0, t2 = 0.0, t3 = 0.0, t4 = 0.0, t5 = 0.0;
    const double (*B)[UVMS_MAX_THRUSTERS] = UVMS_CT(pm->B);
    body_pass(&pm->p, &pm->chain, &pm->k, terms, R_nb, cq, sq, nu, qd, v_c, NULL, hb, S, I); /* h only */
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
    for (int j = 0; j < m; j++) rhs[6 + j] = tau_c[j] - hb[6 + j];
    /* zetadot = M^-1 rhs (np.linalg.solve): by the articulated-body recursion (aba_solve); should
     * that meet a pivot that is not > 0, with M itself: M is symmetric positive definite, so by its
     * Cholesky factor, and by LU (as LAPACK's dgesv) should it not factor numerically either */
    if (aba_solve(pm, (terms & UVMS_TERM_ADDED_MASS) != 0, UVMS_C6(S), I, rhs, zetadot) == UVMS_OK) return UVMS_OK;
    double M[UVMS_MAX_N][UVMS_MAX_N];
    plant_terms(pm, R_nb, cq, sq, nu, qd, v_c, M, hb);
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

/* sin(k / 8) and cos(k / 8), k = 0..51, correctly rounded (the values glibc's sin and cos give) */
static const double sin_k8[52] = {
    0.0, 0.12467473338522769, 0.24740395925452294, 0.36627252908604757, 0.479425538604203, 0.5850972729404622,
    0.6816387600233341, 0.7675435022360271, 0.8414709848078965, 0.9022675940990952, 0.9489846193555862,
    0.9808930570231557, 0.9974949866040544, 0.9985313405398316, 0.9839859468739369, 0.9540857816096938,
    0.9092974268256817, 0.850319789818452, 0.7780731968879212, 0.6936850319532718, 0.5984721441039565,
    0.4939202986100892, 0.38166099205233167, 0.26344599336342084, 0.1411200080598672, 0.016591892229347906,
    -0.10819513453010837, -0.23129381240202182, -0.35078322768961984, -0.46479878803160896,
    -0.5715613187423437, -0.669404826237736, -0.7568024953079282, -0.8323905145579873, -0.8949893582285835,
    -0.9436221923009624, -0.977530117665097, -0.9961840124864793, -0.999292788975378, -0.9868079357144411,
    -0.9589242746631385, -0.9160769210262436, -0.858934493426592, -0.7883886803350965, -0.7055403255703919,
    -0.6116822499992318, -0.5082790774992584, -0.39694437999324705, -0.27941549819892586, -0.157526431008143,
    -0.03317921654755682, 0.09168574849017776};
static const double cos_k8[52] = {
    1.0, 0.992197667229329, 0.9689124217106447, 0.9305076219123143, 0.8775825618903728, 0.8109631195052179,
    0.7316888688738209, 0.6409968581633251, 0.5403023058681398, 0.4311765167986662, 0.3153223623952687,
    0.19454770798898718, 0.0707372016677029, -0.05417713502693632, -0.17824605564949209, -0.29953350618957414,
    -0.4161468365471424, -0.5262663347043051, -0.6281736227227391, -0.7202784714566918, -0.8011436155469337,
    -0.8695071814659844, -0.9243023786324636, -0.9646741463213163, -0.9899924966004454, -0.9998623450816866,
    -0.9941296760805463, -0.9728839459794464, -0.9364566872907963, -0.8854163352030204, -0.8205593573395608,
    -0.7428978251479987, -0.6536436208636119, -0.5541895264924167, -0.4460874899137928, -0.3310244072528874,
    -0.2107957994307797, -0.08727779366103493, 0.03760215288797655, 0.16189533041753676, 0.28366218546322625,
    0.40100258697803604, 0.5120854772418407, 0.6151774449047079, 0.70866977429126, 0.7911035488707386,
    0.8611924171615208, 0.9178426658157577, 0.960170286650366, 0.987514771299061, 0.9994494182244994,
    0.9957879912530557};

/* *c = cos a, *s = sin a up to rounding (within 2 ulp of glibc's cos and sin, 1.2e-16 absolute, on a
 * dense grid of [-6.5, 6.5]), for a fraction of libm's cost: for |a| <= 51/8 (the joints' range)
 * by the angle sum from the nearest x0 = k / 8 (k = round(8 |a|)): d = |a| - x0 is exact (Sterbenz:
 * |a| / x0 is within [1/2, 2] for k >= 1; d = |a| for k = 0) and |d| <= 1/16, where cos d - 1 and
 * sin d by their Taylor series to d^8 and d^9 are exact to below 2^-61 (the first omitted terms,
 * d^10/10! < 2^-61 and d^11/11! < 2^-69); then cos |a| = c0 + (c0 (cos d - 1) - s0 sin d) and
 * sin |a| = s0 + (s0 (cos d - 1) + c0 sin d) with c0, s0 from the tables (the small corrections
 * added last), and sin a takes the sign of a. Larger |a| (and NaN) by cos and sin. */
static inline void sin_cos(double a, double *c, double *s)
{
    double x = fabs(a);
    if (!(x <= 6.375)) {
        *c = cos(a);
        *s = sin(a);
        return;
    }
    int k = (int)(x * 8.0 + 0.5);
    double d = x - 0.125 * (double)k, d2 = d * d;
    double sd = d + d * d2 * (-1.0 / 6.0 + d2 * (1.0 / 120.0 + d2 * (-1.0 / 5040.0 + d2 * (1.0 / 362880.0))));
    double cm = d2 * (-0.5 + d2 * (1.0 / 24.0 + d2 * (-1.0 / 720.0 + d2 * (1.0 / 40320.0))));
    double c0 = cos_k8[k], s0 = sin_k8[k];
    double sx = s0 + (s0 * cm + c0 * sd);
    *c = c0 + (c0 * cm - s0 * sd);
    *s = (a < 0.0) ? -sx : sx;
}

static void angles_of(const double *rpy, const double *q, int m, angles_sc *t)
{
    for (int k = 0; k < 3; k++) sin_cos(rpy[k], &t->c[k], &t->s[k]);
    for (int j = 0; j < m; j++) sin_cos(q[j], &t->c[3 + j], &t->s[3 + j]);
}

/* The RK4 stages' angles a + d from the first stage's a (cosines and sines in t0): for |d| <= 1/64
 * by the angle sum, cos(a + d) = cos a cos d - sin a sin d, sin(a + d) = sin a cos d + cos a sin d,
 * with cos d and sin d from their Taylor series to d^8 and d^7 (the first omitted terms, d^10/10!
 * and d^9/9!, are below 2^-82 and 2^-66 |d|): equal to cos and sin of the stage's angle up to
 * rounding (a few units in the last place of the sums' terms; d = a_stage - a is the fp
 * difference, within half an ulp of the step the stage took). One sin_cos for each angle
 * per RK4 step instead of four; larger steps of an angle call cos and sin themselves. */
#define UVMS_SMALL_ANGLE 0.015625
/* *c, *s = cos and sin of a0 + d from c0, s0 = cos a0, sin a0, for |d| <= UVMS_SMALL_ANGLE */
static inline void angle_add_small(double c0, double s0, double d, double *c, double *s)
{
    double d2 = d * d;
    double sd = d + d * d2 * (-1.0 / 6.0 + d2 * (1.0 / 120.0 + d2 * (-1.0 / 5040.0)));
    double cd = 1.0 + d2 * (-0.5 + d2 * (1.0 / 24.0 + d2 * (-1.0 / 720.0 + d2 * (1.0 / 40320.0))));
    *c = c0 * cd - s0 * sd;
    *s = s0 * cd + c0 * sd;
}

static inline void angle_near(double c0, double s0, double a0, double a, double *c, double *s)
{
    double d = a - a0;
    if (fabs(d) <= UVMS_SMALL_ANGLE) {
        angle_add_small(c0, s0, d, c, s);
    } else {
        *c = cos(a);
        *s = sin(a);
    }
}

/* angle_near for the n angles a[0..n) from a0[0..n) (roll, pitch, yaw, then the joints: adjacent in
 * the packed state), two at a time: when both steps are small the pair takes the same operations
 * side by side (the compiler can take them as two-wide operations), each value the one of angle_near */
static void angles_near(const angles_sc *t0, const double *a0, const double *a, int n, angles_sc *t)
{
    int i = 0;
    for (; i + 2 <= n; i += 2) {
        double d[2] = {a[i] - a0[i], a[i + 1] - a0[i + 1]};
        if (!(fabs(d[0]) <= UVMS_SMALL_ANGLE && fabs(d[1]) <= UVMS_SMALL_ANGLE)) {
            angle_near(t0->c[i], t0->s[i], a0[i], a[i], &t->c[i], &t->s[i]);
            angle_near(t0->c[i + 1], t0->s[i + 1], a0[i + 1], a[i + 1], &t->c[i + 1], &t->s[i + 1]);
            continue;
        }
        for (int l = 0; l < 2; l++) angle_add_small(t0->c[i + l], t0->s[i + l], d[l], &t->c[i + l], &t->s[i + l]);
    }
    if (i < n) angle_near(t0->c[i], t0->s[i], a0[i], a[i], &t->c[i], &t->s[i]);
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
    double tau_c[UVMS_MAX_JOINTS];
    clip_tau(pm, tau_q, tau_c);
    if (dynamics(pm, UVMS_C3(R_nb), t.c + 3, t.s + 3, x->nu, x->qd, x->c_act, tau_c, vc, seg, zetadot, thrust))
        return uvms_fail(UVMS_E_SINGULAR, msg, msg_len, "plant mass matrix M(q): singular");
    return uvms_check_finite("zetadot", zetadot, n, msg, msg_len);
}

#define UVMS_PLANT_NX (12 + 2 * UVMS_MAX_JOINTS + UVMS_MAX_THRUSTERS)

/* Plant.derivative on the packed state X = [eta, q, nu, qd, c_act] with the cosines and sines of
 * its angles in t, the inputs clipped (c_c = clip(c_cmd, -1, 1), tau_c = clip_tau(tau_q): the same
 * at every RK4 stage, so clipped once per step); seg: the thrusters' curve segments (carried over
 * the RK4 stages) */
static int derivative(const uvms_plant_model *pm, const double *X, const angles_sc *t, const double *c_c,
                      const double *tau_c, const double v_c[3], int *seg, double *Xd, char *msg, size_t msg_len)
{
    int m = pm->chain.m, nt = pm->p.n_thr;
    const double *eta = X, *nu = X + 6 + m, *qd = X + 12 + m, *c_act = X + 12 + 2 * m;
    uvms_mat3 R, T;
    int rc = uvms_check_pitch(eta[4], msg, msg_len);
    if (rc) return rc;
    uvms_rot_rpy_T_sc(t->c, t->s, R, T);
    if (dynamics(pm, UVMS_C3(R), t->c + 3, t->s + 3, nu, qd, c_act, tau_c, v_c, seg, Xd + 6 + m, NULL))
        return uvms_fail(UVMS_E_SINGULAR, msg, msg_len, "plant mass matrix M(q): singular");
    uvms_mat3_vec(R, nu, Xd);
    uvms_mat3_vec(T, nu + 3, Xd + 3);
    for (int j = 0; j < m; j++) Xd[6 + j] = qd[j];
    double lag = pm->p.thruster_lag;
    for (int i = 0; i < nt; i++) Xd[12 + 2 * m + i] = (c_c[i] - c_act[i]) / lag;
    return UVMS_OK;
}


/* out = X + h k over n values, two at a time (the pairs are independent, so the compiler can take
 * them as one two-wide operation; each value is X[i] + h * k[i], as the plain loop) */
static inline void rk_axpy(int n, const double *restrict X, double h, const double *restrict k,
                           double *restrict out)
{
    int i = 0;
    for (; i + 2 <= n; i += 2) {
        out[i] = X[i] + h * k[i];
        out[i + 1] = X[i + 1] + h * k[i + 1];
    }
    if (i < n) out[i] = X[i] + h * k[i];
}

/* out = X + h6 (k1 + 2 k2 + 2 k3 + k4), the RK4 combination, likewise two at a time */
static inline void rk_combine(int n, const double *restrict X, double h6, const double *restrict k1,
                              const double *restrict k2, const double *restrict k3, const double *restrict k4,
                              double *restrict out)
{
    int i = 0;
    for (; i + 2 <= n; i += 2) {
        out[i] = X[i] + h6 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        out[i + 1] = X[i + 1] + h6 * (k1[i + 1] + 2.0 * k2[i + 1] + 2.0 * k3[i + 1] + k4[i + 1]);
    }
    if (i < n) out[i] = X[i] + h6 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}

int uvms_plant_step(const uvms_plant_model *pm, uvms_plant_state *x, double dt, const double *c_cmd,
                    const double *tau_q, const double v_c_ned[3], char *msg, size_t msg_len)
{
    int rc, m = pm->chain.m, nt = pm->p.n_thr, nx = 12 + 2 * m + nt;
    const double *vc = v_c_ned ? v_c_ned : zero3;
    double X[UVMS_PLANT_NX], Xs[UVMS_PLANT_NX], k1[UVMS_PLANT_NX], k2[UVMS_PLANT_NX],
        k3[UVMS_PLANT_NX], k4[UVMS_PLANT_NX];
    int seg[UVMS_MAX_THRUSTERS]; /* the first stage's search starts from the last step's segment */
    for (int i = 0; i < nt; i++) seg[i] = x->seg[i];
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
    double h2 = 0.5 * dt, h6 = dt / 6.0, c_c[UVMS_MAX_THRUSTERS], tau_c[UVMS_MAX_JOINTS];
    for (int i = 0; i < nt; i++) c_c[i] = uvms_clip(c_cmd[i], -1.0, 1.0);
    clip_tau(pm, tau_q, tau_c);
    angles_of(X + 3, X + 6, m, &t0);
    if ((rc = derivative(pm, X, &t0, c_c, tau_c, vc, seg, k1, msg, msg_len))) return rc;
    rk_axpy(nx, X, h2, k1, Xs);
    angles_near(&t0, X + 3, Xs + 3, 3 + m, &t);
    if ((rc = derivative(pm, Xs, &t, c_c, tau_c, vc, seg, k2, msg, msg_len))) return rc;
    rk_axpy(nx, X, h2, k2, Xs);
    angles_near(&t0, X + 3, Xs + 3, 3 + m, &t);
    if ((rc = derivative(pm, Xs, &t, c_c, tau_c, vc, seg, k3, msg, msg_len))) return rc;
    rk_axpy(nx, X, dt, k3, Xs);
    angles_near(&t0, X + 3, Xs + 3, 3 + m, &t);
    if ((rc = derivative(pm, Xs, &t, c_c, tau_c, vc, seg, k4, msg, msg_len))) return rc;
    rk_combine(nx, X, h6, k1, k2, k3, k4, Xs);
    if (uvms_finite_probe(Xs, nx) != 0.0 &&
        (rc = uvms_check_finite("plant state after the step", Xs, nx, msg, msg_len)))
        return rc;
    memcpy(x->eta, Xs, 6 * sizeof(double));
    memcpy(x->q, Xs + 6, (size_t)m * sizeof(double));
    memcpy(x->nu, Xs + 6 + m, 6 * sizeof(double));
    memcpy(x->qd, Xs + 12 + m, (size_t)m * sizeof(double));
    memcpy(x->c_act, Xs + 12 + 2 * m, (size_t)nt * sizeof(double));
    for (int i = 0; i < nt; i++) x->seg[i] = seg[i];
    return UVMS_OK;
}

/* planner.ee_position_ned, eta[0:3] + R_nb(Theta) p_ee(q), through the plant's joint frames. With
 * the link poses of body_pass's forward pass (joint frame b at R_b = R_(b-1) Fd Rz(q), p_b = p_(b-1) +
 * R_(b-1) pd; the link frame is R_b P_b^T) the tool point is p_ee = p_m + (R_m P_m^T) ee_p = p_m + R_m e,
 * e = P_m^T ee_p: the reference's p_m + R_link ee_p (rigidbody.end_effector_pose; rot_axis(axis, q)
 * = P Rz(q) P^T is what the joint frames take apart). Only the point is wanted, so it is nested from
 * the tip, v = e, v = pd[i] + Fd[i] Rz(q_i) v for i = m-1 .. 0, p_ee = v (three products of a 3 x 3
 * with a vector per joint instead of the forward pass's 3 x 3 products): equal up to rounding.
 * R_nb, cq, sq: rot_rpy(xi[3:6]) and the joint angles' cosines and sines. */
static void ee_position(const uvms_plant_model *pm, const double *xi, const double (*R_nb)[3], const double *cq,
                        const double *sq, double p[3])
{
    const uvms_plant_consts *k = &pm->k;
    double v[3], w[3];
    memcpy(v, k->ee_e, sizeof v); /* e = P_m^T ee_p, from init */
    for (int i = pm->chain.m - 1; i >= 0; i--) { /* v = pd + Fd (Rz(q) v) */
        double c = cq[i], s = sq[i];
        w[0] = c * v[0] - s * v[1];
        w[1] = s * v[0] + c * v[1];
        w[2] = v[2];
        uvms_mat3_vec(k->Fd[i], w, v);
        uvms_add3(k->pd[i], v, v);
    }
    uvms_mat3_vec(R_nb, v, w);
    for (int c = 0; c < 3; c++) p[c] = xi[c] + w[c];
}

int uvms_plant_ee_position_ned(const uvms_plant_model *pm, const double *xi, double p[3])
{
    uvms_mat3 R_nb, T;
    angles_sc t;
    angles_of(xi + 3, xi + 6, pm->chain.m, &t);
    uvms_rot_rpy_T_sc(t.c, t.s, R_nb, T); /* (R_nb: uvms_rot_rpy's up to the rounding of sin_cos) */
    ee_position(pm, xi, UVMS_C3(R_nb), t.c + 3, t.s + 3, p);
    return (uvms_finite_probe(p, 3) == 0.0) ? UVMS_OK : UVMS_E_NONFINITE;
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
