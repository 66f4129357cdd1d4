/*
 * fmu_model.h - the hooks a model folder (fmus/<Model>/model.c) implements for the shared wrappers.
 *
 * Model code never prints, allocates or exits: it fills msg (naming the variable, the value and the
 * rule) and returns a status. ModelData (generated) holds every FMI variable; ModelCore
 * (fmus/<Model>/model_types.h) holds the core's structs built at initialisation and its evolving
 * state. Both are pointer-free, so an FMU state is a copy of the two.
 */
#ifndef FMU_MODEL_H
#define FMU_MODEL_H

#include <stddef.h>

#include "config.h"

/* status values, the same numbers as fmi2Status / fmi3Status */
typedef enum { FMU_OK = 0, FMU_WARNING = 1, FMU_DISCARD = 2, FMU_ERROR = 3, FMU_FATAL = 4 } FmuStatus;

/* ExitInitializationMode, after the generic checks (finite parameters, table rules): validate the
 * model-specific rules, build the core, compute the outputs at the start time d->time. */
FmuStatus model_initialize(ModelData *d, ModelCore *c, char *msg, size_t msg_len);

/* DoStep from d->time = t to t + dt (inputs already checked finite); outputs at t + dt. */
FmuStatus model_step(ModelData *d, ModelCore *c, double t, double dt, char *msg, size_t msg_len);

/* Outputs that cost a model evaluation may be computed on demand. A model whose model_types.h
 * defines MODEL_LAZY_OUTPUTS provides these two: model_output_stale() says whether the output vr
 * is one of them and not computed since the last step; model_refresh() computes the group of lazy
 * outputs vr belongs to (same contract as model_step: msg names the variable and the value on
 * failure). GetReal / GetFloat64
 * call model_refresh() before reading a stale output, so an importer always reads the values at
 * the current time; masters that never read them do not pay for them. MODEL_LAZY_VR(vr) (a macro
 * of model_types.h) is 1 for the value references model_output_stale() may answer 1 for, so that
 * reading the others costs no call. */
#ifdef MODEL_LAZY_OUTPUTS
int model_output_stale(const ModelCore *c, unsigned vr);
FmuStatus model_refresh(ModelData *d, ModelCore *c, unsigned vr, char *msg, size_t msg_len);
#endif

#endif
