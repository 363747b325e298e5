/* What the sampled controllers share (fullcar.cores.SampledControllerCore, fullcar.feedback.SampledLaw):
 * the sample clock t0 + j * Ts and the actuator limit. Included by one model file each. */
#ifndef FC_SAMPLED_H
#define FC_SAMPLED_H

#include <math.h>
#include <stdint.h>

#include "fc_model.h"

#define FC_N_FORCES 4

typedef struct {
    double next_sample;  /* index j of the next sample instant t0 + j Ts (a whole number) */
    double u[FC_N_FORCES];
    double saturated_samples;
    double samples;
} fc_sampled_state;

/* Sample instants in [t, t + h) (with a tolerance for rounding); advances the clock. */
static inline double fc_sample_count(fc_sampled_state *s, double t, double h, double start, double ts)
{
    const double eps = 1e-6 * ts;
    const double end = floor((t + h - eps - start) / ts) + 1.0;
    const double first = fmax(s->next_sample, ceil((t - eps - start) / ts));
    s->next_sample = fmax(s->next_sample, end);
    return fmax(0.0, end - first);
}

/* u = clip(u, -limit, limit), counting a sample that clipped; then u becomes the held force. */
static inline void fc_apply_limit(fc_sampled_state *s, const double *u, double limit)
{
    int i, clipped = 0;
    for (i = 0; i < FC_N_FORCES; i++)
        if (fabs(u[i]) > limit) clipped = 1;
    for (i = 0; i < FC_N_FORCES; i++) s->u[i] = clipped ? fmin(fmax(u[i], -limit), limit) : u[i];
    if (clipped) s->saturated_samples += 1.0;
    s->samples += 1.0;
}

/* Outputs u1..u4 and saturated_samples from the held state. */
static inline void fc_write_forces(fc_instance *inst, const fc_sampled_state *s, const uint32_t *u_vrs, uint32_t count_vr)
{
    int i;
    for (i = 0; i < FC_N_FORCES; i++) inst->values[u_vrs[i]] = s->u[i];
    inst->values[count_vr] = s->saturated_samples;
}

/* The design values a controller was built for: a different value is refused (redesign = rebuild). */
static inline fc_status fc_check_design(fc_instance *inst, int n, const uint32_t *vrs, const double *values)
{
    int i;
    for (i = 0; i < n; i++) {
        if (inst->values[vrs[i]] != values[i]) {
            fc_log(inst, FC_ERROR, "%s was designed at build time for %s = %.17g; %.17g needs a new design: "
                   "rebuild the native FMU with that value", inst->model->identifier,
                   inst->model->variables[vrs[i]].name, values[i], inst->values[vrs[i]]);
            return FC_ERROR;
        }
    }
    return FC_OK;
}

#endif
