/* The FMI state machine, value access and FMU state, common to FMI 2.0 and FMI 3.0.
 *
 * Every refusal changes nothing and is logged with status Error naming the call, the variable
 * and the reason: a refused value keeps the previous one, and the instance then refuses to
 * step (Discard) until that variable gets a valid value, so a run never goes on silently with
 * a value the host did not mean.
 */
#include "fc_model.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const char *category_of(fc_status status)
{
    switch (status) {
    case FC_WARNING: return "logStatusWarning";
    case FC_DISCARD: return "logStatusDiscard";
    case FC_ERROR: return "logStatusError";
    case FC_FATAL: return "logStatusFatal";
    default: return "logAll";
    }
}

void fc_log(const fc_instance *inst, fc_status status, const char *fmt, ...)
{
    char message[FC_MESSAGE_SIZE];
    va_list args;
    if (!inst || !inst->emit) return;
    /* debug messages only when the host asked for them; problems always */
    if (status == FC_OK && !inst->logging_on) return;
    va_start(args, fmt);
    vsnprintf(message, sizeof message, fmt, args);
    va_end(args);
    inst->emit(inst, status, category_of(status), message);
}

const char *fc_phase_name(int phase)
{
    switch (phase) {
    case FC_INSTANTIATED: return "Instantiated";
    case FC_INITIALIZATION: return "Initialization Mode";
    case FC_STEP: return "Step Mode";
    case FC_EVENT: return "Event Mode";
    case FC_CONTINUOUS_TIME: return "Continuous-Time Mode";
    case FC_TERMINATED: return "Terminated";
    default: return "an unknown phase";
    }
}

fc_status fc_allowed(fc_instance *inst, int phases, const char *function)
{
    if (inst->phase & phases) return FC_OK;
    fc_log(inst, FC_ERROR, "%s: not allowed in %s; the call is refused and changes nothing", function,
           fc_phase_name(inst->phase));
    return FC_ERROR;
}

static char *copy_text(const char *text)
{
    size_t n = strlen(text) + 1;
    char *copy = (char *)malloc(n);
    if (copy) memcpy(copy, text, n);
    return copy;
}

static void set_start_values(fc_instance *inst)
{
    int i;
    for (i = 0; i < inst->model->n_variables; i++) {
        inst->values[i] = inst->model->variables[i].start;
        inst->refused[i] = 0;
    }
    memset(inst->state, 0, inst->model->state_size ? inst->model->state_size : 1);
    inst->time = inst->start_time = 0.0;
    inst->outputs_valid = 0;
    inst->built = 0;
    inst->failed = 0;
    inst->failure[0] = '\0';
}

fc_instance *fc_create(const fc_model *model, const char *name, const char *token, fc_interface interface,
                       int logging_on, void (*emit)(const fc_instance *, fc_status, const char *, const char *),
                       void *host_environment, fc_host_function host_logger)
{
    fc_instance probe, *inst;
    const char *shown = (name && name[0]) ? name : "(unnamed)";
    /* a stack instance so that a refused instantiation can still be logged */
    memset(&probe, 0, sizeof probe);
    probe.model = model;
    probe.name = (char *)shown;
    probe.emit = emit;
    probe.host_environment = host_environment;
    probe.host_logger = host_logger;
    if (!name || !name[0]) {
        fc_log(&probe, FC_ERROR, "instantiate: the instance name is missing or empty; refused");
        return NULL;
    }
    if (!token || strcmp(token, model->token) != 0) {
        fc_log(&probe, FC_ERROR,
               "instantiate: the GUID / instantiation token \"%s\" is not this FMU's \"%s\" (modelDescription.xml "
               "and binary do not match); refused", token ? token : "(null)", model->token);
        return NULL;
    }
    if (interface == FC_MODEL_EXCHANGE && model->n_states == 0) {
        fc_log(&probe, FC_ERROR, "instantiate: %s offers co-simulation only, not model exchange; refused",
               model->identifier);
        return NULL;
    }
    inst = (fc_instance *)calloc(1, sizeof *inst);
    if (!inst) return NULL;
    *inst = probe;
    inst->name = copy_text(name);
    inst->values = (double *)calloc((size_t)model->n_variables, sizeof(double));
    inst->refused = (unsigned char *)calloc((size_t)model->n_variables, 1);
    inst->state = calloc(1, model->state_size ? model->state_size : 1);
    inst->cache = calloc(1, model->cache_size ? model->cache_size : 1);
    if (!inst->name || !inst->values || !inst->refused || !inst->state || !inst->cache) {
        fc_log(&probe, FC_ERROR, "instantiate: out of memory");
        fc_destroy(inst);
        return NULL;
    }
    inst->interface = interface;
    inst->logging_on = logging_on;
    inst->phase = FC_INSTANTIATED;
    set_start_values(inst);
    return inst;
}

