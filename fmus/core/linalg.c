/*
 * linalg.c - small dense linear algebra of the core: 3-vector helpers, LU with partial pivoting
 * (the mass-matrix and CLIK solves, numpy.linalg.solve = LAPACK dgesv), and the cyclic Jacobi
 * eigenvalue method for the allocator's 6 x 6 symmetric pseudo-inverse (numpy.linalg.eigh).
 * (The 3-vector and 3 x 3 helpers are static inline in uvms_internal.h.)
 */
#include <math.h>

#include "uvms_internal.h"


double uvms_norm3(const double a[3]) { return sqrt(uvms_dot3(a, a)); }

void uvms_mat3_mul_tn_(const double (*A)[3], const double (*B)[3], double (*C)[3])
{
    uvms_mat3 T;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            T[i][j] = A[0][i] * B[0][j] + A[1][i] * B[1][j] + A[2][i] * B[2][j];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) C[i][j] = T[i][j];
}

void uvms_skew(const double v[3], uvms_mat3 S)
{
    S[0][0] = 0.0;
    S[0][1] = -v[2];
    S[0][2] = v[1];
    S[1][0] = v[2];
    S[1][1] = 0.0;
    S[1][2] = -v[0];
    S[2][0] = -v[1];
    S[2][1] = v[0];
    S[2][2] = 0.0;
}

/* ------------------------------------------------------------------ LU */
/* A[i][j] = A[i * lda + j]. (For a block-diagonal matrix, factoring the diagonal blocks separately
 * gives bitwise the factors of the whole: partial pivoting never picks a row outside a block, whose
 * other rows hold exact zeros in the pivot column, and the zeros contribute nothing; the
 * controller's fallback for a block that is not numerically positive definite relies on that.) */
int uvms_lu_factor_s(int n, double *A, int lda, int *piv)
{
    for (int k = 0; k < n; k++) {
        double *Ak = A + k * lda;
        int p = k;
        double best = fabs(Ak[k]);
        for (int i = k + 1; i < n; i++) {
            double v = fabs(A[i * lda + k]);
            if (v > best) {
                best = v;
                p = i;
            }
        }
        piv[k] = p;
        if (!(best > 0.0)) return UVMS_E_SINGULAR; /* zero pivot (or NaN) */
        if (p != k) {
            double *Ap = A + p * lda;
            for (int j = 0; j < n; j++) {
                double t = Ak[j];
                Ak[j] = Ap[j];
                Ap[j] = t;
            }
        }
        double inv = 1.0 / Ak[k];
        for (int i = k + 1; i < n; i++) {
            double *Ai = A + i * lda;
            double l = Ai[k] * inv;
            Ai[k] = l;
            if (l != 0.0)
                for (int j = k + 1; j < n; j++) Ai[j] -= l * Ak[j];
        }
    }
    return UVMS_OK;
}

void uvms_lu_solve_s(int n, const double *LU, int lda, const int *piv, double *b)
{
    for (int k = 0; k < n; k++) {
        int p = piv[k];
        if (p != k) {
            double t = b[k];
            b[k] = b[p];
            b[p] = t;
        }
    }
    for (int i = 1; i < n; i++) {
        const double *Li = LU + i * lda;
        double s = b[i];
        for (int j = 0; j < i; j++) s -= Li[j] * b[j];
        b[i] = s;
    }
    for (int i = n - 1; i >= 0; i--) {
        const double *Li = LU + i * lda;
        double s = b[i];
        for (int j = i + 1; j < n; j++) s -= Li[j] * b[j];
        b[i] = s / Li[i];
    }
}

int uvms_lu_factor(int n, double (*A)[UVMS_MAX_N], int *piv) { return uvms_lu_factor_s(n, &A[0][0], UVMS_MAX_N, piv); }

void uvms_lu_solve_(int n, const double (*LU)[UVMS_MAX_N], const int *piv, double *b)
{
    uvms_lu_solve_s(n, &LU[0][0], UVMS_MAX_N, piv, b);
}

