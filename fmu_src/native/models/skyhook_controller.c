/* SkyhookController: Karnopp skyhook/groundhook damping of fullcar.skyhook, active or semi-active.
 *   u_i = c_sky (v5 + x_i v6 + y_i v7) - c_ground v_i, x = (a, a, -b, -b), y = (-s, s, -s, s);
 * semi_active clips u_i to [min(0, c_max vr_i), max(0, c_max vr_i)]; both modes clip at +-u_max. */
#include "fc_config.h"
#include "fc_model.h"
#include "fc_sampled.h"

static const uint32_t u_vrs[FC_N_FORCES] = {VR_u1, VR_u2, VR_u3, VR_u4};
static const uint32_t wheel_v[FC_N_FORCES] = {VR_v1, VR_v2, VR_v3, VR_v4};
static const uint32_t rate_vr[FC_N_FORCES] = {VR_vr1, VR_vr2, VR_vr3, VR_vr4};

static fc_status outputs(fc_instance *inst)
{
    fc_write_forces(inst, (const fc_sampled_state *)inst->state, u_vrs, VR_saturated_samples);
    return FC_OK;
}

static fc_status step(fc_instance *inst, double t, double h)
{
    fc_sampled_state *s = (fc_sampled_state *)inst->state;
    const double *v = inst->values;
    const double x[FC_N_FORCES] = {v[VR_a], v[VR_a], -v[VR_b], -v[VR_b]};
    const double y[FC_N_FORCES] = {-v[VR_s], v[VR_s], -v[VR_s], v[VR_s]};
    const double c_sky = v[VR_c_sky], c_ground = v[VR_c_ground], c_max = v[VR_c_max];
    double u[FC_N_FORCES];
    int i;
    if (fc_sample_count(s, t, h, inst->start_time, v[VR_sample_period]) == 0.0) return FC_OK;
    for (i = 0; i < FC_N_FORCES; i++) {
        if (v[VR_active] == 0.0) {
            u[i] = 0.0;
            continue;
        }
        /* the gain row of fullcar.skyhook.skyhook_gain times the measurement, in its order */
        u[i] = -c_ground * v[wheel_v[i]] + c_sky * v[VR_v5] + (c_sky * x[i]) * v[VR_v6] + (c_sky * y[i]) * v[VR_v7];
        if (v[VR_mode] == ENUM_mode_semi_active) {
            const double bound = c_max * v[rate_vr[i]];
            u[i] = fmin(fmax(u[i], fmin(0.0, bound)), fmax(0.0, bound));
        }
    }
    fc_apply_limit(s, u, v[VR_u_max]);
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
