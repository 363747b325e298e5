/* LqgController: the sampled LQG runtime of fullcar.design.LqgRuntime (current estimator).
 *
 * The design (gains and model matrices) is made at build time by fullcar.design and carried in
 * fc_design.h, with the weights, vehicle and sample period it was made for; those parameters accept
 * only their designed values (a new design is a rebuild). At each sample:
 *   x_post = x_prior + M (y - C x_prior - D u),  u = -K x_post (0 when not active, clipped),
 *   x_prior = Phi x_post + Gamma u,
 * and sample instants inside one step after the first only predict (no new measurement). */
#include <string.h>

#include "fc_config.h"
#include "fc_design.h"
#include "fc_linalg.h"
#include "fc_model.h"
#include "fc_sampled.h"

#define NX FC_DESIGN_N_X
#define NY FC_DESIGN_N_Y

typedef struct {
    fc_sampled_state clock;
    double x_prior[NX];
} lqg_state;

static const uint32_t u_vrs[FC_N_FORCES] = {VR_u1, VR_u2, VR_u3, VR_u4};

static fc_status check(fc_instance *inst)
{
    return fc_check_design(inst, FC_DESIGN_N_FOR, fc_design_for_vrs, fc_design_for_values);
}

static fc_status outputs(fc_instance *inst)
{
    fc_write_forces(inst, &((const lqg_state *)inst->state)->clock, u_vrs, VR_saturated_samples);
    return FC_OK;
}

static void predict(lqg_state *s, const double *x_from)
{
    double x[NX];
    fc_matvec(NX, NX, fc_design_Phi, x_from, x);
    fc_matvec_add(NX, FC_N_FORCES, fc_design_Gamma, s->clock.u, x);
    memcpy(s->x_prior, x, sizeof x);
}

static void sample(fc_instance *inst, lqg_state *s)
{
    double y[NY], innovation[NY], x_post[NX], u[FC_N_FORCES];
    int i;
    for (i = 0; i < NY; i++) y[i] = inst->values[fc_design_input_vrs[i]];
    fc_matvec(NY, NX, fc_design_C, s->x_prior, innovation);
    fc_matvec_add(NY, FC_N_FORCES, fc_design_D, s->clock.u, innovation);
    for (i = 0; i < NY; i++) innovation[i] = y[i] - innovation[i];
    memcpy(x_post, s->x_prior, sizeof x_post);
    fc_matvec_add(NX, NY, fc_design_M, innovation, x_post);
    if (inst->values[VR_active] != 0.0) {
        fc_matvec(FC_N_FORCES, NX, fc_design_K, x_post, u);
        for (i = 0; i < FC_N_FORCES; i++) u[i] = -u[i];
    } else {
        for (i = 0; i < FC_N_FORCES; i++) u[i] = 0.0;
    }
    fc_apply_limit(&s->clock, u, FC_DESIGN_U_MAX);
    predict(s, x_post);
}

static fc_status step(fc_instance *inst, double t, double h)
{
    lqg_state *s = (lqg_state *)inst->state;
    double n = fc_sample_count(&s->clock, t, h, inst->start_time, inst->values[VR_sample_period]);
    if (n == 0.0) return FC_OK;
    sample(inst, s);
    for (; n > 1.0; n -= 1.0) predict(s, s->x_prior);
    return FC_OK;
}

static double max_step(const fc_instance *inst)
{
    return 1e6 * inst->values[VR_sample_period];
}

const fc_model fc_this_model = {
    FC_MODEL_IDENTIFIER, FC_INSTANTIATION_TOKEN, FC_N_VARIABLES, fc_variables, 0, NULL,
    sizeof(lqg_state), 1, check, NULL, outputs, step, max_step, NULL, NULL, NULL,
};
