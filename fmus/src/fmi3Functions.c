/*
 * fmi3Functions.c - the FMI 3.0 co-simulation interface of every UVMS FMU, a thin adapter over
 * fmu_common.c (hasEventMode = false, no intermediate update, no clocks, scalar variables only:
 * Float64, Int32 and Boolean). Every entry point begins with BEGIN(Name): the instance's state must
 * be in the function's row of ALLOWED, else "fmi3Name: expected state A or B but was C".
 */
#include <stdbool.h>
#include <stdint.h>
#include <string.h>

#include "fmi3Functions.h"
#include "fmu_common.h"

enum {
    FN_SetDebugLogging, FN_EnterInitializationMode, FN_ExitInitializationMode, FN_Terminate,
    FN_Reset, FN_GetValue, FN_SetValue, FN_FMUState, FN_DoStep, FN_COUNT
};

#define ST_I FMU_ST_INSTANTIATED
#define ST_INIT FMU_ST_INITIALIZATION
#define ST_S FMU_ST_STEP
#define ST_T FMU_ST_TERMINATED
#define ST_E FMU_ST_ERROR

/* the FMI 3.0 co-simulation state machine without event mode, one mask per function */
static const unsigned ALLOWED[FN_COUNT] = {
    [FN_SetDebugLogging] = FMU_ST_ANY,
    [FN_EnterInitializationMode] = ST_I,
    [FN_ExitInitializationMode] = ST_INIT,
    [FN_Terminate] = ST_S,
    [FN_Reset] = FMU_ST_ALIVE | ST_E,
    [FN_GetValue] = ST_INIT | ST_S | ST_T | ST_E,
    [FN_SetValue] = ST_I | ST_INIT | ST_S,
    [FN_FMUState] = FMU_ST_ALIVE | ST_E,
    [FN_DoStep] = ST_S,
};

