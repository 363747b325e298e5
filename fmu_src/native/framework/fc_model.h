/* The contract between the FMI adapters (fc_fmi2.c, fc_fmi3.c) and one model.
 *
 * A model file defines one `fc_model` (its variable table, sizes and hooks) and the
 * adapters give FMI 2.0 or FMI 3.0 entry points for it. Everything an instance owns lives
 * in its `fc_instance`, passed to every hook: no global mutable state, so a process may hold
 * any number of instances. Values of every variable are kept as doubles indexed by value
 * reference (Integer, Boolean and Enumeration values are whole numbers, exact in a double).
 */
#ifndef FC_MODEL_H
#define FC_MODEL_H

#include <stddef.h>
#include <stdint.h>

#define FC_MESSAGE_SIZE 512

typedef enum { FC_OK = 0, FC_WARNING, FC_DISCARD, FC_ERROR, FC_FATAL } fc_status;
typedef enum { FC_REAL = 0, FC_INTEGER, FC_BOOLEAN, FC_ENUMERATION } fc_type;
typedef enum { FC_PARAMETER = 0, FC_INPUT, FC_OUTPUT, FC_INDEPENDENT /* time (FMI 3.0) */ } fc_causality;
typedef enum { FC_FIXED = 0, FC_TUNABLE, FC_CONTINUOUS, FC_DISCRETE } fc_variability;
typedef enum { FC_COSIMULATION = 0, FC_MODEL_EXCHANGE } fc_interface;

/* Phases of the FMI state machine, as bits: a call names the set of phases it is allowed in. */
enum {
    FC_INSTANTIATED = 1,
    FC_INITIALIZATION = 2,
    FC_STEP = 4,            /* co-simulation: step mode (FMI 2.0 slaveInitialized) */
    FC_EVENT = 8,           /* model exchange: event mode */
    FC_CONTINUOUS_TIME = 16, /* model exchange: continuous-time mode */
    FC_TERMINATED = 32
};

typedef struct {
    const char *name;
    fc_type type;
    fc_causality causality;
    fc_variability variability;
    double start;
    double lo, hi;       /* accepted values lo <= x <= hi (strict where lo_open, hi_open) */
    int lo_open, hi_open;
} fc_variable;

typedef struct fc_instance fc_instance;

typedef struct {
    const char *identifier;  /* modelIdentifier */
    const char *token;       /* GUID (FMI 2.0) / instantiationToken (FMI 3.0) */
    int n_variables;
    const fc_variable *variables;
    int n_states;            /* continuous states offered to Model Exchange; 0: co-simulation only */
    const uint32_t *state_vrs; /* value reference of the variable that shows each state */
    size_t state_size;       /* bytes of the model's state: plain data, saved by get/set FMU state */
    size_t cache_size;       /* bytes of what the model derives from its parameters (not saved) */
    /* Whole-set check of the parameters after one was set (each is in its range already);
       on failure the hook logs why with fc_log and returns FC_ERROR: the value is then refused. */
    fc_status (*check)(fc_instance *);
    /* (Re)build the cache from the parameters; may fail with a logged reason. */
    fc_status (*setup)(fc_instance *);
    /* Outputs from the state, the inputs and the time, into the values. */
    fc_status (*outputs)(fc_instance *);
    /* Co-simulation: advance from t by h (inputs held); on failure leave the state as it was. */
    fc_status (*step)(fc_instance *, double t, double h);
    /* Longest communication step accepted [s] (the work grows with the step). */
    double (*max_step)(const fc_instance *);
    /* Model Exchange: the continuous state vector inside the model's state, and its derivative. */
    double *(*states)(fc_instance *);
    void (*derivatives)(const fc_instance *, const double *x, double *dx);
    /* Free what setup allocated inside the cache (may be NULL). */
    void (*release)(fc_instance *);
} fc_model;

typedef void (*fc_host_function)(void);

