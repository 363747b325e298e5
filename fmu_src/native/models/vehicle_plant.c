/* VehiclePlant: the 7-DOF full vehicle (nonlinear, or linearized with `linear`).
 *
 * The equations are generated from the Python model (fc_plant_equations.c); this file holds
 * the integrators of fullcar.plant: classical RK4 on equal substeps no longer than
 * `max_substep` for the nonlinear model, the exact zero-order-hold transition for the linear
 * one, and the same divergence limit. Model Exchange sees the 14 states (z1..z7, v1..v7).
 */
#include <math.h>
#include <string.h>

#include "fc_config.h"
#include "fc_linalg.h"
#include "fc_model.h"
#include "fc_plant_equations.h"

#define N_STATE 14
#define N_IN 8
#define N_BLOCK (N_STATE + N_IN)
/* A deflection beyond this [m] means the run has left any physical meaning (fullcar.plant). */
#define DIVERGENCE_LIMIT 1e3

typedef struct {
    double x[N_STATE];
} plant_state;

typedef struct {
    double p[FC_PLANT_N_PARAMETERS];
    int linear;
    double max_substep;
    double A[N_STATE * N_STATE], B[N_STATE * N_IN];
    double zoh_step; /* the step Phi, Gamma belong to; 0 if none */
    double Phi[N_STATE * N_STATE], Gamma[N_STATE * N_IN];
    double work[5 * N_STATE];
} plant_cache;

#define VR_ENTRY(name) VR_##name,
static const uint32_t parameter_vrs[FC_PLANT_N_PARAMETERS] = {FC_PLANT_PARAMETERS(VR_ENTRY)};
static const uint32_t output_vrs[FC_PLANT_N_OUTPUTS] = {FC_PLANT_OUTPUTS(VR_ENTRY)};
static const uint32_t state_vrs[N_STATE] = {VR_z1, VR_z2, VR_z3, VR_z4, VR_z5, VR_z6, VR_z7,
                                            VR_v1, VR_v2, VR_v3, VR_v4, VR_v5, VR_v6, VR_v7};
static const uint32_t input_vrs[N_IN] = {VR_z01, VR_z02, VR_z03, VR_z04, VR_u1, VR_u2, VR_u3, VR_u4};

static void inputs(const fc_instance *inst, double w[N_IN])
{
    int i;
    for (i = 0; i < N_IN; i++) w[i] = inst->values[input_vrs[i]];
}

static fc_status setup(fc_instance *inst)
{
    plant_cache *c = (plant_cache *)inst->cache;
    int i;
    for (i = 0; i < FC_PLANT_N_PARAMETERS; i++) c->p[i] = inst->values[parameter_vrs[i]];
    c->linear = inst->values[VR_linear] != 0.0;
    c->max_substep = inst->values[VR_max_substep];
    fc_plant_linear_matrices(c->p, c->A, c->B);
    c->zoh_step = 0.0;
    return FC_OK;
}

static void derivatives(const fc_instance *inst, const double *x, double *dx)
{
    const plant_cache *c = (const plant_cache *)inst->cache;
    double w[N_IN];
    inputs(inst, w);
    memcpy(dx, x + 7, 7 * sizeof(double));
    if (c->linear) fc_plant_accelerations_linear(c->p, x, w, w + 4, dx + 7);
    else fc_plant_accelerations(c->p, x, w, w + 4, dx + 7);
}

static fc_status outputs(fc_instance *inst)
{
    const plant_cache *c = (const plant_cache *)inst->cache;
    const plant_state *s = (const plant_state *)inst->state;
    double w[N_IN], y[FC_PLANT_N_OUTPUTS];
    int i;
    inputs(inst, w);
    if (c->linear) fc_plant_outputs_linear(c->p, s->x, w, w + 4, y);
    else fc_plant_outputs(c->p, s->x, w, w + 4, y);
    for (i = 0; i < FC_PLANT_N_OUTPUTS; i++) inst->values[output_vrs[i]] = y[i];
    return FC_OK;
}

/* Phi = e^(A h), Gamma = int_0^h e^(A t) dt B from the exponential of [[A h, B h], [0, 0]]. */
static fc_status zero_order_hold(fc_instance *inst, double h)
{
    plant_cache *c = (plant_cache *)inst->cache;
    double M[N_BLOCK * N_BLOCK], E[N_BLOCK * N_BLOCK];
    int i, j;
    memset(M, 0, sizeof M);
    for (i = 0; i < N_STATE; i++) {
        for (j = 0; j < N_STATE; j++) M[i * N_BLOCK + j] = c->A[i * N_STATE + j] * h;
        for (j = 0; j < N_IN; j++) M[i * N_BLOCK + N_STATE + j] = c->B[i * N_IN + j] * h;
    }
    if (fc_expm(N_BLOCK, M, E) != 0) {
        fc_log(inst, FC_ERROR, "doStep: the linear plant's transition matrix for step %.17g s could not be "
               "computed", h);
        return FC_DISCARD;
    }
    for (i = 0; i < N_STATE; i++) {
        for (j = 0; j < N_STATE; j++) c->Phi[i * N_STATE + j] = E[i * N_BLOCK + j];
        for (j = 0; j < N_IN; j++) c->Gamma[i * N_IN + j] = E[i * N_BLOCK + N_STATE + j];
    }
    c->zoh_step = h;
    return FC_OK;
}

static fc_status step(fc_instance *inst, double t, double h)
{
    plant_cache *c = (plant_cache *)inst->cache;
    plant_state *s = (plant_state *)inst->state;
    double x[N_STATE], total = 0.0, hi = -INFINITY, lo = INFINITY;
    int i;
    (void)t;
    if (c->linear) {
        double w[N_IN];
        if (c->zoh_step != h && zero_order_hold(inst, h) != FC_OK) return FC_DISCARD;
        inputs(inst, w);
        fc_matvec(N_STATE, N_STATE, c->Phi, s->x, x);
        fc_matvec_add(N_STATE, N_IN, c->Gamma, w, x);
    } else {
        /* as fullcar.plant: n = max(1, ceil(h / max_substep - 1e-9)) equal substeps */
        double n = ceil(h / c->max_substep - 1e-9);
        int substeps = n < 1.0 ? 1 : (int)n;
        memcpy(x, s->x, sizeof x);
        fc_rk4(inst, x, N_STATE, h / substeps, substeps, c->work);
    }
    for (i = 0; i < N_STATE; i++) {
        total += x[i];
        if (x[i] > hi) hi = x[i];
        if (x[i] < lo) lo = x[i];
    }
    if (!(total - total == 0.0) || hi > DIVERGENCE_LIMIT || lo < -DIVERGENCE_LIMIT) {
        fc_log(inst, FC_ERROR, "doStep at t = %.17g: plant state diverged (non-finite or beyond 1e3 in SI units); "
               "the state is kept at the start of the step", inst->time);
        return FC_DISCARD;
    }
    memcpy(s->x, x, sizeof x);
    return FC_OK;
}

static double max_step(const fc_instance *inst)
{
    return 1e6 * inst->values[VR_max_substep];
}

static double *states(fc_instance *inst)
{
    return ((plant_state *)inst->state)->x;
}

const fc_model fc_this_model = {
    FC_MODEL_IDENTIFIER,
    FC_INSTANTIATION_TOKEN,
    FC_N_VARIABLES,
    fc_variables,
    N_STATE,
    state_vrs,
    sizeof(plant_state),
    sizeof(plant_cache),
    NULL, /* every parameter is checked by its range alone */
    setup,
    outputs,
    step,
    max_step,
    states,
    derivatives,
    NULL,
};
