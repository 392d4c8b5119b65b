/* The scenario's disturbance sources (plant/disturbances.py) on one input port, as an FMI 2.0 co-simulation FMU
 * (scaffold: flexsat_fmi2.c), so that a system exchanged as SSP carries its disturbance to any importer.
 *
 * The output y(t) is the sum of the sources at time t, evaluated with the same floating-point operations in the
 * same order as the Python definition (tests/test_disturbance_fmu.py holds every kind to it bit for bit):
 *     impulse   amplitude                             for start - eps <= t < start + duration - eps, else 0
 *     sine      amplitude sin(2 pi frequency (t - start))   for t >= start, else 0
 *     random    x[n] = (std / taps_norm) u[n], n = floor((t - start) / sample_time + eps), for start - eps <= t
 *               (< start + duration - eps), else 0: the filtered unit noise u[n] of RandomVibration, generated
 *               by the Python definition at build time (tabulated up to the stop time the FMU was built for; a
 *               later time fails the step), scaled by the parameter std with Python's two roundings
 * with eps = 1e-9 s (TIME_EPS). After initialisation y = y(t_start); after doStep(t, h), y = y(t + h): a master
 * that steps this FMU after the plant (or a Jacobi master) gives the plant y(t_k) over [t_k, t_k + h), the
 * zero-order hold of flexsat's master. No state: get/set FMU state has only the scaffold's.
 */
#include <math.h>

#include "flexsat_fmi2.h"

#define TIME_EPS 1e-9
#define PI 3.141592653589793   /* numpy.pi, the double nearest to pi */

struct ModelWork {
    int unused;
};

ModelWork *model_alloc_work(Instance *inst) { return (ModelWork *)inst->cb.allocateMemory(1, sizeof(ModelWork)); }

void model_free_work(Instance *inst) {
    if (inst->work) inst->cb.freeMemory(inst->work);
    inst->work = NULL;
}

/* The value of source k at time t; returns 0 (and logs) when a random source's samples do not reach t. */
static int source_value(const Instance *inst, int k, double t, double *value) {
    const SourceSpec *s = &SOURCES[k];
    const double *r = inst->s.r;
    *value = 0.0;
    if (s->kind == KIND_IMPULSE) {
        const double amplitude = r[s->vr[0]], start = r[s->vr[1]], duration = r[s->vr[2]];
        if (start - TIME_EPS <= t && t < start + duration - TIME_EPS) *value = amplitude;
    } else if (s->kind == KIND_SINE) {
        const double amplitude = r[s->vr[0]], frequency = r[s->vr[1]], start = r[s->vr[2]];
        if (t >= start) *value = amplitude * sin(2.0 * PI * frequency * (t - start));
    } else {
        const double std = r[s->vr[0]], start = r[s->vr[1]];
        double n;
        if (t < start - TIME_EPS || (s->bounded && t >= start + s->duration - TIME_EPS)) return 1;
        n = floor((t - start) / s->sample_time + TIME_EPS);
        if (n < 0.0) n = 0.0;
        if (n >= (double)s->count) {
            fmu_log(inst, fmi2Error, "source%d (random): its %lu samples cover t < %.17g s, not t = %.17g s (build "
                    "the FMU for a later stop time: flexsat export-ssp on a system with a later stop_time)", k + 1,
                    s->count, start + (double)s->count * s->sample_time, t);
            return 0;
        }
        *value = (std / s->taps_norm) * TABLE[s->first + (unsigned long)n];
    }
    return 1;
}

/* y(t): one source's value, or the sum from 0.0 in source order (plant.disturbances.DisturbanceSet). */
static fmi2Status evaluate(Instance *inst, double t) {
    double sum = 0.0, value;
    int k;
    for (k = 0; k < N_SOURCES; k++) {
        if (!source_value(inst, k, t, &value)) return fmi2Error;
        sum = N_SOURCES == 1 ? value : sum + value;
    }
    inst->s.r[VR_OUTPUT] = sum;
    return fmi2OK;
}

fmi2Status model_exit_initialization(Instance *inst) {
    int k;
    for (k = 0; k < N_SOURCES; k++)
        if (SOURCES[k].kind == KIND_IMPULSE && !(inst->s.r[SOURCES[k].vr[2]] > 0.0)) {
            fmu_log(inst, fmi2Error, "%s must be > 0", REAL_VARIABLES[SOURCES[k].vr[2]].name);
            return fmi2Error;
        }
    return evaluate(inst, inst->s.time);
}

fmi2Status model_do_step(Instance *inst, double t, double h) { return evaluate(inst, t + h); }
