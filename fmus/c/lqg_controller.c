/* The LQG controller (controllers/lqg.py) as an FMI 2.0 co-simulation FMU (scaffold: flexsat_fmi2.c).
 *
 * doStep(t, h), h = the sample time (a discrete design: the FMU is fixed-step and refuses another h):
 *     y_m = [s, 2 sign(q0) q_vec, omega],   u_prev = command / INPUT_SCALE
 *     z   = z_prior + L (y_m - C z_prior - D u_prev)                  (steady-state Kalman update)
 *     command = clip(INPUT_SCALE .* (-K [z; u_prev]), COMMAND_MIN, COMMAND_MAX)
 *     z_prior = Ad z + Bd (command / INPUT_SCALE)                      (prediction with the applied command)
 * the equations of controllers/lqg.py, with its matrices (lqg_data.c). Outputs are zero until the first step.
 * No allocation after fmi2Instantiate.
 */
#include <math.h>
#include <string.h>

#include "dense_linalg.h"
#include "flexsat_fmi2.h"

struct ModelWork {
    double y_m[NMEAS], innovation[NMEAS], zeta[NZ + NU], wanted[NU], u[NU];
};

ModelWork *model_alloc_work(Instance *inst) { return fmu_alloc_work(inst, sizeof(ModelWork)); }

void model_free_work(Instance *inst) { fmu_free_work(inst); }

fmi2Status model_exit_initialization(Instance *inst) {
    fmu_reset_model(inst, VR_OUTPUT0, NU);
    return fmi2OK;
}

fmi2Status model_do_step(Instance *inst, double t, double h) {
    ModelWork *wk = inst->work;
    ModelState *m = &inst->s.m;
    const double *y = &inst->s.r[VR_INPUT0];
    double *command = &inst->s.r[VR_OUTPUT0];
    const double sign = y[NPZT] < 0.0 ? -1.0 : 1.0;
    int i;
    if (!fmu_fixed_step(inst, t, h, SAMPLE_TIME, "the LQG (a discrete design)")) return fmi2Error;
    memcpy(wk->y_m, y, sizeof(double) * NPZT);
    for (i = 0; i < 3; i++) {
        wk->y_m[NPZT + i] = 2.0 * sign * y[NPZT + 1 + i];
        wk->y_m[NPZT + 3 + i] = y[NPZT + 4 + i];
    }
    for (i = 0; i < NU; i++) wk->zeta[NZ + i] = m->command[i] / INPUT_SCALE[i];
    memcpy(wk->innovation, wk->y_m, sizeof wk->innovation);
    mat_mul(NMEAS, NZ, 1, MEAS_C, 0, m->z_prior, 0, -1.0, 1.0, wk->innovation);
    mat_mul(NMEAS, NU, 1, MEAS_D, 0, wk->zeta + NZ, 0, -1.0, 1.0, wk->innovation);
    memcpy(wk->zeta, m->z_prior, sizeof m->z_prior);
    mat_mul(NZ, NMEAS, 1, KALMAN, 0, wk->innovation, 0, 1.0, 1.0, wk->zeta);
    mat_mul(NU, NZ + NU, 1, LQR_GAIN, 0, wk->zeta, 0, -1.0, 0.0, wk->wanted);
    for (i = 0; i < NU; i++) {
        const double c = fmu_clip(wk->wanted[i] * INPUT_SCALE[i], COMMAND_MIN[i], COMMAND_MAX[i]);
        if (!isfinite(c)) {
            fmu_log(inst, fmi2Error, "doStep(%g, %g): command %s is not finite", t, h,
                    REAL_VARIABLES[VR_OUTPUT0 + i].name);
            return fmi2Error;
        }
        command[i] = m->command[i] = c;
        wk->u[i] = c / INPUT_SCALE[i];
    }
    mat_mul(NZ, NZ, 1, AD, 0, wk->zeta, 0, 1.0, 0.0, m->z_prior);
    mat_mul(NZ, NU, 1, BD, 0, wk->u, 0, 1.0, 1.0, m->z_prior);
    return fmi2OK;
}
