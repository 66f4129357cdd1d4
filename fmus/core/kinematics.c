/*
 * kinematics.c - port of uvms_fmu/kinematics.py: rotations, Fossen's J(eta), J_k, its inverse and
 * derivative, angle wrapping.
 */
#include <math.h>

#include "uvms_internal.h"

void uvms_rot_x(double a, uvms_mat3 R)
{
    double c = cos(a), s = sin(a);
    R[0][0] = 1.0; R[0][1] = 0.0; R[0][2] = 0.0;
    R[1][0] = 0.0; R[1][1] = c;   R[1][2] = -s;
    R[2][0] = 0.0; R[2][1] = s;   R[2][2] = c;
}

void uvms_rot_y(double a, uvms_mat3 R)
{
    double c = cos(a), s = sin(a);
    R[0][0] = c;   R[0][1] = 0.0; R[0][2] = s;
    R[1][0] = 0.0; R[1][1] = 1.0; R[1][2] = 0.0;
    R[2][0] = -s;  R[2][1] = 0.0; R[2][2] = c;
}

void uvms_rot_z(double a, uvms_mat3 R)
{
    double c = cos(a), s = sin(a);
    R[0][0] = c;   R[0][1] = -s;  R[0][2] = 0.0;
    R[1][0] = s;   R[1][1] = c;   R[1][2] = 0.0;
    R[2][0] = 0.0; R[2][1] = 0.0; R[2][2] = 1.0;
}

/* rot_rpy = Rz(yaw) Ry(pitch) Rx(roll), written out: the same products and sums, in the same order,
 * as the two generic 3x3 products (the terms those add are exact zeros), so the result is bitwise
 * that of kinematics.rot_rpy's Rz @ Ry @ Rx evaluated left to right. */
static void rot_rpy_sc(double cx, double sx, double cy, double sy, double cz, double sz, uvms_mat3 R)
{
    double czsy = cz * sy, szsy = sz * sy; /* (Rz Ry)[0][2], (Rz Ry)[1][2] */
    R[0][0] = cz * cy;
    R[0][1] = -sz * cx + czsy * sx;
    R[0][2] = -sz * -sx + czsy * cx;
    R[1][0] = sz * cy;
    R[1][1] = cz * cx + szsy * sx;
    R[1][2] = cz * -sx + szsy * cx;
    R[2][0] = -sy;
    R[2][1] = cy * sx;
    R[2][2] = cy * cx;
}

void uvms_rot_rpy(const double rpy[3], uvms_mat3 R)
{
    rot_rpy_sc(cos(rpy[0]), sin(rpy[0]), cos(rpy[1]), sin(rpy[1]), cos(rpy[2]), sin(rpy[2]), R);
}

/* rot_axis: 1 + sin(angle) K + (1 - cos(angle)) K K with K = skew(axis), written out with the
 * zero entries of K dropped from the sums (K K's entries are the same products, in the same
 * order, as the generic 3x3 product's nonzero terms) */
void uvms_rot_axis(const double axis[3], double angle, uvms_mat3 R)
{
    double x = axis[0], y = axis[1], z = axis[2];
    double s = sin(angle), c1 = 1.0 - cos(angle);
    /* K = [[0, -z, y], [z, 0, -x], [-y, x, 0]] */
    double k00 = -z * z + y * -y, k01 = y * x, k02 = -z * -x;
    double k10 = -x * -y, k11 = z * -z + -x * x, k12 = z * y;
    double k20 = x * z, k21 = -y * -z, k22 = -y * y + x * -x;
    R[0][0] = 1.0 + c1 * k00;
    R[0][1] = s * -z + c1 * k01;
    R[0][2] = s * y + c1 * k02;
    R[1][0] = s * z + c1 * k10;
    R[1][1] = 1.0 + c1 * k11;
    R[1][2] = s * -x + c1 * k12;
    R[2][0] = s * -y + c1 * k20;
    R[2][1] = s * x + c1 * k21;
    R[2][2] = 1.0 + c1 * k22;
}

