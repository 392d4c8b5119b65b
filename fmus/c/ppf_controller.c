/* Positive position feedback (controllers/ppf.py) as an FMI 2.0 co-simulation FMU (scaffold: flexsat_fmi2.c).
 *
 * doStep(t, h), h = the sample time (the filters are discretised at it: a fixed-step FMU), per patch j and target
 * mode i (the prewarped Tustin biquads of controllers/ppf.py, direct form II transposed):
 *     xi_ij = b0_i s_j + w1_ij,  w1_ij <- b1_i s_j - a1_i xi_ij + w2_ij,  w2_ij <- b2_i s_j - a2_i xi_ij
 *     V_j = clip(sum_i g_ij xi_ij),   tau_w = the attitude PD's torques (pd_law with PZT gains zero)
 * Outputs are zero until the first step. No allocation after fmi2Instantiate.
 */
#include <math.h>
#include <string.h>

#include "flexsat_fmi2.h"

struct ModelWork {
    double pd_command[NCMD], s_prev_next[NPZT], s_rate_next[NPZT];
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
    fmu_reset_model(inst, VR_OUTPUT0, NCMD);
    return fmi2OK;
}

fmi2Status model_do_step(Instance *inst, double t, double h) {
    ModelWork *wk = inst->work;
    ModelState *m = &inst->s.m;
    const double *y = &inst->s.r[VR_INPUT0];
    double *command = &inst->s.r[VR_OUTPUT0];
    int i, j;
    if (!fmu_fixed_step(inst, t, h, SAMPLE_TIME, "the PPF (its filters are discretised at it)")) return fmi2Error;
    for (j = 0; j < NPZT; j++) {
        double v = 0.0;
        for (i = 0; i < NTARGET; i++) {
            const int k = i + j * NTARGET;
            const double xi = PPF_B[3 * i] * y[j] + m->w1[k];
            m->w1[k] = PPF_B[3 * i + 1] * y[j] - PPF_A[2 * i] * xi + m->w2[k];
            m->w2[k] = PPF_B[3 * i + 2] * y[j] - PPF_A[2 * i + 1] * xi;
            v += PPF_GAIN[k] * xi;
        }
        command[j] = fmu_clip(v, COMMAND_MIN[j], COMMAND_MAX[j]);
    }
    pd_workspace_eval(&wk->law, y, m->s_prev, m->s_rate, m->has_prev, ATTITUDE_GAINS, COMMAND_MIN, COMMAND_MAX, h,
                wk->pd_command, wk->s_prev_next, wk->s_rate_next);
    for (i = NPZT; i < NCMD; i++) command[i] = wk->pd_command[i];
    for (i = 0; i < NCMD; i++)
        if (!isfinite(command[i])) {
            fmu_log(inst, fmi2Error, "doStep(%g, %g): command %s is not finite", t, h,
                    REAL_VARIABLES[VR_OUTPUT0 + i].name);
            return fmi2Error;
        }
    memcpy(m->s_prev, wk->s_prev_next, sizeof m->s_prev);
    memcpy(m->s_rate, wk->s_rate_next, sizeof m->s_rate);
    m->has_prev = 1;
    return fmi2OK;
}
