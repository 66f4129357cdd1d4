/*
 * fmi2Functions.c - the FMI 2.0 co-simulation interface of every UVMS FMU, a thin adapter over
 * fmu_common.c. Shared by all models; the model is chosen by the generated config.h on the
 * include path.
 *
 * Every entry point begins with BEGIN(Name): the instance's state must be in the function's row
 * of ALLOWED (a mask of FMI states), else the call fails with "fmi2Name: expected state A or B but
 * was C".
 */
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmu_common.h"

enum {
    FN_SetDebugLogging, FN_FreeInstance, FN_SetupExperiment, FN_EnterInitializationMode,
    FN_ExitInitializationMode, FN_Terminate, FN_Reset, FN_GetValue, FN_SetValue, FN_FMUstate,
    FN_GetDirectionalDerivative, FN_SetRealInputDerivatives, FN_GetRealOutputDerivatives,
    FN_DoStep, FN_CancelStep, FN_GetStatus, FN_COUNT
};

#define ST_I FMU_ST_INSTANTIATED
#define ST_INIT FMU_ST_INITIALIZATION
#define ST_S FMU_ST_STEP
#define ST_T FMU_ST_TERMINATED
#define ST_E FMU_ST_ERROR

/* the FMI 2.0 co-simulation state machine (spec section 4.2.4), one mask per function */
static const unsigned ALLOWED[FN_COUNT] = {
    [FN_SetDebugLogging] = FMU_ST_ANY,
    [FN_FreeInstance] = FMU_ST_ANY,
    [FN_SetupExperiment] = ST_I,
    [FN_EnterInitializationMode] = ST_I,
    [FN_ExitInitializationMode] = ST_INIT,
    [FN_Terminate] = ST_S,
    [FN_Reset] = FMU_ST_ALIVE | ST_E,
    [FN_GetValue] = ST_INIT | ST_S | ST_T | ST_E,
    [FN_SetValue] = ST_I | ST_INIT | ST_S,
    [FN_FMUstate] = FMU_ST_ALIVE | ST_E,
    [FN_GetDirectionalDerivative] = ST_INIT | ST_S | ST_T | ST_E,
    [FN_SetRealInputDerivatives] = ST_I | ST_INIT | ST_S,
    [FN_GetRealOutputDerivatives] = ST_S | ST_T | ST_E,
    [FN_DoStep] = ST_S,
    [FN_CancelStep] = ST_S,
    [FN_GetStatus] = ST_S | ST_T | ST_E,
};

