/* FMI 3.0 entry points (co-simulation and model exchange) for the model `fc_this_model`.
 *
 * Real variables are Float64, Integer ones Int32, Enumerations Int64, Booleans Boolean; every
 * other type, clocks, configuration mode and scheduled execution are refused with a message.
 */
#include "fmi3Functions.h"
#include "fc_model.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

extern const fc_model fc_this_model;

#define ANY_PHASE (FC_INSTANTIATED | FC_INITIALIZATION | FC_STEP | FC_EVENT | FC_CONTINUOUS_TIME | FC_TERMINATED)
#define READ_PHASES (FC_INITIALIZATION | FC_STEP | FC_EVENT | FC_CONTINUOUS_TIME | FC_TERMINATED)
#define BIT FC_TYPE_BIT

static const char *const categories[] = {"logStatusWarning", "logStatusDiscard", "logStatusError",
                                         "logStatusFatal", "logAll"};

static void emit(const fc_instance *inst, fc_status status, const char *category, const char *message)
{
    fmi3LogMessageCallback logger = (fmi3LogMessageCallback)inst->host_logger;
    /* FMI 3.0 passes the message as it is: it is never a format */
    if (logger) logger((fmi3InstanceEnvironment)inst->host_environment, (fmi3Status)status, category, message);
}

static fmi3Status st(fc_status s) { return (fmi3Status)s; }

static fc_instance *open_call(fmi3Instance c, const char *function, int phases, int interface, int arrays_ok)
{
    fc_instance *inst = (fc_instance *)c;
    if (!inst) return NULL;
    if (interface >= 0 && inst->interface != (fc_interface)interface) {
        fc_log(inst, FC_ERROR, "%s: this instance was instantiated for %s; refused", function,
               inst->interface == FC_COSIMULATION ? "co-simulation" : "model exchange");
        return NULL;
    }
    if (!arrays_ok) {
        fc_log(inst, FC_ERROR, "%s: a required array argument is NULL; refused", function);
        return NULL;
    }
    if (fc_allowed(inst, phases, function) != FC_OK) return NULL;
    return inst;
}

static fmi3Status refuse(fmi3Instance c, const char *function, const char *why)
{
    if (c) fc_log((fc_instance *)c, FC_ERROR, "%s: %s; refused", function, why);
    return fmi3Error;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categoryList[])
{
    fc_instance *inst = open_call(c, "fmi3SetDebugLogging", ANY_PHASE, -1, !(nCategories && !categoryList));
    size_t i, k;
    if (!inst) return fmi3Error;
    for (i = 0; i < nCategories; i++) {
        int known = 0;
        for (k = 0; k < sizeof categories / sizeof categories[0]; k++)
            if (categoryList[i] && strcmp(categoryList[i], categories[k]) == 0) known = 1;
        if (!known) {
            fc_log(inst, FC_ERROR, "fmi3SetDebugLogging: unknown log category \"%s\"; refused",
                   categoryList[i] ? categoryList[i] : "(null)");
            return fmi3Error;
        }
    }
    inst->logging_on = loggingOn ? 1 : 0;
    return fmi3OK;
}

static fmi3Instance instantiate(fmi3String instanceName, fmi3String token, fmi3Boolean loggingOn,
                                fmi3InstanceEnvironment environment, fmi3LogMessageCallback logMessage,
                                fc_interface interface)
{
    return (fmi3Instance)fc_create(&fc_this_model, instanceName, token, interface, loggingOn ? 1 : 0, emit,
                                   environment, (fc_host_function)logMessage);
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    (void)resourcePath; /* no resources needed: NULL is fine */
    (void)visible;
    return instantiate(instanceName, instantiationToken, loggingOn, instanceEnvironment, logMessage,
                       FC_MODEL_EXCHANGE);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate)
{
    (void)resourcePath; (void)visible; (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    if (eventModeUsed || nRequiredIntermediateVariables) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "fmi3InstantiateCoSimulation: this FMU has no event mode and no intermediate variables "
                       "(hasEventMode = false); refused");
        return NULL;
    }
    return instantiate(instanceName, instantiationToken, loggingOn, instanceEnvironment, logMessage,
                       FC_COSIMULATION);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: this FMU offers co-simulation (and model exchange for the "
                   "plant) only; refused");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance c)
{
    fc_destroy((fc_instance *)c);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (!c) return fmi3Error;
    return st(fc_enter_initialization((fc_instance *)c, startTime));
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c)
{
    if (!c) return fmi3Error;
    return st(fc_exit_initialization((fc_instance *)c));
}

