/* A plain C FMI co-simulation host (no Python in the process), for the tests of the C FMUs.
 *
 *     host LIBRARY GUID STEPS DT FIRST_OUTPUT_VR N_OUTPUTS [rVR=VALUE | iVR=VALUE | bVR=0/1 | uVR=VALUE] ...
 *
 * Loads LIBRARY (dlopen, or LoadLibrary on Windows), instantiates it with the resources of an unzipped FMU
 * (LIBRARY's folder binaries/<platform>/ next to resources/), sets the given Real (r), Integer (i) and Boolean (b)
 * start values, initialises, holds the Real inputs uVR=VALUE from the first step, runs STEPS steps of DT and
 * prints the Real variables FIRST_OUTPUT_VR .. + N_OUTPUTS - 1 after initialisation and after every step, one
 * line each, as %.17g. Exit status 1 on any FMI error.
 *
 * Compiled as it is, an FMI 2.0 host: fmi2Instantiate with the resource location URI file:///.../resources,
 * fmi2SetupExperiment before the start values. Compiled with -DHOST_FMI3, the same program as an FMI 3.0 host:
 * fmi3InstantiateCoSimulation with the resource folder's path (.../resources/, FMI 3.0 passes a path), Float64 (r),
 * Int32 (i) and Boolean (b) values, fmi3EnterInitializationMode at t = 0 after the start values.
 */
#ifndef _WIN32
#define _XOPEN_SOURCE 700      /* realpath */
#endif
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef HOST_FMI3
#include "fmi3FunctionTypes.h"
#else
#include "fmi2FunctionTypes.h"
#endif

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

/* --- the FMI calls the host makes, for each version: 0 on success ------------------------------------------ */
/* FUNCTIONS(X): X(field of Api, FMI 3 name, FMI 2 name) for each function the host calls; FMI_TYPE and FMI_NAME
 * give the function type and the symbol of this build's version. */
#ifdef HOST_FMI3
#define FMI_TYPE(v3, v2) fmi3##v3##TYPE
#define FMI_NAME(v3, v2) "fmi3" #v3
#define VERSION_FUNCTIONS(X)
#else
#define FMI_TYPE(v3, v2) fmi2##v2##TYPE
#define FMI_NAME(v3, v2) "fmi2" #v2
#define VERSION_FUNCTIONS(X) X(setup_experiment, SetupExperiment, SetupExperiment)
#endif
#define FUNCTIONS(X)                                                                      \
    X(instantiate, InstantiateCoSimulation, Instantiate)                                  \
    X(free_instance, FreeInstance, FreeInstance)                                          \
    X(enter_initialization, EnterInitializationMode, EnterInitializationMode)             \
    X(exit_initialization, ExitInitializationMode, ExitInitializationMode)                \
    X(set_real, SetFloat64, SetReal)                                                      \
    X(set_integer, SetInt32, SetInteger)                                                  \
    X(set_boolean, SetBoolean, SetBoolean)                                                \
    X(get_real, GetFloat64, GetReal)                                                      \
    X(do_step, DoStep, DoStep)                                                            \
    X(terminate, Terminate, Terminate)                                                    \
    VERSION_FUNCTIONS(X)

typedef struct {
#define FIELD(field, v3, v2) FMI_TYPE(v3, v2) *field;
    FUNCTIONS(FIELD)
#undef FIELD
} Api;

static int load_api(Library lib, Api *api) {
#define LOAD(field, v3, v2)                                                               \
    if (!(api->field = (FMI_TYPE(v3, v2) *)symbol(lib, FMI_NAME(v3, v2)))) {              \
        fprintf(stderr, "missing symbol %s\n", FMI_NAME(v3, v2));                         \
        return 0;                                                                         \
    }
    FUNCTIONS(LOAD)
#undef LOAD
    return 1;
}

#ifdef HOST_FMI3
typedef fmi3Instance Instance;
typedef fmi3ValueReference ValueReference;

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env;
    fprintf(stderr, "[%s] (status %d): %s\n", category, (int)status, message);
}

/* `folder`: the unzipped FMU's root (no trailing slash). */
static Instance instantiate(const Api *api, const char *guid, const char *folder) {
    char resources[4200];
    snprintf(resources, sizeof resources, "%s/resources/", folder);
    return api->instantiate("host", guid, resources, fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0, NULL,
                            logger, NULL);
}
static int setup(const Api *api, Instance c) { (void)api; (void)c; return 0; }
static int initialize(const Api *api, Instance c) {
    return api->enter_initialization(c, fmi3False, 0.0, 0.0, fmi3False, 0.0) != fmi3OK ||
           api->exit_initialization(c) != fmi3OK;
}
static int set_value(const Api *api, Instance c, char kind, ValueReference vr, const char *value) {
    fmi3Float64 r = atof(value);
    fmi3Int32 i = atoi(value);
    fmi3Boolean b = atoi(value) ? fmi3True : fmi3False;
    fmi3Status s = kind == 'i' ? api->set_integer(c, &vr, 1, &i, 1)
                 : kind == 'b' ? api->set_boolean(c, &vr, 1, &b, 1) : api->set_real(c, &vr, 1, &r, 1);
    return s != fmi3OK;
}
static int get_real(const Api *api, Instance c, ValueReference vr, double *value) {
    return api->get_real(c, &vr, 1, value, 1) != fmi3OK;
}
static int do_step(const Api *api, Instance c, double t, double dt) {
    fmi3Boolean event, stop, early;
    fmi3Float64 last;
    return api->do_step(c, t, dt, fmi3True, &event, &stop, &early, &last) != fmi3OK;
}
static int terminate(const Api *api, Instance c) { return api->terminate(c) != fmi3OK; }
#else
typedef fmi2Component Instance;
typedef fmi2ValueReference ValueReference;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env;
    fprintf(stderr, "[%s] %s (status %d): %s\n", category, name, (int)status, message);
}

static fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

static Instance instantiate(const Api *api, const char *guid, const char *folder) {
    char uri[4200];
    snprintf(uri, sizeof uri, "file://%s%s/resources", folder[0] == '/' ? "" : "/", folder);
    return api->instantiate("host", fmi2CoSimulation, guid, uri, &callbacks, fmi2False, fmi2False);
}
static int setup(const Api *api, Instance c) {
    return api->setup_experiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK;
}
static int initialize(const Api *api, Instance c) {
    return api->enter_initialization(c) != fmi2OK || api->exit_initialization(c) != fmi2OK;
}
static int set_value(const Api *api, Instance c, char kind, ValueReference vr, const char *value) {
    fmi2Real r = atof(value);
    fmi2Integer i = atoi(value);
    fmi2Boolean b = atoi(value) ? fmi2True : fmi2False;
    fmi2Status s = kind == 'i' ? api->set_integer(c, &vr, 1, &i)
                 : kind == 'b' ? api->set_boolean(c, &vr, 1, &b) : api->set_real(c, &vr, 1, &r);
    return s != fmi2OK;
}
static int get_real(const Api *api, Instance c, ValueReference vr, double *value) {
    return api->get_real(c, &vr, 1, value) != fmi2OK;
}
static int do_step(const Api *api, Instance c, double t, double dt) {
    return api->do_step(c, t, dt, fmi2True) != fmi2OK;
}
static int terminate(const Api *api, Instance c) { return api->terminate(c) != fmi2OK; }
#endif

/* Sets the arguments of the kinds in `kinds` ("rib" start values, "u" inputs); 0 on success. */
static int set_arguments(const Api *api, Instance c, int argc, char **argv, const char *kinds) {
    int a;
    for (a = 7; a < argc; a++) {
        const char *value = strchr(argv[a], '=');
        if (!value) {
            fprintf(stderr, "argument %s: no '='\n", argv[a]);
            return 1;
        }
        if (strchr(kinds, argv[a][0]) &&
            set_value(api, c, argv[a][0] == 'u' ? 'r' : argv[a][0], (ValueReference)atoi(argv[a] + 1), value + 1))
            return 1;
    }
    return 0;
}

static int run(const Api *api, Instance c, int argc, char **argv) {
    int steps = atoi(argv[3]), k;
    double dt = atof(argv[4]), t = 0.0, y;
    unsigned first = (unsigned)atoi(argv[5]), n_out = (unsigned)atoi(argv[6]), j;
    if (setup(api, c) || set_arguments(api, c, argc, argv, "rib") || initialize(api, c) ||
        set_arguments(api, c, argc, argv, "u"))
        return 1;
    for (k = 0; k <= steps; k++) {
        if (k > 0) {
            if (do_step(api, c, t, dt)) return 1;
            t += dt;
        }
        for (j = 0; j < n_out; j++) {
            if (get_real(api, c, (ValueReference)(first + j), &y)) return 1;
            printf(j + 1 < n_out ? "%.17g " : "%.17g\n", y);
        }
    }
    return terminate(api, c);
}

int main(int argc, char **argv) {
    Library lib;
    Api api;
    Instance c;
    char path[4096], *cut;
    int levels, status;
    if (argc < 7) {
        fprintf(stderr, "usage: host LIBRARY GUID STEPS DT FIRST_OUTPUT_VR N_OUTPUTS [rVR=V|iVR=V|bVR=V|uVR=V]...\n");
        return 2;
    }
    lib = open_library(argv[1]);
    if (!lib) {
        fprintf(stderr, "cannot load %s\n", argv[1]);
        return 1;
    }
    if (!load_api(lib, &api)) return 1;
    if (!full_path(argv[1], path, sizeof path)) {
        fprintf(stderr, "cannot resolve %s\n", argv[1]);
        return 1;
    }
    for (levels = 0; levels < 3 && (cut = strrchr(path, '/')) != NULL; levels++) *cut = '\0';  /* the FMU's root */
    c = instantiate(&api, argv[2], path);
    if (!c) {
        fprintf(stderr, "instantiation failed\n");
        return 1;
    }
    status = run(&api, c, argc, argv);
    api.free_instance(c);
    close_library(lib);
    return status;
}
