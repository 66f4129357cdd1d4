/*
 * cosim_loop.c - the inner loop of uvms_fmu.cosim.run in C: the same FMI calls in the same order as
 * the Python loop (Gauss-Seidel: planner + plant outputs -> controller -> plant), on FMU instances
 * that fmpy instantiated and initialised. Python runs it between scenario events (thruster
 * failures, payload changes), which it applies itself. Not part of any FMU; compiled on first use by
 * uvms_fmu/native/__init__.py. Only FMI's function-pointer signatures are used (no FMI headers).
 *
 * Per step k (t = k dt), into row r of the log buffer (r = k / le when k % le == 0, else the scratch
 * row n_log; on those unlogged steps each get reads only its first n_short values, what the next
 * call needs):
 *   planner.get(p_vr -> row + o_p); plant.get(q_vr -> row + o_q); ctrl.set(c_vr <- row + o_ci);
 *   ctrl.doStep(t, dt); ctrl.get(cg_vr -> row + o_co); if k == n_steps: stop;
 *   plant.set(qs_vr <- row + o_qs); plant.doStep(t, dt); planner.doStep(t, dt).
 * Returns 0, or the failing call (1..8, in the order above) with its FMI status in bits 8..15; the
 * step of the failure is written to *k_fail.
 */
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#if defined(_WIN32)
#define UVMS_EXPORT __declspec(dllexport)
#else
#define UVMS_EXPORT __attribute__((visibility("default")))
#endif

typedef int (*get2_fn)(void *, const uint32_t *, size_t, double *);
typedef int (*set2_fn)(void *, const uint32_t *, size_t, const double *);
typedef int (*step2_fn)(void *, double, double, int);
typedef int (*get3_fn)(void *, const uint32_t *, size_t, double *, size_t);
typedef int (*set3_fn)(void *, const uint32_t *, size_t, const double *, size_t);
typedef int (*step3_fn)(void *, double, double, bool, bool *, bool *, bool *, double *); /* fmi3Boolean: bool */

typedef struct {
    void *c;     /* the instance */
    void *get;   /* fmi2GetReal / fmi3GetFloat64 */
    void *set;   /* fmi2SetReal / fmi3SetFloat64 */
    void *step;  /* fmi2DoStep / fmi3DoStep */
} uvms_fmu_calls;

typedef struct {
    const uint32_t *vr;
    size_t n;
    size_t offset;  /* in doubles, within a row */
    size_t n_short; /* the values read on a step that is not logged (a prefix of vr) */
} uvms_io;

#define FAIL(call, st) do { *k_fail = k; return (call) | ((st) << 8); } while (0)

UVMS_EXPORT int uvms_cosim_loop(int fmi, const uvms_fmu_calls *planner, const uvms_fmu_calls *ctrl,
                                const uvms_fmu_calls *plant, const uvms_io *p_get, const uvms_io *q_get,
                                const uvms_io *c_set, const uvms_io *c_get, const uvms_io *q_set,
                                double *buf, size_t row_len, long le, long n_log, long n_steps, long k0,
                                long k1, double dt, long *k_fail)
{
    int st;
    for (long k = k0; k < k1 && k <= n_steps; k++) {
        double t = (double)k * dt;
        const int logged = k % le == 0;
        double *row = buf + (size_t)(logged ? k / le : n_log) * row_len;
        const size_t np = logged ? p_get->n : p_get->n_short, nq = logged ? q_get->n : q_get->n_short;
        const size_t nc = logged ? c_get->n : c_get->n_short;
        if (fmi == 2) {
            if ((st = ((get2_fn)planner->get)(planner->c, p_get->vr, np, row + p_get->offset)) > 1) FAIL(1, st);
            if ((st = ((get2_fn)plant->get)(plant->c, q_get->vr, nq, row + q_get->offset)) > 1) FAIL(2, st);
            if ((st = ((set2_fn)ctrl->set)(ctrl->c, c_set->vr, c_set->n, row + c_set->offset)) > 1) FAIL(3, st);
            if ((st = ((step2_fn)ctrl->step)(ctrl->c, t, dt, 1)) > 1) FAIL(4, st);
            if ((st = ((get2_fn)ctrl->get)(ctrl->c, c_get->vr, nc, row + c_get->offset)) > 1) FAIL(5, st);
            if (k == n_steps) break;
            if ((st = ((set2_fn)plant->set)(plant->c, q_set->vr, q_set->n, row + q_set->offset)) > 1) FAIL(6, st);
            if ((st = ((step2_fn)plant->step)(plant->c, t, dt, 1)) > 1) FAIL(7, st);
            if ((st = ((step2_fn)planner->step)(planner->c, t, dt, 1)) > 1) FAIL(8, st);
        } else {
            bool ev = false, term = false, early = false;
            double last = 0.0;
            if ((st = ((get3_fn)planner->get)(planner->c, p_get->vr, np, row + p_get->offset, np)) > 1)
                FAIL(1, st);
            if ((st = ((get3_fn)plant->get)(plant->c, q_get->vr, nq, row + q_get->offset, nq)) > 1)
                FAIL(2, st);
            if ((st = ((set3_fn)ctrl->set)(ctrl->c, c_set->vr, c_set->n, row + c_set->offset, c_set->n)) > 1)
                FAIL(3, st);
            if ((st = ((step3_fn)ctrl->step)(ctrl->c, t, dt, true, &ev, &term, &early, &last)) > 1) FAIL(4, st);
            if ((st = ((get3_fn)ctrl->get)(ctrl->c, c_get->vr, nc, row + c_get->offset, nc)) > 1)
                FAIL(5, st);
            if (k == n_steps) break;
            if ((st = ((set3_fn)plant->set)(plant->c, q_set->vr, q_set->n, row + q_set->offset, q_set->n)) > 1)
                FAIL(6, st);
            if ((st = ((step3_fn)plant->step)(plant->c, t, dt, true, &ev, &term, &early, &last)) > 1) FAIL(7, st);
            if ((st = ((step3_fn)planner->step)(planner->c, t, dt, true, &ev, &term, &early, &last)) > 1) FAIL(8, st);
        }
    }
    return 0;
}
