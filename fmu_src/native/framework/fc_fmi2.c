/* FMI 2.0 entry points (co-simulation and model exchange) for the model `fc_this_model`.
 *
 * Each function checks its arguments and phase, then calls the framework (fc_instance.c).
 * The host's logger is always called with "%s" as its format and the message as argument.
 */
#include "fmi2Functions.h"
#include "fc_model.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

extern const fc_model fc_this_model;

#define ANY_PHASE (FC_INSTANTIATED | FC_INITIALIZATION | FC_STEP | FC_EVENT | FC_CONTINUOUS_TIME | FC_TERMINATED)
#define READ_PHASES (FC_INITIALIZATION | FC_STEP | FC_EVENT | FC_CONTINUOUS_TIME | FC_TERMINATED)

static const char *const categories[] = {"logStatusWarning", "logStatusDiscard", "logStatusError",
                                         "logStatusFatal", "logAll"};

static void emit(const fc_instance *inst, fc_status status, const char *category, const char *message)
{
    fmi2CallbackLogger logger = (fmi2CallbackLogger)inst->host_logger;
    if (logger) logger((fmi2ComponentEnvironment)inst->host_environment, inst->name, (fmi2Status)status, category,
                       "%s", message);
}

static fmi2Status st(fc_status s) { return (fmi2Status)s; }

/* The instance, if the call may go on: an instance of the right interface, arrays present. */
static fc_instance *open_call(fmi2Component c, const char *function, int phases, int interface, int arrays_ok)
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

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categoryList[])
{
    fc_instance *inst = open_call(c, "fmi2SetDebugLogging", ANY_PHASE, -1, !(nCategories && !categoryList));
    size_t i, k;
    if (!inst) return fmi2Error;
    for (i = 0; i < nCategories; i++) {
        int known = 0;
        for (k = 0; k < sizeof categories / sizeof categories[0]; k++)
            if (categoryList[i] && strcmp(categoryList[i], categories[k]) == 0) known = 1;
        if (!known) {
            fc_log(inst, FC_ERROR, "fmi2SetDebugLogging: unknown log category \"%s\"; refused",
                   categoryList[i] ? categoryList[i] : "(null)");
            return fmi2Error;
        }
    }
    inst->logging_on = loggingOn != fmi2False;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    fc_interface interface;
    (void)fmuResourceLocation; /* these FMUs need no resources: NULL is fine */
    (void)visible;
    if (!functions) return NULL;
    if (fmuType == fmi2ModelExchange) {
        interface = FC_MODEL_EXCHANGE;
    } else if (fmuType == fmi2CoSimulation) {
        interface = FC_COSIMULATION;
    } else {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName ? instanceName : "(unnamed)", fmi2Error,
                              "logStatusError", "%s", "fmi2Instantiate: unknown fmuType (neither fmi2ModelExchange "
                              "nor fmi2CoSimulation); refused");
        return NULL;
    }
    return (fmi2Component)fc_create(&fc_this_model, instanceName, fmuGUID, interface, loggingOn != fmi2False, emit,
                                    functions->componentEnvironment, (fc_host_function)functions->logger);
}

void fmi2FreeInstance(fmi2Component c)
{
    fc_destroy((fc_instance *)c);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    fc_instance *inst = open_call(c, "fmi2SetupExperiment", FC_INSTANTIATED, -1, 1);
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (!inst) return fmi2Error;
    if (!isfinite(startTime)) {
        fc_log(inst, FC_ERROR, "fmi2SetupExperiment: start time %.17g is not finite; refused", startTime);
        return fmi2Error;
    }
    inst->start_time = inst->time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    fc_instance *inst = (fc_instance *)c;
    if (!inst) return fmi2Error;
    return st(fc_enter_initialization(inst, inst->start_time));
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    if (!c) return fmi2Error;
    return st(fc_exit_initialization((fc_instance *)c));
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    if (!c) return fmi2Error;
    return st(fc_terminate((fc_instance *)c));
}

fmi2Status fmi2Reset(fmi2Component c)
{
    if (!c) return fmi2Error;
    return st(fc_reset((fc_instance *)c));
}

/* -- values -- */

static fmi2Status get_values(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, unsigned types,
                             const char *function, double *out)
{
    fc_instance *inst = open_call(c, function, READ_PHASES, -1, !(nvr && (!vr || !out)));
    fc_status worst = FC_OK, s;
    size_t i;
    if (!inst) return fmi2Error;
    for (i = 0; i < nvr; i++) {
        s = fc_get_value(inst, vr[i], types, &out[i], function);
        if (s > worst) worst = s;
        if (s >= FC_ERROR) break;
    }
    return st(worst);
}

#define BIT FC_TYPE_BIT

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    return get_values(c, vr, nvr, BIT(FC_REAL), "fmi2GetReal", value);
}

