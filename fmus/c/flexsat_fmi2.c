/* FMI 2.0 co-simulation scaffold of the flexsat C FMUs (interface: flexsat_fmi2.h).
 *
 * State machine (FMI 2.0 section 4.2.4): instantiated -> (setupExperiment) -> initialization mode ->
 * stepping -> terminated, reset back to instantiated from any state; a call out of order returns fmi2Error
 * with a message and changes nothing. Argument errors (unknown value reference, NaN or Inf, a value out of
 * its range, a fixed parameter after initialisation, a constant or an output) return fmi2Error naming the
 * variable and leave the instance usable. A failed step puts it in the error state, from which
 * fmi2SetFMUstate, fmi2Reset and fmi2FreeInstance recover or end it.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "flexsat_fmi2.h"

#define SERIAL_MAGIC 0x464c5853u   /* "FLXS" */
#define SERIAL_VERSION 1u
#define GUID_BYTES 40

typedef struct {
    uint32_t magic;
    uint32_t version;
    uint64_t size;                 /* bytes of the whole serialised state, header included */
    char guid[GUID_BYTES];
} SerialHeader;

static const char *PHASE_NAMES[] = {"instantiated", "initialization mode", "stepping", "terminated", "error"};

/* The message goes to the logger as its format string, with every '%' doubled (FMI 2.0 loggers expand it;
 * a logger that does not, e.g. one written in Python, still reads the text). */
void fmu_log(const Instance *inst, fmi2Status status, const char *format, ...) {
    char message[512], escaped[1024];
    size_t i, j = 0;
    va_list args;
    if (!inst->cb.logger || (status < fmi2Warning && !inst->logging)) return;
    va_start(args, format);
    vsnprintf(message, sizeof message, format, args);
    va_end(args);
    for (i = 0; message[i] && j + 2 < sizeof escaped; i++) {
        if (message[i] == '%') escaped[j++] = '%';
        escaped[j++] = message[i];
    }
    escaped[j] = '\0';
    inst->cb.logger(inst->cb.componentEnvironment, inst->name, status,
                    status >= fmi2Error ? "logStatusError" : status == fmi2Warning ? "logStatusWarning" : "logAll",
                    escaped);
}

int fmu_fixed_step(const Instance *inst, double t, double h, double sample_time, const char *model) {
    if (fabs(h - sample_time) <= 1e-9 * sample_time) return 1;
    fmu_log(inst, fmi2Error, "doStep(%g, %g): %s runs only at its sample time %g s (a fixed-step FMU)", t, h, model,
            sample_time);
    return 0;
}

void fmu_reset_model(Instance *inst, int first_output, int n_outputs) {
    int k;
    memset(&inst->s.m, 0, sizeof inst->s.m);
    for (k = 0; k < n_outputs; k++) inst->s.r[first_output + k] = 0.0;
}

ModelWork *fmu_alloc_work(Instance *inst, size_t size) { return (ModelWork *)inst->cb.allocateMemory(1, size); }

void fmu_free_work(Instance *inst) {
    if (inst->work) inst->cb.freeMemory(inst->work);
    inst->work = NULL;
}

/* Returns nonzero if the instance is in one of the phases of `mask` (bit k = phase k); else logs. */
static int allowed(Instance *inst, const char *call, unsigned mask) {
    if (!inst) return 0;
    if (mask & (1u << inst->s.phase)) return 1;
    fmu_log(inst, fmi2Error, "%s is not allowed in the %s state", call, PHASE_NAMES[inst->s.phase]);
    return 0;
}

#define IN(p) (1u << (p))
#define ANY (IN(PHASE_INSTANTIATED) | IN(PHASE_INITIALIZATION) | IN(PHASE_STEPPING) | IN(PHASE_TERMINATED) | IN(PHASE_ERROR))
#define BEFORE_STEPPING (IN(PHASE_INSTANTIATED) | IN(PHASE_INITIALIZATION))
#define READABLE (IN(PHASE_INITIALIZATION) | IN(PHASE_STEPPING) | IN(PHASE_TERMINATED) | IN(PHASE_ERROR))

static void set_starts(FmuState *s) {
    int k;
    memset(s, 0, sizeof *s);
    s->phase = PHASE_INSTANTIATED;
    for (k = 0; k < N_REAL; k++) s->r[k] = REAL_VARIABLES[k].start;
    for (k = 0; k < N_INTEGER; k++) s->i[k] = INTEGER_VARIABLES[k].start;
    for (k = 0; k < N_BOOLEAN; k++) s->b[k] = BOOLEAN_VARIABLES[k].start;
}

