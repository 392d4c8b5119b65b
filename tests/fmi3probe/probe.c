/* An FMI 3.0 co-simulation FMU in C that does what FMUs of other tools do, for the master's tests.
 *
 * 64-bit integers, computed in doStep (n = steps completed so far, counted in doStep):
 *     i_out = i_in - n    (Int64, modulo 2^64 as two's complement: no signed overflow)
 *     u_out = u_in - n    (UInt64, modulo 2^64)
 *     steps = n (Int32), x = the time reached [s] (Float64); `narrow` (Int32 input) is only held
 * Ending the simulation: the step that would pass end_time [s] ends it, as end_mode says:
 *     0  the step is computed; fmi3OK with terminateSimulation = true and lastSuccessfulTime = t + h
 *     1  the step is not computed; fmi3Discard with terminateSimulation = true and lastSuccessfulTime = t
 * Rejection: a step longer than h_max [s] is discarded (fmi3Discard, terminateSimulation false, state unchanged).
 * PROBE_FIXED_STEP (compile time, and fixedInternalStepSize in the model description): a step that is not a
 *     whole multiple of it is an error; `steps` counts internal steps of PROBE_FIXED_STEP then.
 * get_error = 1: fmi3GetInt64 returns fmi3Error before the first step (an FMU that cannot give its outputs
 *     at initialisation).
 *
 * Value references: 0 time, 1 i_in, 2 i_out, 3 u_in, 4 u_out, 5 steps, 6 x, 7 end_time, 8 end_mode, 9 h_max,
 * 10 get_error, 11 narrow. FMU state: get/set/free (a heap copy of State), for rollback.
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

typedef struct {
    double time, x, end_time, h_max;
    int64_t i_in, i_out;
    uint64_t u_in, u_out;
    int32_t steps, end_mode, get_error, narrow;
} State;

typedef struct { State s; } Instance;

static State *st(fmi3Instance c) { return &((Instance *)c)->s; }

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
    if (inst) {
        inst->s.end_time = 1e9;
        inst->s.h_max = 1e9;
        inst->s.i_in = INT64_MAX;
        inst->s.u_in = UINT64_MAX;
    }
    return inst;
}

void fmi3FreeInstance(fmi3Instance c) { free(c); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tolDefined, fmi3Float64 tol,
        fmi3Float64 start, fmi3Boolean stopDefined, fmi3Float64 stop) {
    (void)tolDefined; (void)tol; (void)stopDefined; (void)stop;
    st(c)->time = start;
    st(c)->x = start;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    State *s = st(c);
    s->i_out = s->i_in;
    s->u_out = s->u_in;
    return fmi3OK;
}

fmi3Status fmi3EnterStepMode(fmi3Instance c) { (void)c; return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance c) { (void)c; return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance c) { (void)c; return fmi3Error; }

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 v[], size_t nv) {
    State *s = st(c);
    if (nv != nvr) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        switch (vr[i]) {
            case 0: v[i] = s->time; break;
            case 6: v[i] = s->x; break;
            case 7: v[i] = s->end_time; break;
            case 9: v[i] = s->h_max; break;
            default: return fmi3Error;
        }
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 v[],
        size_t nv) {
    State *s = st(c);
    if (nv != nvr) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        switch (vr[i]) {
            case 7: s->end_time = v[i]; break;
            case 9: s->h_max = v[i]; break;
            default: return fmi3Error;
        }
    }
    return fmi3OK;
}

fmi3Status fmi3GetInt64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Int64 v[], size_t nv) {
    State *s = st(c);
    if (nv != nvr || (s->get_error && s->steps == 0)) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] == 1) v[i] = s->i_in;
        else if (vr[i] == 2) v[i] = s->i_out;
        else return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3SetInt64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Int64 v[],
        size_t nv) {
    if (nv != nvr) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] != 1) return fmi3Error;
        st(c)->i_in = v[i];
    }
    return fmi3OK;
}

fmi3Status fmi3GetUInt64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 v[], size_t nv) {
    State *s = st(c);
    if (nv != nvr) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] == 3) v[i] = s->u_in;
        else if (vr[i] == 4) v[i] = s->u_out;
        else return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3SetUInt64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3UInt64 v[],
        size_t nv) {
    if (nv != nvr) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] != 3) return fmi3Error;
        st(c)->u_in = v[i];
    }
    return fmi3OK;
}

static int32_t *int32_slot(State *s, fmi3ValueReference vr) {
    switch (vr) {
        case 5: return &s->steps;
        case 8: return &s->end_mode;
        case 10: return &s->get_error;
        case 11: return &s->narrow;
        default: return NULL;
    }
}

fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Int32 v[], size_t nv) {
    if (nv != nvr) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        int32_t *p = int32_slot(st(c), vr[i]);
        if (!p) return fmi3Error;
        v[i] = *p;
    }
    return fmi3OK;
}

fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 v[],
        size_t nv) {
    if (nv != nvr) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        int32_t *p = int32_slot(st(c), vr[i]);
        if (!p || vr[i] == 5) return fmi3Error;
        *p = v[i];
    }
    return fmi3OK;
}

static void advance(State *s, double t, double h) {
#ifdef PROBE_FIXED_STEP
    s->steps += (int32_t)lround(h / PROBE_FIXED_STEP);
#else
    s->steps += 1;
#endif
    s->i_out = (int64_t)((uint64_t)s->i_in - (uint64_t)s->steps);
    s->u_out = s->u_in - (uint64_t)s->steps;
    s->time = t + h;
    s->x = s->time;
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSetPrior,
        fmi3Boolean *eventNeeded, fmi3Boolean *terminate, fmi3Boolean *earlyReturn, fmi3Float64 *lastTime) {
    State *s = st(c);
    (void)noSetPrior;
    *eventNeeded = fmi3False;
    *terminate = fmi3False;
    *earlyReturn = fmi3False;
    *lastTime = s->time;
    if (fabs(t - s->time) > 1e-12 * (1.0 + fabs(t)) || !(h > 0)) return fmi3Error;
#ifdef PROBE_FIXED_STEP
    double n = h / PROBE_FIXED_STEP;
    if (n < 0.5 || fabs(n - round(n)) > 1e-9 * n) return fmi3Error;
#endif
    if (h > s->h_max * (1.0 + 1e-12)) return fmi3Discard;
    if (t + h > s->end_time + 1e-12 * (1.0 + fabs(s->end_time))) {
        *terminate = fmi3True;
        if (s->end_mode == 1) return fmi3Discard;
        advance(s, t, h);
        *lastTime = s->time;
        return fmi3OK;
    }
    advance(s, t, h);
    *lastTime = s->time;
    return fmi3OK;
}

fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *state) {
    if (*state == NULL) *state = malloc(sizeof(State));
    if (*state == NULL) return fmi3Error;
    memcpy(*state, st(c), sizeof(State));
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState state) {
    if (state == NULL) return fmi3Error;
    memcpy(st(c), state, sizeof(State));
    return fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *state) {
    (void)c;
    free(*state);
    *state = NULL;
    return fmi3OK;
}