void fc_destroy(fc_instance *inst)
{
    if (!inst) return;
    if (inst->model && inst->model->release && inst->cache) inst->model->release(inst);
    free(inst->name);
    free(inst->values);
    free(inst->refused);
    free(inst->state);
    free(inst->cache);
    free(inst);
}

static const char *type_name(fc_type type)
{
    switch (type) {
    case FC_REAL: return "Real";
    case FC_INTEGER: return "Integer";
    case FC_BOOLEAN: return "Boolean";
    default: return "Enumeration";
    }
}

/* Why `x` is not an acceptable value of `var`, or NULL. */
static const char *range_problem(const fc_variable *var, double x, char *buf, size_t n)
{
    if (!isfinite(x)) return "not finite";
    if (var->type != FC_REAL && x != floor(x)) return "not a whole number";
    if (x < var->lo || (var->lo_open && x == var->lo)) {
        snprintf(buf, n, "below its minimum: must be %s %.17g", var->lo_open ? ">" : ">=", var->lo);
        return buf;
    }
    if (x > var->hi || (var->hi_open && x == var->hi)) {
        snprintf(buf, n, "above its maximum: must be %s %.17g", var->hi_open ? "<" : "<=", var->hi);
        return buf;
    }
    return NULL;
}

static int settable_phases(const fc_variable *var)
{
    if (var->causality == FC_INPUT)
        return FC_INSTANTIATED | FC_INITIALIZATION | FC_STEP | FC_EVENT | FC_CONTINUOUS_TIME;
    if (var->variability == FC_TUNABLE) return FC_INSTANTIATED | FC_INITIALIZATION | FC_STEP | FC_EVENT;
    return FC_INSTANTIATED | FC_INITIALIZATION;
}

static const char *requested_name(unsigned types)
{
    if (types & FC_TYPE_BIT(FC_REAL)) return "Real";
    if (types & FC_TYPE_BIT(FC_INTEGER)) return "Integer";
    if (types & FC_TYPE_BIT(FC_BOOLEAN)) return "Boolean";
    return "Enumeration";
}

static fc_status refuse_value(fc_instance *inst, uint32_t vr, double value, const char *function, const char *why)
{
    const fc_variable *var = &inst->model->variables[vr];
    inst->refused[vr] = 1;
    fc_log(inst, FC_ERROR, "%s: %s = %.17g refused (%s); %s kept at %.17g, and the FMU will not step until %s "
           "gets a valid value", function, var->name, value, why, var->name, inst->values[vr], var->name);
    return FC_ERROR;
}

fc_status fc_set_value(fc_instance *inst, uint32_t vr, unsigned types, double value, const char *function)
{
    const fc_variable *var;
    const char *why;
    char buf[160];
    double old;
    if (vr >= (uint32_t)inst->model->n_variables) {
        fc_log(inst, FC_ERROR, "%s: unknown value reference %u; refused", function, (unsigned)vr);
        return FC_ERROR;
    }
    var = &inst->model->variables[vr];
    if (!(types & FC_TYPE_BIT(var->type))) {
        fc_log(inst, FC_ERROR, "%s: %s (value reference %u) is of type %s, not %s; refused", function, var->name,
               (unsigned)vr, type_name(var->type), requested_name(types));
        return FC_ERROR;
    }
    if (var->causality == FC_OUTPUT || var->causality == FC_INDEPENDENT) {
        fc_log(inst, FC_ERROR, "%s: %s is an %s and cannot be set; refused", function, var->name,
               var->causality == FC_OUTPUT ? "output" : "independent variable");
        return FC_ERROR;
    }
    if (!(inst->phase & settable_phases(var))) {
        fc_log(inst, FC_ERROR, "%s: %s (%s %s) cannot be set in %s; refused, %s kept at %.17g", function,
               var->name, var->variability == FC_TUNABLE ? "tunable" : (var->causality == FC_INPUT ? "input" : "fixed"),
               var->causality == FC_INPUT ? "variable" : "parameter", fc_phase_name(inst->phase), var->name,
               inst->values[vr]);
        return FC_ERROR;
    }
    why = range_problem(var, value, buf, sizeof buf);
    if (why) return refuse_value(inst, vr, value, function, why);
    old = inst->values[vr];
    inst->values[vr] = value;
    if (var->causality == FC_PARAMETER && inst->model->check && inst->model->check(inst) != FC_OK) {
        inst->values[vr] = old;
        return refuse_value(inst, vr, value, function, "inconsistent with the other parameters, see above");
    }
    inst->refused[vr] = 0;
    inst->outputs_valid = 0;
    if (var->causality == FC_PARAMETER && old != value) inst->built = 0;
    return FC_OK;
}