#define BEGIN(name, row)                                                                        \
    FmuInstance *inst = (FmuInstance *)c;                                                     \
    if (!fmu_enter(inst, "fmi2" #name, ALLOWED[row])) return fmi2Error

#define CHECK_ARRAYS(name, a, b)                                                                \
    if (nvr > 0 && (!(a) || !(b))) {                                                           \
        fmu_log(inst, FMU_ERROR, FMU_LOG_ERROR, "fmi2" #name ": %zu value references but a NULL " \
                "array", nvr);                                                                 \
        return fmi2Error;                                                                      \
    }

/* FMI 2 messages are printf formats for the importer: escape '%' */
static void logger2(const FmuInstance *inst, FmuStatus status, const char *category,
                    const char *message)
{
    const fmi2CallbackFunctions *cb = inst->cb_data;
    if (!cb || !cb->logger) return;
    char buf[4096];
    size_t k = 0;
    for (const char *p = message; *p && k + 2 < sizeof buf; p++) {
        if (*p == '%') buf[k++] = '%';
        buf[k++] = *p;
    }
    buf[k] = '\0';
    cb->logger(cb->componentEnvironment, inst->name, (fmi2Status)status, category, buf);
}

/* ------------------------------------------------------------------------------ common */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    BEGIN(SetDebugLogging, FN_SetDebugLogging);
    return (fmi2Status)fmu_set_debug_logging(inst, loggingOn, nCategories, categories);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    (void)fmuResourceLocation;
    (void)visible;
    fmi2CallbackFunctions *cb = malloc(sizeof *cb); /* a copy: the importer's may not live on */
    if (!cb) return NULL;
    if (functions)
        *cb = *functions;
    else
        memset(cb, 0, sizeof *cb);
    FmuInstance *inst = fmu_instantiate(instanceName, fmuGUID, 2, loggingOn, logger2, cb, NULL,
                                        cb->componentEnvironment);
    if (!inst) {
        free(cb);
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        fmu_log(inst, FMU_ERROR, FMU_LOG_ERROR, "fmi2Instantiate: expected fmuType fmi2CoSimulation "
                "but was fmi2ModelExchange (%s supports co-simulation only)", MODEL_IDENTIFIER_STRING);
        fmu_free(inst);
        free(cb);
        return NULL;
    }
    return inst;
}

void fmi2FreeInstance(fmi2Component c)
{
    FmuInstance *inst = (FmuInstance *)c;
    if (!inst) return;
    void *cb = (void *)inst->cb_data;
    fmu_free(inst);
    free(cb);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    BEGIN(SetupExperiment, FN_SetupExperiment);
    (void)toleranceDefined;
    (void)tolerance;
    inst->start_time = startTime;
    inst->stop_defined = stopTimeDefined;
    inst->stop_time = stopTime;
    inst->s.d.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    BEGIN(EnterInitializationMode, FN_EnterInitializationMode);
    return (fmi2Status)fmu_enter_initialization(inst, inst->start_time, inst->stop_defined,
                                                inst->stop_time);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    BEGIN(ExitInitializationMode, FN_ExitInitializationMode);
    return (fmi2Status)fmu_exit_initialization(inst);
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    BEGIN(Terminate, FN_Terminate);
    return (fmi2Status)fmu_terminate(inst);
}

fmi2Status fmi2Reset(fmi2Component c)
{
    BEGIN(Reset, FN_Reset);
    return (fmi2Status)fmu_reset(inst);
}

/* ------------------------------------------------------------------------------ values */
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    BEGIN(GetReal, FN_GetValue);
    CHECK_ARRAYS(GetReal, vr, value);
    return fmu_get_reals(inst, vr, nvr, value) == FMU_OK ? fmi2OK : fmi2Error;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[])
{
    BEGIN(GetInteger, FN_GetValue);
    CHECK_ARRAYS(GetInteger, vr, value);
    for (size_t i = 0; i < nvr; i++)
        if (fmu_get_int(inst, vr[i], FMU_INTEGER, &value[i]) != FMU_OK) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[])
{
    BEGIN(GetBoolean, FN_GetValue);
    CHECK_ARRAYS(GetBoolean, vr, value);
    for (size_t i = 0; i < nvr; i++)
        if (fmu_get_int(inst, vr[i], FMU_BOOLEAN, &value[i]) != FMU_OK) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[])
{
    BEGIN(GetString, FN_GetValue);
    (void)value;
    return (fmi2Status)fmu_no_such_type(inst, "fmi2GetString", nvr, vr);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    BEGIN(SetReal, FN_SetValue);
    CHECK_ARRAYS(SetReal, vr, value);
    return fmu_set_reals(inst, vr, nvr, value) == FMU_OK ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    BEGIN(SetInteger, FN_SetValue);
    CHECK_ARRAYS(SetInteger, vr, value);
    for (size_t i = 0; i < nvr; i++)
        if (fmu_set_int(inst, vr[i], FMU_INTEGER, value[i]) != FMU_OK) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    BEGIN(SetBoolean, FN_SetValue);
    CHECK_ARRAYS(SetBoolean, vr, value);
    for (size_t i = 0; i < nvr; i++)
        if (fmu_set_int(inst, vr[i], FMU_BOOLEAN, value[i]) != FMU_OK) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    BEGIN(SetString, FN_SetValue);
    (void)value;
    return (fmi2Status)fmu_no_such_type(inst, "fmi2SetString", nvr, vr);
}

