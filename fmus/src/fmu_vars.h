/*
 * fmu_vars.h - what the generated per-FMU files provide to the shared FMI wrappers.
 *
 * Each FMU's variables are defined once, in a Python table (uvms_fmu/fmu/variables.py). From it the
 * builder generates, per FMU:
 *   config.h      MODEL_IDENTIFIER, INSTANTIATION_TOKEN, VR_* macros, the plain ModelData struct
 *                 (every variable, no pointers: saving a state is a copy)
 *   model_vars.c  fmu_vars[] (name, type, causality, variability, rule and offset of every value
 *                 reference; vr == index), the Real input / output index and offset lists (over
 *                 which doStep's finiteness probes go), the fast-pass offset tables and
 *                 fmu_start_values()
 * Generated files are build products, never edited or committed.
 */
#ifndef FMU_VARS_H
#define FMU_VARS_H

#include <stddef.h>

#include "config.h"

typedef enum { FMU_REAL = 0, FMU_INTEGER = 1, FMU_BOOLEAN = 2 } FmuType;
typedef enum {
    FMU_PARAMETER = 0, FMU_INPUT = 1, FMU_OUTPUT = 2, FMU_LOCAL = 3, FMU_INDEPENDENT = 4
} FmuCausality;
typedef enum {
    FMU_CONSTANT = 0, FMU_FIXED = 1, FMU_TUNABLE = 2, FMU_DISCRETE = 3, FMU_CONTINUOUS = 4
} FmuVariability;
/* checked for Real parameters at ExitInitializationMode */
typedef enum { FMU_RULE_NONE = 0, FMU_RULE_POSITIVE = 1, FMU_RULE_NONNEG = 2 } FmuRule;

typedef struct {
    const char *name;          /* the FMI name, e.g. "nominal.arm.joint[2].link.mass" */
    unsigned char type;        /* FmuType; Integer and Boolean are stored as int */
    unsigned char causality;   /* FmuCausality */
    unsigned char variability; /* FmuVariability */
    unsigned char rule;        /* FmuRule */
    size_t offset;             /* offsetof(ModelData, <c field>) */
} FmuVar;

extern const FmuVar fmu_vars[N_VARIABLES];
/* value references of the Real inputs / outputs (in table order), their offsets in ModelData and
 * how many there are */
extern const unsigned fmu_real_inputs[], fmu_real_inputs_count;
extern const unsigned fmu_real_outputs[], fmu_real_outputs_count;
extern const size_t fmu_real_inputs_offset[], fmu_real_outputs_offset[];
/* by value reference: the offset in ModelData of a Real (fmu_real_get_offset) or of a Real input
 * (fmu_real_set_offset), -1 for any other variable (GetReal / SetReal's fast pass) */
extern const int fmu_real_get_offset[N_VARIABLES], fmu_real_set_offset[N_VARIABLES];

/* memset 0, then the start value of every variable that has one (and the structural sizes) */
void fmu_start_values(ModelData *d);

#endif