static fc_status build(fc_instance *inst)
{
    fc_status status;
    if (inst->built) return FC_OK;
    status = inst->model->setup ? inst->model->setup(inst) : FC_OK;
    if (status == FC_OK) inst->built = 1;
    return status;
}

fc_status fc_ensure_outputs(fc_instance *inst)
{
    fc_status status = build(inst);
    if (status != FC_OK) return status;
    if (!inst->outputs_valid) {
        status = inst->model->outputs ? inst->model->outputs(inst) : FC_OK;
        if (status != FC_OK) return status;
        inst->outputs_valid = 1;
    }
    return FC_OK;
}

fc_status fc_get_value(fc_instance *inst, uint32_t vr, unsigned types, double *value, const char *function)
{
    const fc_variable *var;
    fc_status status;
    if (vr >= (uint32_t)inst->model->n_variables) {
        fc_log(inst, FC_ERROR, "%s: unknown value reference %u; refused", function, (unsigned)vr);
        return FC_ERROR;
    }
    var = &inst->model->variables[vr];
    if (!(types & FC_TYPE_BIT(var->type))) {
        fc_log(inst, FC_ERROR, "%s: %s (value reference %u) is of type %s, not %s; refused", function, var->name,
               (unsigned)vr, type_name(var->type), requested_name(types));
        return FC_ERROR;
    }
    if (var->causality == FC_INDEPENDENT) {
        *value = inst->time;
        return FC_OK;
    }
    if (var->causality == FC_OUTPUT) {
        status = fc_ensure_outputs(inst);
        if (status != FC_OK) return status;
    }
    *value = inst->values[vr];
    return FC_OK;
}

fc_status fc_enter_initialization(fc_instance *inst, double start_time)
{
    fc_status status;
    if (fc_allowed(inst, FC_INSTANTIATED, "enterInitializationMode") != FC_OK) return FC_ERROR;
    if (!isfinite(start_time)) {
        fc_log(inst, FC_ERROR, "enterInitializationMode: start time %.17g is not finite; refused", start_time);
        return FC_ERROR;
    }
    inst->start_time = inst->time = start_time;
    inst->phase = FC_INITIALIZATION;
    inst->outputs_valid = 0;
    status = build(inst);
    if (status != FC_OK) {
        inst->failed = 1;
        snprintf(inst->failure, sizeof inst->failure, "the model could not be built from its parameters");
    }
    return status;
}

fc_status fc_exit_initialization(fc_instance *inst)
{
    fc_status status;
    if (fc_allowed(inst, FC_INITIALIZATION, "exitInitializationMode") != FC_OK) return FC_ERROR;
    inst->phase = inst->interface == FC_COSIMULATION ? FC_STEP : FC_EVENT;
    status = build(inst);
    if (status != FC_OK) {
        inst->failed = 1;
        snprintf(inst->failure, sizeof inst->failure, "the model could not be built from its parameters");
        return status;
    }
    inst->failed = 0;
    inst->failure[0] = '\0';
    return FC_OK;
}

/* Names of the variables whose last value was refused, into buf; 0 if none. */
static int refused_names(const fc_instance *inst, char *buf, size_t n)
{
    int i, count = 0;
    size_t used = 0;
    buf[0] = '\0';
    for (i = 0; i < inst->model->n_variables; i++) {
        if (!inst->refused[i]) continue;
        if (used + 1 < n) {
            int w = snprintf(buf + used, n - used, "%s%s", count ? ", " : "", inst->model->variables[i].name);
            if (w > 0) used += (size_t)w;
            if (used >= n) used = n - 1;
        }
        count++;
    }
    return count;
}

