/* FMI 3.0 co-simulation interface of the flexsat C FMUs, on the FMI 2.0 scaffold (flexsat_fmi2.c).
 *
 * Every FMI 3 call maps onto the FMI 2 call of the same meaning, so the state machine, the range, finiteness and
 * order checks, the messages and the whole-state get/set/serialise are the scaffold's, and a model written for it
 * (rom_plant.c, pd_controller.c, ...) gets an FMI 3 build unchanged (fmus/c/build.py, fmi_version=3).
 *
 * Value references: FMI 3 has one space for all types; the generated model description (fmus/c/fmi3.py) numbers
 *     Float64 k -> k,   Int32 k -> N_REAL + k,   Boolean k -> N_REAL + N_INTEGER + k,   time -> VR_TIME_FMI3
 * (k: the FMI 2 value reference within its type). Scalars only (nValues == nValueReferences).
 * Mapping: fmi3EnterInitializationMode = fmi2SetupExperiment + fmi2EnterInitializationMode; fmi3DoStep =
 * fmi2DoStep (never early return, no event handling, no termination request; lastSuccessfulTime = the time
 * reached). Memory: calloc/free (FMI 3 has no allocator callbacks). Log messages reach the FMI 3 logMessage
 * callback with the scaffold's '%' escaping undone. Event mode, model exchange, scheduled execution, clocks,
 * configuration mode and the types the FMUs do not have are refused with a message (fmi3_unsupported.c,
 * generated from fmi3Functions.h by fmus/c/fmi3.py).
 */
#include <stdlib.h>
#include <string.h>

#include "flexsat_fmi2.h"
#include "fmi3Functions.h"

#define VR_TIME_FMI3 (N_REAL + N_INTEGER + N_BOOLEAN)

typedef struct {
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback log;
} Host;

static void forward_log(fmi2ComponentEnvironment environment, fmi2String instanceName, fmi2Status status,
                        fmi2String category, fmi2String message, ...) {
    const Host *host = (const Host *)environment;
    char text[1024];
    size_t i, j = 0;
    (void)instanceName;
    for (i = 0; message[i] && j + 1 < sizeof text; i++) {
        if (message[i] == '%' && message[i + 1] == '%') i++;
        text[j++] = message[i];
    }
    text[j] = '\0';
    host->log(host->environment, (fmi3Status)status, category, text);
}

static void *allocate(size_t n, size_t size) { return calloc(n, size); }

fmi3Status flexsat_fmi3_unsupported(fmi3Instance instance, const char *function);

fmi3Status flexsat_fmi3_unsupported(fmi3Instance instance, const char *function) {
    if (instance) fmu_log((Instance *)instance, fmi2Error, "%s is not supported by this co-simulation FMU", function);
    return fmi3Error;
}

static fmi3Status status3(fmi2Status status) { return status <= fmi2Fatal ? (fmi3Status)status : fmi3Error; }

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    return status3(fmi2SetDebugLogging(instance, loggingOn, nCategories, categories));
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    fmi2CallbackFunctions callbacks;
    Host *host;
    fmi2Component component;
    (void)earlyReturnAllowed; (void)requiredIntermediateVariables; (void)nRequiredIntermediateVariables;
    (void)intermediateUpdate;     /* mightReturnEarlyFromDoStep and providesIntermediateUpdate are false */
    host = (Host *)calloc(1, sizeof(Host));
    if (!host) return NULL;
    host->environment = instanceEnvironment;
    host->log = logMessage;
    memset(&callbacks, 0, sizeof callbacks);
    callbacks.logger = logMessage ? forward_log : NULL;
    callbacks.allocateMemory = allocate;
    callbacks.freeMemory = free;
    callbacks.componentEnvironment = host;
    if (eventModeUsed) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "fmi3InstantiateCoSimulation: this FMU has no event mode (hasEventMode = false)");
        free(host);
        return NULL;
    }
    component = fmi2Instantiate(instanceName, fmi2CoSimulation, instantiationToken, resourcePath, &callbacks,
                                visible, loggingOn);
    if (!component) free(host);
    return component;
}

void fmi3FreeInstance(fmi3Instance instance) {
    Host *host;
    if (!instance) return;
    host = (Host *)((Instance *)instance)->cb.componentEnvironment;
    fmi2FreeInstance(instance);
    free(host);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    fmi2Status status = fmi2SetupExperiment(instance, toleranceDefined, tolerance, startTime, stopTimeDefined,
                                            stopTime);
    return status3(status == fmi2OK ? fmi2EnterInitializationMode(instance) : status);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    return status3(fmi2ExitInitializationMode(instance));
}

fmi3Status fmi3Terminate(fmi3Instance instance) { return status3(fmi2Terminate(instance)); }

fmi3Status fmi3Reset(fmi3Instance instance) { return status3(fmi2Reset(instance)); }

/* --- variables ------------------------------------------------------------------------------------- */
static int scalars(Instance *inst, const char *call, size_t nValueReferences, size_t nValues) {
    if (nValues == nValueReferences) return 1;
    fmu_log(inst, fmi2Error, "%s: %u values for %u value references (this FMU has no arrays)", call,
            (unsigned)nValues, (unsigned)nValueReferences);
    return 0;
}

