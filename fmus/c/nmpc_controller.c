/* The NMPC of controllers/nmpc.py (LTV-MPC with its Kalman filter) as an FMI 2.0 co-simulation FMU
 * (scaffold: flexsat_fmi2.c). doStep(t, h) runs one sample of controllers/nmpc_step.c (the Kalman update, the
 * re-linearisation policy, DAQP's QP with its fallback chain, the command, the Kalman prediction over h: the
 * same C that the Python NMPCController runs) on the measurements y = [s, q, omega] sampled at t, with the
 * FMU's tunable options; a failed QP is logged as a warning with the fallback that acted, every other failure
 * as an error. The counters (stats.*) and the largest KKT residual are local variables copied from the state.
 * Memory: ModelWork (DAQP's workspace included) is allocated in fmi2Instantiate; nothing per step.
 */
#include <math.h>
#include <string.h>

#include "flexsat_fmi2.h"

struct ModelWork {
    NmpcStepWork step;
    DAQPWorkspace *daqp;
    casadi_int_t *iw;
    double *w;
};

static void free_work(Instance *inst, ModelWork *wk) {
    nmpc_step_free(&wk->step);
    if (wk->daqp) inst->cb.freeMemory(wk->daqp);
    if (wk->iw) inst->cb.freeMemory(wk->iw);
    if (wk->w) inst->cb.freeMemory(wk->w);
    inst->cb.freeMemory(wk);
}

ModelWork *model_alloc_work(Instance *inst) {
    long long n_iw, n_w;
    ModelWork *wk;
    if (nmpc_rom_work(&n_iw, &n_w)) return NULL;
    wk = (ModelWork *)inst->cb.allocateMemory(1, sizeof(ModelWork));
    if (!wk) return NULL;
    wk->iw = (casadi_int_t *)inst->cb.allocateMemory((size_t)n_iw + 1, sizeof(casadi_int_t));
    wk->w = (double *)inst->cb.allocateMemory((size_t)n_w + 1, sizeof(double));
    wk->daqp = (DAQPWorkspace *)inst->cb.allocateMemory(1, sizeof(DAQPWorkspace));
    if (!wk->iw || !wk->w || !wk->daqp || nmpc_step_init(&wk->step, wk->daqp, wk->iw, wk->w, &NMPC_DESIGN)) {
        free_work(inst, wk);
        return NULL;
    }
    return wk;
}

void model_free_work(Instance *inst) {
    if (!inst->work) return;
    free_work(inst, inst->work);
    inst->work = NULL;
}

/* The options of this sample from the FMU's variables. */
static void options(const Instance *inst, NmpcOptions *o) {
    const double pzt = inst->s.r[VR_PZT_NOISE_STD], att = inst->s.r[VR_ATTITUDE_NOISE_STD];
    const double rate = inst->s.r[VR_RATE_NOISE_STD];
    int i;
    o->relinearize_tol = inst->s.r[VR_RELINEARIZE_TOL];
    for (i = 0; i < NPZT; i++) o->noise_var[i] = pzt * pzt;
    for (i = 0; i < 3; i++) {
        o->noise_var[NPZT + i] = att * att;
        o->noise_var[NPZT + 3 + i] = rate * rate;
    }
    o->terminal_cost = inst->s.b[BVR_TERMINAL_COST];
    o->iteration_limit = inst->s.i[IVR_ITERATION_LIMIT];
}

/* The counters and the largest KKT residual of the state into the FMU's local variables. */
static void publish_counters(Instance *inst) {
    int k;
    for (k = 0; k < NMPC_N_STATS; k++) inst->s.i[IVR_STATS + k] = inst->s.m.stats[k];
    inst->s.r[VR_MAX_KKT_RESIDUAL] = inst->s.m.max_kkt_residual;
}

fmi2Status model_exit_initialization(Instance *inst) {
    int k;
    if (!inst->s.b[BVR_FAST_SOLVER]) {
        fmu_log(inst, fmi2Error, "fast_solver = false selects cvxpy + Clarabel, which only the Python "
                "nmpc_controller FMU has (flexsat build-fmus --only nmpc_controller); this C FMU solves with DAQP");
        return fmi2Error;
    }
    nmpc_state_reset(&inst->s.m, &NMPC_DESIGN);
    for (k = 0; k < NU; k++) inst->s.r[VR_OUTPUT0 + k] = 0.0;
    publish_counters(inst);
    return fmi2OK;
}

static const char *const FAILURES[] = {
    "",
    "singular innovation covariance in the Kalman update (are all params.sensors.* noise standard deviations "
    "zero?)",
    "the Kalman estimate became non-finite (measurements far out of range?)",
    "the linearisation at the estimate, or its hold over the step, is not finite",
};

fmi2Status model_do_step(Instance *inst, double t, double h) {
    NmpcOptions o;
    NmpcStepInfo info;
    NmpcStatus status;
    int i;
    options(inst, &o);
    status = nmpc_step(&inst->work->step, &NMPC_DESIGN, &o, &inst->s.m, &inst->s.r[VR_INPUT0], h, &info);
    publish_counters(inst);
    if (info.qp_failed)
        fmu_log(inst, fmi2Warning, "doStep(%g, %g): QP not solved (DAQP exit flag %d, KKT residual %g, tolerance "
                "%g); fallback: %s", t, h, info.exitflag, info.residual, NMPC_DESIGN.kkt_tol,
                info.fallback_linear_feedback ? "saturated linear feedback -K_lqr z" : "the shifted previous plan");
    if (status == NMPC_COMMAND_NOT_FINITE) {
        for (i = 0; i < NU - 1 && isfinite(inst->s.m.command[i]); i++) {}
        fmu_log(inst, fmi2Error, "doStep(%g, %g): command %s is not finite", t, h, REAL_VARIABLES[VR_OUTPUT0 + i].name);
        return fmi2Error;
    }
    if (status != NMPC_OK) {
        fmu_log(inst, fmi2Error, "doStep(%g, %g): %s", t, h, FAILURES[status]);
        return fmi2Error;
    }
    for (i = 0; i < NU; i++) inst->s.r[VR_OUTPUT0 + i] = inst->s.m.command[i];
    return fmi2OK;
}
