/* PassiveController: zero actuator force. It accepts (and checks) LqgController's parameters, so it
 * swaps in unchanged, and keeps the sample clock so its state matches the reference FMU's. */
#include "fc_config.h"
#include "fc_model.h"
#include "fc_sampled.h"

static const uint32_t u_vrs[FC_N_FORCES] = {VR_u1, VR_u2, VR_u3, VR_u4};

static fc_status outputs(fc_instance *inst)
{
    fc_write_forces(inst, (const fc_sampled_state *)inst->state, u_vrs, VR_saturated_samples);
    return FC_OK;
}

static fc_status step(fc_instance *inst, double t, double h)
{
    fc_sample_count((fc_sampled_state *)inst->state, t, h, inst->start_time, inst->values[VR_sample_period]);
    return FC_OK;
}

static double max_step(const fc_instance *inst)
{
    return 1e6 * inst->values[VR_sample_period];
}

const fc_model fc_this_model = {
    FC_MODEL_IDENTIFIER, FC_INSTANTIATION_TOKEN, FC_N_VARIABLES, fc_variables, 0, NULL,
    sizeof(fc_sampled_state), 1, NULL, NULL, outputs, step, max_step, NULL, NULL, NULL,
};
