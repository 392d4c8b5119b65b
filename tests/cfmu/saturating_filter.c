/* A small FMI 2.0 co-simulation FMU written in C (not made by pythonfmu), for the tests of FMUs and master.
 *
 * A PZT amplifier model: second-order low-pass filter with DC gain k, then a symmetric output limit.
 *
 *     x1' = x2
 *     x2' = wn^2 (k u - x1) - 2 zeta wn x2          u held constant over each communication step
 *     y   = clamp(x1, -limit, +limit)                [V]
 *
 * integrated with classical RK4 in sub-steps of at most 0.05 / wn. Value references (modelDescription.xml):
 *     0 u [V] input    1 y [V] output    2 gain [1]    3 limit [V]    4 natural_frequency [rad/s]
 *     5 damping_ratio [1]   (2-5: fixed parameters)
 *
 * Behaviours a co-simulation master must survive, chosen at compile time:
 *     CFMU_FIXED_STEP              doStep rejects (fmi2Error) a step size other than the first one
 *                                  (modelDescription: canHandleVariableCommunicationStepSize="false")
 *     CFMU_NO_STATE                fmi2Get/Set/Serialize FMU state return fmi2Error
 *                                  (modelDescription: canGetAndSetFMUstate="false")
 *     CFMU_OUTPUTS_AFTER_FIRST_STEP   y reads NaN with fmi2Warning until the first doStep has completed
 *     CFMU_TERMINATE_AT=t_end      the step that would pass t_end [s] is not computed: fmi2Discard, after which
 *                                  fmi2GetBooleanStatus(fmi2Terminated) is true (the FMU ends the simulation)
 * Always: doStep rejects (fmi2Error) a currentCommunicationPoint that is not the end of the previous step
 * (a time discontinuity), unless the FMU state was set to that time.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define VR_U 0
#define VR_Y 1
#define VR_GAIN 2
#define VR_LIMIT 3
#define VR_WN 4
#define VR_ZETA 5
#define N_REAL 6

typedef struct {
    double r[N_REAL];          /* u, y (unused slot), gain, limit, wn, zeta */
    double x1, x2;             /* filter state [V], [V/s] */
    double time;               /* end of the last step [s] */
    double first_step;         /* step size of the first doStep, 0 before it [s] */
    int stepped;               /* a doStep has completed */
} State;

typedef struct {
    State s;
    int initialized;
    int terminated;            /* the FMU asked to end the simulation (CFMU_TERMINATE_AT) */
    fmi2CallbackFunctions cb;
    char name[128];
} Instance;

static void logmsg(Instance *c, fmi2Status status, const char *msg) {
    if (c->cb.logger) c->cb.logger(c->cb.componentEnvironment, c->name, status, "logAll", "%s", msg);
}

static double output(const State *s) {
    double lim = s->r[VR_LIMIT];
    return s->x1 > lim ? lim : (s->x1 < -lim ? -lim : s->x1);
}

static void rhs(const State *s, double x1, double x2, double *d1, double *d2) {
    double wn = s->r[VR_WN];
    *d1 = x2;
    *d2 = wn * wn * (s->r[VR_GAIN] * s->r[VR_U] - x1) - 2.0 * s->r[VR_ZETA] * wn * x2;
}

static void integrate(State *s, double h) {
    int n = (int)ceil(h * s->r[VR_WN] / 0.05);
    double dt = h / (n < 1 ? 1 : n);
    for (int i = 0; i < (n < 1 ? 1 : n); i++) {
        double a1, a2, b1, b2, c1, c2, d1, d2;
        rhs(s, s->x1, s->x2, &a1, &a2);
        rhs(s, s->x1 + 0.5 * dt * a1, s->x2 + 0.5 * dt * a2, &b1, &b2);
        rhs(s, s->x1 + 0.5 * dt * b1, s->x2 + 0.5 * dt * b2, &c1, &c2);
        rhs(s, s->x1 + dt * c1, s->x2 + dt * c2, &d1, &d2);
        s->x1 += dt / 6.0 * (a1 + 2 * b1 + 2 * c1 + d1);
        s->x2 += dt / 6.0 * (a2 + 2 * b2 + 2 * c2 + d2);
    }
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[]) {
    (void)c; (void)on; (void)n; (void)cats;
    return fmi2OK;
}

