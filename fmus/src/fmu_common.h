/*
 * fmu_common.h - the FMI-version-independent part of every UVMS FMU: the instance, its state
 * machine, logging by category, variable access through the generated table, FMU states and their
 * serialisation, initialisation checks and the co-simulation step. fmi2Functions.c and
 * fmi3Functions.c are thin adapters over these functions.
 *
 * Several instances per process: everything lives in the instance (no global mutable state).
 */
#ifndef FMU_COMMON_H
#define FMU_COMMON_H

#include <stddef.h>

#include "fmu_model.h"
#include "fmu_vars.h"

/* FMI states as bits, so that "allowed in" is a mask */
typedef enum {
    FMU_ST_INSTANTIATED = 1u << 0,
    FMU_ST_INITIALIZATION = 1u << 1,
    FMU_ST_STEP = 1u << 2, /* FMI 2: stepComplete, FMI 3: StepMode */
    FMU_ST_TERMINATED = 1u << 3,
    FMU_ST_ERROR = 1u << 4,
    FMU_ST_FATAL = 1u << 5
} FmuState;
#define FMU_N_STATES 6
#define FMU_ST_ALIVE (FMU_ST_INSTANTIATED | FMU_ST_INITIALIZATION | FMU_ST_STEP | FMU_ST_TERMINATED)
#define FMU_ST_ANY (FMU_ST_ALIVE | FMU_ST_ERROR | FMU_ST_FATAL)

/* log categories (the names are in the modelDescription's <LogCategories>) */
typedef enum {
    FMU_LOG_EVENTS = 0,  /* mode changes, resets, state save / restore */
    FMU_LOG_WARNING = 1, /* logStatusWarning */
    FMU_LOG_DISCARD = 2, /* logStatusDiscard */
    FMU_LOG_ERROR = 3,   /* logStatusError */
    FMU_LOG_FATAL = 4,   /* logStatusFatal */
    FMU_LOG_N = 5
} FmuLogCategory;
extern const char *const fmu_log_category_names[FMU_LOG_N]; /* "logEvents", ... */

struct FmuInstance;
/* the FMI version's logger adapter */
typedef void (*FmuLogger)(const struct FmuInstance *inst, FmuStatus status, const char *category,
                          const char *message);

/* everything that is saved by GetFMUState: pointer-free, a state is a copy */
typedef struct {
    unsigned state; /* FmuState at the time of the save */
    int ready;      /* the core was built (ExitInitializationMode succeeded) */
    ModelData d;
    ModelCore core;
} FmuSnapshot;

typedef struct FmuInstance {
    char *name;
    int fmi_version; /* 2 or 3: for the state names in messages */
    FmuLogger logger;
    const void *cb_data;  /* FMI 2: the fmi2CallbackFunctions */
    void (*cb_fn)(void);  /* FMI 3: the fmi3LogMessageCallback (cast back by the adapter) */
    void *env;            /* FMI 2 componentEnvironment / FMI 3 instanceEnvironment */
    unsigned log_mask;    /* bit i: category i is sent to the logger */
    double start_time, stop_time;
    int stop_defined;
    FmuSnapshot s;
    /* GetReal's fast-pass table: fmu_real_get_offset, with a lazy output's entry (MODEL_LAZY_VR)
     * stored as -2 - offset, so that one test per value finds both "not a Real" (-1) and "lazy" */
    int get_off[N_VARIABLES];
    char msg[1024]; /* scratch for model messages */
} FmuInstance;

/* a new instance (calloc) with start values, or NULL after logging why (token mismatch) */
FmuInstance *fmu_instantiate(const char *name, const char *token, int fmi_version, int logging_on,
                             FmuLogger logger, const void *cb_data, void (*cb_fn)(void), void *env);
void fmu_free(FmuInstance *inst);

/* The one gate of every entry point: 1 if inst->s.state is in `allowed`, else logs
 * "<fn>: expected state A or B but was C" and returns 0. */
int fmu_enter(FmuInstance *inst, const char *fn, unsigned allowed);

void fmu_log(const FmuInstance *inst, FmuStatus status, FmuLogCategory cat, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;
FmuStatus fmu_set_debug_logging(FmuInstance *inst, int on, size_t n, const char *const categories[]);

/* life cycle */
FmuStatus fmu_enter_initialization(FmuInstance *inst, double start, int stop_defined, double stop);
FmuStatus fmu_exit_initialization(FmuInstance *inst);
FmuStatus fmu_do_step(FmuInstance *inst, double t, double dt);
FmuStatus fmu_terminate(FmuInstance *inst);
FmuStatus fmu_reset(FmuInstance *inst);

/* variable access by value reference; Integer and Boolean through int */
FmuStatus fmu_get_real(FmuInstance *inst, unsigned vr, double *value);
FmuStatus fmu_get_int(FmuInstance *inst, unsigned vr, FmuType type, int *value);
FmuStatus fmu_set_real(FmuInstance *inst, unsigned vr, double value);
/* the same for n values (a fast pass; the element-wise checks and messages where it stops) */
FmuStatus fmu_get_reals(FmuInstance *inst, const unsigned *vr, size_t n, double *value);
FmuStatus fmu_set_reals(FmuInstance *inst, const unsigned *vr, size_t n, const double *value);
FmuStatus fmu_set_int(FmuInstance *inst, unsigned vr, FmuType type, int value);
/* error "no variable of type T": for the FMI types this FMU has none of (String, Float32, ...) */
FmuStatus fmu_no_such_type(FmuInstance *inst, const char *fn, size_t nvr, const unsigned *vr);

/* FMU states */
FmuStatus fmu_state_get(FmuInstance *inst, FmuSnapshot **state);
FmuStatus fmu_state_set(FmuInstance *inst, const FmuSnapshot *state);
FmuStatus fmu_state_free(FmuInstance *inst, FmuSnapshot **state);
size_t fmu_state_serialized_size(void);
FmuStatus fmu_state_serialize(FmuInstance *inst, const FmuSnapshot *state, unsigned char *buf,
                              size_t size);
FmuStatus fmu_state_deserialize(FmuInstance *inst, const unsigned char *buf, size_t size,
                                FmuSnapshot **state);

/* worst of two statuses */
static inline FmuStatus fmu_worst(FmuStatus a, FmuStatus b) { return a > b ? a : b; }

#endif
