/* Random legal and illegal FMI 3.0 call sequences against one C FMU's FMI 3 build, linked with its sources
 * (fmus/c/flexsat_fmi3.c on the FMI 2 scaffold), for ASan + UBSan.
 *
 *     fuzz3 SEED CALLS
 *
 * Each call is drawn at random: instantiation (the right or a wrong token, event mode requested or not), enter
 * initialisation with good and bad start times, exit, terminate, reset, free; get/set of Float64, Int32 and
 * Boolean with any value reference (other types', the time's, unknown ones) and any value, with the number of
 * values right or wrong; doStep with good and bad times and step sizes; FMU states (get, set, free, serialise,
 * deserialise intact, truncated or corrupted); calls this FMU does not support (event mode, clocks, Float32,
 * model exchange). Aborts if a successful doStep leaves a non-finite Float64 or does not report its end time;
 * the sanitizers abort on memory errors, undefined behaviour and leaks. Prints "steps N restores M".
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "model_config.h"
#include "fuzz_common.h"

#define N_VARIABLES (N_REAL + N_INTEGER + N_BOOLEAN)
#define N_STATES 4

static void quiet(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env; (void)status; (void)category; (void)message;
}

int main(int argc, char **argv) {
    fmi3Instance c = NULL;
    fmi3FMUState states[N_STATES] = {NULL};
    fmi3Byte *blob = NULL;
    size_t blob_size = 0;
    long calls, k, steps_ok = 0, restores = 0;
    double t = 0.0;
    if (argc < 3) return 2;
    seed_random(argv[1]);
    calls = atol(argv[2]);
    for (k = 0; k < calls; k++) {
        int action = pick(21);
        if (!c && action > 1) action = 0;
        switch (action) {
        case 0:
            if (!c) c = fmi3InstantiateCoSimulation("fuzz3", pick(6) ? MODEL_GUID : "{not-this-fmu}", NULL,
                                                    fmi3False, pick(2), pick(8) == 0, fmi3False, NULL, 0, NULL,
                                                    pick(4) ? quiet : NULL, NULL);
            break;
        case 1:
            if (c && pick(4) == 0) {
                int s;
                for (s = 0; s < N_STATES; s++) fmi3FreeFMUState(c, &states[s]);
                fmi3FreeInstance(c);
                c = NULL;
                t = 0.0;
            }
            break;
        case 2: fmi3EnterInitializationMode(c, fmi3False, 0.0, pick(4) ? 0.0 : any_value(), fmi3False, 0.0); break;
        case 3: fmi3ExitInitializationMode(c); break;
        case 4: case 5: {
            fmi3ValueReference vr = (fmi3ValueReference)pick(N_VARIABLES + 3);
            fmi3Float64 v[2] = {any_value(), any_value()};
            fmi3SetFloat64(c, &vr, 1, v, pick(8) ? 1 : 2);
            break;
        }
        case 6: {
            fmi3ValueReference vr = (fmi3ValueReference)pick(N_VARIABLES + 3);
            fmi3Float64 v[2];
            fmi3GetFloat64(c, &vr, 1, v, pick(8) ? 1 : 2);
            break;
        }
        case 7: {
            fmi3ValueReference vr = (fmi3ValueReference)pick(N_VARIABLES + 3);
            fmi3Int32 i = pick(3) ? pick(100) : -pick(100000);
            fmi3Boolean b = pick(2);
            if (pick(2)) fmi3SetInt32(c, &vr, 1, &i, 1); else fmi3SetBoolean(c, &vr, 1, &b, 1);
            if (pick(2)) fmi3GetInt32(c, &vr, 1, &i, 1); else fmi3GetBoolean(c, &vr, 1, &b, 1);
            break;
        }
        case 8: case 9: case 10: {
            static const double steps[] = {0.01, 0.01, 0.005, 0.02, 0.0, -0.01, 1e9};
            double h = pick(10) ? steps[pick(7)] : any_value();
            double at = pick(10) ? t : any_value();
            fmi3Boolean event = fmi3True, terminate = fmi3True, early = fmi3True;
            fmi3Float64 last = NAN;
            if (fmi3DoStep(c, at, h, fmi3True, &event, &terminate, &early, &last) == fmi3OK) {
                fmi3ValueReference vr;
                if (event || terminate || early || !(last == at + h)) {
                    fprintf(stderr, "a successful doStep reported event/terminate/early or ended at %g\n", last);
                    abort();
                }
                t = last;
                steps_ok++;
                for (vr = 0; vr < N_REAL; vr++) {
                    fmi3Float64 v;
                    fmi3GetFloat64(c, &vr, 1, &v, 1);
                    if (!isfinite(v)) {
                        fprintf(stderr, "a successful doStep left Float64 %u non-finite\n", (unsigned)vr);
                        abort();
                    }
                }
            }
            break;
        }
        case 11: fmi3Terminate(c); break;
        case 12: if (pick(3) == 0) { fmi3Reset(c); t = 0.0; } break;
        case 13: fmi3GetFMUState(c, &states[pick(N_STATES)]); break;
        case 14: {
            int s = pick(N_STATES);
            if (states[s] && fmi3SetFMUState(c, states[s]) == fmi3OK) {
                fmi3ValueReference vr = N_VARIABLES;        /* the time */
                restores++;
                fmi3GetFloat64(c, &vr, 1, &t, 1);
            }
            break;
        }
        case 15: fmi3FreeFMUState(c, &states[pick(N_STATES)]); break;
        case 16: {
            int s = pick(N_STATES);
            size_t size;
            if (states[s] && fmi3SerializedFMUStateSize(c, states[s], &size) == fmi3OK) {
                free(blob);
                blob = (fmi3Byte *)malloc(size);
                blob_size = size;
                if (fmi3SerializeFMUState(c, states[s], blob, pick(5) ? size : size / 2) != fmi3OK) blob_size = 0;
            }
            break;
        }
        case 17: {
            fmi3ValueReference vr = 0;
            fmi3Float32 f;
            fmi3Boolean flags[4];
            fmi3Float64 next;
            switch (pick(4)) {
            case 0: fmi3GetFloat32(c, &vr, 1, &f, 1); break;
            case 1: fmi3EnterEventMode(c); break;
            case 2: fmi3UpdateDiscreteStates(c, &flags[0], &flags[1], &flags[2], &flags[3], &flags[0], &next); break;
            default: fmi3EnterStepMode(c); break;
            }
            break;
        }
        default: {
            if (blob && blob_size) {
                size_t size;
                fmi3Byte *copy = damaged_copy(blob, blob_size, &size);
                fmi3DeserializeFMUState(c, copy, size, &states[pick(N_STATES)]);
                free(copy);
            }
            break;
        }
        }
    }
    if (c) {
        int s;
        for (s = 0; s < N_STATES; s++) fmi3FreeFMUState(c, &states[s]);
        fmi3FreeInstance(c);
    }
    free(blob);
    printf("steps %ld restores %ld\n", steps_ok, restores);
    return 0;
}