#define BEGIN(name, row)                                                                        \
    FmuInstance *inst = (FmuInstance *)instance;                                              \
    if (!fmu_enter(inst, "fmi3" #name, ALLOWED[row])) return fmi3Error

/* scalar variables only: one value per value reference */
/* fmu_get_reals / fmu_set_reals take the value references as unsigned int (fmi2ValueReference);
 * fmi3ValueReference is uint32_t, the same type on every platform the FMUs are built for */
typedef char fmi3_vr_is_unsigned_int[(sizeof(fmi3ValueReference) == sizeof(unsigned) && (fmi3ValueReference)-1 == (unsigned)-1) ? 1 : -1];

#define CHECK_ARRAYS(name)                                                                      \
    if (nValueReferences > 0 && (!valueReferences || !values)) {                               \
        fmu_log(inst, FMU_ERROR, FMU_LOG_ERROR, "fmi3" #name ": %zu value references but a NULL " \
                "array", nValueReferences);                                                    \
        return fmi3Error;                                                                      \
    }                                                                                          \
    if (nValues != nValueReferences) {                                                         \
        fmu_log(inst, FMU_ERROR, FMU_LOG_ERROR, "fmi3" #name ": expected nValues = %zu (every "  \
                "variable of %s is a scalar) but was %zu", nValueReferences,                   \
                MODEL_IDENTIFIER_STRING, nValues);                                             \
        return fmi3Error;                                                                      \
    }

static void logger3(const FmuInstance *inst, FmuStatus status, const char *category,
                    const char *message)
{
    fmi3LogMessageCallback cb = (fmi3LogMessageCallback)inst->cb_fn;
    if (cb) cb(inst->env, (fmi3Status)status, category, message);
}

static fmi3Status unsupported(fmi3Instance instance, const char *fn, const char *why)
{
    FmuInstance *inst = (FmuInstance *)instance;
    if (!inst) return fmi3Error;
    fmu_log(inst, FMU_ERROR, FMU_LOG_ERROR, "%s: not supported by %s (%s)", fn,
            MODEL_IDENTIFIER_STRING, why);
    return fmi3Error;
}

#define NO_ME "a co-simulation FMU without model exchange"
#define NO_EVENTS "hasEventMode = false"
#define NO_CLOCKS "no clocks"
#define NO_SE "no scheduled execution"

/* ------------------------------------------------------------------------------ common */
const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    BEGIN(SetDebugLogging, FN_SetDebugLogging);
    return (fmi3Status)fmu_set_debug_logging(inst, loggingOn, nCategories, categories);
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    (void)instanceName, (void)instantiationToken, (void)resourcePath, (void)visible, (void)loggingOn;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateModelExchange: " MODEL_IDENTIFIER_STRING
                   " is a co-simulation FMU (no model exchange)");
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible,
                                         fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate)
{
    (void)resourcePath, (void)visible, (void)earlyReturnAllowed, (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables, (void)intermediateUpdate;
    FmuInstance *inst = fmu_instantiate(instanceName, instantiationToken, 3, loggingOn, logger3,
                                        NULL, (void (*)(void))logMessage, instanceEnvironment);
    if (inst && eventModeUsed) {
        fmu_log(inst, FMU_ERROR, FMU_LOG_ERROR, "fmi3InstantiateCoSimulation: expected "
                "eventModeUsed = false (hasEventMode = false) but was true");
        fmu_free(inst);
        return NULL;
    }
    return inst;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName,
                                               fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName, (void)instantiationToken, (void)resourcePath, (void)visible, (void)loggingOn;
    (void)clockUpdate, (void)lockPreemption, (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: " MODEL_IDENTIFIER_STRING
                   " is a co-simulation FMU (no scheduled execution)");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) { fmu_free((FmuInstance *)instance); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    BEGIN(EnterInitializationMode, FN_EnterInitializationMode);
    (void)toleranceDefined, (void)tolerance;
    return (fmi3Status)fmu_enter_initialization(inst, startTime, stopTimeDefined, stopTime);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    BEGIN(ExitInitializationMode, FN_ExitInitializationMode);
    return (fmi3Status)fmu_exit_initialization(inst);
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EnterEventMode", NO_EVENTS);
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    BEGIN(Terminate, FN_Terminate);
    return (fmi3Status)fmu_terminate(inst);
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    BEGIN(Reset, FN_Reset);
    return (fmi3Status)fmu_reset(inst);
}

/* ------------------------------------------------------------------------------ values */
fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues)
{
    BEGIN(GetFloat64, FN_GetValue);
    CHECK_ARRAYS(GetFloat64);
    return fmu_get_reals(inst, (const unsigned *)valueReferences, nValueReferences, values) == FMU_OK ? fmi3OK : fmi3Error;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues)
{
    BEGIN(SetFloat64, FN_SetValue);
    CHECK_ARRAYS(SetFloat64);
    return fmu_set_reals(inst, (const unsigned *)valueReferences, nValueReferences, values) == FMU_OK ? fmi3OK : fmi3Error;
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Int32 values[], size_t nValues)
{
    BEGIN(GetInt32, FN_GetValue);
    CHECK_ARRAYS(GetInt32);
    for (size_t i = 0; i < nValueReferences; i++) {
        int v = 0;
        if (fmu_get_int(inst, valueReferences[i], FMU_INTEGER, &v) != FMU_OK) return fmi3Error;
        values[i] = (fmi3Int32)v;
    }
    return fmi3OK;
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Int32 values[], size_t nValues)
{
    BEGIN(SetInt32, FN_SetValue);
    CHECK_ARRAYS(SetInt32);
    for (size_t i = 0; i < nValueReferences; i++)
        if (fmu_set_int(inst, valueReferences[i], FMU_INTEGER, (int)values[i]) != FMU_OK)
            return fmi3Error;
    return fmi3OK;
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Boolean values[], size_t nValues)
{
    BEGIN(GetBoolean, FN_GetValue);
    CHECK_ARRAYS(GetBoolean);
    for (size_t i = 0; i < nValueReferences; i++) {
        int v = 0;
        if (fmu_get_int(inst, valueReferences[i], FMU_BOOLEAN, &v) != FMU_OK) return fmi3Error;
        values[i] = v != 0;
    }
    return fmi3OK;
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Boolean values[], size_t nValues)
{
    BEGIN(SetBoolean, FN_SetValue);
    CHECK_ARRAYS(SetBoolean);
    for (size_t i = 0; i < nValueReferences; i++)
        if (fmu_set_int(inst, valueReferences[i], FMU_BOOLEAN, values[i] ? 1 : 0) != FMU_OK)
            return fmi3Error;
    return fmi3OK;
}