/* ------------------------------------------------------------------ Cholesky */
/* A = L L^T for a symmetric positive definite A (row stride lda, lower triangle read); L overwrites
 * the lower triangle. UVMS_E_SINGULAR if a pivot is not > 0 (not positive definite, or NaN). */
int uvms_chol_factor_s(int n, double *A, int lda)
{
    for (int j = 0; j < n; j++) {
        double *Aj = A + j * lda;
        double d = Aj[j];
        for (int k = 0; k < j; k++) d -= Aj[k] * Aj[k];
        if (!(d > 0.0)) return UVMS_E_SINGULAR;
        double ljj = sqrt(d);
        Aj[j] = ljj;
        for (int i = j + 1; i < n; i++) {
            double *Ai = A + i * lda;
            double s = Ai[j];
            for (int k = 0; k < j; k++) s -= Ai[k] * Aj[k];
            Ai[j] = s / ljj;
        }
    }
    return UVMS_OK;
}

/* b1 = A^-1 b1, b2 = A^-1 b2 from uvms_chol_factor_s's L: L y = b, L^T x = y (both right-hand
 * sides in one pass over L) */
void uvms_chol_solve2_s(int n, const double *L, int lda, double *b1, double *b2)
{
    for (int i = 0; i < n; i++) {
        const double *Li = L + i * lda;
        double s1 = b1[i], s2 = b2[i];
        for (int k = 0; k < i; k++) {
            s1 -= Li[k] * b1[k];
            s2 -= Li[k] * b2[k];
        }
        b1[i] = s1 / Li[i];
        b2[i] = s2 / Li[i];
    }
    for (int i = n - 1; i >= 0; i--) {
        double s1 = b1[i], s2 = b2[i];
        for (int k = i + 1; k < n; k++) {
            double l = L[k * lda + i];
            s1 -= l * b1[k];
            s2 -= l * b2[k];
        }
        double d = L[i * lda + i];
        b1[i] = s1 / d;
        b2[i] = s2 / d;
    }
}

int uvms_chol6_factor(const double *A, int lda, uvms_chol6 *c)
{
    double (*L)[6] = c->L, *inv = c->inv, d;
#define A_(i, j) A[(i) * lda + (j)]
    /* L[i][j] = (A[i][j] - L[i][:j] . L[j][:j]) / L[j][j], L[i][i] = sqrt(A[i][i] - |L[i][:i]|^2) */
#define OFF(i, j) (L[i][j] = (A_(i, j) - uvms_dot_k(L[i], L[j], j)) * inv[j])
#define PIVOT(i)                                            \
    d = A_(i, i) - uvms_dot_k(L[i], L[i], i);               \
    if (!(d > 0.0)) return UVMS_E_SINGULAR;                 \
    inv[i] = 1.0 / sqrt(d)
    PIVOT(0);
    OFF(1, 0);
    PIVOT(1);
    OFF(2, 0); OFF(2, 1);
    PIVOT(2);
    OFF(3, 0); OFF(3, 1); OFF(3, 2);
    PIVOT(3);
    OFF(4, 0); OFF(4, 1); OFF(4, 2); OFF(4, 3);
    PIVOT(4);
    OFF(5, 0); OFF(5, 1); OFF(5, 2); OFF(5, 3); OFF(5, 4);
    PIVOT(5);
#undef PIVOT
#undef OFF
#undef A_
    return UVMS_OK;
}

static inline double dot6(const double *a, const double *b)
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] + a[4] * b[4] + a[5] * b[5];
}

