/*
 * fmu_common.c - instance, state machine, logging, variable access, FMU states and the
 * co-simulation step shared by the FMI 2 and FMI 3 adapters (see fmu_common.h).
 */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmu_common.h"

const char *const fmu_log_category_names[FMU_LOG_N] = {
    "logEvents", "logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal"};

#define LOG_ALL ((1u << FMU_LOG_N) - 1u)
#define LOG_DEFAULT ((1u << FMU_LOG_ERROR) | (1u << FMU_LOG_FATAL))

static const char *const state_names_fmi2[FMU_N_STATES] = {
    "Instantiated", "InitializationMode", "StepComplete", "Terminated", "Error", "Fatal"};
static const char *const state_names_fmi3[FMU_N_STATES] = {
    "Instantiated", "InitializationMode", "StepMode", "Terminated", "Error", "Fatal"};

static const char *const type_names[3] = {"Real", "Integer", "Boolean"};
static const char *const causality_names[5] = {"parameter", "input", "output", "local",
                                               "independent"};

static const char *state_name(const FmuInstance *inst, unsigned state)
{
    const char *const *names = inst->fmi_version == 2 ? state_names_fmi2 : state_names_fmi3;
    for (int i = 0; i < FMU_N_STATES; i++)
        if (state == (1u << i)) return names[i];
    return "?";
}

/* ------------------------------------------------------------------------------ logging */
void fmu_log(const FmuInstance *inst, FmuStatus status, FmuLogCategory cat, const char *fmt, ...)
{
    if (!inst || !inst->logger || !(inst->log_mask & (1u << cat))) return;
    char buf[2048];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    inst->logger(inst, status, fmu_log_category_names[cat], buf);
}