/* the types this FMU has no variables of */
#define NO_TYPE(Get, T)                                                                        \
    fmi3Status fmi3##Get(fmi3Instance instance, const fmi3ValueReference valueReferences[],    \
                         size_t nValueReferences, T values[], size_t nValues)                 \
    {                                                                                          \
        BEGIN(Get, FN_GetValue);                                                               \
        (void)values, (void)nValues;                                                           \
        return (fmi3Status)fmu_no_such_type(inst, "fmi3" #Get, nValueReferences, valueReferences); \
    }
#define NO_TYPE_SET(Set, T)                                                                    \
    fmi3Status fmi3##Set(fmi3Instance instance, const fmi3ValueReference valueReferences[],    \
                         size_t nValueReferences, const T values[], size_t nValues)           \
    {                                                                                          \
        BEGIN(Set, FN_SetValue);                                                               \
        (void)values, (void)nValues;                                                           \
        return (fmi3Status)fmu_no_such_type(inst, "fmi3" #Set, nValueReferences, valueReferences); \
    }

NO_TYPE(GetFloat32, fmi3Float32)
NO_TYPE(GetInt8, fmi3Int8)
NO_TYPE(GetUInt8, fmi3UInt8)
NO_TYPE(GetInt16, fmi3Int16)
NO_TYPE(GetUInt16, fmi3UInt16)
NO_TYPE(GetUInt32, fmi3UInt32)
NO_TYPE(GetInt64, fmi3Int64)
NO_TYPE(GetUInt64, fmi3UInt64)
NO_TYPE(GetString, fmi3String)
NO_TYPE_SET(SetFloat32, fmi3Float32)
NO_TYPE_SET(SetInt8, fmi3Int8)
NO_TYPE_SET(SetUInt8, fmi3UInt8)
NO_TYPE_SET(SetInt16, fmi3Int16)
NO_TYPE_SET(SetUInt16, fmi3UInt16)
NO_TYPE_SET(SetUInt32, fmi3UInt32)
NO_TYPE_SET(SetInt64, fmi3Int64)
NO_TYPE_SET(SetUInt64, fmi3UInt64)
NO_TYPE_SET(SetString, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, size_t valueSizes[], fmi3Binary values[],
                         size_t nValues)
{
    BEGIN(GetBinary, FN_GetValue);
    (void)valueSizes, (void)values, (void)nValues;
    return (fmi3Status)fmu_no_such_type(inst, "fmi3GetBinary", nValueReferences, valueReferences);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues)
{
    BEGIN(SetBinary, FN_SetValue);
    (void)valueSizes, (void)values, (void)nValues;
    return (fmi3Status)fmu_no_such_type(inst, "fmi3SetBinary", nValueReferences, valueReferences);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Clock values[])
{
    (void)valueReferences, (void)nValueReferences, (void)values;
    return unsupported(instance, "fmi3GetClock", NO_CLOCKS);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Clock values[])
{
    (void)valueReferences, (void)nValueReferences, (void)values;
    return unsupported(instance, "fmi3SetClock", NO_CLOCKS);
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance,
                                               fmi3ValueReference valueReference,
                                               size_t *nDependencies)
{
    (void)valueReference, (void)nDependencies;
    return unsupported(instance, "fmi3GetNumberOfVariableDependencies",
                       "the dependencies are in the modelDescription");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[], size_t nDependencies)
{
    (void)dependent, (void)elementIndicesOfDependent, (void)independents;
    (void)elementIndicesOfIndependents, (void)dependencyKinds, (void)nDependencies;
    return unsupported(instance, "fmi3GetVariableDependencies",
                       "the dependencies are in the modelDescription");
}

/* ------------------------------------------------------------------------------ FMU states */
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    BEGIN(GetFMUState, FN_FMUState);
    return (fmi3Status)fmu_state_get(inst, (FmuSnapshot **)FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState)
{
    BEGIN(SetFMUState, FN_FMUState);
    return (fmi3Status)fmu_state_set(inst, (const FmuSnapshot *)FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    BEGIN(FreeFMUState, FN_FMUState);
    return (fmi3Status)fmu_state_free(inst, (FmuSnapshot **)FMUState);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size)
{
    BEGIN(SerializedFMUStateSize, FN_FMUState);
    (void)FMUState;
    if (!size) return fmi3Error;
    *size = fmu_state_serialized_size();
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size)
{
    BEGIN(SerializeFMUState, FN_FMUState);
    return (fmi3Status)fmu_state_serialize(inst, (const FmuSnapshot *)FMUState, serializedState,
                                           size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState *FMUState)
{
    BEGIN(DeserializeFMUState, FN_FMUState);
    return (fmi3Status)fmu_state_deserialize(inst, serializedState, size, (FmuSnapshot **)FMUState);
}

/* ------------------------------------------------------------------------------ derivatives */
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[],
                                        size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns, (void)nUnknowns, (void)knowns, (void)nKnowns, (void)seed, (void)nSeed;
    (void)sensitivity, (void)nSensitivity;
    return unsupported(instance, "fmi3GetDirectionalDerivative", "providesDirectionalDerivatives = false");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[],
                                    size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                    fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns, (void)nUnknowns, (void)knowns, (void)nKnowns, (void)seed, (void)nSeed;
    (void)sensitivity, (void)nSensitivity;
    return unsupported(instance, "fmi3GetAdjointDerivative", "providesAdjointDerivatives = false");
}

/* ------------------------------------------------------------------------------ configuration,
 * clocks, events, model exchange: not offered */
fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EnterConfigurationMode", "no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3ExitConfigurationMode", "no structural parameters");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[])
{
    (void)valueReferences, (void)nValueReferences, (void)intervals, (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalDecimal", NO_CLOCKS);
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[],
                                   fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[])
{
    (void)valueReferences, (void)nValueReferences, (void)counters, (void)resolutions, (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalFraction", NO_CLOCKS);
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[])
{
    (void)valueReferences, (void)nValueReferences, (void)shifts;
    return unsupported(instance, "fmi3GetShiftDecimal", NO_CLOCKS);
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[],
                                fmi3UInt64 resolutions[])
{
    (void)valueReferences, (void)nValueReferences, (void)counters, (void)resolutions;
    return unsupported(instance, "fmi3GetShiftFraction", NO_CLOCKS);
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[])
{
    (void)valueReferences, (void)nValueReferences, (void)intervals;
    return unsupported(instance, "fmi3SetIntervalDecimal", NO_CLOCKS);
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[])
{
    (void)valueReferences, (void)nValueReferences, (void)counters, (void)resolutions;
    return unsupported(instance, "fmi3SetIntervalFraction", NO_CLOCKS);
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[])
{
    (void)valueReferences, (void)nValueReferences, (void)shifts;
    return unsupported(instance, "fmi3SetShiftDecimal", NO_CLOCKS);
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[])
{
    (void)valueReferences, (void)nValueReferences, (void)counters, (void)resolutions;
    return unsupported(instance, "fmi3SetShiftFraction", NO_CLOCKS);
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EvaluateDiscreteStates", NO_EVENTS);
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime)
{
    (void)discreteStatesNeedUpdate, (void)terminateSimulation, (void)nominalsOfContinuousStatesChanged;
    (void)valuesOfContinuousStatesChanged, (void)nextEventTimeDefined, (void)nextEventTime;
    return unsupported(instance, "fmi3UpdateDiscreteStates", NO_EVENTS);
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EnterContinuousTimeMode", NO_ME);
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                       fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint, (void)enterEventMode, (void)terminateSimulation;
    return unsupported(instance, "fmi3CompletedIntegratorStep", NO_ME);
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    (void)time;
    return unsupported(instance, "fmi3SetTime", NO_ME);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates)
{
    (void)continuousStates, (void)nContinuousStates;
    return unsupported(instance, "fmi3SetContinuousStates", NO_ME);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates)
{
    (void)derivatives, (void)nContinuousStates;
    return unsupported(instance, "fmi3GetContinuousStateDerivatives", NO_ME);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[],
                                  size_t nEventIndicators)
{
    (void)eventIndicators, (void)nEventIndicators;
    return unsupported(instance, "fmi3GetEventIndicators", NO_ME);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[],
                                   size_t nContinuousStates)
{
    (void)continuousStates, (void)nContinuousStates;
    return unsupported(instance, "fmi3GetContinuousStates", NO_ME);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates)
{
    (void)nominals, (void)nContinuousStates;
    return unsupported(instance, "fmi3GetNominalsOfContinuousStates", NO_ME);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators)
{
    (void)nEventIndicators;
    return unsupported(instance, "fmi3GetNumberOfEventIndicators", NO_ME);
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates)
{
    (void)nContinuousStates;
    return unsupported(instance, "fmi3GetNumberOfContinuousStates", NO_ME);
}

/* ------------------------------------------------------------------------------ co-simulation */
fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EnterStepMode", NO_EVENTS);
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[],
                                    fmi3Float64 values[], size_t nValues)
{
    (void)valueReferences, (void)nValueReferences, (void)orders, (void)values, (void)nValues;
    return unsupported(instance, "fmi3GetOutputDerivatives", "maxOutputDerivativeOrder = 0");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    BEGIN(DoStep, FN_DoStep);
    (void)noSetFMUStatePriorToCurrentPoint;
    FmuStatus st = fmu_do_step(inst, currentCommunicationPoint, communicationStepSize);
    if (eventHandlingNeeded) *eventHandlingNeeded = false;
    if (terminateSimulation) *terminateSimulation = false;
    if (earlyReturn) *earlyReturn = false;
    if (lastSuccessfulTime) *lastSuccessfulTime = inst->s.d.time;
    return (fmi3Status)st;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime)
{
    (void)clockReference, (void)activationTime;
    return unsupported(instance, "fmi3ActivateModelPartition", NO_SE);
}