fc_status fc_do_step(fc_instance *inst, double t, double h)
{
    char names[256];
    double limit;
    fc_status status;
    if (fc_allowed(inst, FC_STEP, "doStep") != FC_OK) return FC_ERROR;
    if (inst->failed) {
        fc_log(inst, FC_DISCARD, "doStep at t = %.17g: refused, initialization failed: %s", t, inst->failure);
        return FC_DISCARD;
    }
    if (refused_names(inst, names, sizeof names)) {
        fc_log(inst, FC_DISCARD, "doStep at t = %.17g: refused values not corrected: %s", t, names);
        return FC_DISCARD;
    }
    if (!(h > 0.0) || !isfinite(h) || !isfinite(t + h)) {
        fc_log(inst, FC_ERROR, "doStep at t = %.17g: step size %.17g must be positive and finite; refused", t, h);
        return FC_ERROR;
    }
    if (!isfinite(t) || fabs(t - inst->time) > 1e-9 * fmax(1.0, fabs(inst->time)) + 1e-6 * h) {
        fc_log(inst, FC_ERROR, "doStep at t = %.17g but the FMU is at t = %.17g; refused", t, inst->time);
        return FC_ERROR;
    }
    limit = inst->model->max_step ? inst->model->max_step(inst) : INFINITY;
    if (h > limit) {
        fc_log(inst, FC_ERROR, "doStep with step size %.17g s: longer than this FMU's limit %.17g s (10^6 internal "
               "steps); use shorter steps; refused", h, limit);
        return FC_ERROR;
    }
    status = build(inst);
    if (status != FC_OK) return FC_DISCARD;
    status = inst->model->step(inst, inst->time, h);
    inst->outputs_valid = 0;
    if (status != FC_OK) return status;
    inst->time = t + h;
    return FC_OK;
}

fc_status fc_terminate(fc_instance *inst)
{
    if (fc_allowed(inst, FC_STEP | FC_EVENT | FC_CONTINUOUS_TIME, "terminate") != FC_OK) return FC_ERROR;
    inst->phase = FC_TERMINATED;
    return FC_OK;
}

fc_status fc_reset(fc_instance *inst)
{
    set_start_values(inst);
    inst->phase = FC_INSTANTIATED;
    return FC_OK;
}

/* -- Model Exchange --------------------------------------------------------------------------- */

fc_status fc_set_time(fc_instance *inst, double t)
{
    if (fc_allowed(inst, FC_EVENT | FC_CONTINUOUS_TIME, "setTime") != FC_OK) return FC_ERROR;
    if (!isfinite(t)) {
        fc_log(inst, FC_ERROR, "setTime: time %.17g is not finite; refused", t);
        return FC_ERROR;
    }
    inst->time = t;
    inst->outputs_valid = 0;
    return FC_OK;
}

static fc_status check_count(fc_instance *inst, const void *array, size_t n, const char *function)
{
    if (n != (size_t)inst->model->n_states || (n && !array)) {
        fc_log(inst, FC_ERROR, "%s: %lu values given for %d continuous states; refused", function,
               (unsigned long)n, inst->model->n_states);
        return FC_ERROR;
    }
    return FC_OK;
}

fc_status fc_set_states(fc_instance *inst, const double *x, size_t n)
{
    size_t i;
    double *states;
    if (fc_allowed(inst, FC_EVENT | FC_CONTINUOUS_TIME, "setContinuousStates") != FC_OK) return FC_ERROR;
    if (check_count(inst, x, n, "setContinuousStates") != FC_OK) return FC_ERROR;
    for (i = 0; i < n; i++) {
        if (!isfinite(x[i])) {
            fc_log(inst, FC_ERROR, "setContinuousStates: state %lu (%s) = %.17g is not finite; refused, the states "
                   "are unchanged", (unsigned long)i, inst->model->variables[inst->model->state_vrs[i]].name, x[i]);
            return FC_ERROR;
        }
    }
    states = inst->model->states(inst);
    memcpy(states, x, n * sizeof(double));
    inst->outputs_valid = 0;
    return FC_OK;
}