static FmuStatus fail(FmuInstance *inst, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;

/* log an error (category logStatusError) and return FMU_ERROR */
static FmuStatus fail(FmuInstance *inst, const char *fmt, ...)
{
    if (inst && inst->logger && (inst->log_mask & (1u << FMU_LOG_ERROR))) {
        char buf[2048];
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(buf, sizeof buf, fmt, ap);
        va_end(ap);
        inst->logger(inst, FMU_ERROR, fmu_log_category_names[FMU_LOG_ERROR], buf);
    }
    return FMU_ERROR;
}

static FmuStatus report(FmuInstance *inst, FmuStatus st, const char *where, const char *msg)
{
    if (st == FMU_OK && msg[0])
        fmu_log(inst, st, FMU_LOG_EVENTS, "%s: %s", where, msg);
    else if (st == FMU_WARNING)
        fmu_log(inst, st, FMU_LOG_WARNING, "%s: %s", where, msg);
    else if (st == FMU_DISCARD)
        fmu_log(inst, st, FMU_LOG_DISCARD, "%s: %s", where, msg);
    else if (st >= FMU_ERROR)
        fail(inst, "%s: %s", where, msg);
    return st;
}

FmuStatus fmu_set_debug_logging(FmuInstance *inst, int on, size_t n, const char *const categories[])
{
    if (n == 0) {
        inst->log_mask = on ? LOG_ALL : 0u;
        return FMU_OK;
    }
    if (!categories) return fail(inst, "SetDebugLogging: %zu categories but no array", n);
    FmuStatus st = FMU_OK;
    for (size_t i = 0; i < n; i++) {
        unsigned bits = 0;
        const char *c = categories[i] ? categories[i] : "";
        if (strcmp(c, "logAll") == 0) bits = LOG_ALL;
        for (int k = 0; k < FMU_LOG_N; k++)
            if (strcmp(c, fmu_log_category_names[k]) == 0) bits = 1u << k;
        if (!bits) {
            fmu_log(inst, FMU_WARNING, FMU_LOG_WARNING,
                    "SetDebugLogging: unknown log category '%s': expected logAll, logEvents, "
                    "logStatusWarning, logStatusDiscard, logStatusError or logStatusFatal", c);
            st = FMU_WARNING;
            continue;
        }
        inst->log_mask = on ? (inst->log_mask | bits) : (inst->log_mask & ~bits);
    }
    return st;
}

/* ------------------------------------------------------------------------------ instance */
FmuInstance *fmu_instantiate(const char *name, const char *token, int fmi_version, int logging_on,
                             FmuLogger logger, const void *cb_data, void (*cb_fn)(void), void *env)
{
    FmuInstance *inst = calloc(1, sizeof *inst);
    if (!inst) return NULL;
    const char *nm = name ? name : "";
    inst->name = malloc(strlen(nm) + 1);
    if (!inst->name) {
        free(inst);
        return NULL;
    }
    strcpy(inst->name, nm);
    inst->fmi_version = fmi_version;
    inst->logger = logger;
    inst->cb_data = cb_data;
    inst->cb_fn = cb_fn;
    inst->env = env;
    inst->log_mask = logging_on ? LOG_ALL : LOG_DEFAULT;
    if (!token || strcmp(token, INSTANTIATION_TOKEN) != 0) {
        fail(inst, "Instantiate: expected the instantiation token %s of %s but was %s",
             INSTANTIATION_TOKEN, MODEL_IDENTIFIER_STRING, token ? token : "NULL");
        fmu_free(inst);
        return NULL;
    }
    fmu_start_values(&inst->s.d);
    for (unsigned vr = 0; vr < N_VARIABLES; vr++) {
        int o = fmu_real_get_offset[vr];
        if (o < 0) o = -1; /* not a Real */
#ifdef MODEL_LAZY_OUTPUTS
        else if (MODEL_LAZY_VR(vr)) o = -2 - o; /* a lazy output */
#endif
        inst->get_off[vr] = o;
    }
    inst->s.state = FMU_ST_INSTANTIATED;
    fmu_log(inst, FMU_OK, FMU_LOG_EVENTS, "Instantiate: %s %s (FMI %d)", MODEL_IDENTIFIER_STRING,
            INSTANTIATION_TOKEN, fmi_version);
    return inst;
}

void fmu_free(FmuInstance *inst)
{
    if (!inst) return;
    free(inst->name);
    free(inst);
}

int fmu_enter(FmuInstance *inst, const char *fn, unsigned allowed)
{
    if (!inst) return 0;
    if (inst->s.state & allowed) return 1;
    char expected[256] = "";
    size_t len = 0;
    for (int i = 0; i < FMU_N_STATES; i++) {
        if (!(allowed & (1u << i))) continue;
        int w = snprintf(expected + len, sizeof expected - len, "%s%s", len ? " or " : "",
                         state_name(inst, 1u << i));
        if (w < 0 || (size_t)w >= sizeof expected - len) break;
        len += (size_t)w;
    }
    fail(inst, "%s: expected state %s but was %s", fn, len ? expected : "(none)",
         state_name(inst, inst->s.state));
    return 0;
}

/* ------------------------------------------------------------------------------ life cycle */
FmuStatus fmu_enter_initialization(FmuInstance *inst, double start, int stop_defined, double stop)
{
    if (!isfinite(start))
        return fail(inst, "EnterInitializationMode: startTime = %g: expected a finite number", start);
    inst->start_time = start;
    inst->stop_defined = stop_defined;
    inst->stop_time = stop;
    inst->s.d.time = start;
    inst->s.state = FMU_ST_INITIALIZATION;
    fmu_log(inst, FMU_OK, FMU_LOG_EVENTS, "EnterInitializationMode at t = %g", start);
    return FMU_OK;
}

static double *real_at(ModelData *d, unsigned vr) { return (double *)((char *)d + fmu_vars[vr].offset); }
static int *int_at(ModelData *d, unsigned vr) { return (int *)((char *)d + fmu_vars[vr].offset); }

/* the generic parameter checks: every Real parameter finite, the table's rules */
static FmuStatus check_parameters(FmuInstance *inst)
{
    for (unsigned vr = 0; vr < N_VARIABLES; vr++) {
        const FmuVar *v = &fmu_vars[vr];
        if (v->type != FMU_REAL || v->causality != FMU_PARAMETER) continue;
        double x = *real_at(&inst->s.d, vr);
        if (!isfinite(x))
            return fail(inst, "ExitInitializationMode: parameter '%s' = %g: expected a finite number",
                        v->name, x);
        if (v->rule == FMU_RULE_POSITIVE && !(x > 0))
            return fail(inst, "ExitInitializationMode: parameter '%s' = %g: expected > 0", v->name, x);
        if (v->rule == FMU_RULE_NONNEG && !(x >= 0))
            return fail(inst, "ExitInitializationMode: parameter '%s' = %g: expected >= 0", v->name, x);
    }
    return FMU_OK;
}

/* 0 if every double at the n offsets is finite, else NaN: one add per value in two sums, as the
 * core's uvms_finite_probe (uvms_internal.h) does over an array; one flat pass over the generated
 * offsets (the Real inputs and outputs are many short runs, e.g. q[0..m) of q[UVMS_MAX_JOINTS],
 * where a probe per run costs more in loop set-up than in adds) */
static double offsets_probe(const char *base, const size_t *off, unsigned n)
{
    double s0 = 0.0, s1 = 0.0;
    unsigned i = 0;
    for (; i + 1 < n; i += 2) {
        s0 += *(const double *)(base + off[i]);
        s1 += *(const double *)(base + off[i + 1]);
    }
    if (i < n) s0 += *(const double *)(base + off[i]);
    return (s0 + s1) * 0.0;
}

/* every Real input (or output) finite. The message's context is `where`, or "DoStep at t = <t>"
 * when where is NULL, formatted on failure only (doStep is a hot path: one add per value, the
 * element-wise pass only after a probe that is not 0) */
static FmuStatus check_finite(FmuInstance *inst, FmuCausality causality, const char *where, double t)
{
    const unsigned *vrs = causality == FMU_INPUT ? fmu_real_inputs : fmu_real_outputs;
    const size_t *off = causality == FMU_INPUT ? fmu_real_inputs_offset : fmu_real_outputs_offset;
    const unsigned n = causality == FMU_INPUT ? N_REAL_INPUTS : N_REAL_OUTPUTS; /* (= fmu_real_*_count) */
    const char *base = (const char *)&inst->s.d;
    if (offsets_probe(base, off, n) == 0.0)
        return FMU_OK;
    for (unsigned i = 0; i < n; i++) {
        double x = *(const double *)(base + off[i]);
        if (!isfinite(x)) {
            char buf[96];
            if (!where) {
                snprintf(buf, sizeof buf, "DoStep at t = %.17g", t);
                where = buf;
            }
            return fail(inst, "%s: %s '%s' = %g: expected a finite number", where,
                        causality_names[causality], fmu_vars[vrs[i]].name, x);
        }
    }
    return FMU_OK;
}

FmuStatus fmu_exit_initialization(FmuInstance *inst)
{
    FmuStatus st = check_parameters(inst);
    if (st == FMU_OK) st = check_finite(inst, FMU_INPUT, "ExitInitializationMode", 0.0);
    if (st == FMU_OK) {
        inst->msg[0] = '\0';
        memset(&inst->s.core, 0, sizeof inst->s.core);
        st = report(inst, model_initialize(&inst->s.d, &inst->s.core, inst->msg, sizeof inst->msg),
                    "ExitInitializationMode", inst->msg);
    }
    if (st < FMU_ERROR) st = fmu_worst(st, check_finite(inst, FMU_OUTPUT, "ExitInitializationMode", 0.0));
    if (st >= FMU_ERROR) {
        inst->s.state = FMU_ST_ERROR;
        return st;
    }
    inst->s.ready = 1;
    inst->s.state = FMU_ST_STEP;
    fmu_log(inst, FMU_OK, FMU_LOG_EVENTS, "ExitInitializationMode: initialised at t = %g",
            inst->s.d.time);
    return st;
}

static const char *step_where(char *buf, size_t len, double t)
{
    if (!buf[0]) snprintf(buf, len, "DoStep at t = %.17g", t);
    return buf;
}

FmuStatus fmu_do_step(FmuInstance *inst, double t, double dt)
{
    FmuStatus st = FMU_OK;
    char where[96];
    where[0] = '\0';
    if (!isfinite(t))
        st = fail(inst, "DoStep: currentCommunicationPoint = %g: expected a finite number", t);
    else if (!(dt > 0) || !isfinite(dt))
        st = fail(inst, "%s: communicationStepSize = %g: expected a finite number > 0",
                  step_where(where, sizeof where, t), dt);
    if (st == FMU_OK) st = check_finite(inst, FMU_INPUT, NULL, t);
    if (st == FMU_OK) {
        inst->msg[0] = '\0';
        inst->s.d.time = t;
        FmuStatus ms = model_step(&inst->s.d, &inst->s.core, t, dt, inst->msg, sizeof inst->msg);
        if (ms != FMU_OK || inst->msg[0])
            st = report(inst, ms, step_where(where, sizeof where, t), inst->msg);
    }
    if (st < FMU_ERROR) st = fmu_worst(st, check_finite(inst, FMU_OUTPUT, NULL, t));
    if (st >= FMU_ERROR) {
        inst->s.state = FMU_ST_ERROR;
        return st;
    }
    inst->s.d.time = t + dt;
    return st;
}

FmuStatus fmu_terminate(FmuInstance *inst)
{
    inst->s.state = FMU_ST_TERMINATED;
    fmu_log(inst, FMU_OK, FMU_LOG_EVENTS, "Terminate at t = %g", inst->s.d.time);
    return FMU_OK;
}

FmuStatus fmu_reset(FmuInstance *inst)
{
    memset(&inst->s, 0, sizeof inst->s);
    fmu_start_values(&inst->s.d);
    inst->s.state = FMU_ST_INSTANTIATED;
    inst->start_time = inst->stop_time = 0.0;
    inst->stop_defined = 0;
    fmu_log(inst, FMU_OK, FMU_LOG_EVENTS, "Reset: back to the start values");
    return FMU_OK;
}

/* ------------------------------------------------------------------------------ variables */
static FmuStatus lookup(FmuInstance *inst, const char *fn, unsigned vr, FmuType type)
{
    if (vr >= N_VARIABLES)
        return fail(inst, "%s: unknown value reference %u (%s has 0..%d)", fn, vr,
                    MODEL_IDENTIFIER_STRING, N_VARIABLES - 1);
    if (fmu_vars[vr].type != type)
        return fail(inst, "%s: variable '%s' (value reference %u) is %s, not %s", fn,
                    fmu_vars[vr].name, vr, type_names[fmu_vars[vr].type], type_names[type]);
    return FMU_OK;
}

static FmuStatus settable(FmuInstance *inst, const char *fn, unsigned vr)
{
    const FmuVar *v = &fmu_vars[vr];
    if (v->causality == FMU_OUTPUT || v->causality == FMU_LOCAL || v->causality == FMU_INDEPENDENT
        || v->variability == FMU_CONSTANT)
        return fail(inst, "%s: variable '%s' (value reference %u) is %s%s: it cannot be set", fn,
                    v->name, vr, v->variability == FMU_CONSTANT ? "a constant " : "an ",
                    causality_names[v->causality]);
    if (v->causality == FMU_PARAMETER && v->variability == FMU_FIXED
        && !(inst->s.state & (FMU_ST_INSTANTIATED | FMU_ST_INITIALIZATION)))
        return fail(inst, "%s: parameter '%s' (value reference %u) is fixed: it can be set in "
                    "Instantiated or InitializationMode only, the FMU is in %s", fn, v->name, vr,
                    state_name(inst, inst->s.state));
    return FMU_OK;
}

#ifdef MODEL_LAZY_OUTPUTS
/* compute the lazy output vr's group (model_refresh), the message naming vr on failure */
static FmuStatus refresh(FmuInstance *inst, unsigned vr)
{
    char where[96];
    inst->msg[0] = '\0';
    FmuStatus st = model_refresh(&inst->s.d, &inst->s.core, vr, inst->msg, sizeof inst->msg);
    if (st != FMU_OK || inst->msg[0]) {
        snprintf(where, sizeof where, "GetReal '%s' at t = %.17g", fmu_vars[vr].name, inst->s.d.time);
        st = report(inst, st, where, inst->msg);
    }
    if (st >= FMU_ERROR) inst->s.state = FMU_ST_ERROR;
    return st;
}
#endif

FmuStatus fmu_get_real(FmuInstance *inst, unsigned vr, double *value)
{
    FmuStatus st = lookup(inst, "GetReal", vr, FMU_REAL);
#ifdef MODEL_LAZY_OUTPUTS
    if (st == FMU_OK && model_output_stale(&inst->s.core, vr) && (st = refresh(inst, vr)) >= FMU_ERROR)
        return st;
#endif
    if (st < FMU_ERROR) *value = *real_at(&inst->s.d, vr);
    return st;
}

/* GetReal / SetReal of n values: one pass that copies while every value reference is a Real in
 * range (and, for a set, an input: settable in any state but Terminated and Error, which the state
 * machine already excludes), computing a stale lazy output's group when it comes; at the first
 * value reference that is not, the rest goes through fmu_get_real / fmu_set_real, which check and
 * name the variable. The result is the element-wise loop's, in ~8 instructions per value instead
 * of ~40 (a get: one range check and one test of inst->get_off per value). */
FmuStatus fmu_get_reals(FmuInstance *inst, const unsigned *vr, size_t n, double *value)
{
    const char *base = (const char *)&inst->s.d;
    const int *tab = inst->get_off;
    FmuStatus worst = FMU_OK;
    size_t i = 0;
    for (; i < n; i++) {
        unsigned r = vr[i];
        int o;
        if (r >= N_VARIABLES) break;
        if ((o = tab[r]) < 0) {
            if (o == -1) break; /* not a Real */
            o = -2 - o;         /* a lazy output */
#ifdef MODEL_LAZY_OUTPUTS
            if (model_output_stale(&inst->s.core, r)) {
                FmuStatus st = refresh(inst, r);
                if (st >= FMU_ERROR) return st;
                worst = fmu_worst(worst, st);
            }
#endif
        }
        value[i] = *(const double *)(base + o);
    }
    for (; i < n; i++) {
        FmuStatus st = fmu_get_real(inst, vr[i], &value[i]);
        if (st >= FMU_ERROR) return st;
        worst = fmu_worst(worst, st);
    }
    return worst;
}

FmuStatus fmu_set_reals(FmuInstance *inst, const unsigned *vr, size_t n, const double *value)
{
    char *base = (char *)&inst->s.d;
    size_t i = 0;
    for (; i < n; i++) {
        unsigned r = vr[i];
        int o;
        if (r >= N_VARIABLES || (o = fmu_real_set_offset[r]) < 0) break;
        *(double *)(base + o) = value[i];
    }
    for (; i < n; i++) {
        FmuStatus st = fmu_set_real(inst, vr[i], value[i]);
        if (st != FMU_OK) return st;
    }
    return FMU_OK;
}

FmuStatus fmu_get_int(FmuInstance *inst, unsigned vr, FmuType type, int *value)
{
    FmuStatus st = lookup(inst, type == FMU_BOOLEAN ? "GetBoolean" : "GetInteger", vr, type);
    if (st == FMU_OK) *value = *int_at(&inst->s.d, vr);
    return st;
}

FmuStatus fmu_set_real(FmuInstance *inst, unsigned vr, double value)
{
    FmuStatus st = lookup(inst, "SetReal", vr, FMU_REAL);
    if (st == FMU_OK) st = settable(inst, "SetReal", vr);
    if (st == FMU_OK) *real_at(&inst->s.d, vr) = value;
    return st;
}

FmuStatus fmu_set_int(FmuInstance *inst, unsigned vr, FmuType type, int value)
{
    const char *fn = type == FMU_BOOLEAN ? "SetBoolean" : "SetInteger";
    FmuStatus st = lookup(inst, fn, vr, type);
    if (st == FMU_OK) st = settable(inst, fn, vr);
    if (st == FMU_OK) *int_at(&inst->s.d, vr) = type == FMU_BOOLEAN ? (value != 0) : value;
    return st;
}

FmuStatus fmu_no_such_type(FmuInstance *inst, const char *fn, size_t nvr, const unsigned *vr)
{
    if (nvr == 0) return FMU_OK;
    return fail(inst, "%s: %s has no variable of this type (value reference %u)", fn,
                MODEL_IDENTIFIER_STRING, vr ? vr[0] : 0u);
}

/* ------------------------------------------------------------------------------ FMU states */
#define STATE_MAGIC "UVMSFMU1"
#define STATE_HEADER 16u

static uint32_t token_hash(void)
{
    uint32_t h = 2166136261u; /* FNV-1a */
    for (const char *p = INSTANTIATION_TOKEN; *p; p++) h = (h ^ (unsigned char)*p) * 16777619u;
    return h;
}

FmuStatus fmu_state_get(FmuInstance *inst, FmuSnapshot **state)
{
    if (!state) return fail(inst, "GetFMUState: FMUState pointer is NULL");
    if (!*state) {
        *state = malloc(sizeof **state);
        if (!*state) return fail(inst, "GetFMUState: out of memory (%zu bytes)", sizeof **state);
    }
    memcpy(*state, &inst->s, sizeof inst->s);
    fmu_log(inst, FMU_OK, FMU_LOG_EVENTS, "GetFMUState at t = %g", inst->s.d.time);
    return FMU_OK;
}

FmuStatus fmu_state_set(FmuInstance *inst, const FmuSnapshot *state)
{
    if (!state) return fail(inst, "SetFMUState: FMUState is NULL");
    memcpy(&inst->s, state, sizeof inst->s);
    fmu_log(inst, FMU_OK, FMU_LOG_EVENTS, "SetFMUState: back to t = %g (%s)", inst->s.d.time,
            state_name(inst, inst->s.state));
    return FMU_OK;
}

FmuStatus fmu_state_free(FmuInstance *inst, FmuSnapshot **state)
{
    (void)inst;
    if (state) {
        free(*state);
        *state = NULL;
    }
    return FMU_OK;
}

size_t fmu_state_serialized_size(void) { return STATE_HEADER + sizeof(FmuSnapshot); }

FmuStatus fmu_state_serialize(FmuInstance *inst, const FmuSnapshot *state, unsigned char *buf,
                              size_t size)
{
    if (!state || !buf) return fail(inst, "SerializeFMUState: NULL state or buffer");
    if (size < fmu_state_serialized_size())
        return fail(inst, "SerializeFMUState: buffer of %zu bytes: expected >= %zu", size,
                    fmu_state_serialized_size());
    uint32_t n = (uint32_t)sizeof(FmuSnapshot), h = token_hash();
    memcpy(buf, STATE_MAGIC, 8);
    memcpy(buf + 8, &n, 4);
    memcpy(buf + 12, &h, 4);
    memcpy(buf + STATE_HEADER, state, sizeof *state);
    return FMU_OK;
}

FmuStatus fmu_state_deserialize(FmuInstance *inst, const unsigned char *buf, size_t size,
                                FmuSnapshot **state)
{
    if (!buf || !state) return fail(inst, "DeserializeFMUState: NULL buffer or state pointer");
    uint32_t n = 0, h = 0;
    if (size >= STATE_HEADER) {
        memcpy(&n, buf + 8, 4);
        memcpy(&h, buf + 12, 4);
    }
    if (size != fmu_state_serialized_size() || memcmp(buf, STATE_MAGIC, 8) != 0
        || n != sizeof(FmuSnapshot))
        return fail(inst, "DeserializeFMUState: expected a serialized %s state of %zu bytes but "
                    "was %zu bytes", MODEL_IDENTIFIER_STRING, fmu_state_serialized_size(), size);
    if (h != token_hash())
        return fail(inst, "DeserializeFMUState: expected a state of %s %s but it was serialized "
                    "by an FMU with another instantiation token", MODEL_IDENTIFIER_STRING,
                    INSTANTIATION_TOKEN);
    FmuSnapshot tmp;
    memcpy(&tmp, buf + STATE_HEADER, sizeof tmp);
    if (tmp.state == 0 || (tmp.state & ~(unsigned)FMU_ST_ANY) || (tmp.state & (tmp.state - 1)))
        return fail(inst, "DeserializeFMUState: corrupt state (FMI state bits 0x%x)", tmp.state);
    if (!*state) {
        *state = malloc(sizeof **state);
        if (!*state) return fail(inst, "DeserializeFMUState: out of memory");
    }
    memcpy(*state, &tmp, sizeof tmp);
    return FMU_OK;
}
