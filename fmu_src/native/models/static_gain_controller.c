/* LqrController and OutputFeedbackController: the sampled static gain u = -K y of
 * fullcar.feedback.StaticGainRuntime, clipped at u_max. K (from fullcar.design / fullcar.feedback at
 * build time), the inputs it reads and the values it was designed for are in fc_design.h. */
#include "fc_config.h"
#include "fc_design.h"
#include "fc_linalg.h"
#include "fc_model.h"
#include "fc_sampled.h"

static const uint32_t u_vrs[FC_N_FORCES] = {VR_u1, VR_u2, VR_u3, VR_u4};

static fc_status check(fc_instance *inst)
{
    return fc_check_design(inst, FC_DESIGN_N_FOR, fc_design_for_vrs, fc_design_for_values);
}

static fc_status outputs(fc_instance *inst)
{
    fc_write_forces(inst, (const fc_sampled_state *)inst->state, u_vrs, VR_saturated_samples);
    return FC_OK;
}

static fc_status step(fc_instance *inst, double t, double h)
{
    fc_sampled_state *s = (fc_sampled_state *)inst->state;
    double y[FC_DESIGN_N_Y], u[FC_N_FORCES];
    int i;
    if (fc_sample_count(s, t, h, inst->start_time, inst->values[VR_sample_period]) == 0.0) return FC_OK;
    /* one evaluation per step: later sample instants in the step have no new measurement */
    for (i = 0; i < FC_DESIGN_N_Y; i++) y[i] = inst->values[fc_design_input_vrs[i]];
    if (inst->values[VR_active] != 0.0) {
        fc_matvec(FC_N_FORCES, FC_DESIGN_N_Y, fc_design_K, y, u);
        for (i = 0; i < FC_N_FORCES; i++) u[i] = -u[i];
    } else {
        for (i = 0; i < FC_N_FORCES; i++) u[i] = 0.0;
    }
    fc_apply_limit(s, u, FC_DESIGN_U_MAX);
    return FC_OK;
}

static double max_step(const fc_instance *inst)
{
    return 1e6 * inst->values[VR_sample_period];
}

const fc_model fc_this_model = {
    FC_MODEL_IDENTIFIER, FC_INSTANTIATION_TOKEN, FC_N_VARIABLES, fc_variables, 0, NULL,
    sizeof(fc_sampled_state), 1, check, NULL, outputs, step, max_step, NULL, NULL, NULL,
};
