/* A plain C co-simulation host: dlopen()s a native FMU's binary and runs it, FMI 2.0 or 3.0.
 *
 *   c_host LIBRARY VERSION TOKEN STEPS [in:VR ...] [out:VR ...]
 *
 * Each input VR gets 0.01 sin(7 t + VR) (t = k 1 ms); after each step the outputs are printed
 * ("k v1 v2 ..." with %.17g). No Python anywhere: used by test_native_c_host.py with an empty
 * environment. Exits 2 if a call fails. */
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"
#include "fmi3FunctionTypes.h"

static void log_fmi2(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                 fmi2String message, ...)
{
    char text[1024];
    va_list args;
    (void)env; (void)category;
    va_start(args, message);
    vsnprintf(text, sizeof text, message, args);
    va_end(args);
    fprintf(stderr, "[%d] %s: %s\n", (int)status, name, text);
}

static void log_fmi3(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message)
{
    (void)env; (void)category;
    fprintf(stderr, "[%d] %s\n", (int)status, message);
}

#define NEED(sym)                                                                                   \
    do {                                                                                            \
        if (!(sym)) {                                                                               \
            fprintf(stderr, "missing or failed: %s\n", #sym);                                       \
            return 2;                                                                               \
        }                                                                                           \
    } while (0)

int main(int argc, char **argv)
{
    void *lib;
    int version, steps, k, i, n_in = 0, n_out = 0;
    unsigned in[64], out[64];
    double h = 1e-3;
    if (argc < 5) {
        fprintf(stderr, "usage: c_host LIBRARY VERSION TOKEN STEPS [in:VR ...] [out:VR ...]\n");
        return 2;
    }
    version = atoi(argv[2]);
    steps = atoi(argv[4]);
    for (i = 5; i < argc; i++) {
        if (strncmp(argv[i], "in:", 3) == 0 && n_in < 64) in[n_in++] = (unsigned)atoi(argv[i] + 3);
        if (strncmp(argv[i], "out:", 4) == 0 && n_out < 64) out[n_out++] = (unsigned)atoi(argv[i] + 4);
    }
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    NEED(lib);
    if (version == 2) {
        fmi2InstantiateTYPE *instantiate = (fmi2InstantiateTYPE *)dlsym(lib, "fmi2Instantiate");
        fmi2SetupExperimentTYPE *setup = (fmi2SetupExperimentTYPE *)dlsym(lib, "fmi2SetupExperiment");
        fmi2EnterInitializationModeTYPE *enter = (fmi2EnterInitializationModeTYPE *)dlsym(lib, "fmi2EnterInitializationMode");
        fmi2ExitInitializationModeTYPE *exit_ = (fmi2ExitInitializationModeTYPE *)dlsym(lib, "fmi2ExitInitializationMode");
        fmi2SetRealTYPE *set = (fmi2SetRealTYPE *)dlsym(lib, "fmi2SetReal");
        fmi2GetRealTYPE *get = (fmi2GetRealTYPE *)dlsym(lib, "fmi2GetReal");
        fmi2DoStepTYPE *step = (fmi2DoStepTYPE *)dlsym(lib, "fmi2DoStep");
        fmi2TerminateTYPE *terminate = (fmi2TerminateTYPE *)dlsym(lib, "fmi2Terminate");
        fmi2FreeInstanceTYPE *free_ = (fmi2FreeInstanceTYPE *)dlsym(lib, "fmi2FreeInstance");
        fmi2CallbackFunctions cb = {log_fmi2, calloc, free, NULL, NULL};
        fmi2Component c;
        NEED(instantiate && setup && enter && exit_ && set && get && step && terminate && free_);
        c = instantiate("host", fmi2CoSimulation, argv[3], NULL, &cb, fmi2False, fmi2False);
        NEED(c);
        NEED(setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) == fmi2OK);
        NEED(enter(c) == fmi2OK && exit_(c) == fmi2OK);
        for (k = 0; k < steps; k++) {
            double values[64];
            for (i = 0; i < n_in; i++) values[i] = 0.01 * sin(7.0 * k * h + in[i]);
            NEED(set(c, in, (size_t)n_in, values) == fmi2OK);
            NEED(step(c, k * h, h, fmi2True) == fmi2OK);
            NEED(get(c, out, (size_t)n_out, values) == fmi2OK);
            printf("%d", k);
            for (i = 0; i < n_out; i++) printf(" %.17g", values[i]);
            printf("\n");
        }
        NEED(terminate(c) == fmi2OK);
        free_(c);
    } else {
        fmi3InstantiateCoSimulationTYPE *instantiate =
            (fmi3InstantiateCoSimulationTYPE *)dlsym(lib, "fmi3InstantiateCoSimulation");
        fmi3EnterInitializationModeTYPE *enter = (fmi3EnterInitializationModeTYPE *)dlsym(lib, "fmi3EnterInitializationMode");
        fmi3ExitInitializationModeTYPE *exit_ = (fmi3ExitInitializationModeTYPE *)dlsym(lib, "fmi3ExitInitializationMode");
        fmi3SetFloat64TYPE *set = (fmi3SetFloat64TYPE *)dlsym(lib, "fmi3SetFloat64");
        fmi3GetFloat64TYPE *get = (fmi3GetFloat64TYPE *)dlsym(lib, "fmi3GetFloat64");
        fmi3DoStepTYPE *step = (fmi3DoStepTYPE *)dlsym(lib, "fmi3DoStep");
        fmi3TerminateTYPE *terminate = (fmi3TerminateTYPE *)dlsym(lib, "fmi3Terminate");
        fmi3FreeInstanceTYPE *free_ = (fmi3FreeInstanceTYPE *)dlsym(lib, "fmi3FreeInstance");
        fmi3Instance c;
        NEED(instantiate && enter && exit_ && set && get && step && terminate && free_);
        c = instantiate("host", argv[3], NULL, fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0, NULL, log_fmi3, NULL);
        NEED(c);
        NEED(enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0) == fmi3OK && exit_(c) == fmi3OK);
        for (k = 0; k < steps; k++) {
            double values[64];
            fmi3Boolean event, stop, early;
            fmi3Float64 last;
            for (i = 0; i < n_in; i++) values[i] = 0.01 * sin(7.0 * k * h + in[i]);
            NEED(set(c, in, (size_t)n_in, values, (size_t)n_in) == fmi3OK);
            NEED(step(c, k * h, h, fmi3True, &event, &stop, &early, &last) == fmi3OK);
            NEED(get(c, out, (size_t)n_out, values, (size_t)n_out) == fmi3OK);
            printf("%d", k);
            for (i = 0; i < n_out; i++) printf(" %.17g", values[i]);
            printf("\n");
        }
        NEED(terminate(c) == fmi3OK);
        free_(c);
    }
    /* no _exit(): a native FMU leaves nothing behind that could crash at exit */
    dlclose(lib);
    return 0;
}
