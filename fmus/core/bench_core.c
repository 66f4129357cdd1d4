/*
 * bench_core.c - times the C core's controller step (and the plant's RK4 step) in a closed loop.
 * Not part of the core library (it has a main() and prints).
 *
 *   bench_core PARAMS.bin [N_STEPS [WARMUP]]
 *
 * PARAMS.bin is written by uvms_fmu.cparams.dump_params(path, params, gains, controller, h):
 *   char magic[8] = "UVMSDMP1"; uint32 sizeof(uvms_params); uint32 sizeof(uvms_gains);
 *   uvms_params; uvms_gains; int32 controller type; float64 h   (native layout and byte order).
 * The loop: the plant (same parameters) starts at rest at the arm's home pose, trimmed
 * (uvms_plant_trim) against a 0.1 m/s current; the reference is a
 * constant offset of the pose (+[0.5, -0.3, 0.2] m, +0.3 rad heading, +0.1 rad on every joint);
 * every step runs one controller step (dt = h) and one plant step of dt. Each call is timed on its
 * own (CLOCK_MONOTONIC; the cost of one clock read pair, printed as "clock overhead", is included);
 * after WARMUP untimed steps (default 100) prints per call the median, min, mean and p90 in ns, and
 * the median and min of the mean over batches of 100 consecutive calls:
 *   uvms_ctrl_step:  <median> ns/step (median), min <min>, mean <mean>, p90 <p90>; batches of 100: median <m>, min <m>
 *   uvms_plant_step: (the same)
 * (benchmarks/bench_c_core.py parses these lines.)
 */
#define _POSIX_C_SOURCE 199309L
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "uvms_core.h"

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double median_sorted(const double *t, long n) { return (n % 2) ? t[n / 2] : 0.5 * (t[n / 2 - 1] + t[n / 2]); }

#define BATCH 100 /* steps per batch of the batch statistics */

/* prints the per-call median, min, mean and p90 of t[0..n) (sorted in place), and the median and
 * min of the means of consecutive batches of BATCH calls (like a timer around a loop of calls) */
static void report(const char *name, double *t, long n)
{
    double sum = 0.0, bmed = 0.0, bmin = 0.0;
    long nb = n / BATCH;
    double *bm = (nb > 0) ? malloc((size_t)nb * sizeof *bm) : NULL;
    for (long i = 0; i < n; i++) sum += t[i];
    if (bm) {
        for (long b = 0; b < nb; b++) {
            double s = 0.0;
            for (long i = 0; i < BATCH; i++) s += t[b * BATCH + i];
            bm[b] = s / BATCH;
        }
        qsort(bm, (size_t)nb, sizeof *bm, cmp_double);
        bmed = median_sorted(bm, nb);
        bmin = bm[0];
        free(bm);
    }
    qsort(t, (size_t)n, sizeof *t, cmp_double);
    printf("%-16s %.0f ns/step (median), min %.0f, mean %.0f, p90 %.0f", name, median_sorted(t, n), t[0],
           sum / (double)n, t[(long)(0.9 * (double)(n - 1))]);
    if (nb > 0) printf("; batches of %d: median %.0f, min %.0f", BATCH, bmed, bmin);
    printf("\n");
}

static int read_exact(FILE *fh, void *dst, size_t size)
{
    return fread(dst, 1, size, fh) == size;
}

