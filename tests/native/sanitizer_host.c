/* A plain C host linked with one native FMU's sources (FMI 2.0), built with
 * -fsanitize=address,undefined by test_native_sanitizers.py: it makes good and bad calls and runs
 * a short simulation, and any memory error or undefined behaviour ends it with a report.
 * Prints "done <checksum>" at the end; exits 1 if an FMI call did not give the expected status. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fc_config.h"
#include "fmi2Functions.h"

extern const fc_model fc_this_model;

static int failures = 0;
static int messages = 0;
/* "vr=value" settings from the command line, applied after the start values */
static int n_settings = 0;
static unsigned setting_vr[32];
static double setting_value[32];

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    char text[1024];
    va_list args;
    (void)env; (void)name; (void)status; (void)category;
    /* a host that formats: the FMU must hand over "%s" and the text */
    va_start(args, message);
    vsnprintf(text, sizeof text, message, args);
    va_end(args);
    messages++;
}

#define EXPECT(call, status)                                                                          \
    do {                                                                                              \
        fmi2Status got_ = (call);                                                                     \
        if (got_ != (status)) {                                                                       \
            fprintf(stderr, "line %d: %s gave %d, expected %d\n", __LINE__, #call, got_, (status));   \
            failures++;                                                                               \
        }                                                                                             \
    } while (0)

static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

static fmi2Component start(fmi2Type type, const char *name)
{
    fmi2Component c = fmi2Instantiate(name, type, FC_INSTANTIATION_TOKEN, NULL, &callbacks, fmi2False, fmi2True);
    unsigned vr;
    if (!c) {
        fprintf(stderr, "instantiate failed\n");
        exit(1);
    }
    for (vr = 0; vr < FC_N_VARIABLES; vr++) {
        const fc_variable *v = &fc_variables[vr];
        fmi2Real r = v->start;
        fmi2Integer i = (fmi2Integer)v->start;
        fmi2Boolean b = v->start != 0.0;
        if (v->causality == FC_OUTPUT) continue;
        if (v->type == FC_REAL) EXPECT(fmi2SetReal(c, &vr, 1, &r), fmi2OK);
        else if (v->type == FC_BOOLEAN) EXPECT(fmi2SetBoolean(c, &vr, 1, &b), fmi2OK);
        else EXPECT(fmi2SetInteger(c, &vr, 1, &i), fmi2OK);
    }
    for (vr = 0; vr < (unsigned)n_settings; vr++) {
        const fc_variable *v = &fc_variables[setting_vr[vr]];
        fmi2Real r = setting_value[vr];
        fmi2Integer i = (fmi2Integer)setting_value[vr];
        if (v->type == FC_REAL) EXPECT(fmi2SetReal(c, &setting_vr[vr], 1, &r), fmi2OK);
        else EXPECT(fmi2SetInteger(c, &setting_vr[vr], 1, &i), fmi2OK);
    }
    return c;
}

static void set_inputs(fmi2Component c, double t)
{
    unsigned vr;
    for (vr = 0; vr < FC_N_VARIABLES; vr++) {
        if (fc_variables[vr].causality != FC_INPUT) continue;
        {
            fmi2Real x = 0.01 * sin(7.0 * t + vr);
            EXPECT(fmi2SetReal(c, &vr, 1, &x), fmi2OK);
        }
    }
}

static double read_outputs(fmi2Component c)
{
    double sum = 0.0;
    unsigned vr;
    for (vr = 0; vr < FC_N_VARIABLES; vr++) {
        if (fc_variables[vr].causality != FC_OUTPUT) continue;
        if (fc_variables[vr].type == FC_REAL) {
            fmi2Real x;
            EXPECT(fmi2GetReal(c, &vr, 1, &x), fmi2OK);
            sum += x;
        } else {
            fmi2Integer i;
            EXPECT(fmi2GetInteger(c, &vr, 1, &i), fmi2OK);
            sum += i;
        }
    }
    return sum;
}

static void bad_calls(void)
{
    fmi2Component c;
    fmi2ValueReference vr = 0, unknown = 100000;
    fmi2Real nan = NAN, x = 0.0;
    fmi2FMUstate state = NULL, copy = NULL;
    fmi2Byte *bytes;
    size_t size;
    /* wrong GUID, wrong type, NULL callbacks */
    if (fmi2Instantiate("x", fmi2CoSimulation, "{wrong}", NULL, &callbacks, 0, 1)) failures++;
    if (fmi2Instantiate("x", (fmi2Type)7, FC_INSTANTIATION_TOKEN, NULL, &callbacks, 0, 1)) failures++;
    if (fmi2Instantiate("x", fmi2CoSimulation, FC_INSTANTIATION_TOKEN, NULL, NULL, 0, 1)) failures++;
    /* a name that is a format string */
    c = start(fmi2CoSimulation, "evil %s %n %x %%");
    EXPECT(fmi2DoStep(c, 0.0, 1e-3, fmi2True), fmi2Error);          /* before initialization */
    EXPECT(fmi2GetReal(c, &vr, 1, &x), fmi2Error);                  /* get in Instantiated */
    EXPECT(fmi2SetReal(c, &unknown, 1, &x), fmi2Error);
    EXPECT(fmi2SetReal(c, NULL, 1, &x), fmi2Error);
    EXPECT(fmi2SetString(c, &vr, 1, NULL), fmi2Error);
    EXPECT(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), fmi2OK);
    EXPECT(fmi2EnterInitializationMode(c), fmi2OK);
    EXPECT(fmi2ExitInitializationMode(c), fmi2OK);
    EXPECT(fmi2EnterContinuousTimeMode(c), fmi2Error);              /* model exchange only */
    EXPECT(fmi2DoStep(c, 0.0, INFINITY, fmi2True), fmi2Error);
    if (fc_this_model.max_step) EXPECT(fmi2DoStep(c, 0.0, 1e300, fmi2True), fmi2Error); /* huge step */
    EXPECT(fmi2DoStep(c, 0.0, -1.0, fmi2True), fmi2Error);
    EXPECT(fmi2DoStep(c, 5.0, 1e-3, fmi2True), fmi2Error);          /* wrong time */
    EXPECT(fmi2GetFMUstate(c, &state), fmi2OK);
    EXPECT(fmi2SerializedFMUstateSize(c, state, &size), fmi2OK);
    bytes = (fmi2Byte *)malloc(size + 8);
    EXPECT(fmi2SerializeFMUstate(c, state, bytes, size), fmi2OK);
    EXPECT(fmi2DeSerializeFMUstate(c, bytes, size - 1, &copy), fmi2Error);
    EXPECT(fmi2DeSerializeFMUstate(c, bytes, size + 8, &copy), fmi2Error);
    bytes[size / 2] ^= 0x5a;
    EXPECT(fmi2DeSerializeFMUstate(c, bytes, size, &copy), fmi2Error);
    bytes[size / 2] ^= 0x5a;
    EXPECT(fmi2DeSerializeFMUstate(c, bytes, size, &copy), fmi2OK);
    EXPECT(fmi2SetFMUstate(c, copy), fmi2OK);
    EXPECT(fmi2FreeFMUstate(c, &copy), fmi2OK);
    EXPECT(fmi2FreeFMUstate(c, &state), fmi2OK);
    free(bytes);
    {
        unsigned k;
        for (k = 0; k < FC_N_VARIABLES; k++) {
            if (fc_variables[k].causality != FC_INPUT) continue;
            EXPECT(fmi2SetReal(c, &k, 1, &nan), fmi2Error);     /* NaN input: refused */
            EXPECT(fmi2DoStep(c, 0.0, 1e-3, fmi2True), fmi2Discard);
            EXPECT(fmi2SetReal(c, &k, 1, &x), fmi2OK);
            break;
        }
    }
    EXPECT(fmi2DoStep(c, 0.0, 1e-3, fmi2True), fmi2OK);
    EXPECT(fmi2Terminate(c), fmi2OK);
    EXPECT(fmi2Terminate(c), fmi2Error);
    EXPECT(fmi2Reset(c), fmi2OK);
    fmi2FreeInstance(c);
    fmi2FreeInstance(NULL);
    EXPECT(fmi2DoStep(NULL, 0.0, 1e-3, fmi2True), fmi2Error);
}

