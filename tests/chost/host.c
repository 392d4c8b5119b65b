/* A plain C FMI 2.0 co-simulation host (no Python in the process), for the tests of the C FMUs.
 *
 *     host LIBRARY GUID STEPS DT FIRST_OUTPUT_VR N_OUTPUTS [rVR=VALUE | iVR=VALUE | bVR=0/1 | uVR=VALUE] ...
 *
 * Loads LIBRARY (dlopen, or LoadLibrary on Windows), instantiates it with the resource location of an unzipped
 * FMU (LIBRARY's folder binaries/<platform>/ next to resources/: file:///.../resources), sets the given Real (r), Integer (i) and
 * Boolean (b) start values, initialises, holds the Real inputs uVR=VALUE from the first step, runs STEPS steps
 * of DT and prints the outputs FIRST_OUTPUT_VR .. + N_OUTPUTS - 1 after initialisation and after every step,
 * one line each, as %.17g. Exit status 1 on any FMI error.
 */
#ifndef _WIN32
#define _XOPEN_SOURCE 700      /* realpath */
#endif
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#ifdef _WIN32
#include <windows.h>
typedef HMODULE Library;
static Library open_library(const char *path) { return LoadLibraryA(path); }
static int full_path(const char *path, char *out, size_t size) {
    DWORD n = GetFullPathNameA(path, (DWORD)size, out, NULL);
    size_t k;
    for (k = 0; k < n; k++)
        if (out[k] == '\\') out[k] = '/';
    return n > 0 && n < size;
}
static void *symbol(Library lib, const char *name) { return (void *)GetProcAddress(lib, name); }
static void close_library(Library lib) { FreeLibrary(lib); }
#else
#include <dlfcn.h>
typedef void *Library;
static Library open_library(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static int full_path(const char *path, char *out, size_t size) {
    char *real = realpath(path, NULL);
    int ok = real && strlen(real) < size;
    if (ok) strcpy(out, real);
    free(real);
    return ok;
}
static void *symbol(Library lib, const char *name) { return dlsym(lib, name); }
static void close_library(Library lib) { dlclose(lib); }
#endif

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env;
    fprintf(stderr, "[%s] %s (status %d): %s\n", category, name, (int)status, message);
}

#define LOAD(type, name)                                                                  \
    type *name = (type *)symbol(lib, #name);                                              \
    if (!name) {                                                                          \
        fprintf(stderr, "missing symbol %s\n", #name);                                    \
        return 1;                                                                         \
    }

int main(int argc, char **argv) {
    Library lib;
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c;
    int steps, k, a;
    double dt, t = 0.0;
    unsigned first, n_out, j;
    double *y;
    char path[4096], uri[4200], *cut;
    int levels;
    if (argc < 7) {
        fprintf(stderr, "usage: host LIBRARY GUID STEPS DT FIRST_OUTPUT_VR N_OUTPUTS [rVR=V|iVR=V|bVR=V|uVR=V]...\n");
        return 2;
    }
    lib = open_library(argv[1]);
    if (!lib) {
        fprintf(stderr, "cannot load %s\n", argv[1]);
        return 1;
    }
    {
        LOAD(fmi2InstantiateTYPE, fmi2Instantiate)
        LOAD(fmi2FreeInstanceTYPE, fmi2FreeInstance)
        LOAD(fmi2SetupExperimentTYPE, fmi2SetupExperiment)
        LOAD(fmi2EnterInitializationModeTYPE, fmi2EnterInitializationMode)
        LOAD(fmi2ExitInitializationModeTYPE, fmi2ExitInitializationMode)
        LOAD(fmi2SetRealTYPE, fmi2SetReal)
        LOAD(fmi2SetIntegerTYPE, fmi2SetInteger)
        LOAD(fmi2SetBooleanTYPE, fmi2SetBoolean)
        LOAD(fmi2GetRealTYPE, fmi2GetReal)
        LOAD(fmi2DoStepTYPE, fmi2DoStep)
        LOAD(fmi2TerminateTYPE, fmi2Terminate)
        steps = atoi(argv[3]);
        dt = atof(argv[4]);
        first = (unsigned)atoi(argv[5]);
        n_out = (unsigned)atoi(argv[6]);
        if (!full_path(argv[1], path, sizeof path)) {
            fprintf(stderr, "cannot resolve %s\n", argv[1]);
            return 1;
        }
        for (levels = 0; levels < 3 && (cut = strrchr(path, '/')) != NULL; levels++) *cut = '\0';
        snprintf(uri, sizeof uri, "file://%s%s/resources", path[0] == '/' ? "" : "/", path);
        c = fmi2Instantiate("host", fmi2CoSimulation, argv[2], uri, &cb, fmi2False, fmi2False);
        if (!c) {
            fprintf(stderr, "fmi2Instantiate failed\n");
            return 1;
        }
        if (fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK) return 1;
        for (a = 7; a < argc; a++) {
            fmi2ValueReference vr = (fmi2ValueReference)atoi(argv[a] + 1);
            const char *value = strchr(argv[a], '=') + 1;
            fmi2Real r = atof(value);
            fmi2Integer i = atoi(value);
            fmi2Boolean b = atoi(value) ? fmi2True : fmi2False;
            fmi2Status s = argv[a][0] == 'r' ? fmi2SetReal(c, &vr, 1, &r)
                         : argv[a][0] == 'i' ? fmi2SetInteger(c, &vr, 1, &i)
                         : argv[a][0] == 'b' ? fmi2SetBoolean(c, &vr, 1, &b) : fmi2OK;
            if (s != fmi2OK) return 1;
        }
        if (fmi2EnterInitializationMode(c) != fmi2OK || fmi2ExitInitializationMode(c) != fmi2OK) return 1;
        for (a = 7; a < argc; a++) {
            if (argv[a][0] == 'u') {
                fmi2ValueReference vr = (fmi2ValueReference)atoi(argv[a] + 1);
                fmi2Real r = atof(strchr(argv[a], '=') + 1);
                if (fmi2SetReal(c, &vr, 1, &r) != fmi2OK) return 1;
            }
        }
        y = (double *)calloc(n_out, sizeof(double));
        for (k = 0; k <= steps; k++) {
            if (k > 0) {
                if (fmi2DoStep(c, t, dt, fmi2True) != fmi2OK) return 1;
                t += dt;
            }
            for (j = 0; j < n_out; j++) {
                fmi2ValueReference vr = first + j;
                if (fmi2GetReal(c, &vr, 1, &y[j]) != fmi2OK) return 1;
                printf(j + 1 < n_out ? "%.17g " : "%.17g\n", y[j]);
            }
        }
        free(y);
        if (fmi2Terminate(c) != fmi2OK) return 1;
        fmi2FreeInstance(c);
    }
    close_library(lib);
    return 0;
}