struct fc_instance {
    const fc_model *model;
    char *name;
    fc_interface interface;
    int phase;
    int logging_on;
    double time;
    double start_time;
    double *values;           /* every variable's current value, by value reference */
    unsigned char *refused;   /* 1 where the last value set was refused (the previous one kept) */
    void *state;              /* model state (state_size bytes) */
    void *cache;              /* model cache (cache_size bytes) */
    int outputs_valid;        /* the output values belong to the current state and inputs */
    int built;                /* the cache belongs to the current parameters */
    int failed;               /* initialization failed: the instance refuses to step */
    char failure[FC_MESSAGE_SIZE];
    /* the host's logger, called by the adapter's `emit` with "%s" as the format */
    void (*emit)(const fc_instance *, fc_status, const char *category, const char *message);
    void *host_environment;
    fc_host_function host_logger;
};

/* -- services of the framework to the models and adapters (fc_instance.c) -- */

fc_instance *fc_create(const fc_model *model, const char *name, const char *token, fc_interface interface,
                       int logging_on, void (*emit)(const fc_instance *, fc_status, const char *, const char *),
                       void *host_environment, fc_host_function host_logger);
void fc_destroy(fc_instance *inst);

/* Log a message (printf-style formatting here, the host only ever sees "%s" and the text). */
void fc_log(const fc_instance *inst, fc_status status, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

/* FC_OK if the instance is in one of `phases`; else logs why `function` is refused and FC_ERROR. */
fc_status fc_allowed(fc_instance *inst, int phases, const char *function);
const char *fc_phase_name(int phase);

/* `types`: the variable types the calling function may access, as a mask of FC_TYPE_BIT(type) */
#define FC_TYPE_BIT(type) (1u << (unsigned)(type))
fc_status fc_set_value(fc_instance *inst, uint32_t vr, unsigned types, double value, const char *function);
fc_status fc_get_value(fc_instance *inst, uint32_t vr, unsigned types, double *value, const char *function);
fc_status fc_ensure_outputs(fc_instance *inst);

fc_status fc_enter_initialization(fc_instance *inst, double start_time);
fc_status fc_exit_initialization(fc_instance *inst);
fc_status fc_do_step(fc_instance *inst, double t, double h);
fc_status fc_terminate(fc_instance *inst);
fc_status fc_reset(fc_instance *inst);

/* Model Exchange */
fc_status fc_set_time(fc_instance *inst, double t);
fc_status fc_set_states(fc_instance *inst, const double *x, size_t n);
fc_status fc_get_states(fc_instance *inst, double *x, size_t n);
fc_status fc_get_derivatives(fc_instance *inst, double *dx, size_t n);
fc_status fc_get_nominals(fc_instance *inst, double *nominals, size_t n);

/* FMU state: an opaque snapshot that is also its own serialized form. */
size_t fc_snapshot_size(const fc_instance *inst);
fc_status fc_snapshot_take(fc_instance *inst, void **snapshot);
fc_status fc_snapshot_restore(fc_instance *inst, const void *snapshot, const char *function);
fc_status fc_snapshot_check(fc_instance *inst, const void *bytes, size_t size, const char *function);
void fc_snapshot_free(void *snapshot);
/* the serialized form of a state is the state itself: these check it and copy it, for both FMI versions */
fc_status fc_snapshot_serialized_size(fc_instance *inst, const void *snapshot, size_t *size, const char *function);
fc_status fc_snapshot_serialize(fc_instance *inst, const void *snapshot, unsigned char *bytes, size_t size,
                                const char *function);
fc_status fc_snapshot_deserialize(fc_instance *inst, const unsigned char *bytes, size_t size, void **snapshot,
                                  const char *function);

/* Classical Runge-Kutta 4 on x (n entries) over `substeps` equal steps of length h with the
   model's derivatives; `work` holds 5 * n doubles. */
void fc_rk4(const fc_instance *inst, double *x, int n, double h, int substeps, double *work);

/* The value of variable vr (no checks: for models reading their own table). */
#define FC_VALUE(inst, vr) ((inst)->values[(vr)])

#endif