/* x = A^-1 b for a symmetric positive definite n x n A (row stride UVMS_MAX_N; only the lower
 * triangle is read, A and b are not modified; x may be b): the Cholesky factor A = L L^T and the two
 * triangular solves. For n >= 6 by blocks, A = [[A11, .], [A21, A22]] with the leading 6 x 6 A11
 * (the vehicle's block of a mass matrix):
 *   A11 = L11 L11^T (uvms_chol6_factor, written out), L21 = A21 L11^-T (row i: L11^-1 A21[i]),
 *   A22 - L21 L21^T = L22 L22^T (by rows, loops of n - 6),
 * the same factor as the plain algorithm (uvms_chol_factor_s; its sums in another order, and the
 * divisions by L[j][j] as products with 1 / L[j][j]: equal up to rounding), so that most of the
 * work is in the fixed-size, written-out pieces. UVMS_E_SINGULAR if a pivot is not > 0 (not
 * positive definite, or NaN). */
int uvms_chol_solve_lower(int n, const double (*A)[UVMS_MAX_N], const double *b, double *x)
{
    if (n < 6) { /* the plain algorithm */
        double L[6][6], inv[6];
        for (int i = 0; i < n; i++) {
            for (int j = 0; j < i; j++) {
                double s = A[i][j];
                for (int k = 0; k < j; k++) s -= L[i][k] * L[j][k];
                L[i][j] = s * inv[j];
            }
            double d = A[i][i], s = b[i];
            for (int k = 0; k < i; k++) {
                d -= L[i][k] * L[i][k];
                s -= L[i][k] * x[k];
            }
            if (!(d > 0.0)) return UVMS_E_SINGULAR;
            inv[i] = 1.0 / sqrt(d);
            x[i] = s * inv[i];
        }
        for (int i = n - 1; i >= 0; i--) {
            double xi = x[i] * inv[i];
            x[i] = xi;
            for (int k = 0; k < i; k++) x[k] = x[k] - L[i][k] * xi;
        }
        return UVMS_OK;
    }
    int m = n - 6;
    uvms_chol6 c;
    double L21[UVMS_MAX_N - 6][6], L22[UVMS_MAX_N - 6][UVMS_MAX_N - 6], inv22[UVMS_MAX_N - 6];
    double y[UVMS_MAX_N];
    if (uvms_chol6_factor(&A[0][0], UVMS_MAX_N, &c)) return UVMS_E_SINGULAR;
    for (int k = 0; k < 6; k++) y[k] = b[k];
    uvms_chol6_fwd(&c, y); /* y1 = L11^-1 b1 */
    for (int i = 0; i < m; i++) {
        const double *Ai = A[6 + i];
        double *l = L21[i], *Li = L22[i];
        for (int k = 0; k < 6; k++) l[k] = Ai[k];
        uvms_chol6_fwd(&c, l); /* L21[i] = L11^-1 A21[i] */
        /* row i of L22 from the Schur complement A22 - L21 L21^T, and y2[i] = (b2[i] - L21[i] . y1 -
         * L22[i][:i] . y2[:i]) / L22[i][i] */
        double d = Ai[6 + i] - dot6(l, l), s = b[6 + i] - dot6(l, y);
        for (int j = 0; j < i; j++) {
            double t = Ai[6 + j] - dot6(l, L21[j]);
            for (int k = 0; k < j; k++) t -= Li[k] * L22[j][k];
            t = t * inv22[j];
            Li[j] = t;
            d -= t * t;
            s -= t * y[6 + j];
        }
        if (!(d > 0.0)) return UVMS_E_SINGULAR;
        inv22[i] = 1.0 / sqrt(d);
        y[6 + i] = s * inv22[i];
    }
    /* x2 = L22^-T y2 (by columns of L22^T), y1 -= L21^T x2, x1 = L11^-T y1 */
    for (int i = m - 1; i >= 0; i--) {
        double xi = y[6 + i] * inv22[i];
        y[6 + i] = xi;
        for (int k = 0; k < i; k++) y[6 + k] = y[6 + k] - L22[i][k] * xi;
        for (int k = 0; k < 6; k++) y[k] = y[k] - L21[i][k] * xi;
    }
    uvms_chol6_bwd(&c, y);
    for (int k = 0; k < n; k++) x[k] = y[k];
    return UVMS_OK;
}