fc_status fc_get_states(fc_instance *inst, double *x, size_t n)
{
    if (fc_allowed(inst, FC_INITIALIZATION | FC_EVENT | FC_CONTINUOUS_TIME | FC_TERMINATED,
                   "getContinuousStates") != FC_OK) return FC_ERROR;
    if (check_count(inst, x, n, "getContinuousStates") != FC_OK) return FC_ERROR;
    memcpy(x, inst->model->states(inst), n * sizeof(double));
    return FC_OK;
}

fc_status fc_get_derivatives(fc_instance *inst, double *dx, size_t n)
{
    fc_status status;
    if (fc_allowed(inst, FC_INITIALIZATION | FC_EVENT | FC_CONTINUOUS_TIME | FC_TERMINATED,
                   "getDerivatives") != FC_OK) return FC_ERROR;
    if (check_count(inst, dx, n, "getDerivatives") != FC_OK) return FC_ERROR;
    status = build(inst);
    if (status != FC_OK) return status;
    inst->model->derivatives(inst, inst->model->states(inst), dx);
    return FC_OK;
}

fc_status fc_get_nominals(fc_instance *inst, double *nominals, size_t n)
{
    size_t i;
    if (fc_allowed(inst, FC_INSTANTIATED | FC_INITIALIZATION | FC_EVENT | FC_CONTINUOUS_TIME | FC_TERMINATED,
                   "getNominalsOfContinuousStates") != FC_OK) return FC_ERROR;
    if (check_count(inst, nominals, n, "getNominalsOfContinuousStates") != FC_OK) return FC_ERROR;
    for (i = 0; i < n; i++) nominals[i] = 1.0;
    return FC_OK;
}

/* -- FMU state ---------------------------------------------------------------------------------
 * Layout (native byte order; a snapshot is for the same build on the same platform):
 *   magic[8] "FCSTATE1", uint32 version, uint32 interface, uint64 size, uint64 token hash,
 *   uint64 checksum (FNV-1a 64 of everything after it), then int32 phase, int32 failed,
 *   double time, double start_time, double values[n], uint8 refused[n], model state.
 */
#define SNAP_MAGIC "FCSTATE1"
#define SNAP_VERSION 1u
#define SNAP_HEADER 40u

static uint64_t fnv1a(const unsigned char *p, size_t n, uint64_t h)
{
    size_t i;
    for (i = 0; i < n; i++) {
        h ^= p[i];
        h *= 1099511628211ull;
    }
    return h;
}

#define FNV_BASIS 14695981039346656037ull

size_t fc_snapshot_size(const fc_instance *inst)
{
    size_t n = (size_t)inst->model->n_variables;
    return SNAP_HEADER + 2 * sizeof(int32_t) + 2 * sizeof(double) + n * sizeof(double) + n + inst->model->state_size;
}

static uint64_t token_hash(const fc_instance *inst)
{
    return fnv1a((const unsigned char *)inst->model->token, strlen(inst->model->token), FNV_BASIS);
}

/* Magic and size of a snapshot of this model: the first two checks, reading the header only. */
static int header_fits(const unsigned char *b, size_t expected)
{
    uint64_t size64;
    if (memcmp(b, SNAP_MAGIC, 8) != 0) return 0;
    memcpy(&size64, b + 16, 8);
    return size64 == expected;
}