static int in_type(Instance *inst, const char *call, fmi3ValueReference vr, long long first, long long count) {
    if ((long long)vr >= first && (long long)vr < first + count) return 1;
    fmu_log(inst, fmi2Error, "%s: value reference %u is not a variable of this type", call, (unsigned)vr);
    return 0;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues) {
    Instance *inst = (Instance *)instance;
    size_t k;
    if (!inst || !scalars(inst, "fmi3GetFloat64", nValueReferences, nValues)) return fmi3Error;
    for (k = 0; k < nValueReferences; k++) {
        if (valueReferences[k] == VR_TIME_FMI3) {
            values[k] = inst->s.time;
            continue;
        }
        if (!in_type(inst, "fmi3GetFloat64", valueReferences[k], 0, N_REAL)) return fmi3Error;
        if (fmi2GetReal(instance, &valueReferences[k], 1, &values[k]) != fmi2OK) return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues) {
    Instance *inst = (Instance *)instance;
    size_t k;
    if (!inst || !scalars(inst, "fmi3SetFloat64", nValueReferences, nValues)) return fmi3Error;
    for (k = 0; k < nValueReferences; k++)
        if (!in_type(inst, "fmi3SetFloat64", valueReferences[k], 0, N_REAL)) return fmi3Error;
    return status3(fmi2SetReal(instance, valueReferences, nValueReferences, values));   /* same references */
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Int32 values[], size_t nValues) {
    Instance *inst = (Instance *)instance;
    size_t k;
    if (!inst || !scalars(inst, "fmi3GetInt32", nValueReferences, nValues)) return fmi3Error;
    for (k = 0; k < nValueReferences; k++) {
        fmi2ValueReference vr = valueReferences[k] - N_REAL;
        fmi2Integer value;
        if (!in_type(inst, "fmi3GetInt32", valueReferences[k], N_REAL, N_INTEGER)) return fmi3Error;
        if (fmi2GetInteger(instance, &vr, 1, &value) != fmi2OK) return fmi3Error;
        values[k] = value;
    }
    return fmi3OK;
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Int32 values[], size_t nValues) {
    Instance *inst = (Instance *)instance;
    int saved[STORE(N_INTEGER)];
    size_t k;
    if (!inst || !scalars(inst, "fmi3SetInt32", nValueReferences, nValues)) return fmi3Error;
    memcpy(saved, inst->s.i, sizeof saved);       /* a rejected call changes nothing */
    for (k = 0; k < nValueReferences; k++) {
        fmi2ValueReference vr = valueReferences[k] - N_REAL;
        fmi2Integer value = values[k];
        if (!in_type(inst, "fmi3SetInt32", valueReferences[k], N_REAL, N_INTEGER)
            || fmi2SetInteger(instance, &vr, 1, &value) != fmi2OK) {
            memcpy(inst->s.i, saved, sizeof saved);
            return fmi3Error;
        }
    }
    return fmi3OK;
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Boolean values[], size_t nValues) {
    Instance *inst = (Instance *)instance;
    size_t k;
    if (!inst || !scalars(inst, "fmi3GetBoolean", nValueReferences, nValues)) return fmi3Error;
    for (k = 0; k < nValueReferences; k++) {
        fmi2ValueReference vr = valueReferences[k] - N_REAL - N_INTEGER;
        fmi2Boolean value;
        if (!in_type(inst, "fmi3GetBoolean", valueReferences[k], N_REAL + N_INTEGER, N_BOOLEAN)) return fmi3Error;
        if (fmi2GetBoolean(instance, &vr, 1, &value) != fmi2OK) return fmi3Error;
        values[k] = value != fmi2False;
    }
    return fmi3OK;
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Boolean values[], size_t nValues) {
    Instance *inst = (Instance *)instance;
    int saved[STORE(N_BOOLEAN)];
    size_t k;
    if (!inst || !scalars(inst, "fmi3SetBoolean", nValueReferences, nValues)) return fmi3Error;
    memcpy(saved, inst->s.b, sizeof saved);
    for (k = 0; k < nValueReferences; k++) {
        fmi2ValueReference vr = valueReferences[k] - N_REAL - N_INTEGER;
        fmi2Boolean value = values[k] ? fmi2True : fmi2False;
        if (!in_type(inst, "fmi3SetBoolean", valueReferences[k], N_REAL + N_INTEGER, N_BOOLEAN)
            || fmi2SetBoolean(instance, &vr, 1, &value) != fmi2OK) {
            memcpy(inst->s.b, saved, sizeof saved);
            return fmi3Error;
        }
    }
    return fmi3OK;
}

/* --- stepping ------------------------------------------------------------------------------------- */
fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    Instance *inst = (Instance *)instance;
    fmi2Status status;
    if (!inst) return fmi3Error;
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime) {
        fmu_log(inst, fmi2Error, "fmi3DoStep: an output argument is NULL");
        return fmi3Error;
    }
    status = fmi2DoStep(instance, currentCommunicationPoint, communicationStepSize, noSetFMUStatePriorToCurrentPoint);
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = inst->s.time;
    return status3(status);
}

/* --- FMU state ------------------------------------------------------------------------------------- */
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    return status3(fmi2GetFMUstate(instance, (fmi2FMUstate *)FMUState));
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    return status3(fmi2SetFMUstate(instance, FMUState));
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    return status3(fmi2FreeFMUstate(instance, (fmi2FMUstate *)FMUState));
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    return status3(fmi2SerializedFMUstateSize(instance, FMUState, size));
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    return status3(fmi2SerializeFMUstate(instance, FMUState, (fmi2Byte *)serializedState, size));
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    return status3(fmi2DeSerializeFMUstate(instance, (const fmi2Byte *)serializedState, size,
                                           (fmi2FMUstate *)FMUState));
}