static fmi2Status get_converted(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, unsigned types,
                                const char *function, void *value, int boolean)
{
    double buf[64];
    size_t done, n, k;
    fmi2Status status = fmi2OK, s;
    if (nvr == 0 || !vr || !value) return get_values(c, vr, nvr, types, function, nvr ? NULL : buf);
    for (done = 0; done < nvr; done += n) {
        n = nvr - done > 64 ? 64 : nvr - done;
        s = get_values(c, vr + done, n, types, function, buf);
        if (s > status) status = s;
        if (s >= fmi2Error) return s;
        for (k = 0; k < n; k++) {
            if (boolean) ((fmi2Boolean *)value)[done + k] = buf[k] != 0.0 ? fmi2True : fmi2False;
            else ((fmi2Integer *)value)[done + k] = (fmi2Integer)buf[k];
        }
    }
    return status;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    return get_converted(c, vr, nvr, BIT(FC_INTEGER) | BIT(FC_ENUMERATION), "fmi2GetInteger", value, 0);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    return get_converted(c, vr, nvr, BIT(FC_BOOLEAN), "fmi2GetBoolean", value, 1);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    fc_instance *inst = open_call(c, "fmi2GetString", READ_PHASES, -1, !(nvr && (!vr || !value)));
    if (!inst) return fmi2Error;
    if (nvr) {
        fc_log(inst, FC_ERROR, "fmi2GetString: %s has no String variables (value reference %u); refused",
               inst->model->identifier, (unsigned)vr[0]);
        return fmi2Error;
    }
    return fmi2OK;
}