/* T_Theta, its inverse and its derivative from the sines and cosines (kinematics.T_theta, T_theta_inv,
 * T_theta_dot); the angle forms below compute them and call these */
static void T_theta_sc(double cp, double sp, double ct, double tt, uvms_mat3 T)
{
    T[0][0] = 1.0; T[0][1] = sp * tt; T[0][2] = cp * tt;
    T[1][0] = 0.0; T[1][1] = cp;      T[1][2] = -sp;
    T[2][0] = 0.0; T[2][1] = sp / ct; T[2][2] = cp / ct;
}

static void T_theta_inv_sc(double cp, double sp, double ct, double st, uvms_mat3 T)
{
    T[0][0] = 1.0; T[0][1] = 0.0;  T[0][2] = -st;
    T[1][0] = 0.0; T[1][1] = cp;   T[1][2] = ct * sp;
    T[2][0] = 0.0; T[2][1] = -sp;  T[2][2] = ct * cp;
}

static void T_theta_dot_sc(double cp, double sp, double ct, double st, double tt, double phidot,
                           double thetadot, uvms_mat3 T)
{
    double sec2 = 1.0 / (ct * ct);
    T[0][0] = 0.0;
    T[0][1] = cp * tt * phidot + sp * sec2 * thetadot;
    T[0][2] = -sp * tt * phidot + cp * sec2 * thetadot;
    T[1][0] = 0.0;
    T[1][1] = -sp * phidot;
    T[1][2] = -cp * phidot;
    T[2][0] = 0.0;
    T[2][1] = cp / ct * phidot + sp * st * sec2 * thetadot;
    T[2][2] = -sp / ct * phidot + cp * st * sec2 * thetadot;
}

void uvms_T_theta(double phi, double theta, uvms_mat3 T)
{
    T_theta_sc(cos(phi), sin(phi), cos(theta), tan(theta), T);
}

void uvms_T_theta_inv(double phi, double theta, uvms_mat3 T)
{
    T_theta_inv_sc(cos(phi), sin(phi), cos(theta), sin(theta), T);
}

void uvms_T_theta_dot(double phi, double theta, double phidot, double thetadot, uvms_mat3 T)
{
    T_theta_dot_sc(cos(phi), sin(phi), cos(theta), sin(theta), tan(theta), phidot, thetadot, T);
}

/* R_nb and T_Theta from the angles' cosines c and sines s: R bitwise uvms_rot_rpy's (for c, s =
 * cos, sin of rpy), T uvms_T_theta's up to rounding (tan(theta) as sin(theta) / cos(theta)) */
void uvms_rot_rpy_T_sc(const double c[3], const double s[3], uvms_mat3 R, uvms_mat3 T)
{
    rot_rpy_sc(c[0], s[0], c[1], s[1], c[2], s[2], R);
    T_theta_sc(c[0], s[0], c[1], s[1] / c[1], T);
}

void uvms_attitude_of(const double eta[6], uvms_attitude *a)
{
    a->cphi = cos(eta[3]);
    a->sphi = sin(eta[3]);
    a->cth = cos(eta[4]);
    a->sth = sin(eta[4]);
    a->tth = a->sth / a->cth; /* tan(theta), up to rounding */
    a->cpsi = cos(eta[5]);
    a->spsi = sin(eta[5]);
    rot_rpy_sc(a->cphi, a->sphi, a->cth, a->sth, a->cpsi, a->spsi, a->R);
    T_theta_sc(a->cphi, a->sphi, a->cth, a->tth, a->T);
    T_theta_inv_sc(a->cphi, a->sphi, a->cth, a->sth, a->Ti);
}