static double simulate(int n_instances, int steps)
{
    fmi2Component c[8];
    double sum = 0.0, h = 1e-3;
    int i, k;
    for (i = 0; i < n_instances; i++) {
        char name[32];
        snprintf(name, sizeof name, "instance%d", i);
        c[i] = start(fmi2CoSimulation, name);
        EXPECT(fmi2SetupExperiment(c[i], fmi2False, 0.0, 0.0, fmi2False, 0.0), fmi2OK);
        EXPECT(fmi2EnterInitializationMode(c[i]), fmi2OK);
        EXPECT(fmi2ExitInitializationMode(c[i]), fmi2OK);
    }
    for (k = 0; k < steps; k++) {
        for (i = 0; i < n_instances; i++) {
            set_inputs(c[i], k * h);
            sum += read_outputs(c[i]);
            EXPECT(fmi2DoStep(c[i], k * h, h, fmi2True), fmi2OK);
        }
    }
    for (i = 0; i < n_instances; i++) {
        EXPECT(fmi2Terminate(c[i]), fmi2OK);
        fmi2FreeInstance(c[i]);
    }
    return sum;
}

static void model_exchange(void)
{
    fmi2Component c = start(fmi2ModelExchange, "me");
    fmi2EventInfo info;
    double x[64], dx[64];
    int k, n = fc_this_model.n_states;
    fmi2Boolean enter, stop;
    EXPECT(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), fmi2OK);
    EXPECT(fmi2EnterInitializationMode(c), fmi2OK);
    EXPECT(fmi2ExitInitializationMode(c), fmi2OK);
    EXPECT(fmi2NewDiscreteStates(c, &info), fmi2OK);
    EXPECT(fmi2EnterContinuousTimeMode(c), fmi2OK);
    EXPECT(fmi2GetContinuousStates(c, x, (size_t)n), fmi2OK);
    EXPECT(fmi2GetContinuousStates(c, x, (size_t)n + 1), fmi2Error);
    for (k = 0; k < 1000; k++) { /* explicit Euler, the host's own integrator */
        int j;
        set_inputs(c, k * 1e-4);
        EXPECT(fmi2SetTime(c, k * 1e-4), fmi2OK);
        EXPECT(fmi2GetDerivatives(c, dx, (size_t)n), fmi2OK);
        for (j = 0; j < n; j++) x[j] += 1e-4 * dx[j];
        EXPECT(fmi2SetContinuousStates(c, x, (size_t)n), fmi2OK);
        EXPECT(fmi2CompletedIntegratorStep(c, fmi2True, &enter, &stop), fmi2OK);
    }
    x[0] = NAN;
    EXPECT(fmi2SetContinuousStates(c, x, (size_t)n), fmi2Error);
    EXPECT(fmi2DoStep(c, 0.0, 1e-3, fmi2True), fmi2Error);          /* co-simulation only */
    EXPECT(fmi2Terminate(c), fmi2OK);
    fmi2FreeInstance(c);
}

int main(int argc, char **argv)
{
    double sum;
    int a;
    for (a = 1; a < argc && n_settings < 32; a++) {
        if (sscanf(argv[a], "%u=%lf", &setting_vr[n_settings], &setting_value[n_settings]) == 2 &&
            setting_vr[n_settings] < FC_N_VARIABLES)
            n_settings++;
    }
    bad_calls();
    sum = simulate(3, 2000);
    if (fc_this_model.n_states > 0) model_exchange();
    printf("done %.17g messages %d failures %d\n", sum, messages, failures);
    return failures ? 1 : 0;
}