fmi3Status fmi3EnterEventMode(fmi3Instance c)
{
    fc_instance *inst = open_call(c, "fmi3EnterEventMode", FC_EVENT | FC_CONTINUOUS_TIME, FC_MODEL_EXCHANGE, 1);
    if (!inst) return fmi3Error;
    inst->phase = FC_EVENT;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance c)
{
    if (!c) return fmi3Error;
    return st(fc_terminate((fc_instance *)c));
}

fmi3Status fmi3Reset(fmi3Instance c)
{
    if (!c) return fmi3Error;
    return st(fc_reset((fc_instance *)c));
}

/* -- values -- */

static fmi3Status check_counts(fc_instance *inst, const char *function, size_t nvr, size_t nValues)
{
    if (nvr != nValues) {
        fc_log(inst, FC_ERROR, "%s: %lu values for %lu scalar variables; refused", function, (unsigned long)nValues,
               (unsigned long)nvr);
        return fmi3Error;
    }
    return fmi3OK;
}

/* Read nvr values of the given types; `store(k, x)` writes each one in the caller's type. */
typedef void (*store_fn)(void *out, size_t k, double x);
static void store_f64(void *out, size_t k, double x) { ((fmi3Float64 *)out)[k] = x; }
static void store_i32(void *out, size_t k, double x) { ((fmi3Int32 *)out)[k] = (fmi3Int32)x; }
static void store_i64(void *out, size_t k, double x) { ((fmi3Int64 *)out)[k] = (fmi3Int64)x; }
static void store_bool(void *out, size_t k, double x) { ((fmi3Boolean *)out)[k] = x != 0.0; }

static fmi3Status get_values(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, void *values,
                             size_t nValues, unsigned types, const char *function, store_fn store)
{
    fc_instance *inst = open_call(c, function, READ_PHASES, -1, !(nvr && (!vr || !values)));
    fc_status worst = FC_OK, s;
    size_t i;
    double x;
    if (!inst) return fmi3Error;
    if (check_counts(inst, function, nvr, nValues) != fmi3OK) return fmi3Error;
    for (i = 0; i < nvr; i++) {
        s = fc_get_value(inst, vr[i], types, &x, function);
        if (s > worst) worst = s;
        if (s >= FC_ERROR) break;
        store(values, i, x);
    }
    return st(worst);
}

typedef double (*load_fn)(const void *in, size_t k);
static double load_f64(const void *in, size_t k) { return ((const fmi3Float64 *)in)[k]; }
static double load_i32(const void *in, size_t k) { return (double)((const fmi3Int32 *)in)[k]; }
static double load_i64(const void *in, size_t k)
{
    fmi3Int64 v = ((const fmi3Int64 *)in)[k];
    /* beyond what a double holds exactly, say it is out of range rather than round it into range */
    if (v > 9007199254740992LL || v < -9007199254740992LL) return v > 0 ? HUGE_VAL : -HUGE_VAL;
    return (double)v;
}
static double load_bool(const void *in, size_t k) { return ((const fmi3Boolean *)in)[k] ? 1.0 : 0.0; }

static fmi3Status set_values(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const void *values,
                             size_t nValues, unsigned types, const char *function, load_fn load)
{
    fc_instance *inst = open_call(c, function, ANY_PHASE, -1, !(nvr && (!vr || !values)));
    fc_status worst = FC_OK, s;
    size_t i;
    if (!inst) return fmi3Error;
    if (check_counts(inst, function, nvr, nValues) != fmi3OK) return fmi3Error;
    for (i = 0; i < nvr; i++) {
        s = fc_set_value(inst, vr[i], types, load(values, i), function);
        if (s > worst) worst = s;
    }
    return st(worst);
}

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 values[],
                          size_t nValues)
{
    return get_values(c, vr, nvr, values, nValues, BIT(FC_REAL), "fmi3GetFloat64", store_f64);
}

fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Int32 values[],
                        size_t nValues)
{
    return get_values(c, vr, nvr, values, nValues, BIT(FC_INTEGER), "fmi3GetInt32", store_i32);
}

