/* RoadInput: road elevations z01..z04 under the four tires (fullcar.road), every profile.
 *
 * At time t the front axle is at x = speed t, the rear axle at x - wheelbase. Stochastic tracks
 * (white_noise, iso8608) are synthesized once on the spatial grid as in fullcar.road: one cosine of
 * amplitude sqrt(2 psd_k / length) per frequency bin with a random phase, summed by an inverse DFT.
 * The phases come from splitmix64 seeded with `seed`, so one seed gives the same road on every
 * platform (not numpy's stream: the native road equals the Python one statistically, not sample by
 * sample). The right track is c * left + sqrt(1 - c^2) * other, c the coherence.
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "fc_config.h"
#include "fc_fft.h"
#include "fc_model.h"
#include "fc_road_tables.h"

#define TWO_PI 6.283185307179586476925286766559

typedef struct {
    double *left, *right; /* one period plus the first point again */
    double points;        /* grid points of a period */
    double step;
    int profile;
} road_cache;

static int stochastic(double profile)
{
    return profile == ENUM_profile_white_noise || profile == ENUM_profile_iso8608;
}

/* The checks of fullcar.road.RoadSettings that involve more than one setting. */
static fc_status check(fc_instance *inst)
{
    const double *v = inst->values;
    double points, nyquist, top, lowest;
    if (!(v[VR_n_max] > v[VR_n_min])) {
        fc_log(inst, FC_ERROR, "road setting n_max = %.17g must be > n_min = %.17g [cycles/m]", v[VR_n_max],
               v[VR_n_min]);
        return FC_ERROR;
    }
    if (!stochastic(v[VR_profile])) return FC_OK;
    points = nearbyint(v[VR_road_length] / v[VR_spatial_step]);
    if (fabs(points * v[VR_spatial_step] - v[VR_road_length]) > 1e-9 * v[VR_road_length] || points < 2.0) {
        fc_log(inst, FC_ERROR, "road setting road_length = %.17g must be a whole multiple (>= 2) of spatial_step = "
               "%.17g [m]", v[VR_road_length], v[VR_spatial_step]);
        return FC_ERROR;
    }
    if (points > FC_ROAD_MAX_GRID_POINTS) {
        fc_log(inst, FC_ERROR, "road setting road_length = %.17g / spatial_step = %.17g gives %.0f grid points, more "
               "than %.0f", v[VR_road_length], v[VR_spatial_step], points, (double)FC_ROAD_MAX_GRID_POINTS);
        return FC_ERROR;
    }
    nyquist = 0.5 / v[VR_spatial_step];
    if (v[VR_profile] == ENUM_profile_iso8608) {
        top = v[VR_n_max];
        lowest = fmax(1.0, ceil(v[VR_n_min] * v[VR_road_length]));
    } else {
        top = v[VR_white_noise_bandwidth] / v[VR_speed];
        lowest = 1.0;
    }
    if (top >= nyquist) {
        fc_log(inst, FC_ERROR, "road setting %s: top spatial frequency %.17g cycles/m must be below the grid's Nyquist "
               "frequency 1/(2*spatial_step) = %.17g cycles/m",
               v[VR_profile] == ENUM_profile_iso8608 ? "n_max" : "white_noise_bandwidth", top, nyquist);
        return FC_ERROR;
    }
    if (floor(top * v[VR_road_length]) < lowest) {
        fc_log(inst, FC_ERROR, "road setting road_length = %.17g m is too short to hold a spatial frequency in the "
               "band of %s (resolution 1/road_length cycles/m)", v[VR_road_length],
               v[VR_profile] == ENUM_profile_iso8608 ? "n_max" : "white_noise_bandwidth");
        return FC_ERROR;
    }
    return FC_OK;
}