int main(int argc, char **argv)
{
    uvms_params p;
    uvms_gains g;
    uvms_ctrl c;
    uvms_ctrl_state s;
    uvms_plant_model pm;
    uvms_plant_state x;
    uvms_ctrl_input in;
    uvms_ctrl_output out;
    char magic[8], msg[256];
    uint32_t sp, sg;
    int32_t type;
    double h;
    if (argc < 2) {
        fprintf(stderr, "usage: %s PARAMS.bin [N_STEPS]\n", argv[0]);
        return 2;
    }
    long n_steps = (argc > 2) ? strtol(argv[2], NULL, 10) : 10000;
    long warmup = (argc > 3) ? strtol(argv[3], NULL, 10) : 100;
    if (n_steps < 1) n_steps = 1;
    if (warmup < 0) warmup = 0;
    FILE *fh = fopen(argv[1], "rb");
    if (!fh) {
        fprintf(stderr, "bench_core: cannot open %s\n", argv[1]);
        return 2;
    }
    int ok = read_exact(fh, magic, 8) && memcmp(magic, "UVMSDMP1", 8) == 0 && read_exact(fh, &sp, 4) &&
             read_exact(fh, &sg, 4);
    if (!ok || sp != sizeof p || sg != sizeof g) {
        fprintf(stderr, "bench_core: %s is not a parameter dump of this build (sizes %u/%zu, %u/%zu)\n",
                argv[1], (unsigned)sp, sizeof p, (unsigned)sg, sizeof g);
        fclose(fh);
        return 2;
    }
    ok = read_exact(fh, &p, sizeof p) && read_exact(fh, &g, sizeof g) && read_exact(fh, &type, 4) &&
         read_exact(fh, &h, 8);
    fclose(fh);
    if (!ok) {
        fprintf(stderr, "bench_core: %s is truncated\n", argv[1]);
        return 2;
    }
    uvms_plant_switches sw = {1, 1, 1};
    int rc = uvms_ctrl_init(&p, &g, type, h, &c, &s, msg, sizeof msg);
    if (!rc) rc = uvms_plant_init(&p, sw, &pm, msg, sizeof msg);
    if (rc) {
        fprintf(stderr, "bench_core: init failed (%d): %s\n", rc, msg);
        return 1;
    }
    int m = p.m, n = 6 + m;
    memset(&x, 0, sizeof x);
    memset(&in, 0, sizeof in);
    for (int j = 0; j < m; j++) x.q[j] = p.home[j];
    const double v_c[3] = {0.1, 0.05, 0.0};
    if ((rc = uvms_plant_trim(&pm, x.eta, x.q, v_c, x.c_act, msg, sizeof msg))) {
        fprintf(stderr, "bench_core: trim failed (%d): %s\n", rc, msg);
        return 1;
    }
    const double offset[6] = {0.5, -0.3, 0.2, 0.0, 0.0, 0.3};
    for (int i = 0; i < 6; i++) in.xi_d[i] = x.eta[i] + offset[i];
    for (int j = 0; j < m; j++) in.xi_d[6 + j] = x.q[j] + 0.1;
    double *t_ctrl = malloc((size_t)n_steps * sizeof *t_ctrl), *t_plant = malloc((size_t)n_steps * sizeof *t_plant);
    if (!t_ctrl || !t_plant) {
        fprintf(stderr, "bench_core: out of memory\n");
        return 1;
    }
    for (long k = -warmup; k < n_steps; k++) {
        memcpy(in.eta, x.eta, sizeof x.eta);
        memcpy(in.nu, x.nu, sizeof x.nu);
        memcpy(in.q, x.q, sizeof x.q);
        memcpy(in.qdot, x.qd, sizeof x.qd);
        double t0 = now_ns();
        rc = uvms_ctrl_step(&c, &s, &in, h, &out, msg, sizeof msg);
        double t1 = now_ns();
        if (rc) {
            fprintf(stderr, "bench_core: controller step %ld failed (%d): %s\n", k, rc, msg);
            return 1;
        }
        rc = uvms_plant_step(&pm, &x, h, out.esc, out.tau_q, v_c, msg, sizeof msg);
        double t2 = now_ns();
        if (rc) {
            fprintf(stderr, "bench_core: plant step %ld failed (%d): %s\n", k, rc, msg);
            return 1;
        }
        if (k >= 0) {
            t_ctrl[k] = t1 - t0;
            t_plant[k] = t2 - t1;
        }
    }
    double err = 0.0;
    for (int i = 0; i < n; i++) err += out.e[i] * out.e[i];
    double t_clock = 1e300;
    for (int i = 0; i < 1000; i++) {
        double a = now_ns(), b = now_ns();
        if (b - a < t_clock) t_clock = b - a;
    }
    printf("controller type %d, m = %d, n_thr = %d, h = %g s, %ld steps\n", (int)type, m, p.n_thr, h, n_steps);
    report("uvms_ctrl_step:", t_ctrl, n_steps);
    report("uvms_plant_step:", t_plant, n_steps);
    printf("clock overhead %.0f ns (min of a clock read pair, included above)\n", t_clock);
    printf("final |e|^2 = %.6g\n", err);
    free(t_ctrl);
    free(t_plant);
    return 0;
}
