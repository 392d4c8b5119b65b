/* The PD baseline controller (controllers/pd.py) as an FMI 2.0 co-simulation FMU (scaffold: flexsat_fmi2.c).
 *
 * doStep(t, h) samples the measurements at t and outputs the saturated command held over [t, t + h): one call of
 * the generated pd_law (controllers/pd_law.py has the equations) with the gains and limits of the variable store,
 *     command_min = [voltage_min per patch, -torque_max x 3],  command_max = [voltage_max per patch, torque_max x 3].
 * Outputs are zero until the first step. No allocation after fmi2Instantiate.
 */
#include <math.h>
#include <string.h>

#include "flexsat_fmi2.h"

#define NCMD (NPZT + 3)

struct ModelWork {
    double command_min[NCMD], command_max[NCMD];
    double s_prev_next[NPZT], s_rate_next[NPZT];
    PdLawWork law;
};

ModelWork *model_alloc_work(Instance *inst) {
    return (ModelWork *)pd_model_work_alloc(&inst->cb, sizeof(ModelWork), offsetof(ModelWork, law));
}

void model_free_work(Instance *inst) {
    pd_model_work_free(&inst->cb, inst->work, offsetof(ModelWork, law));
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
    fmu_reset_model(inst, VR_OUTPUT0, NCMD);
    return fmi2OK;
}

fmi2Status model_do_step(Instance *inst, double t, double h) {
    ModelWork *wk = inst->work;
    ModelState *m = &inst->s.m;
    const double *r = inst->s.r;
    double *command = &inst->s.r[VR_OUTPUT0];
    int k;
    for (k = 0; k < NPZT; k++) {
        wk->command_min[k] = r[VR_VOLTAGE_MIN[k]];
        wk->command_max[k] = r[VR_VOLTAGE_MAX[k]];
    }
    for (k = NPZT; k < NCMD; k++) {
        wk->command_min[k] = -r[VR_TORQUE_MAX];
        wk->command_max[k] = r[VR_TORQUE_MAX];
    }
    pd_workspace_eval(&wk->law, &r[VR_INPUT0], m->s_prev, m->s_rate, m->has_prev, &r[VR_GAINS0], wk->command_min,
                wk->command_max, h, command, wk->s_prev_next, wk->s_rate_next);
    for (k = 0; k < NCMD; k++)
        if (!isfinite(command[k])) {
            fmu_log(inst, fmi2Error, "doStep(%g, %g): command %s is not finite", t, h,
                    REAL_VARIABLES[VR_OUTPUT0 + k].name);
            return fmi2Error;
        }
    memcpy(m->s_prev, wk->s_prev_next, sizeof m->s_prev);
    memcpy(m->s_rate, wk->s_rate_next, sizeof m->s_rate);
    m->has_prev = 1;
    return fmi2OK;
}