/* J_k_dot's two blocks: R_nb S(omega) and d/dt T_Theta at thetadot = T_Theta omega */
void uvms_attitude_dot(const uvms_attitude *a, const double omega[3], uvms_mat3 RS, uvms_mat3 Td)
{
    uvms_mat3 S;
    double thetadot[3];
    uvms_mat3_vec(a->T, omega, thetadot);
    uvms_skew(omega, S);
    uvms_mat3_mul(a->R, S, RS);
    T_theta_dot_sc(a->cphi, a->sphi, a->cth, a->sth, a->tth, thetadot[0], thetadot[1], Td);
}

static void zero_n(int n, double (*J)[UVMS_MAX_N], int identity)
{
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) J[i][j] = (identity && i == j) ? 1.0 : 0.0;
}

void uvms_J_k(const double eta[6], int m, double (*J)[UVMS_MAX_N])
{
    uvms_attitude a;
    uvms_attitude_of(eta, &a);
    zero_n(6 + m, J, 1);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            J[i][j] = a.R[i][j];
            J[3 + i][3 + j] = a.T[i][j];
        }
}

void uvms_J_k_inv(const double eta[6], int m, double (*J)[UVMS_MAX_N])
{
    uvms_attitude a;
    uvms_attitude_of(eta, &a);
    zero_n(6 + m, J, 1);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            J[i][j] = a.R[j][i];
            J[3 + i][3 + j] = a.Ti[i][j];
        }
}

void uvms_J_k_dot(const double eta[6], const double *zeta, int m, double (*J)[UVMS_MAX_N])
{
    uvms_attitude a;
    uvms_mat3 RS, Td;
    uvms_attitude_of(eta, &a);
    uvms_attitude_dot(&a, zeta + 3, RS, Td);
    zero_n(6 + m, J, 0);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            J[i][j] = RS[i][j];
            J[3 + i][3 + j] = Td[i][j];
        }
}

/* J_k x = [R_nb x[0:3]; T_Theta x[3:6]; x[6:]] and J_k^-1 x, J_k^T x, J_k^-T x by blocks: the same
 * products, summed in the same order, as the dense (6+m)^2 products (J_k @ x etc.) whose other
 * terms are exact zeros (or one times x[i]); x and y may not alias */
void uvms_J_k_vec(const uvms_attitude *a, int m, const double *x, double *y)
{
    uvms_mat3_vec(a->R, x, y);
    uvms_mat3_vec(a->T, x + 3, y + 3);
    for (int j = 0; j < m; j++) y[6 + j] = x[6 + j];
}

void uvms_J_k_inv_vec(const uvms_attitude *a, int m, const double *x, double *y)
{
    uvms_mat3_tvec(a->R, x, y);
    uvms_mat3_vec(a->Ti, x + 3, y + 3);
    for (int j = 0; j < m; j++) y[6 + j] = x[6 + j];
}

void uvms_J_k_tvec(const uvms_attitude *a, int m, const double *x, double *y)
{
    uvms_mat3_tvec(a->R, x, y);
    uvms_mat3_tvec(a->T, x + 3, y + 3);
    for (int j = 0; j < m; j++) y[6 + j] = x[6 + j];
}

void uvms_J_k_inv_tvec(const uvms_attitude *a, int m, const double *x, double *y)
{
    uvms_mat3_vec(a->R, x, y);
    uvms_mat3_tvec(a->Ti, x + 3, y + 3);
    for (int j = 0; j < m; j++) y[6 + j] = x[6 + j];
}

double uvms_wrap_angle(double a)
{
    /* numpy's float remainder: fmod, then shifted into the divisor's sign */
    const double two_pi = 2.0 * UVMS_PI;
    const double x = a + UVMS_PI;
    if (x > 0.0 && x < two_pi) return x - UVMS_PI; /* fmod(x, 2 pi) = x: the same result, no call */
    double r = fmod(x, two_pi);
    if (r != 0.0) {
        if (r < 0.0) r += two_pi;
    } else {
        r = 0.0;
    }
    return r - UVMS_PI;
}