/* May a variable of `kind` be set in the current phase? */
static int settable(Instance *inst, const char *name, int kind) {
    if (kind == VAR_CONSTANT || kind == VAR_OUTPUT || kind == VAR_LOCAL) {
        fmu_log(inst, fmi2Error, "%s is %s and cannot be set", name, kind == VAR_CONSTANT ? "a constant" :
                kind == VAR_OUTPUT ? "an output" : "a diagnostic (local) variable");
        return 0;
    }
    if (kind == VAR_PARAMETER && inst->s.phase > PHASE_INITIALIZATION) {
        fmu_log(inst, fmi2Error, "%s is a fixed parameter: set it before fmi2ExitInitializationMode", name);
        return 0;
    }
    return 1;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    Instance *inst = (Instance *)c;
    (void)nCategories; (void)categories;
    if (!inst) return fmi2Error;
    inst->logging = loggingOn;
    return fmi2OK;
}

static int hex_digit(char ch) {
    if (ch >= '0' && ch <= '9') return ch - '0';
    if (ch >= 'a' && ch <= 'f') return ch - 'a' + 10;
    if (ch >= 'A' && ch <= 'F') return ch - 'A' + 10;
    return -1;
}

/* The file path of a resource location URI (FMI 2.0 section 2.1.7): "file:///C:/dir/resources/",
 * "file://localhost/dir", "file:/dir" -> "C:/dir/resources/", "/dir", "/dir", percent escapes decoded; a plain
 * path is taken as it is. Returns 0 if it does not fit into `out`. */
static int resource_path(const char *uri, char *out, size_t size) {
    size_t j = 0;
    const char *p = uri;
    if (strncmp(p, "file://localhost/", 17) == 0) p += 16;
    else if (strncmp(p, "file:///", 8) == 0) p += 7;
    else if (strncmp(p, "file:/", 6) == 0) p += 5;
    if (p[0] == '/' && p[1] && p[2] == ':') p++;          /* /C:/... on Windows */
    for (; *p; p++) {
        char ch = *p;
        if (ch == '%' && hex_digit(p[1]) >= 0 && hex_digit(p[2]) >= 0) {
            ch = (char)(16 * hex_digit(p[1]) + hex_digit(p[2]));
            p += 2;
        }
        if (j + 1 >= size) return 0;
        out[j++] = ch;
    }
    out[j] = '\0';
    return 1;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    Instance *inst;
    Instance probe;
    (void)visible;
    if (!functions || !functions->allocateMemory || !functions->freeMemory) return NULL;
    memset(&probe, 0, sizeof probe);
    probe.cb = *functions;
    snprintf(probe.name, sizeof probe.name, "%s", instanceName ? instanceName : "?");
    if (fmuResourceLocation && !resource_path(fmuResourceLocation, probe.resources, sizeof probe.resources)) {
        fmu_log(&probe, fmi2Error, "fmi2Instantiate: the resource location is longer than %u bytes",
                (unsigned)sizeof probe.resources - 1);
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        fmu_log(&probe, fmi2Error, "fmi2Instantiate: %s is a co-simulation FMU only", MODEL_IDENTIFIER_STRING);
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        fmu_log(&probe, fmi2Error, "fmi2Instantiate: GUID %s does not match this FMU's %s",
                fmuGUID ? fmuGUID : "(null)", MODEL_GUID);
        return NULL;
    }
    inst = (Instance *)functions->allocateMemory(1, sizeof(Instance));
    if (!inst) return NULL;
    *inst = probe;
    inst->logging = loggingOn;
    set_starts(&inst->s);
    inst->work = model_alloc_work(inst);
    if (!inst->work) {
        fmu_log(inst, fmi2Error, "fmi2Instantiate: %s could not be set up (out of memory, or see the message "
                "before)", MODEL_IDENTIFIER_STRING);
        functions->freeMemory(inst);
        return NULL;
    }
    return inst;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!inst) return;
    model_free_work(inst);
    inst->cb.freeMemory(inst);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Instance *inst = (Instance *)c;
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (!allowed(inst, "fmi2SetupExperiment", IN(PHASE_INSTANTIATED))) return fmi2Error;
    if (!isfinite(startTime)) {
        fmu_log(inst, fmi2Error, "fmi2SetupExperiment: startTime is not finite");
        return fmi2Error;
    }
    inst->s.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!allowed(inst, "fmi2EnterInitializationMode", IN(PHASE_INSTANTIATED))) return fmi2Error;
    inst->s.phase = PHASE_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!allowed(inst, "fmi2ExitInitializationMode", IN(PHASE_INITIALIZATION))) return fmi2Error;
    if (model_exit_initialization(inst) != fmi2OK) return fmi2Error;
    inst->s.phase = PHASE_STEPPING;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!allowed(inst, "fmi2Terminate", IN(PHASE_STEPPING) | IN(PHASE_ERROR))) return fmi2Error;
    inst->s.phase = PHASE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!allowed(inst, "fmi2Reset", ANY)) return fmi2Error;
    set_starts(&inst->s);
    return fmi2OK;
}

