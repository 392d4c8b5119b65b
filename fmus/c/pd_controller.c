/* The PD baseline controller (controllers/pd.py) as an FMI 2.0 co-simulation FMU (scaffold: flexsat_fmi2.c).
 *
 * doStep(t, h) samples the measurements at t and outputs the saturated command held over [t, t + h):
 *     a = h / (T_f + h),   ds/dt <- (1 - a) ds/dt + a (s - s_prev) / h     (from the second sample on)
 *     V_j   = sat(-k_p s_j - k_d ds_j/dt)                                  [V], limits per patch
 *     tau_w = sat(-K_p,att 2 sign(q0) q_vec - K_d,att omega)               [N m], +-torque_max
 * with sign(0) = 1. Outputs are zero until the first step.
 */
#include <math.h>
#include <string.h>

#include "attitude_pd.h"
#include "flexsat_fmi2.h"

struct ModelWork {
    int unused;
};

ModelWork *model_alloc_work(Instance *inst) { return (ModelWork *)inst->cb.allocateMemory(1, sizeof(ModelWork)); }

void model_free_work(Instance *inst) {
    if (inst->work) inst->cb.freeMemory(inst->work);
    inst->work = NULL;
}

fmi2Status model_exit_initialization(Instance *inst) {
    int k;
    for (k = 0; k < NPZT; k++)
        if (!(inst->s.r[VR_VOLTAGE_MIN[k]] < inst->s.r[VR_VOLTAGE_MAX[k]])) {
            fmu_log(inst, fmi2Error, "%s must be below %s", REAL_VARIABLES[VR_VOLTAGE_MIN[k]].name,
                    REAL_VARIABLES[VR_VOLTAGE_MAX[k]].name);
            return fmi2Error;
        }
    memset(&inst->s.m, 0, sizeof inst->s.m);
    for (k = 0; k < NPZT + 3; k++) inst->s.r[VR_OUTPUT0 + k] = 0.0;
    return fmi2OK;
}

fmi2Status model_do_step(Instance *inst, double t, double h) {
    ModelState *m = &inst->s.m;
    const double *r = inst->s.r;
    const double *s = &r[VR_INPUT0], *q = &r[VR_INPUT0 + NPZT], *w = &r[VR_INPUT0 + NPZT + 4];
    double *command = &inst->s.r[VR_OUTPUT0];
    int k;
    (void)t;
    if (m->has_prev) {
        const double a = h / (r[VR_DERIVATIVE_FILTER] + h);
        for (k = 0; k < NPZT; k++) m->s_rate[k] = (1.0 - a) * m->s_rate[k] + a * (s[k] - m->s_prev[k]) / h;
    }
    memcpy(m->s_prev, s, sizeof m->s_prev);
    m->has_prev = 1;
    for (k = 0; k < NPZT; k++)
        command[k] = flexsat_clip(-r[VR_PZT_KP] * s[k] - r[VR_PZT_KD] * m->s_rate[k], r[VR_VOLTAGE_MIN[k]],
                                  r[VR_VOLTAGE_MAX[k]]);
    attitude_pd(q, w, r[VR_ATTITUDE_KP], r[VR_ATTITUDE_KD], r[VR_TORQUE_MAX], &command[NPZT]);
    for (k = 0; k < NPZT + 3; k++)
        if (!isfinite(command[k])) {
            fmu_log(inst, fmi2Error, "doStep(%g, %g): command %s is not finite", t, h,
                    REAL_VARIABLES[VR_OUTPUT0 + k].name);
            return fmi2Error;
        }
    return fmi2OK;
}