static fmi2Status set_values(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, unsigned types,
                             const char *function, const fmi2Real *real, const fmi2Integer *integer,
                             const fmi2Boolean *boolean)
{
    fc_instance *inst = open_call(c, function, ANY_PHASE, -1,
                                  !(nvr && (!vr || (!real && !integer && !boolean))));
    fc_status worst = FC_OK, s;
    size_t i;
    if (!inst) return fmi2Error;
    for (i = 0; i < nvr; i++) {
        double x = real ? real[i] : integer ? (double)integer[i] : (boolean[i] != fmi2False ? 1.0 : 0.0);
        s = fc_set_value(inst, vr[i], types, x, function);
        if (s > worst) worst = s;
    }
    return st(worst);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    return set_values(c, vr, nvr, BIT(FC_REAL), "fmi2SetReal", value, NULL, NULL);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{
    return set_values(c, vr, nvr, BIT(FC_INTEGER) | BIT(FC_ENUMERATION), "fmi2SetInteger", NULL, value, NULL);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{
    return set_values(c, vr, nvr, BIT(FC_BOOLEAN), "fmi2SetBoolean", NULL, NULL, value);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{
    fc_instance *inst = open_call(c, "fmi2SetString", ANY_PHASE, -1, !(nvr && (!vr || !value)));
    if (!inst) return fmi2Error;
    if (nvr) {
        fc_log(inst, FC_ERROR, "fmi2SetString: %s has no String variables (value reference %u); choices are "
               "Enumerations, set with fmi2SetInteger; refused", inst->model->identifier, (unsigned)vr[0]);
        return fmi2Error;
    }
    return fmi2OK;
}

/* -- FMU state -- */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    fc_instance *inst = open_call(c, "fmi2GetFMUstate", ANY_PHASE, -1, FMUstate != NULL);
    void *snapshot = NULL;
    if (!inst) return fmi2Error;
    snapshot = *FMUstate;
    if (fc_snapshot_take(inst, &snapshot) != FC_OK) return fmi2Error;
    *FMUstate = snapshot;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    fc_instance *inst = open_call(c, "fmi2SetFMUstate", ANY_PHASE, -1, 1);
    if (!inst) return fmi2Error;
    return st(fc_snapshot_restore(inst, FMUstate, "fmi2SetFMUstate"));
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    fc_instance *inst = open_call(c, "fmi2FreeFMUstate", ANY_PHASE, -1, FMUstate != NULL);
    if (!inst) return fmi2Error;
    fc_snapshot_free(*FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    fc_instance *inst = open_call(c, "fmi2SerializedFMUstateSize", ANY_PHASE, -1, size != NULL);
    if (!inst) return fmi2Error;
    return st(fc_snapshot_serialized_size(inst, FMUstate, size, "fmi2SerializedFMUstateSize"));
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size)
{
    fc_instance *inst = open_call(c, "fmi2SerializeFMUstate", ANY_PHASE, -1, serializedState != NULL);
    if (!inst) return fmi2Error;
    return st(fc_snapshot_serialize(inst, FMUstate, (unsigned char *)serializedState, size, "fmi2SerializeFMUstate"));
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    fc_instance *inst = open_call(c, "fmi2DeSerializeFMUstate", ANY_PHASE, -1, FMUstate != NULL);
    if (!inst) return fmi2Error;
    return st(fc_snapshot_deserialize(inst, (const unsigned char *)serializedState, size, FMUstate, "fmi2DeSerializeFMUstate"));
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    if (c) fc_log((fc_instance *)c, FC_ERROR, "fmi2GetDirectionalDerivative: not provided by this FMU");
    return fmi2Error;
}

/* -- model exchange -- */

fmi2Status fmi2EnterEventMode(fmi2Component c)
{
    fc_instance *inst = open_call(c, "fmi2EnterEventMode", FC_EVENT | FC_CONTINUOUS_TIME, FC_MODEL_EXCHANGE, 1);
    if (!inst) return fmi2Error;
    inst->phase = FC_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo)
{
    fc_instance *inst = open_call(c, "fmi2NewDiscreteStates", FC_EVENT, FC_MODEL_EXCHANGE, eventInfo != NULL);
    if (!inst) return fmi2Error;
    /* no discrete states, no time events: nothing changes at an event */
    eventInfo->newDiscreteStatesNeeded = fmi2False;
    eventInfo->terminateSimulation = fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    eventInfo->valuesOfContinuousStatesChanged = fmi2False;
    eventInfo->nextEventTimeDefined = fmi2False;
    eventInfo->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c)
{
    fc_instance *inst = open_call(c, "fmi2EnterContinuousTimeMode", FC_EVENT, FC_MODEL_EXCHANGE, 1);
    if (!inst) return fmi2Error;
    inst->phase = FC_CONTINUOUS_TIME;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation)
{
    fc_instance *inst = open_call(c, "fmi2CompletedIntegratorStep", FC_CONTINUOUS_TIME, FC_MODEL_EXCHANGE,
                                  enterEventMode && terminateSimulation);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!inst) return fmi2Error;
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    fc_instance *inst = open_call(c, "fmi2SetTime", ANY_PHASE, FC_MODEL_EXCHANGE, 1);
    if (!inst) return fmi2Error;
    return st(fc_set_time(inst, time));
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    fc_instance *inst = open_call(c, "fmi2SetContinuousStates", ANY_PHASE, FC_MODEL_EXCHANGE, 1);
    if (!inst) return fmi2Error;
    return st(fc_set_states(inst, x, nx));
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx)
{
    fc_instance *inst = open_call(c, "fmi2GetDerivatives", ANY_PHASE, FC_MODEL_EXCHANGE, 1);
    if (!inst) return fmi2Error;
    return st(fc_get_derivatives(inst, derivatives, nx));
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni)
{
    fc_instance *inst = open_call(c, "fmi2GetEventIndicators", READ_PHASES, FC_MODEL_EXCHANGE, 1);
    (void)eventIndicators;
    if (!inst) return fmi2Error;
    if (ni != 0) {
        fc_log(inst, FC_ERROR, "fmi2GetEventIndicators: %lu asked, this FMU has none; refused", (unsigned long)ni);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    fc_instance *inst = open_call(c, "fmi2GetContinuousStates", ANY_PHASE, FC_MODEL_EXCHANGE, 1);
    if (!inst) return fmi2Error;
    return st(fc_get_states(inst, x, nx));
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx)
{
    fc_instance *inst = open_call(c, "fmi2GetNominalsOfContinuousStates", ANY_PHASE, FC_MODEL_EXCHANGE, 1);
    if (!inst) return fmi2Error;
    return st(fc_get_nominals(inst, x_nominal, nx));
}

/* -- co-simulation -- */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    if (c) fc_log((fc_instance *)c, FC_ERROR, "fmi2SetRealInputDerivatives: this FMU does not interpolate inputs "
                  "(canInterpolateInputs = false); refused");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    if (c) fc_log((fc_instance *)c, FC_ERROR, "fmi2GetRealOutputDerivatives: this FMU gives no output derivatives "
                  "(maxOutputDerivativeOrder = 0); refused");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentCommunicationPoint)
{
    fc_instance *inst = open_call(c, "fmi2DoStep", ANY_PHASE, FC_COSIMULATION, 1);
    (void)noSetFMUStatePriorToCurrentCommunicationPoint;
    if (!inst) return fmi2Error;
    return st(fc_do_step(inst, currentCommunicationPoint, communicationStepSize));
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    if (c) fc_log((fc_instance *)c, FC_ERROR, "fmi2CancelStep: steps are never asynchronous here; refused");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    (void)s; (void)value;
    if (c) fc_log((fc_instance *)c, FC_DISCARD, "fmi2GetStatus: steps are never asynchronous here");
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    fc_instance *inst = open_call(c, "fmi2GetRealStatus", ANY_PHASE, FC_COSIMULATION, value != NULL);
    if (!inst) return fmi2Error;
    if (s != fmi2LastSuccessfulTime) {
        fc_log(inst, FC_DISCARD, "fmi2GetRealStatus: only fmi2LastSuccessfulTime is available");
        return fmi2Discard;
    }
    *value = inst->time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s; (void)value;
    if (c) fc_log((fc_instance *)c, FC_DISCARD, "fmi2GetIntegerStatus: no integer status is available");
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    fc_instance *inst = open_call(c, "fmi2GetBooleanStatus", ANY_PHASE, FC_COSIMULATION, value != NULL);
    if (!inst) return fmi2Error;
    if (s != fmi2Terminated) {
        fc_log(inst, FC_DISCARD, "fmi2GetBooleanStatus: only fmi2Terminated is available");
        return fmi2Discard;
    }
    *value = fmi2False; /* the FMU never asks to end the simulation */
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)s; (void)value;
    if (c) fc_log((fc_instance *)c, FC_DISCARD, "fmi2GetStringStatus: no string status is available");
    return fmi2Discard;
}
