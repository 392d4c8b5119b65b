/* One evaluation of the generated PD law (pd_law.c: CasADi's C of controllers/pd_law.py) with its workspace,
 * for the C FMUs that run it (pd_controller.c; ppf_controller.c for its attitude PD). Included by their model
 * headers (model_config.h), which a host of the FMI 3 build (tests/chost/fuzz3.c) includes without the FMI 2
 * headers: it includes those itself, for fmi2CallbackFunctions. */
#ifndef FLEXSAT_PD_LAW_EVAL_H
#define FLEXSAT_PD_LAW_EVAL_H

#include "fmi2Functions.h"
#include "pd_law.h"

typedef struct {
    double has_prev, h;
    const double *arg[16];
    double *res[16];
    casadi_int_t *iw;
    double *w;
} PdLawWork;

/* Allocate the law's workspace through the environment's allocator: 0, or -1 with nothing left allocated. */
int pd_workspace_alloc(const fmi2CallbackFunctions *cb, PdLawWork *work);
void pd_workspace_free(const fmi2CallbackFunctions *cb, PdLawWork *work);
/* The model_alloc_work / model_free_work of a model whose ModelWork (`size` bytes) holds the law's workspace at
 * byte `law_offset` (offsetof(ModelWork, law)) and nothing else allocated: one block, NULL if out of memory. */
void *pd_model_work_alloc(const fmi2CallbackFunctions *cb, size_t size, size_t law_offset);
void pd_model_work_free(const fmi2CallbackFunctions *cb, void *work, size_t law_offset);
/* One sample of the law (controllers/pd_law.py has the equations); no allocation. */
void pd_workspace_eval(PdLawWork *work, const double *y, const double *s_prev, const double *s_rate, int has_prev,
                 const double *gains, const double *command_min, const double *command_max, double h,
                 double *command, double *s_prev_next, double *s_rate_next);

#endif
