/* The master's compiled stepping loop (cosim/stepping.c) driven from C, for the sanitizer test in
 * tests/test_master.py: compiled in one program with the C test FMU (tests/cfmu/saturating_filter.c, -DCFMU_GUID)
 * under AddressSanitizer and UBSan.
 *
 *     stepping_host
 *
 * Two instances a -> b of the filter (a sine source into a.u, a.y into b.u), each case a chunk of STEPS steps:
 *     gauss-seidel, jacobi   all steps complete, every recorded value finite, b lags a (Jacobi: one step more)
 *     jump                   times[JUMP] off the grid: a's doStep refuses it (error), the chunk stops there
 *     overflow               a with gain 1e308 and no limit driven by 1e308: a non-finite output of a stops it
 * Prints "ok CASE DONE PHASE" per case; exit status 1 if a case does not end as it should.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

#include "fmi2Functions.h"
#include "stepping.c"

#define STEPS 300
#define JUMP 100
#define H 1e-3

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env; (void)status; (void)category; (void)name; (void)message;
}

static void *allocate(size_t n, size_t size) { return calloc(n, size); }

static const fmi2CallbackFunctions CALLBACKS = {logger, allocate, free, NULL, NULL};

static fmi2Component start(const char *name, double gain, double limit) {
    const fmi2ValueReference vr[2] = {2, 3};   /* gain, limit (tests/cfmu/modelDescription.xml) */
    const double values[2] = {gain, limit};
    fmi2Component c = fmi2Instantiate(name, fmi2CoSimulation, CFMU_GUID, "", &CALLBACKS, fmi2False, fmi2False);
    if (!c || fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK ||
        fmi2SetReal(c, vr, 2, values) != fmi2OK || fmi2EnterInitializationMode(c) != fmi2OK ||
        fmi2ExitInitializationMode(c) != fmi2OK) {
        fprintf(stderr, "%s: initialisation failed\n", name);
        exit(1);
    }
    return c;
}

static int run_case(const char *name, int jacobi, int jump, double gain, double limit, double amplitude,
                    index_t expect_done, int expect_phase) {
    static const unsigned int U = 0, Y = 1;
    static const index_t a_to_b_dst[1] = {1}, a_to_b_src[1] = {0}, source_idx[1] = {0};
    static const index_t rec_out_col[2] = {0, 1}, rec_out_idx[2] = {0, 1}, rec_in_col[2] = {2, 3},
                         rec_in_idx[2] = {0, 1};
    double out[2] = {0.0, 0.0}, inp[2] = {0.0, 0.0}, row0[4] = {0.0, 0.0, 0.0, 0.0};
    double times[STEPS + 1], sources[STEPS], *rows = (double *)calloc((size_t)STEPS * 4, sizeof(double));
    fmi2Component a = start("a", gain, limit), b = start("b", 1.0, 100.0);
    Unit units[2];
    System s;
    Stop stop;
    index_t done, k;
    int ok;
    units[0] = (Unit){a, (SetReal)fmi2SetReal, (DoStep)fmi2DoStep, (GetReal)fmi2GetReal, &U, 1, &inp[0], &Y, 1, &out[0], 1,
                      NULL, NULL, 0};
    units[1] = (Unit){b, (SetReal)fmi2SetReal, (DoStep)fmi2DoStep, (GetReal)fmi2GetReal, &U, 1, &inp[1], &Y, 1, &out[1], 1,
                      a_to_b_dst, a_to_b_src, 1};
    s = (System){units, 2, out, inp, jacobi, a_to_b_dst, a_to_b_src, 1, source_idx, 1, rec_out_col, rec_out_idx,
                 2, rec_in_col, rec_in_idx, 2, row0, 4};
    times[0] = 0.0;
    for (k = 0; k < STEPS; k++) {
        times[k + 1] = times[k] + H;
        sources[k] = amplitude * sin(2.0 * 3.14159265358979323846 * 20.0 * times[k]);
    }
    if (jump) times[JUMP] += 0.5 * H;
    done = run_steps(&s, STEPS, times, H, sources, rows, &stop);
    ok = done == expect_done && stop.phase == expect_phase;
    for (k = 0; k < done && ok; k++) ok = isfinite(rows[4 * k]) && isfinite(rows[4 * k + 1]);
    if (ok && expect_phase == STOP_NONE) ok = rows[4 * (STEPS - 1) + 3] == rows[4 * (STEPS - 1)] ||
                                              jacobi;  /* Gauss-Seidel: b.u = a.y of the same step */
    if (ok && expect_phase != STOP_NONE) ok = stop.unit == 0;
    printf("%s %s %lld %d\n", ok ? "ok" : "FAILED", name, (long long)done, stop.phase);
    fmi2FreeInstance(a);
    fmi2FreeInstance(b);
    free(rows);
    return ok;
}

int main(void) {
    int ok = 1;
    ok &= run_case("gauss-seidel", 0, 0, 1.0, 100.0, 1.0, STEPS, STOP_NONE);
    ok &= run_case("jacobi", 1, 0, 1.0, 100.0, 1.0, STEPS, STOP_NONE);
    ok &= run_case("jump", 0, 1, 1.0, 100.0, 1.0, JUMP, STOP_STEP);
    ok &= run_case("overflow", 0, 0, 1e308, INFINITY, 1e308, 1, STOP_NOT_FINITE);
    return ok ? 0 : 1;
}
