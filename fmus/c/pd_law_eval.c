/* One evaluation of the generated PD law with its workspace (pd_law_eval.h). */
#include "flexsat_fmi2.h"

int pd_workspace_alloc(const fmi2CallbackFunctions *cb, PdLawWork *work) {
    casadi_int_t n_arg, n_res, n_iw, n_w;
    pd_law_work(&n_arg, &n_res, &n_iw, &n_w);
    work->iw = NULL;
    work->w = NULL;
    if (n_arg > 16 || n_res > 16) return -1;
    work->iw = (casadi_int_t *)cb->allocateMemory((size_t)n_iw + 1, sizeof(casadi_int_t));
    work->w = (double *)cb->allocateMemory((size_t)n_w + 1, sizeof(double));
    if (!work->iw || !work->w) {
        pd_workspace_free(cb, work);
        return -1;
    }
    return 0;
}

void pd_workspace_free(const fmi2CallbackFunctions *cb, PdLawWork *work) {
    if (work->iw) cb->freeMemory(work->iw);
    if (work->w) cb->freeMemory(work->w);
    work->iw = NULL;
    work->w = NULL;
}

void pd_workspace_eval(PdLawWork *work, const double *y, const double *s_prev, const double *s_rate, int has_prev,
                 const double *gains, const double *command_min, const double *command_max, double h,
                 double *command, double *s_prev_next, double *s_rate_next) {
    work->has_prev = has_prev ? 1.0 : 0.0;
    work->h = h;
    work->arg[0] = y;
    work->arg[1] = s_prev;
    work->arg[2] = s_rate;
    work->arg[3] = &work->has_prev;
    work->arg[4] = gains;
    work->arg[5] = command_min;
    work->arg[6] = command_max;
    work->arg[7] = &work->h;
    work->res[0] = command;
    work->res[1] = s_prev_next;
    work->res[2] = s_rate_next;
    pd_law(work->arg, work->res, work->iw, work->w, 0);
}

void *pd_model_work_alloc(const fmi2CallbackFunctions *cb, size_t size, size_t law_offset) {
    char *work = (char *)cb->allocateMemory(1, size);
    if (work && pd_workspace_alloc(cb, (PdLawWork *)(work + law_offset))) {
        cb->freeMemory(work);
        return NULL;
    }
    return work;
}

void pd_model_work_free(const fmi2CallbackFunctions *cb, void *work, size_t law_offset) {
    if (!work) return;
    pd_workspace_free(cb, (PdLawWork *)((char *)work + law_offset));
    cb->freeMemory(work);
}
