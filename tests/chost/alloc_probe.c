/* Counts heap allocations while a C FMU steps (linked with the FMU's own sources and -Wl,--wrap=malloc,...).
 *
 *     alloc_probe STEPS
 *
 * Instantiates the FMU (allocations allowed), initialises it, takes and frees one FMU state, then runs STEPS
 * steps of 0.01 s with every Real input set to a different sine, a state saved before the loop restored every
 * 10 steps, and counts every malloc, calloc and realloc made meanwhile, by the FMU's code or by the libraries
 * compiled into it (DAQP), through the FMI callbacks or directly. Prints "instantiate I allocations N steps M"
 * (I: the allocations of fmi2Instantiate, which shows that the counting works) and exits 0; status 1 on any FMI
 * error.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "flexsat_fmi2.h"

static long counting, allocations;

void *__real_malloc(size_t size);
void *__real_calloc(size_t n, size_t size);
void *__real_realloc(void *p, size_t size);
void *__wrap_malloc(size_t size) { allocations += counting; return __real_malloc(size); }
void *__wrap_calloc(size_t n, size_t size) { allocations += counting; return __real_calloc(n, size); }
void *__wrap_realloc(void *p, size_t size) { allocations += counting; return __real_realloc(p, size); }

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env; (void)name; (void)category;
    if (status >= fmi2Error) fprintf(stderr, "%s\n", message);
}

int main(int argc, char **argv) {
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c;
    fmi2FMUstate saved = NULL;
    fmi2ValueReference vr;
    double t;
    long steps = argc > 1 ? atol(argv[1]) : 100, k;
    long at_instantiation;
    counting = 1;
    c = fmi2Instantiate("probe", fmi2CoSimulation, MODEL_GUID, NULL, &cb, fmi2False, fmi2False);
    at_instantiation = allocations;
    counting = 0;
    allocations = 0;
    if (!c || fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK ||
        fmi2EnterInitializationMode(c) != fmi2OK || fmi2ExitInitializationMode(c) != fmi2OK ||
        fmi2GetFMUstate(c, &saved) != fmi2OK)
        return 1;
    counting = 1;
    for (k = 0; k < steps; k++) {
        for (vr = 0; vr < N_REAL; vr++)
            if (REAL_VARIABLES[vr].kind == VAR_INPUT) {
                const double value = 0.1 * sin(0.05 * (double)k + (double)vr);
                if (fmi2SetReal(c, &vr, 1, &value) != fmi2OK) return 1;
            }
        if (k % 10 == 9 && fmi2SetFMUstate(c, saved) != fmi2OK) return 1;
        if (fmi2GetRealStatus(c, fmi2LastSuccessfulTime, &t) != fmi2OK) return 1;
        if (fmi2DoStep(c, t, 0.01, fmi2True) != fmi2OK) return 1;
    }
    counting = 0;
    fmi2FreeFMUstate(c, &saved);
    fmi2FreeInstance(c);
    printf("instantiate %ld allocations %ld steps %ld\n", at_instantiation, allocations, steps);
    return 0;
}