/* ------------------------------------------------------------------ Jacobi */
/* Cyclic Jacobi with the threshold strategy (Rutishauser): rotations annihilate a[p][q] row by
 * row; in the first three sweeps only elements above a threshold are rotated; after the fourth an
 * element negligible against both diagonal entries is set to zero. The sum of the rotations'
 * diagonal updates is accumulated separately (b, z) to limit rounding. Converges quadratically;
 * a 6 x 6 needs about 6-8 sweeps, the bound of 60 is never reached for finite input. */
void uvms_jacobi_eig_(int n, const double (*A)[6], double *w, double (*V)[6])
{
    double a[6][6], b[6], z[6];
    for (int i = 0; i < n; i++) {
        for (int j = 0; j < n; j++) {
            a[i][j] = A[i][j];
            V[i][j] = (i == j) ? 1.0 : 0.0;
        }
        b[i] = w[i] = A[i][i];
        z[i] = 0.0;
    }
    for (int sweep = 1; sweep <= 60; sweep++) {
        double off = 0.0;
        for (int p = 0; p < n - 1; p++)
            for (int q = p + 1; q < n; q++) off += fabs(a[p][q]);
        if (off == 0.0) return;
        double thresh = (sweep < 4) ? 0.2 * off / (double)(n * n) : 0.0;
        for (int p = 0; p < n - 1; p++) {
            for (int q = p + 1; q < n; q++) {
                double apq = a[p][q];
                double g = 100.0 * fabs(apq);
                if (sweep > 4 && fabs(w[p]) + g == fabs(w[p]) && fabs(w[q]) + g == fabs(w[q])) {
                    a[p][q] = 0.0;
                    continue;
                }
                if (!(fabs(apq) > thresh)) continue;
                double hd = w[q] - w[p], t;
                if (fabs(hd) + g == fabs(hd)) {
                    t = apq / hd;
                } else {
                    double theta = 0.5 * hd / apq;
                    t = 1.0 / (fabs(theta) + sqrt(1.0 + theta * theta));
                    if (theta < 0.0) t = -t;
                }
                double c = 1.0 / sqrt(1.0 + t * t), s = t * c, tau = s / (1.0 + c);
                double h = t * apq;
                z[p] -= h;
                z[q] += h;
                w[p] -= h;
                w[q] += h;
                a[p][q] = 0.0;
#define UVMS_ROT(M, i, j, k, l)                        \
    do {                                               \
        double g_ = M[i][j], h_ = M[k][l];             \
        M[i][j] = g_ - s * (h_ + g_ * tau);            \
        M[k][l] = h_ + s * (g_ - h_ * tau);            \
    } while (0)
                for (int j = 0; j < p; j++) UVMS_ROT(a, j, p, j, q);
                for (int j = p + 1; j < q; j++) UVMS_ROT(a, p, j, j, q);
                for (int j = q + 1; j < n; j++) UVMS_ROT(a, p, j, q, j);
                for (int j = 0; j < n; j++) UVMS_ROT(V, j, p, j, q);
#undef UVMS_ROT
            }
        }
        for (int i = 0; i < n; i++) {
            b[i] += z[i];
            w[i] = b[i];
            z[i] = 0.0;
        }
    }
}

void uvms_sym_pinv_(int n, const double (*A)[6], double (*P)[6])
{
    double w[6], V[6][6], inv_w[6];
    uvms_jacobi_eig(n, A, w, V);
    double w_max = 0.0;
    for (int i = 0; i < n; i++)
        if (w[i] > w_max) w_max = w[i];
    for (int i = 0; i < n; i++) inv_w[i] = (w[i] > UVMS_PINV_RTOL * w_max) ? 1.0 / w[i] : 0.0;
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) {
            double s = 0.0;
            for (int k = 0; k < n; k++) s += V[i][k] * inv_w[k] * V[j][k];
            P[i][j] = s;
        }
}
