/* Random legal and illegal FMI 2.0 call sequences against one C FMU, linked with its sources (for ASan + UBSan).
 *
 *     fuzz SEED CALLS [RESOURCE_URI]
 *
 * RESOURCE_URI: the FMU's resource location (file:///.../resources), for a model that reads resources at
 * instantiation (the NARX network); default none.
 * Each call is drawn at random: the life cycle (instantiate with the right or a wrong GUID, setup, enter/exit
 * initialisation, terminate, reset, free), set/get of Real, Integer and Boolean variables with any value
 * reference and any value (NaN, Inf, huge, negative), doStep with good and bad times and step sizes, and FMU
 * states (get, set, free, serialise, deserialise intact, truncated or corrupted). The program aborts if a
 * successful doStep leaves a non-finite Real; the sanitizers abort on memory errors, undefined behaviour and
 * leaks. Prints "steps N restores M" (successful doSteps and state restores) and exits 0 after CALLS calls.
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "model_config.h"

static uint64_t rng_state;

static uint64_t next_random(void) {
    rng_state ^= rng_state << 13;
    rng_state ^= rng_state >> 7;
    rng_state ^= rng_state << 17;
    return rng_state;
}

static int pick(int n) { return (int)(next_random() % (uint64_t)n); }

static double any_value(void) {
    static const double special[] = {0.0, -1.0, 1.0, 1e300, -1e300, 1e-300, 0.01, -0.01, 100.0};
    switch (pick(6)) {
    case 0: return NAN;
    case 1: return pick(2) ? INFINITY : -INFINITY;
    case 2: return special[pick(9)];
    default: return ((double)pick(20001) - 10000.0) * 1e-3;
    }
}

static void quiet_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                         fmi2String message, ...) {
    (void)env; (void)name; (void)status; (void)category; (void)message;
}

#define N_STATES 4

int main(int argc, char **argv) {
    fmi2CallbackFunctions cb = {quiet_logger, calloc, free, NULL, NULL};
    fmi2Component c = NULL;
    fmi2FMUstate states[N_STATES] = {NULL};
    fmi2Byte *blob = NULL;
    size_t blob_size = 0;
    long calls, k, steps_ok = 0, restores = 0;
    double t = 0.0;
    const char *resources;
    if (argc < 3) return 2;
    resources = argc > 3 ? argv[3] : NULL;
    rng_state = strtoull(argv[1], NULL, 10) * 2654435761ULL + 1;
    calls = atol(argv[2]);
    for (k = 0; k < calls; k++) {
        int action = pick(20);
        if (!c && action > 1) action = 0;
        switch (action) {
        case 0:
            if (!c) c = fmi2Instantiate("fuzz", pick(8) ? fmi2CoSimulation : fmi2ModelExchange,
                                        pick(6) ? MODEL_GUID : "{not-this-fmu}", resources, &cb, fmi2False,
                                        pick(2));
            break;
        case 1:
            if (c && pick(4) == 0) {
                int s;
                for (s = 0; s < N_STATES; s++) fmi2FreeFMUstate(c, &states[s]);
                fmi2FreeInstance(c);
                c = NULL;
                t = 0.0;
            }
            break;
        case 2: fmi2SetupExperiment(c, fmi2False, 0.0, pick(4) ? 0.0 : any_value(), fmi2False, 0.0); break;
        case 3: fmi2EnterInitializationMode(c); break;
        case 4: fmi2ExitInitializationMode(c); break;
        case 5: case 6: {
            fmi2ValueReference vr = (fmi2ValueReference)pick(N_REAL + 3);
            fmi2Real v = any_value();
            fmi2SetReal(c, &vr, 1, &v);
            break;
        }
        case 7: {
            fmi2ValueReference vr = (fmi2ValueReference)pick(N_REAL + 3);
            fmi2Real v;
            fmi2GetReal(c, &vr, 1, &v);
            break;
        }
        case 8: {
            fmi2ValueReference vr = (fmi2ValueReference)pick(3);
            fmi2Integer i = pick(3) ? pick(100) : -pick(100000);
            fmi2Boolean b = pick(2);
            if (pick(2)) fmi2SetInteger(c, &vr, 1, &i); else fmi2SetBoolean(c, &vr, 1, &b);
            if (pick(2)) fmi2GetInteger(c, &vr, 1, &i); else fmi2GetBoolean(c, &vr, 1, &b);
            break;
        }
        case 9: case 10: case 11: {
            static const double steps[] = {0.01, 0.01, 0.005, 0.02, 0.0, -0.01, 1e9};
            double h = pick(10) ? steps[pick(7)] : any_value();
            double at = pick(10) ? t : any_value();
            if (fmi2DoStep(c, at, h, fmi2True) == fmi2OK) {
                fmi2ValueReference vr;
                t = at + h;
                steps_ok++;
                for (vr = 0; vr < N_REAL; vr++) {
                    fmi2Real v;
                    fmi2GetReal(c, &vr, 1, &v);
                    if (!isfinite(v)) {
                        fprintf(stderr, "a successful doStep left Real %u non-finite\n", (unsigned)vr);
                        abort();
                    }
                }
            } else {
                fmi2Real last;
                if (fmi2GetRealStatus(c, fmi2LastSuccessfulTime, &last) == fmi2OK) t = last;
            }
            break;
        }
        case 12: fmi2Terminate(c); break;
        case 13: if (pick(3) == 0) { fmi2Reset(c); t = 0.0; } break;
        case 14: fmi2GetFMUstate(c, &states[pick(N_STATES)]); break;
        case 15: {
            int s = pick(N_STATES);
            if (states[s] && fmi2SetFMUstate(c, states[s]) == fmi2OK) {
                fmi2Real last;
                restores++;
                if (fmi2GetRealStatus(c, fmi2LastSuccessfulTime, &last) == fmi2OK) t = last;
            }
            break;
        }
        case 16: fmi2FreeFMUstate(c, &states[pick(N_STATES)]); break;
        case 17: {
            int s = pick(N_STATES);
            size_t size;
            if (states[s] && fmi2SerializedFMUstateSize(c, states[s], &size) == fmi2OK) {
                free(blob);
                blob = (fmi2Byte *)malloc(size);
                blob_size = size;
                if (fmi2SerializeFMUstate(c, states[s], blob, pick(5) ? size : size / 2) != fmi2OK) blob_size = 0;
            }
            break;
        }
        default: {
            if (blob && blob_size) {
                size_t size = blob_size;
                fmi2Byte *copy = (fmi2Byte *)malloc(blob_size);
                memcpy(copy, blob, blob_size);
                switch (pick(4)) {
                case 0: size = blob_size - 1 - (size_t)pick((int)blob_size - 1); break;     /* truncated */
                case 1: copy[pick((int)(blob_size < 64 ? blob_size : 64))] ^= 0x5a; break;   /* header corrupted */
                default: break;
                }
                fmi2DeSerializeFMUstate(c, copy, size, &states[pick(N_STATES)]);
                free(copy);
            }
            break;
        }
        }
    }
    if (c) {
        int s;
        for (s = 0; s < N_STATES; s++) fmi2FreeFMUstate(c, &states[s]);
        fmi2FreeInstance(c);
    }
    free(blob);
    printf("steps %ld restores %ld\n", steps_ok, restores);
    return 0;
}