/* ------------------------------------------------------------------------------ FMU states */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    BEGIN(GetFMUstate, FN_FMUstate);
    return (fmi2Status)fmu_state_get(inst, (FmuSnapshot **)FMUstate);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    BEGIN(SetFMUstate, FN_FMUstate);
    return (fmi2Status)fmu_state_set(inst, (const FmuSnapshot *)FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    BEGIN(FreeFMUstate, FN_FMUstate);
    return (fmi2Status)fmu_state_free(inst, (FmuSnapshot **)FMUstate);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    BEGIN(SerializedFMUstateSize, FN_FMUstate);
    (void)FMUstate;
    if (!size) return fmi2Error;
    *size = fmu_state_serialized_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size)
{
    BEGIN(SerializeFMUstate, FN_FMUstate);
    return (fmi2Status)fmu_state_serialize(inst, (const FmuSnapshot *)FMUstate,
                                           (unsigned char *)serializedState, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    BEGIN(DeSerializeFMUstate, FN_FMUstate);
    return (fmi2Status)fmu_state_deserialize(inst, (const unsigned char *)serializedState, size,
                                             (FmuSnapshot **)FMUstate);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    BEGIN(GetDirectionalDerivative, FN_GetDirectionalDerivative);
    (void)vUnknown_ref, (void)nUnknown, (void)vKnown_ref, (void)nKnown, (void)dvKnown, (void)dvUnknown;
    fmu_log(inst, FMU_ERROR, FMU_LOG_ERROR, "fmi2GetDirectionalDerivative: not provided "
            "(providesDirectionalDerivative = false)");
    return fmi2Error;
}

/* ------------------------------------------------------------------------------ co-simulation */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    BEGIN(SetRealInputDerivatives, FN_SetRealInputDerivatives);
    (void)vr, (void)nvr, (void)order, (void)value;
    fmu_log(inst, FMU_ERROR, FMU_LOG_ERROR, "fmi2SetRealInputDerivatives: inputs are held over a "
            "step (canInterpolateInputs = false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    BEGIN(GetRealOutputDerivatives, FN_GetRealOutputDerivatives);
    (void)vr, (void)nvr, (void)order, (void)value;
    fmu_log(inst, FMU_ERROR, FMU_LOG_ERROR, "fmi2GetRealOutputDerivatives: not provided "
            "(maxOutputDerivativeOrder = 0)");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    BEGIN(DoStep, FN_DoStep);
    (void)noSetFMUStatePriorToCurrentPoint;
    return (fmi2Status)fmu_do_step(inst, currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    BEGIN(CancelStep, FN_CancelStep);
    fmu_log(inst, FMU_ERROR, FMU_LOG_ERROR, "fmi2CancelStep: doStep is synchronous, nothing to cancel");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    BEGIN(GetStatus, FN_GetStatus);
    if (s != fmi2DoStepStatus || !value) {
        fmu_log(inst, FMU_DISCARD, FMU_LOG_DISCARD, "fmi2GetStatus: only fmi2DoStepStatus is provided");
        return fmi2Discard;
    }
    *value = inst->s.state == FMU_ST_ERROR ? fmi2Error : fmi2OK;
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    BEGIN(GetRealStatus, FN_GetStatus);
    if (s != fmi2LastSuccessfulTime || !value) {
        fmu_log(inst, FMU_DISCARD, FMU_LOG_DISCARD, "fmi2GetRealStatus: only fmi2LastSuccessfulTime "
                "is provided");
        return fmi2Discard;
    }
    *value = inst->s.d.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    BEGIN(GetIntegerStatus, FN_GetStatus);
    (void)s, (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    BEGIN(GetBooleanStatus, FN_GetStatus);
    if (s != fmi2Terminated || !value) return fmi2Discard;
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    BEGIN(GetStringStatus, FN_GetStatus);
    (void)s, (void)value;
    return fmi2Discard;
}

/* ------------------------------------------------------------------------------ model exchange:
 * not offered (the modelDescription has no <ModelExchange>); defined so that an importer that
 * binds every FMI 2 symbol gets a clear error instead of a missing symbol. */
static fmi2Status no_me(fmi2Component c, const char *fn)
{
    FmuInstance *inst = (FmuInstance *)c;
    if (inst)
        fmu_log(inst, FMU_ERROR, FMU_LOG_ERROR, "%s: %s is a co-simulation FMU (no model exchange)",
                fn, MODEL_IDENTIFIER_STRING);
    return fmi2Error;
}

fmi2Status fmi2EnterEventMode(fmi2Component c)
{
    return no_me(c, "fmi2EnterEventMode");
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo)
{
    (void)eventInfo;
    return no_me(c, "fmi2NewDiscreteStates");
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c)
{
    return no_me(c, "fmi2EnterContinuousTimeMode");
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint, (void)enterEventMode, (void)terminateSimulation;
    return no_me(c, "fmi2CompletedIntegratorStep");
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    (void)time;
    return no_me(c, "fmi2SetTime");
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    (void)x, (void)nx;
    return no_me(c, "fmi2SetContinuousStates");
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx)
{
    (void)derivatives, (void)nx;
    return no_me(c, "fmi2GetDerivatives");
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni)
{
    (void)eventIndicators, (void)ni;
    return no_me(c, "fmi2GetEventIndicators");
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    (void)x, (void)nx;
    return no_me(c, "fmi2GetContinuousStates");
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx)
{
    (void)x_nominal, (void)nx;
    return no_me(c, "fmi2GetNominalsOfContinuousStates");
}
