/* A minimal FMI 3.0 co-simulation FMU in C, for the master's tests: a first-order lag
 *
 *     dx/dt = -a x + u,   stepped exactly with u held:  x+ = e^{-a h} x + (1 - e^{-a h}) / a u,   y = x
 *
 * Value references: 0 time (independent), 1 u (input, Float64), 2 y (output), 3 a (parameter), 4 x0
 * (parameter). Implements instantiation, initialisation, Float64 get/set, doStep and get/set/free FMU state;
 * every other FMI 3 function fmpy loads is a stub in stubs.c that returns fmi3Error.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

typedef struct { double u, y, a, x0, time; } State;
typedef struct { State s; } Instance;

static double *slot(Instance *inst, fmi3ValueReference vr) {
    switch (vr) {
        case 0: return &inst->s.time;
        case 1: return &inst->s.u;
        case 2: return &inst->s.y;
        case 3: return &inst->s.a;
        case 4: return &inst->s.x0;
        default: return NULL;
    }
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cats[]) {
    (void)c; (void)on; (void)n; (void)cats;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String resources,
        fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
        const fmi3ValueReference required[], size_t nRequired, fmi3InstanceEnvironment env,
        fmi3LogMessageCallback log, fmi3IntermediateUpdateCallback update) {
    (void)name; (void)token; (void)resources; (void)visible; (void)loggingOn; (void)earlyReturnAllowed;
    (void)required; (void)nRequired; (void)env; (void)log; (void)update;
    if (eventModeUsed) return NULL;
    Instance *inst = calloc(1, sizeof(Instance));
    if (inst) { inst->s.a = 2.0; inst->s.x0 = 1.0; }
    return inst;
}

void fmi3FreeInstance(fmi3Instance c) { free(c); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tolDefined, fmi3Float64 tol,
        fmi3Float64 start, fmi3Boolean stopDefined, fmi3Float64 stop) {
    (void)tolDefined; (void)tol; (void)stopDefined; (void)stop;
    ((Instance *)c)->s.time = start;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    Instance *inst = c;
    if (!(inst->s.a > 0)) return fmi3Error;
    inst->s.y = inst->s.x0;
    return fmi3OK;
}

fmi3Status fmi3EnterStepMode(fmi3Instance c) { (void)c; return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance c) { (void)c; return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance c) { (void)c; return fmi3Error; }

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 v[], size_t nv) {
    if (nv != nvr) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        double *p = slot(c, vr[i]);
        if (!p) return fmi3Error;
        v[i] = *p;
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 v[],
        size_t nv) {
    if (nv != nvr) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        double *p = slot(c, vr[i]);
        if (!p || vr[i] == 0 || vr[i] == 2) return fmi3Error;
        *p = v[i];
    }
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSetPrior,
        fmi3Boolean *eventNeeded, fmi3Boolean *terminate, fmi3Boolean *earlyReturn, fmi3Float64 *lastTime) {
    (void)noSetPrior;
    State *s = &((Instance *)c)->s;
    if (fabs(t - s->time) > 1e-12 * (1.0 + fabs(t)) || !(h > 0)) return fmi3Error;
    double e = exp(-s->a * h);
    s->y = e * s->y + (1.0 - e) / s->a * s->u;
    s->time = t + h;
    *eventNeeded = fmi3False;
    *terminate = fmi3False;
    *earlyReturn = fmi3False;
    *lastTime = s->time;
    return fmi3OK;
}

fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *state) {
    if (*state == NULL) *state = malloc(sizeof(State));
    if (*state == NULL) return fmi3Error;
    memcpy(*state, &((Instance *)c)->s, sizeof(State));
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState state) {
    if (state == NULL) return fmi3Error;
    memcpy(&((Instance *)c)->s, state, sizeof(State));
    return fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *state) {
    (void)c;
    free(*state);
    *state = NULL;
    return fmi3OK;
}