static void set_defaults(State *s) {
    memset(s, 0, sizeof(*s));
    s->r[VR_GAIN] = 1.0;
    s->r[VR_LIMIT] = 100.0;
    s->r[VR_WN] = 2.0 * 3.14159265358979323846 * 50.0;
    s->r[VR_ZETA] = 0.7;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    (void)resources; (void)visible; (void)logging;
    if (type != fmi2CoSimulation || strcmp(guid, CFMU_GUID) != 0) return NULL;
    Instance *c = (Instance *)calloc(1, sizeof(Instance));
    if (!c) return NULL;
    c->cb = *cb;
    snprintf(c->name, sizeof(c->name), "%s", name ? name : "cfmu");
    set_defaults(&c->s);
    return c;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDefined, fmi2Real stop) {
    (void)tolDefined; (void)tol; (void)stopDefined; (void)stop;
    ((Instance *)c)->s.time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *inst = (Instance *)c;
    State *s = &inst->s;
    if (!(s->r[VR_WN] > 0) || !(s->r[VR_ZETA] > 0) || !(s->r[VR_LIMIT] > 0)) {
        logmsg(inst, fmi2Error, "natural_frequency, damping_ratio and limit must be positive");
        return fmi2Error;
    }
    inst->initialized = 1;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2Reset(fmi2Component c) {
    Instance *inst = (Instance *)c;
    set_defaults(&inst->s);
    inst->initialized = 0;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
    Instance *inst = (Instance *)c;
    fmi2Status status = fmi2OK;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= N_REAL) return fmi2Error;
        if (vr[i] == VR_Y) {
#ifdef CFMU_OUTPUTS_AFTER_FIRST_STEP
            if (!inst->s.stepped) {
                value[i] = NAN;
                logmsg(inst, fmi2Warning, "y is not computed before the first doStep");
                status = fmi2Warning;
                continue;
            }
#endif
            value[i] = output(&inst->s);
        } else {
            value[i] = inst->s.r[vr[i]];
        }
    }
    return status;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
    Instance *inst = (Instance *)c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= N_REAL || vr[i] == VR_Y) return fmi2Error;
        if (vr[i] != VR_U && inst->initialized) {
            logmsg(inst, fmi2Error, "gain, limit, natural_frequency, damping_ratio are fixed after initialization");
            return fmi2Error;
        }
        inst->s.r[vr[i]] = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    (void)c; (void)vr; (void)v;
    return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    (void)c; (void)vr; (void)v;
    return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    (void)c; (void)vr; (void)v;
    return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    (void)c; (void)vr; (void)v;
    return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    (void)c; (void)vr; (void)v;
    return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
    (void)c; (void)vr; (void)v;
    return n ? fmi2Error : fmi2OK;
}

/* --- FMU state: a heap copy of State; serialised as its bytes ------------------------------------------ */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
#ifdef CFMU_NO_STATE
    logmsg((Instance *)c, fmi2Error, "this FMU cannot get its state");
    (void)state;
    return fmi2Error;
#else
    if (*state == NULL) *state = malloc(sizeof(State));
    if (*state == NULL) return fmi2Error;
    memcpy(*state, &((Instance *)c)->s, sizeof(State));
    return fmi2OK;
#endif
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
#ifdef CFMU_NO_STATE
    logmsg((Instance *)c, fmi2Error, "this FMU cannot set its state");
    (void)state;
    return fmi2Error;
#else
    memcpy(&((Instance *)c)->s, state, sizeof(State));
    return fmi2OK;
#endif
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    (void)c;
    free(*state);
    *state = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    (void)c; (void)state;
    *size = sizeof(State);
#ifdef CFMU_NO_STATE
    return fmi2Error;
#else
    return fmi2OK;
#endif
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    (void)c;
    if (size < sizeof(State)) return fmi2Error;
    memcpy(bytes, state, sizeof(State));
#ifdef CFMU_NO_STATE
    return fmi2Error;
#else
    return fmi2OK;
#endif
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state) {
    (void)c;
#ifdef CFMU_NO_STATE
    (void)bytes; (void)size; (void)state;
    return fmi2Error;
#else
    if (size != sizeof(State)) return fmi2Error;
    if (*state == NULL) *state = malloc(sizeof(State));
    if (*state == NULL) return fmi2Error;
    memcpy(*state, bytes, sizeof(State));
    return fmi2OK;
#endif
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[],
                                        fmi2Real dz[]) {
    (void)c; (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    return fmi2Error;
}

/* --- co-simulation ------------------------------------------------------------------------------------ */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)c; (void)vr; (void)n; (void)order; (void)value;
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)c; (void)vr; (void)n; (void)order; (void)value;
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    Instance *inst = (Instance *)c;
    State *s = &inst->s;
    char msg[200];
    (void)noSetPrior;
    if (!(h > 0)) {
        logmsg(inst, fmi2Error, "communication step size must be positive");
        return fmi2Error;
    }
    if (fabs(t - s->time) > 1e-9 * (1.0 + fabs(t))) {
        snprintf(msg, sizeof(msg), "time discontinuity: doStep at t = %.17g but the last step ended at %.17g",
                 t, s->time);
        logmsg(inst, fmi2Error, msg);
        return fmi2Error;
    }
#ifdef CFMU_FIXED_STEP
    if (s->first_step > 0 && fabs(h - s->first_step) > 1e-9 * s->first_step) {
        snprintf(msg, sizeof(msg), "fixed-step FMU: step size %.17g differs from the first one %.17g",
                 h, s->first_step);
        logmsg(inst, fmi2Error, msg);
        return fmi2Error;
    }
#endif
#ifdef CFMU_TERMINATE_AT
    if (t + h > CFMU_TERMINATE_AT + 1e-12 * (1.0 + fabs(CFMU_TERMINATE_AT))) {
        inst->terminated = 1;
        logmsg(inst, fmi2Discard, "the simulation ends at the end of the previous step (CFMU_TERMINATE_AT)");
        return fmi2Discard;
    }
#endif
    if (s->first_step == 0) s->first_step = h;
    integrate(s, h);
    s->time = t + h;
    s->stepped = 1;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) {
    (void)c; (void)k; (void)v;
    return fmi2Discard;
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    Instance *inst = (Instance *)c;
    if (k != fmi2LastSuccessfulTime) return fmi2Discard;
    *v = inst->s.time;
    return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) {
    (void)c; (void)k; (void)v;
    return fmi2Discard;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) {
    if (k != fmi2Terminated) return fmi2Discard;
    *v = ((Instance *)c)->terminated ? fmi2True : fmi2False;
    return fmi2OK;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) {
    (void)c; (void)k; (void)v;
    return fmi2Discard;
}