/* --- variables ------------------------------------------------------------------------------------- */
#define CHECK_VR(vr, n, type)                                                                         \
    if ((long long)(vr) >= (long long)(n)) {                                                          \
        fmu_log(inst, fmi2Error, "unknown " type " value reference %u", (unsigned)(vr));              \
        return fmi2Error;                                                                             \
    }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    Instance *inst = (Instance *)c;
    size_t k;
    if (!allowed(inst, "fmi2GetReal", READABLE)) return fmi2Error;
    if (nvr && (!vr || !value)) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        CHECK_VR(vr[k], N_REAL, "Real");
        value[k] = inst->s.r[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    Instance *inst = (Instance *)c;
    size_t k;
    if (!allowed(inst, "fmi2GetInteger", READABLE)) return fmi2Error;
    if (nvr && (!vr || !value)) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        CHECK_VR(vr[k], N_INTEGER, "Integer");
        value[k] = inst->s.i[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    Instance *inst = (Instance *)c;
    size_t k;
    if (!allowed(inst, "fmi2GetBoolean", READABLE)) return fmi2Error;
    if (nvr && (!vr || !value)) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        CHECK_VR(vr[k], N_BOOLEAN, "Boolean");
        value[k] = inst->s.b[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    Instance *inst = (Instance *)c;
    (void)vr; (void)value;
    if (!allowed(inst, "fmi2GetString", READABLE)) return fmi2Error;
    if (nvr) {
        fmu_log(inst, fmi2Error, "this FMU has no String variables");
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    Instance *inst = (Instance *)c;
    size_t k;
    if (!allowed(inst, "fmi2SetReal", BEFORE_STEPPING | IN(PHASE_STEPPING))) return fmi2Error;
    if (nvr && (!vr || !value)) return fmi2Error;
    for (k = 0; k < nvr; k++) {       /* check all first: a rejected call changes nothing */
        const RealVariable *v;
        CHECK_VR(vr[k], N_REAL, "Real");
        v = &REAL_VARIABLES[vr[k]];
        if (!settable(inst, v->name, v->kind)) return fmi2Error;
        if (!isfinite(value[k])) {
            fmu_log(inst, fmi2Error, "%s: %g is not a finite number", v->name, value[k]);
            return fmi2Error;
        }
        if (value[k] < v->min || value[k] > v->max) {
            fmu_log(inst, fmi2Error, "%s = %g is out of its range [%g, %g]", v->name, value[k], v->min, v->max);
            return fmi2Error;
        }
    }
    for (k = 0; k < nvr; k++) inst->s.r[vr[k]] = value[k];
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    Instance *inst = (Instance *)c;
    size_t k;
    if (!allowed(inst, "fmi2SetInteger", BEFORE_STEPPING | IN(PHASE_STEPPING))) return fmi2Error;
    if (nvr && (!vr || !value)) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        const IntegerVariable *v;
        CHECK_VR(vr[k], N_INTEGER, "Integer");
        v = &INTEGER_VARIABLES[vr[k]];
        if (!settable(inst, v->name, v->kind)) return fmi2Error;
        if (value[k] < v->min || value[k] > v->max) {
            fmu_log(inst, fmi2Error, "%s = %d is out of its range [%d, %d]", v->name, value[k], v->min, v->max);
            return fmi2Error;
        }
    }
    for (k = 0; k < nvr; k++) inst->s.i[vr[k]] = value[k];
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    Instance *inst = (Instance *)c;
    size_t k;
    if (!allowed(inst, "fmi2SetBoolean", BEFORE_STEPPING | IN(PHASE_STEPPING))) return fmi2Error;
    if (nvr && (!vr || !value)) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        CHECK_VR(vr[k], N_BOOLEAN, "Boolean");
        if (!settable(inst, BOOLEAN_VARIABLES[vr[k]].name, BOOLEAN_VARIABLES[vr[k]].kind)) return fmi2Error;
    }
    for (k = 0; k < nvr; k++) inst->s.b[vr[k]] = value[k] ? fmi2True : fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    Instance *inst = (Instance *)c;
    (void)vr; (void)value;
    if (!allowed(inst, "fmi2SetString", ANY)) return fmi2Error;
    if (nvr) {
        fmu_log(inst, fmi2Error, "this FMU has no String variables");
        return fmi2Error;
    }
    return fmi2OK;
}

/* --- stepping ------------------------------------------------------------------------------------- */
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance *inst = (Instance *)c;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!allowed(inst, "fmi2DoStep", IN(PHASE_STEPPING))) return fmi2Error;
    if (!isfinite(communicationStepSize) || communicationStepSize <= 0.0 || !isfinite(currentCommunicationPoint)) {
        fmu_log(inst, fmi2Error, "fmi2DoStep(%g, %g): the step size must be finite and positive",
                currentCommunicationPoint, communicationStepSize);
        return fmi2Error;
    }
    if (fabs(currentCommunicationPoint - inst->s.time) > 1e-9 * fmax(1.0, fabs(inst->s.time))) {
        fmu_log(inst, fmi2Error, "fmi2DoStep(%g, %g): the FMU is at t = %.17g (restore a state to step elsewhere)",
                currentCommunicationPoint, communicationStepSize, inst->s.time);
        return fmi2Error;
    }
    if (model_do_step(inst, currentCommunicationPoint, communicationStepSize) != fmi2OK) {
        inst->s.phase = PHASE_ERROR;
        return fmi2Error;
    }
    inst->s.time = currentCommunicationPoint + communicationStepSize;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (inst) fmu_log(inst, fmi2Error, "fmi2CancelStep: doStep never runs asynchronously here");
    return fmi2Error;
}