static uint64_t splitmix64(uint64_t *s)
{
    uint64_t z = (*s += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

static double uniform_phase(uint64_t *s)
{
    return (double)(splitmix64(s) >> 11) * (1.0 / 9007199254740992.0) * TWO_PI;
}

static void release(fc_instance *inst)
{
    road_cache *c = (road_cache *)inst->cache;
    free(c->left);
    free(c->right);
    c->left = c->right = NULL;
}

/* One period of a track: x_j = Re sum_k amplitude_k e^(i phase_k) e^(2 pi i j k / N). */
static int synthesize(size_t n, const double *amplitude, const double *phase, size_t bins, double *track, double *im)
{
    size_t k;
    memset(track, 0, n * sizeof(double));
    memset(im, 0, n * sizeof(double));
    for (k = 1; k < bins; k++) {
        /* bin 0 and the Nyquist bin carry no power here (the band excludes them) */
        if (amplitude[k] == 0.0 || 2 * k >= n) continue;
        track[k] = amplitude[k] * cos(phase[k]);
        im[k] = amplitude[k] * sin(phase[k]);
    }
    return fc_dft(n, 1, track, im);
}

static fc_status build_tracks(fc_instance *inst)
{
    road_cache *c = (road_cache *)inst->cache;
    const double *v = inst->values;
    const size_t n = (size_t)c->points, bins = n / 2 + 1;
    const double length = c->points * c->step, coherence = v[VR_coherence];
    double *psd = (double *)calloc(bins, sizeof(double)), *phases = (double *)malloc(2 * bins * sizeof(double));
    double *other = (double *)malloc(n * sizeof(double)), *im = (double *)malloc(n * sizeof(double));
    size_t k, count = 0;
    uint64_t rng = (uint64_t)v[VR_seed];
    int failed = 0;
    c->left = (double *)malloc((n + 1) * sizeof(double));
    c->right = (double *)malloc((n + 1) * sizeof(double));
    if (!psd || !phases || !other || !im || !c->left || !c->right) failed = 1;
    if (!failed) {
        const double gd0 = fc_road_iso_gd0[(int)v[VR_iso_class] - 1];
        for (k = 0; k < bins; k++) {
            const double nk = (double)k / length;
            if (v[VR_profile] == ENUM_profile_iso8608) {
                if (nk >= v[VR_n_min] && nk <= v[VR_n_max])
                    psd[k] = gd0 * pow(nk / FC_ROAD_ISO_N0, -FC_ROAD_ISO_WAVINESS);
            } else if (nk > 0.0 && nk <= v[VR_white_noise_bandwidth] / v[VR_speed]) {
                psd[k] = 1.0;
                count++;
            }
        }
        for (k = 0; k < bins; k++) {
            if (v[VR_profile] == ENUM_profile_white_noise && psd[k] != 0.0)
                psd[k] = v[VR_white_noise_rms] * v[VR_white_noise_rms] * length / (double)count;
            /* bin k carries variance psd_k / length: a cosine of amplitude sqrt(2 psd_k / length) */
            psd[k] = sqrt(2.0 * psd[k] / length);
        }
        /* both phase sets are always drawn, in this order: the left track depends only on the seed */
        for (k = 0; k < 2 * bins; k++) phases[k] = uniform_phase(&rng);
        if (synthesize(n, psd, phases, bins, c->left, im) || synthesize(n, psd, phases + bins, bins, other, im))
            failed = 1;
    }
    if (!failed) {
        const double a = sqrt(1.0 - coherence * coherence);
        for (k = 0; k < n; k++) c->right[k] = coherence * c->left[k] + a * other[k];
        c->left[n] = c->left[0];
        c->right[n] = c->right[0];
    }
    free(psd);
    free(phases);
    free(other);
    free(im);
    if (failed) {
        release(inst);
        fc_log(inst, FC_ERROR, "road: out of memory synthesizing a track of %.0f points", c->points);
        return FC_ERROR;
    }
    return FC_OK;
}

static fc_status setup(fc_instance *inst)
{
    road_cache *c = (road_cache *)inst->cache;
    release(inst);
    c->profile = (int)inst->values[VR_profile];
    if (!stochastic(inst->values[VR_profile])) return FC_OK;
    c->step = inst->values[VR_spatial_step];
    c->points = nearbyint(inst->values[VR_road_length] / c->step);
    return build_tracks(inst);
}

static double grid(const double *track, double points, double step, double x)
{
    const double u = x / step, i = floor(u), f = u - i;
    double j = fmod(i, points);
    size_t k;
    if (j < 0.0) j += points;
    k = (size_t)j;
    return track[k] + f * (track[k + 1] - track[k]);
}

static double bump(const double *v, double x)
{
    const double d = x - v[VR_bump_position];
    if (0.0 <= d && d <= v[VR_bump_length])
        return 0.5 * v[VR_bump_height] * (1.0 - cos(TWO_PI * d / v[VR_bump_length]));
    return 0.0;
}

static double sine_phase(const double *v, double x)
{
    const double wavenumber = TWO_PI * v[VR_sine_frequency] / v[VR_speed];
    const double tau = fmax(x, 0.0) / v[VR_speed];
    return wavenumber * x + 3.14159265358979323846264338327950 * v[VR_sine_sweep_rate] * tau * tau;
}

static fc_status outputs(fc_instance *inst)
{
    const road_cache *c = (const road_cache *)inst->cache;
    const double *v = inst->values;
    const double xf = v[VR_speed] * inst->time, xr = xf - v[VR_wheelbase];
    double z[4] = {0.0, 0.0, 0.0, 0.0};
    if (c->profile == ENUM_profile_white_noise || c->profile == ENUM_profile_iso8608) {
        z[0] = grid(c->left, c->points, c->step, xf);
        z[1] = grid(c->right, c->points, c->step, xf);
        z[2] = grid(c->left, c->points, c->step, xr);
        z[3] = grid(c->right, c->points, c->step, xr);
    } else if (c->profile == ENUM_profile_bump) {
        const double left = v[VR_bump_sides] == ENUM_bump_sides_right ? 0.0 : 1.0;
        const double right = v[VR_bump_sides] == ENUM_bump_sides_left ? 0.0 : 1.0;
        const double front = bump(v, xf), rear = bump(v, xr);
        z[0] = left * front;
        z[1] = right * front;
        z[2] = left * rear;
        z[3] = right * rear;
    } else if (c->profile == ENUM_profile_sine) {
        const double a = v[VR_sine_amplitude], phi = v[VR_sine_phase_right];
        const double pf = sine_phase(v, xf), pr = sine_phase(v, xr);
        z[0] = a * sin(pf);
        z[1] = a * sin(pf + phi);
        z[2] = a * sin(pr);
        z[3] = a * sin(pr + phi);
    }
    inst->values[VR_z01] = z[0];
    inst->values[VR_z02] = z[1];
    inst->values[VR_z03] = z[2];
    inst->values[VR_z04] = z[3];
    return FC_OK;
}

static fc_status step(fc_instance *inst, double t, double h)
{
    /* the elevations are a function of the time, which the framework advances */
    (void)inst; (void)t; (void)h;
    return FC_OK;
}

const fc_model fc_this_model = {
    FC_MODEL_IDENTIFIER, FC_INSTANTIATION_TOKEN, FC_N_VARIABLES, fc_variables, 0, NULL,
    0, sizeof(road_cache), check, setup, outputs, step, NULL, NULL, NULL, release,
};