fc_status fc_snapshot_take(fc_instance *inst, void **snapshot)
{
    size_t size = fc_snapshot_size(inst), n = (size_t)inst->model->n_variables, at = 0;
    unsigned char *b;
    uint32_t version = SNAP_VERSION, interface = (uint32_t)inst->interface;
    uint64_t size64 = size, hash = token_hash(inst), sum;
    int32_t phase = inst->phase, failed = inst->failed;
    if (!snapshot) {
        fc_log(inst, FC_ERROR, "getFMUState: no place to return the state (NULL); refused");
        return FC_ERROR;
    }
    /* a state handed back for reuse (one of ours, of this model) is overwritten in place */
    if (*snapshot && header_fits((const unsigned char *)*snapshot, size)) {
        b = (unsigned char *)*snapshot;
    } else {
        b = (unsigned char *)malloc(size);
        if (!b) {
            fc_log(inst, FC_ERROR, "getFMUState: out of memory");
            return FC_ERROR;
        }
    }
    memcpy(b, SNAP_MAGIC, 8);
    memcpy(b + 8, &version, 4);
    memcpy(b + 12, &interface, 4);
    memcpy(b + 16, &size64, 8);
    memcpy(b + 24, &hash, 8);
    at = SNAP_HEADER;
    memcpy(b + at, &phase, 4); at += 4;
    memcpy(b + at, &failed, 4); at += 4;
    memcpy(b + at, &inst->time, 8); at += 8;
    memcpy(b + at, &inst->start_time, 8); at += 8;
    memcpy(b + at, inst->values, n * sizeof(double)); at += n * sizeof(double);
    memcpy(b + at, inst->refused, n); at += n;
    memcpy(b + at, inst->state, inst->model->state_size);
    sum = fnv1a(b + SNAP_HEADER, size - SNAP_HEADER, fnv1a(b, 32, FNV_BASIS));
    memcpy(b + 32, &sum, 8);
    *snapshot = b;
    return FC_OK;
}

static int phase_valid(int phase, fc_interface interface)
{
    int allowed = FC_INSTANTIATED | FC_INITIALIZATION | FC_TERMINATED |
                  (interface == FC_COSIMULATION ? FC_STEP : (FC_EVENT | FC_CONTINUOUS_TIME));
    return phase && (phase & allowed) == phase && (phase & (phase - 1)) == 0;
}

fc_status fc_snapshot_check(fc_instance *inst, const void *bytes, size_t size, const char *function)
{
    const unsigned char *b = (const unsigned char *)bytes;
    uint32_t version, interface;
    uint64_t size64, hash, sum;
    int32_t phase;
    size_t expected = fc_snapshot_size(inst), n = (size_t)inst->model->n_variables, i, at;
    if (!b) {
        fc_log(inst, FC_ERROR, "%s: no state given (NULL); refused, the instance keeps its state", function);
        return FC_ERROR;
    }
    if (size != expected) {
        fc_log(inst, FC_ERROR, "%s: %lu bytes is not the size of a %s state (%lu bytes); refused, the instance "
               "keeps its state", function, (unsigned long)size, inst->model->identifier, (unsigned long)expected);
        return FC_ERROR;
    }
    /* magic and size before anything else: a foreign pointer is read no further than its header */
    if (!header_fits(b, expected)) {
        fc_log(inst, FC_ERROR, "%s: the bytes are not an FMU state of this framework and model (magic or size "
               "differ); refused, the instance keeps its state", function);
        return FC_ERROR;
    }
    memcpy(&version, b + 8, 4);
    memcpy(&interface, b + 12, 4);
    memcpy(&size64, b + 16, 8);
    memcpy(&hash, b + 24, 8);
    memcpy(&sum, b + 32, 8);
    if (memcmp(b, SNAP_MAGIC, 8) != 0 || version != SNAP_VERSION || size64 != expected) {
        fc_log(inst, FC_ERROR, "%s: the bytes are not an FMU state of this framework (magic, version or size "
               "differ); refused, the instance keeps its state", function);
        return FC_ERROR;
    }
    if (hash != token_hash(inst)) {
        fc_log(inst, FC_ERROR, "%s: the state belongs to another FMU or build (instantiation token differs); "
               "refused, the instance keeps its state", function);
        return FC_ERROR;
    }
    if (sum != fnv1a(b + SNAP_HEADER, size - SNAP_HEADER, fnv1a(b, 32, FNV_BASIS))) {
        fc_log(inst, FC_ERROR, "%s: the state's checksum does not match (corrupted bytes); refused, the instance "
               "keeps its state", function);
        return FC_ERROR;
    }
    memcpy(&phase, b + SNAP_HEADER, 4);
    if (interface != (uint32_t)inst->interface || !phase_valid(phase, inst->interface)) {
        fc_log(inst, FC_ERROR, "%s: the state is of another interface (co-simulation / model exchange) or phase; "
               "refused, the instance keeps its state", function);
        return FC_ERROR;
    }
    /* parameters and inputs of a valid state are values this FMU accepted */
    at = SNAP_HEADER + 8 + 16;
    for (i = 0; i < n; i++) {
        const fc_variable *var = &inst->model->variables[i];
        double x;
        char buf[160];
        memcpy(&x, b + at + i * sizeof(double), sizeof x);
        if (var->causality != FC_OUTPUT && var->causality != FC_INDEPENDENT && range_problem(var, x, buf, sizeof buf)) {
            fc_log(inst, FC_ERROR, "%s: the state holds %s = %.17g, not a valid value; refused, the instance keeps "
                   "its state", function, var->name, x);
            return FC_ERROR;
        }
    }
    return FC_OK;
}