fmi3Status fmi3GetInt64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Int64 values[],
                        size_t nValues)
{
    return get_values(c, vr, nvr, values, nValues, BIT(FC_ENUMERATION), "fmi3GetInt64", store_i64);
}

fmi3Status fmi3GetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Boolean values[],
                          size_t nValues)
{
    return get_values(c, vr, nvr, values, nValues, BIT(FC_BOOLEAN), "fmi3GetBoolean", store_bool);
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 values[],
                          size_t nValues)
{
    return set_values(c, vr, nvr, values, nValues, BIT(FC_REAL), "fmi3SetFloat64", load_f64);
}

fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 values[],
                        size_t nValues)
{
    return set_values(c, vr, nvr, values, nValues, BIT(FC_INTEGER), "fmi3SetInt32", load_i32);
}

fmi3Status fmi3SetInt64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Int64 values[],
                        size_t nValues)
{
    return set_values(c, vr, nvr, values, nValues, BIT(FC_ENUMERATION), "fmi3SetInt64", load_i64);
}

fmi3Status fmi3SetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Boolean values[],
                          size_t nValues)
{
    return set_values(c, vr, nvr, values, nValues, BIT(FC_BOOLEAN), "fmi3SetBoolean", load_bool);
}

/* Types this FMU has no variables of: any value reference is refused (an empty call is fine). */
#define NO_VARIABLES_OF(function, type, qualifier)                                                           \
    fmi3Status function(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, qualifier type values[],   \
                        size_t nValues)                                                                        \
    {                                                                                                          \
        (void)vr; (void)values; (void)nValues;                                                                 \
        if (!c) return fmi3Error;                                                                              \
        if (nvr == 0) return fmi3OK;                                                                           \
        return refuse(c, #function, "this FMU has no variables of that type");                                  \
    }

NO_VARIABLES_OF(fmi3GetFloat32, fmi3Float32, )
NO_VARIABLES_OF(fmi3GetInt8, fmi3Int8, )
NO_VARIABLES_OF(fmi3GetUInt8, fmi3UInt8, )
NO_VARIABLES_OF(fmi3GetInt16, fmi3Int16, )
NO_VARIABLES_OF(fmi3GetUInt16, fmi3UInt16, )
NO_VARIABLES_OF(fmi3GetUInt32, fmi3UInt32, )
NO_VARIABLES_OF(fmi3GetUInt64, fmi3UInt64, )
NO_VARIABLES_OF(fmi3GetString, fmi3String, )
NO_VARIABLES_OF(fmi3SetFloat32, fmi3Float32, const)
NO_VARIABLES_OF(fmi3SetInt8, fmi3Int8, const)
NO_VARIABLES_OF(fmi3SetUInt8, fmi3UInt8, const)
NO_VARIABLES_OF(fmi3SetInt16, fmi3Int16, const)
NO_VARIABLES_OF(fmi3SetUInt16, fmi3UInt16, const)
NO_VARIABLES_OF(fmi3SetUInt32, fmi3UInt32, const)
NO_VARIABLES_OF(fmi3SetUInt64, fmi3UInt64, const)
NO_VARIABLES_OF(fmi3SetString, fmi3String, const)

fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                         fmi3Binary values[], size_t nValues)
{
    (void)vr; (void)valueSizes; (void)values; (void)nValues;
    if (!c) return fmi3Error;
    return nvr ? refuse(c, "fmi3GetBinary", "this FMU has no Binary variables") : fmi3OK;
}

fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues)
{
    (void)vr; (void)valueSizes; (void)values; (void)nValues;
    if (!c) return fmi3Error;
    return nvr ? refuse(c, "fmi3SetBinary", "this FMU has no Binary variables") : fmi3OK;
}

fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[])
{
    (void)vr; (void)nvr; (void)values;
    return refuse(c, "fmi3GetClock", "this FMU has no clocks");
}

fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[])
{
    (void)vr; (void)nvr; (void)values;
    return refuse(c, "fmi3SetClock", "this FMU has no clocks");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference valueReference,
                                               size_t *nDependencies)
{
    (void)valueReference; (void)nDependencies;
    return refuse(c, "fmi3GetNumberOfVariableDependencies", "dependencies are given in modelDescription.xml only");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies)
{
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    return refuse(c, "fmi3GetVariableDependencies", "dependencies are given in modelDescription.xml only");
}

/* -- FMU state -- */

fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *FMUState)
{
    fc_instance *inst = open_call(c, "fmi3GetFMUState", ANY_PHASE, -1, FMUState != NULL);
    void *snapshot = NULL;
    if (!inst) return fmi3Error;
    snapshot = *FMUState;
    if (fc_snapshot_take(inst, &snapshot) != FC_OK) return fmi3Error;
    *FMUState = snapshot;
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState FMUState)
{
    fc_instance *inst = open_call(c, "fmi3SetFMUState", ANY_PHASE, -1, 1);
    if (!inst) return fmi3Error;
    return st(fc_snapshot_restore(inst, FMUState, "fmi3SetFMUState"));
}

fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *FMUState)
{
    fc_instance *inst = open_call(c, "fmi3FreeFMUState", ANY_PHASE, -1, FMUState != NULL);
    if (!inst) return fmi3Error;
    fc_snapshot_free(*FMUState);
    *FMUState = NULL;
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState FMUState, size_t *size)
{
    fc_instance *inst = open_call(c, "fmi3SerializedFMUStateSize", ANY_PHASE, -1, size != NULL);
    if (!inst) return fmi3Error;
    return st(fc_snapshot_serialized_size(inst, FMUState, size, "fmi3SerializedFMUStateSize"));
}

fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState FMUState, fmi3Byte serializedState[], size_t size)
{
    fc_instance *inst = open_call(c, "fmi3SerializeFMUState", ANY_PHASE, -1, serializedState != NULL);
    if (!inst) return fmi3Error;
    return st(fc_snapshot_serialize(inst, FMUState, (unsigned char *)serializedState, size, "fmi3SerializeFMUState"));
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState)
{
    fc_instance *inst = open_call(c, "fmi3DeserializeFMUState", ANY_PHASE, -1, FMUState != NULL);
    if (!inst) return fmi3Error;
    return st(fc_snapshot_deserialize(inst, (const unsigned char *)serializedState, size, FMUState, "fmi3DeserializeFMUState"));
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return refuse(c, "fmi3GetDirectionalDerivative", "not provided by this FMU");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return refuse(c, "fmi3GetAdjointDerivative", "not provided by this FMU");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance c)
{
    return refuse(c, "fmi3EnterConfigurationMode", "this FMU has no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance c)
{
    return refuse(c, "fmi3ExitConfigurationMode", "this FMU has no structural parameters");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[])
{
    (void)vr; (void)nvr; (void)intervals; (void)qualifiers;
    return refuse(c, "fmi3GetIntervalDecimal", "this FMU has no clocks");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                   fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[])
{
    (void)vr; (void)nvr; (void)counters; (void)resolutions; (void)qualifiers;
    return refuse(c, "fmi3GetIntervalFraction", "this FMU has no clocks");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 shifts[])
{
    (void)vr; (void)nvr; (void)shifts;
    return refuse(c, "fmi3GetShiftDecimal", "this FMU has no clocks");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 counters[],
                                fmi3UInt64 resolutions[])
{
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return refuse(c, "fmi3GetShiftFraction", "this FMU has no clocks");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                  const fmi3Float64 intervals[])
{
    (void)vr; (void)nvr; (void)intervals;
    return refuse(c, "fmi3SetIntervalDecimal", "this FMU has no clocks");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return refuse(c, "fmi3SetIntervalFraction", "this FMU has no clocks");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 shifts[])
{
    (void)vr; (void)nvr; (void)shifts;
    return refuse(c, "fmi3SetShiftDecimal", "this FMU has no clocks");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return refuse(c, "fmi3SetShiftFraction", "this FMU has no clocks");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c)
{
    fc_instance *inst = open_call(c, "fmi3EvaluateDiscreteStates", FC_EVENT, -1, 1);
    return inst ? fmi3OK : fmi3Error;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime)
{
    fc_instance *inst = open_call(c, "fmi3UpdateDiscreteStates", FC_EVENT, -1,
                                  discreteStatesNeedUpdate && terminateSimulation &&
                                      nominalsOfContinuousStatesChanged && valuesOfContinuousStatesChanged &&
                                      nextEventTimeDefined && nextEventTime);
    if (!inst) return fmi3Error;
    /* no discrete states and no time events */
    *discreteStatesNeedUpdate = fmi3False;
    *terminateSimulation = fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = fmi3False;
    *nextEventTimeDefined = fmi3False;
    *nextEventTime = 0.0;
    return fmi3OK;
}

/* -- model exchange -- */

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c)
{
    fc_instance *inst = open_call(c, "fmi3EnterContinuousTimeMode", FC_EVENT, FC_MODEL_EXCHANGE, 1);
    if (!inst) return fmi3Error;
    inst->phase = FC_CONTINUOUS_TIME;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation)
{
    fc_instance *inst = open_call(c, "fmi3CompletedIntegratorStep", FC_CONTINUOUS_TIME, FC_MODEL_EXCHANGE,
                                  enterEventMode && terminateSimulation);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!inst) return fmi3Error;
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time)
{
    fc_instance *inst = open_call(c, "fmi3SetTime", ANY_PHASE, FC_MODEL_EXCHANGE, 1);
    if (!inst) return fmi3Error;
    return st(fc_set_time(inst, time));
}

fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 continuousStates[], size_t nContinuousStates)
{
    fc_instance *inst = open_call(c, "fmi3SetContinuousStates", ANY_PHASE, FC_MODEL_EXCHANGE, 1);
    if (!inst) return fmi3Error;
    return st(fc_set_states(inst, continuousStates, nContinuousStates));
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 derivatives[], size_t nContinuousStates)
{
    fc_instance *inst = open_call(c, "fmi3GetContinuousStateDerivatives", ANY_PHASE, FC_MODEL_EXCHANGE, 1);
    if (!inst) return fmi3Error;
    return st(fc_get_derivatives(inst, derivatives, nContinuousStates));
}

fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 eventIndicators[], size_t nEventIndicators)
{
    fc_instance *inst = open_call(c, "fmi3GetEventIndicators", READ_PHASES, FC_MODEL_EXCHANGE, 1);
    (void)eventIndicators;
    if (!inst) return fmi3Error;
    if (nEventIndicators != 0) {
        fc_log(inst, FC_ERROR, "fmi3GetEventIndicators: %lu asked, this FMU has none; refused",
               (unsigned long)nEventIndicators);
        return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 continuousStates[], size_t nContinuousStates)
{
    fc_instance *inst = open_call(c, "fmi3GetContinuousStates", ANY_PHASE, FC_MODEL_EXCHANGE, 1);
    if (!inst) return fmi3Error;
    return st(fc_get_states(inst, continuousStates, nContinuousStates));
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 nominals[], size_t nContinuousStates)
{
    fc_instance *inst = open_call(c, "fmi3GetNominalsOfContinuousStates", ANY_PHASE, FC_MODEL_EXCHANGE, 1);
    if (!inst) return fmi3Error;
    return st(fc_get_nominals(inst, nominals, nContinuousStates));
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *nEventIndicators)
{
    fc_instance *inst = open_call(c, "fmi3GetNumberOfEventIndicators", ANY_PHASE, -1, nEventIndicators != NULL);
    if (!inst) return fmi3Error;
    *nEventIndicators = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *nContinuousStates)
{
    fc_instance *inst = open_call(c, "fmi3GetNumberOfContinuousStates", ANY_PHASE, -1, nContinuousStates != NULL);
    if (!inst) return fmi3Error;
    *nContinuousStates = inst->interface == FC_MODEL_EXCHANGE ? (size_t)inst->model->n_states : 0;
    return fmi3OK;
}

/* -- co-simulation -- */

fmi3Status fmi3EnterStepMode(fmi3Instance c)
{
    return refuse(c, "fmi3EnterStepMode", "this FMU has no event mode in co-simulation; it is in Step Mode after "
                  "fmi3ExitInitializationMode");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues)
{
    (void)vr; (void)nvr; (void)orders; (void)values; (void)nValues;
    return refuse(c, "fmi3GetOutputDerivatives", "this FMU gives no output derivatives");
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    fc_instance *inst = open_call(c, "fmi3DoStep", ANY_PHASE, FC_COSIMULATION,
                                  eventHandlingNeeded && terminateSimulation && earlyReturn && lastSuccessfulTime);
    fc_status status;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!inst) return fmi3Error;
    status = fc_do_step(inst, currentCommunicationPoint, communicationStepSize);
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = inst->time;
    return st(status);
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime)
{
    (void)clockReference; (void)activationTime;
    return refuse(c, "fmi3ActivateModelPartition", "scheduled execution is not offered");
}