static fmi2Status status_query(fmi2Component c, const char *call) {
    Instance *inst = (Instance *)c;
    if (inst) fmu_log(inst, fmi2Error, "%s: doStep never returns fmi2Pending here", call);
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s; (void)value;
    return status_query(c, "fmi2GetStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    Instance *inst = (Instance *)c;
    if (inst && s == fmi2LastSuccessfulTime && value) {
        *value = inst->s.time;
        return fmi2OK;
    }
    return status_query(c, "fmi2GetRealStatus");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s; (void)value;
    return status_query(c, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)s; (void)value;
    return status_query(c, "fmi2GetBooleanStatus");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s; (void)value;
    return status_query(c, "fmi2GetStringStatus");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    Instance *inst = (Instance *)c;
    (void)vr; (void)nvr; (void)order; (void)value;
    if (inst) fmu_log(inst, fmi2Error, "fmi2SetRealInputDerivatives: canInterpolateInputs is false");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    Instance *inst = (Instance *)c;
    (void)vr; (void)nvr; (void)order; (void)value;
    if (inst) fmu_log(inst, fmi2Error, "fmi2GetRealOutputDerivatives: maxOutputDerivativeOrder is 0");
    return fmi2Error;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown[], size_t nUnknown,
                                        const fmi2ValueReference vKnown[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    Instance *inst = (Instance *)c;
    (void)vUnknown; (void)nUnknown; (void)vKnown; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    if (inst) fmu_log(inst, fmi2Error, "fmi2GetDirectionalDerivative: providesDirectionalDerivative is false");
    return fmi2Error;
}

/* --- FMU state ------------------------------------------------------------------------------------- */
/* A model whose state is not all in FmuState (closed_loop.c: the nested FMUs') defines FLEXSAT_NO_FMU_STATE
 * (canGetAndSetFMUstate="false"): the state calls then fail with a message. */
#ifdef FLEXSAT_NO_FMU_STATE
#define REFUSE_STATE(inst, call)                                                                          \
    do {                                                                                                  \
        if (inst) fmu_log(inst, fmi2Error, "%s: this FMU cannot save its state (canGetAndSetFMUstate is false)", \
                          call);                                                                          \
        return fmi2Error;                                                                                 \
    } while (0)
#else
#define REFUSE_STATE(inst, call) (void)0
#endif

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    Instance *inst = (Instance *)c;
    FmuState *copy;
    REFUSE_STATE(inst, "fmi2GetFMUstate");
    if (!allowed(inst, "fmi2GetFMUstate", ANY) || !state) return fmi2Error;
    copy = *state ? (FmuState *)*state : (FmuState *)inst->cb.allocateMemory(1, sizeof(FmuState));
    if (!copy) {
        fmu_log(inst, fmi2Error, "fmi2GetFMUstate: out of memory");
        return fmi2Error;
    }
    *copy = inst->s;
    *state = copy;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    Instance *inst = (Instance *)c;
    REFUSE_STATE(inst, "fmi2SetFMUstate");
    if (!allowed(inst, "fmi2SetFMUstate", ANY)) return fmi2Error;
    if (!state) {
        fmu_log(inst, fmi2Error, "fmi2SetFMUstate: no state given");
        return fmi2Error;
    }
    inst->s = *(const FmuState *)state;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    Instance *inst = (Instance *)c;
    if (!inst || !state) return fmi2Error;
    if (*state) inst->cb.freeMemory(*state);
    *state = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    Instance *inst = (Instance *)c;
    REFUSE_STATE(inst, "fmi2SerializedFMUstateSize");
    (void)state;
    if (!allowed(inst, "fmi2SerializedFMUstateSize", ANY) || !size) return fmi2Error;
    *size = sizeof(SerialHeader) + sizeof(FmuState);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte serializedState[], size_t size) {
    Instance *inst = (Instance *)c;
    SerialHeader header;
    REFUSE_STATE(inst, "fmi2SerializeFMUstate");
    if (!allowed(inst, "fmi2SerializeFMUstate", ANY) || !state || !serializedState) return fmi2Error;
    if (size < sizeof header + sizeof(FmuState)) {
        fmu_log(inst, fmi2Error, "fmi2SerializeFMUstate: %u bytes given, %u needed", (unsigned)size,
                (unsigned)(sizeof header + sizeof(FmuState)));
        return fmi2Error;
    }
    memset(&header, 0, sizeof header);
    header.magic = SERIAL_MAGIC;
    header.version = SERIAL_VERSION;
    header.size = sizeof header + sizeof(FmuState);
    strncpy(header.guid, MODEL_GUID, GUID_BYTES - 1);
    memcpy(serializedState, &header, sizeof header);
    memcpy(serializedState + sizeof header, state, sizeof(FmuState));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *state) {
    Instance *inst = (Instance *)c;
    SerialHeader header;
    FmuState *copy;
    REFUSE_STATE(inst, "fmi2DeSerializeFMUstate");
    if (!allowed(inst, "fmi2DeSerializeFMUstate", ANY) || !serializedState || !state) return fmi2Error;
    if (size != sizeof header + sizeof(FmuState)) {
        fmu_log(inst, fmi2Error, "fmi2DeSerializeFMUstate: %u bytes, this FMU's states have %u",
                (unsigned)size, (unsigned)(sizeof header + sizeof(FmuState)));
        return fmi2Error;
    }
    memcpy(&header, serializedState, sizeof header);
    if (header.magic != SERIAL_MAGIC || header.size != size) {
        fmu_log(inst, fmi2Error, "fmi2DeSerializeFMUstate: not a flexsat FMU state (bad magic number or size)");
        return fmi2Error;
    }
    if (header.version != SERIAL_VERSION) {
        fmu_log(inst, fmi2Error, "fmi2DeSerializeFMUstate: state format version %u, this FMU reads %u",
                (unsigned)header.version, SERIAL_VERSION);
        return fmi2Error;
    }
    if (strncmp(header.guid, MODEL_GUID, GUID_BYTES - 1) != 0) {
        fmu_log(inst, fmi2Error, "fmi2DeSerializeFMUstate: the state is from another FMU (GUID %.40s)", header.guid);
        return fmi2Error;
    }
    memcpy(&inst->scratch, serializedState + sizeof header, sizeof(FmuState));
    if (inst->scratch.phase < PHASE_INSTANTIATED || inst->scratch.phase > PHASE_ERROR) {
        fmu_log(inst, fmi2Error, "fmi2DeSerializeFMUstate: corrupt state (phase %d)", inst->scratch.phase);
        return fmi2Error;
    }
    copy = *state ? (FmuState *)*state : (FmuState *)inst->cb.allocateMemory(1, sizeof(FmuState));
    if (!copy) {
        fmu_log(inst, fmi2Error, "fmi2DeSerializeFMUstate: out of memory");
        return fmi2Error;
    }
    *copy = inst->scratch;
    *state = copy;
    return fmi2OK;
}