fc_status fc_snapshot_restore(fc_instance *inst, const void *snapshot, const char *function)
{
    const unsigned char *b = (const unsigned char *)snapshot;
    size_t n = (size_t)inst->model->n_variables, at = SNAP_HEADER;
    int32_t phase, failed;
    if (fc_snapshot_check(inst, snapshot, fc_snapshot_size(inst), function) != FC_OK) return FC_ERROR;
    memcpy(&phase, b + at, 4); at += 4;
    memcpy(&failed, b + at, 4); at += 4;
    memcpy(&inst->time, b + at, 8); at += 8;
    memcpy(&inst->start_time, b + at, 8); at += 8;
    memcpy(inst->values, b + at, n * sizeof(double)); at += n * sizeof(double);
    memcpy(inst->refused, b + at, n); at += n;
    memcpy(inst->state, b + at, inst->model->state_size);
    inst->phase = phase;
    inst->failed = failed != 0;
    if (inst->failed) snprintf(inst->failure, sizeof inst->failure, "restored state had failed to initialize");
    inst->built = 0;
    inst->outputs_valid = 0;
    return FC_OK;
}

void fc_snapshot_free(void *snapshot)
{
    free(snapshot);
}

/* -- integration -------------------------------------------------------------------------------- */

void fc_rk4(const fc_instance *inst, double *x, int n, double h, int substeps, double *work)
{
    double *k1 = work, *k2 = work + n, *k3 = work + 2 * n, *k4 = work + 3 * n, *xs = work + 4 * n;
    const double hh = 0.5 * h, h6 = h / 6.0;
    int s, i;
    for (s = 0; s < substeps; s++) {
        inst->model->derivatives(inst, x, k1);
        for (i = 0; i < n; i++) xs[i] = x[i] + hh * k1[i];
        inst->model->derivatives(inst, xs, k2);
        for (i = 0; i < n; i++) xs[i] = x[i] + hh * k2[i];
        inst->model->derivatives(inst, xs, k3);
        for (i = 0; i < n; i++) xs[i] = x[i] + h * k3[i];
        inst->model->derivatives(inst, xs, k4);
        /* grouped as the reference plant: x + h/6 (k1 + 2 (k2 + k3) + k4) */
        for (i = 0; i < n; i++) x[i] = x[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
    }
}

fc_status fc_snapshot_serialized_size(fc_instance *inst, const void *snapshot, size_t *size, const char *function)
{
    if (fc_snapshot_check(inst, snapshot, fc_snapshot_size(inst), function) != FC_OK) return FC_ERROR;
    *size = fc_snapshot_size(inst);
    return FC_OK;
}

fc_status fc_snapshot_serialize(fc_instance *inst, const void *snapshot, unsigned char *bytes, size_t size,
                                const char *function)
{
    size_t needed = fc_snapshot_size(inst);
    if (fc_snapshot_check(inst, snapshot, needed, function) != FC_OK) return FC_ERROR;
    if (size < needed) {
        fc_log(inst, FC_ERROR, "%s: buffer of %lu bytes, the state needs %lu; refused", function,
               (unsigned long)size, (unsigned long)needed);
        return FC_ERROR;
    }
    memcpy(bytes, snapshot, needed);
    return FC_OK;
}

fc_status fc_snapshot_deserialize(fc_instance *inst, const unsigned char *bytes, size_t size, void **snapshot,
                                  const char *function)
{
    void *copy;
    if (fc_snapshot_check(inst, bytes, size, function) != FC_OK) return FC_ERROR;
    /* the bytes are a checked snapshot: it is copied into a state of ours (a new one, or the one
       handed back for reuse) */
    copy = *snapshot;
    if (fc_snapshot_take(inst, &copy) != FC_OK) return FC_ERROR;
    memcpy(copy, bytes, size);
    *snapshot = copy;
    return FC_OK;
}
