/*
 * currents.c - port of the pure functions of uvms_fmu/currents.py: the exact step of the bounded
 * first-order Gauss-Markov process and the current's NED velocity.
 *
 * The standard-normal draws are an argument. numpy's GaussMarkovCurrent draws them from
 * numpy.random.Generator(PCG64(seed)); an FMU uses its own seeded generator, which is not
 * bit-compatible with that stream (only the distribution is the same), so a C run reproduces a
 * numpy run's current exactly only when it is given the same draws.
 */
#include <math.h>

#include "uvms_internal.h"

double uvms_gauss_markov_std(double mu, double q, double h)
{
    double var;
    if (mu > 0.0)
        var = q * -expm1(-2.0 * mu * h) / (2.0 * mu);
    else
        var = q * h;
    return sqrt(var);
}

int uvms_gauss_markov_step(int n, const double *x, const double *mean, const double *mu, const double *q,
                           const double *lower, const double *upper, double h, const double *noise,
                           double *out, char *msg, size_t msg_len)
{
    int rc;
    uvms_msg_ok(msg, msg_len);
    /* one probe over every input (called once per plant step); the checks that name the
     * argument run only when it is not 0 */
    if (h * 0.0 + uvms_finite_probe(x, n) + uvms_finite_probe(mean, n) + uvms_finite_probe(mu, n) +
            uvms_finite_probe(q, n) + uvms_finite_probe(noise, n) != 0.0) {
        if ((rc = uvms_check_finite("h", &h, 1, msg, msg_len))) return rc;
        if ((rc = uvms_check_finite("x", x, n, msg, msg_len))) return rc;
        if ((rc = uvms_check_finite("mean", mean, n, msg, msg_len))) return rc;
        if ((rc = uvms_check_finite("mu", mu, n, msg, msg_len))) return rc;
        if ((rc = uvms_check_finite("q", q, n, msg, msg_len))) return rc;
        if ((rc = uvms_check_finite("noise", noise, n, msg, msg_len))) return rc;
    }
    if (!(h > 0.0)) return uvms_fail(UVMS_E_PARAM, msg, msg_len, "h = %g: must be > 0", h);
    for (int i = 0; i < n; i++) {
        if (isnan(lower[i]) || isnan(upper[i]))
            return uvms_fail(UVMS_E_NONFINITE, msg, msg_len, "bounds[%d]: must not be NaN", i);
        if (!(mu[i] >= 0.0)) return uvms_fail(UVMS_E_PARAM, msg, msg_len, "mu[%d] = %g: must be >= 0", i, mu[i]);
        if (!(q[i] >= 0.0)) return uvms_fail(UVMS_E_PARAM, msg, msg_len, "q[%d] = %g: must be >= 0", i, q[i]);
    }
    for (int i = 0; i < n; i++) {
        double phi = exp(-mu[i] * h);
        double dev = phi * (x[i] - mean[i]) + uvms_gauss_markov_std(mu[i], q[i], h) * noise[i];
        out[i] = uvms_clip(mean[i] + dev, lower[i], upper[i]);
    }
    return UVMS_OK;
}

void uvms_current_ned(double Vc, double alpha, double beta, double v[3])
{
    double ca = cos(alpha), sa = sin(alpha), cb = cos(beta), sb = sin(beta);
    v[0] = Vc * (ca * cb);
    v[1] = Vc * sb;
    v[2] = Vc * (sa * cb);
}
