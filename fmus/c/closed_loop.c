/* A system of FMUs as one FMI 2.0 co-simulation FMU (scaffold: flexsat_fmi2.c), stepped exactly as flexsat's
 * co-simulation master steps the system file it was exported from (cosim/master.py, docs/cosim.md):
 *
 *   instantiation   every nested FMU resources/<name>/binaries/<platform>/<identifier>.so|.dll is loaded and
 *                   instantiated (its resources: resources/<name>/resources)
 *   initialisation  in SEQUENCE: the nested parameters (this FMU's parameters "<name>.<variable>") are set,
 *                   setupExperiment(t0), enterInitializationMode; then in INIT_ORDER (unfed components first)
 *                   each gets its inputs (LINKS from the outputs known so far, this FMU's inputs), exits
 *                   initialisation and has its outputs read
 *   doStep(t, h)    Gauss-Seidel: in SEQUENCE, each component gets its inputs from the latest outputs, steps
 *                   and has its outputs read; Jacobi (JACOBI 1): every component gets its inputs from the
 *                   outputs at t, then each steps
 *
 * This FMU's variables are the nested FMUs' outputs ("<name>.<output>"), the inputs no link drives and the
 * settable parameters, each mapped to one nested variable (REAL_MAP, INTEGER_MAP, BOOLEAN_MAP). A nested call
 * that fails fails this FMU's call, naming the component. The nested FMUs' states are not saved
 * (canGetAndSetFMUstate is false). Memory: everything is allocated at instantiation.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "flexsat_fmi2.h"

#ifdef _WIN32
#include <windows.h>
#define PLATFORM "win64"
#define LIBRARY_SUFFIX ".dll"
#else
#include <dlfcn.h>
#define PLATFORM "linux64"
#define LIBRARY_SUFFIX ".so"
#endif

#define PATH_BYTES 4096
#define N_VALUES (N_REAL + N_LINKS + N_INTEGER + N_BOOLEAN + 1)

typedef struct {
    void *library;
    fmi2Component c;
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup_experiment;
    fmi2EnterInitializationModeTYPE *enter_initialization;
    fmi2ExitInitializationModeTYPE *exit_initialization;
    fmi2ResetTYPE *reset;
    fmi2GetRealTYPE *get_real;
    fmi2SetRealTYPE *set_real;
    fmi2SetIntegerTYPE *set_integer;
    fmi2SetBooleanTYPE *set_boolean;
    fmi2DoStepTYPE *do_step;
} Nested;

struct ModelWork {
    Nested n[N_COMPONENTS];
    int initialized;                         /* the nested FMUs went through initialisation once */
    fmi2ValueReference vr[N_VALUES];         /* batch buffers of one get/set call */
    fmi2Real real[N_VALUES];
    fmi2Integer integer[N_VALUES];
    fmi2Boolean boolean[N_VALUES];
    unsigned local[N_VALUES];                /* this FMU's value reference of each batched value */
};

/* --- loading ------------------------------------------------------------------------------------------- */
static void *open_library(const char *path) {
#ifdef _WIN32
    return (void *)LoadLibraryA(path);
#else
    return dlopen(path, RTLD_NOW | RTLD_LOCAL);
#endif
}

static void close_library(void *library) {
#ifdef _WIN32
    FreeLibrary((HMODULE)library);
#else
    dlclose(library);
#endif
}

/* Writes the address of `name` into *function (a function pointer); returns 0 if missing. */
static int symbol(void *library, const char *name, void *function) {
#ifdef _WIN32
    FARPROC address = GetProcAddress((HMODULE)library, name);
#else
    void *address = dlsym(library, name);
#endif
    if (!address) return 0;
    memcpy(function, &address, sizeof address);
    return 1;
}

static int load(Instance *inst, int k, const char *resources) {
    Nested *n = &inst->work->n[k];
    const Component *c = &COMPONENTS[k];
    char library[PATH_BYTES], location[PATH_BYTES];
    if (snprintf(library, sizeof library, "%s/%s/binaries/" PLATFORM "/%s" LIBRARY_SUFFIX, resources, c->name,
                 c->identifier) >= (int)sizeof library ||
        snprintf(location, sizeof location, "file://%s%s/%s/resources", resources[0] == '/' ? "" : "/", resources,
                 c->name) >= (int)sizeof location) {
        fmu_log(inst, fmi2Error, "component %s: the path of its files is longer than %d bytes", c->name, PATH_BYTES);
        return 0;
    }
    n->library = open_library(library);
    if (!n->library) {
        fmu_log(inst, fmi2Error, "component %s: cannot load %s", c->name, library);
        return 0;
    }
    if (!symbol(n->library, "fmi2Instantiate", &n->instantiate) ||
        !symbol(n->library, "fmi2FreeInstance", &n->free_instance) ||
        !symbol(n->library, "fmi2SetupExperiment", &n->setup_experiment) ||
        !symbol(n->library, "fmi2EnterInitializationMode", &n->enter_initialization) ||
        !symbol(n->library, "fmi2ExitInitializationMode", &n->exit_initialization) ||
        !symbol(n->library, "fmi2Reset", &n->reset) || !symbol(n->library, "fmi2GetReal", &n->get_real) ||
        !symbol(n->library, "fmi2SetReal", &n->set_real) || !symbol(n->library, "fmi2SetInteger", &n->set_integer) ||
        !symbol(n->library, "fmi2SetBoolean", &n->set_boolean) || !symbol(n->library, "fmi2DoStep", &n->do_step)) {
        fmu_log(inst, fmi2Error, "component %s: %s lacks an FMI 2.0 function", c->name, library);
        return 0;
    }
    n->c = n->instantiate(c->name, fmi2CoSimulation, c->guid, location, &inst->cb, fmi2False, inst->logging);
    if (!n->c) {
        fmu_log(inst, fmi2Error, "component %s: fmi2Instantiate failed", c->name);
        return 0;
    }
    return 1;
}

ModelWork *model_alloc_work(Instance *inst) {
    int k;
    inst->work = (ModelWork *)inst->cb.allocateMemory(1, sizeof(ModelWork));
    if (!inst->work) return NULL;
    if (!inst->resources[0]) {
        fmu_log(inst, fmi2Error, "fmi2Instantiate: no resource location: the nested FMUs are in resources/");
        model_free_work(inst);
        return NULL;
    }
    for (k = 0; k < N_COMPONENTS; k++)
        if (!load(inst, k, inst->resources)) {
            model_free_work(inst);
            return NULL;
        }
    return inst->work;
}

void model_free_work(Instance *inst) {
    int k;
    if (!inst->work) return;
    for (k = 0; k < N_COMPONENTS; k++) {
        Nested *n = &inst->work->n[k];
        if (n->c) n->free_instance(n->c);
        if (n->library) close_library(n->library);
    }
    inst->cb.freeMemory(inst->work);
    inst->work = NULL;
}

/* --- data exchange --------------------------------------------------------------------------------------- */
static fmi2Status failed(Instance *inst, int k, const char *call) {
    fmu_log(inst, fmi2Error, "component %s: %s failed at t = %.17g s", COMPONENTS[k].name, call, inst->s.time);
    return fmi2Error;
}

/* Component k's inputs: the links into it (from this FMU's output store) and this FMU's inputs mapped to it. */
static fmi2Status set_inputs(Instance *inst, int k) {
    ModelWork *w = inst->work;
    size_t m = 0;
    unsigned j;
    for (j = 0; j < N_LINKS; j++)
        if (LINKS[j].component == k) {
            w->vr[m] = LINKS[j].vr;
            w->real[m++] = inst->s.r[LINKS[j].source];
        }
    for (j = 0; j < N_REAL; j++)
        if (REAL_VARIABLES[j].kind == VAR_INPUT && REAL_MAP[j].component == k) {
            w->vr[m] = REAL_MAP[j].vr;
            w->real[m++] = inst->s.r[j];
        }
    return m && w->n[k].set_real(w->n[k].c, w->vr, m, w->real) > fmi2Warning ? failed(inst, k, "fmi2SetReal") : fmi2OK;
}

static fmi2Status get_outputs(Instance *inst, int k) {
    ModelWork *w = inst->work;
    size_t m = 0, i;
    unsigned j;
    for (j = 0; j < N_REAL; j++)
        if (REAL_VARIABLES[j].kind == VAR_OUTPUT && REAL_MAP[j].component == k) {
            w->vr[m] = REAL_MAP[j].vr;
            w->local[m++] = j;
        }
    if (m && w->n[k].get_real(w->n[k].c, w->vr, m, w->real) > fmi2Warning) return failed(inst, k, "fmi2GetReal");
    for (i = 0; i < m; i++) inst->s.r[w->local[i]] = w->real[i];
    return fmi2OK;
}

static fmi2Status set_parameters(Instance *inst, int k) {
    ModelWork *w = inst->work;
    Nested *n = &w->n[k];
    size_t m = 0;
    unsigned j;
    for (j = 0; j < N_REAL; j++)
        if (REAL_VARIABLES[j].kind == VAR_PARAMETER && REAL_MAP[j].component == k) {
            w->vr[m] = REAL_MAP[j].vr;
            w->real[m++] = inst->s.r[j];
        }
    if (m && n->set_real(n->c, w->vr, m, w->real) > fmi2Warning) return failed(inst, k, "setting its Real parameters");
    m = 0;
    for (j = 0; j < N_INTEGER; j++)
        if (INTEGER_VARIABLES[j].kind == VAR_PARAMETER && INTEGER_MAP[j].component == k) {
            w->vr[m] = INTEGER_MAP[j].vr;
            w->integer[m++] = inst->s.i[j];
        }
    if (m && n->set_integer(n->c, w->vr, m, w->integer) > fmi2Warning)
        return failed(inst, k, "setting its Integer parameters");
    m = 0;
    for (j = 0; j < N_BOOLEAN; j++)
        if (BOOLEAN_VARIABLES[j].kind == VAR_PARAMETER && BOOLEAN_MAP[j].component == k) {
            w->vr[m] = BOOLEAN_MAP[j].vr;
            w->boolean[m++] = inst->s.b[j];
        }
    if (m && n->set_boolean(n->c, w->vr, m, w->boolean) > fmi2Warning)
        return failed(inst, k, "setting its Boolean parameters");
    return fmi2OK;
}

/* --- the model hooks ------------------------------------------------------------------------------------- */
fmi2Status model_exit_initialization(Instance *inst) {
    ModelWork *w = inst->work;
    int j;
    for (j = 0; j < N_COMPONENTS; j++) {
        const int k = SEQUENCE[j];
        Nested *n = &w->n[k];
        if (w->initialized && n->reset(n->c) > fmi2Warning) return failed(inst, k, "fmi2Reset");
        if (set_parameters(inst, k) != fmi2OK) return fmi2Error;
        if (n->setup_experiment(n->c, fmi2False, 0.0, inst->s.time, fmi2False, 0.0) > fmi2Warning)
            return failed(inst, k, "fmi2SetupExperiment");
        if (n->enter_initialization(n->c) > fmi2Warning) return failed(inst, k, "fmi2EnterInitializationMode");
    }
    w->initialized = 1;
    for (j = 0; j < N_REAL; j++)
        if (REAL_VARIABLES[j].kind == VAR_OUTPUT) inst->s.r[j] = 0.0;   /* outputs not yet known: 0 */
    for (j = 0; j < N_COMPONENTS; j++) {
        const int k = INIT_ORDER[j];
        if (set_inputs(inst, k) != fmi2OK) return fmi2Error;
        if (w->n[k].exit_initialization(w->n[k].c) > fmi2Warning) return failed(inst, k, "fmi2ExitInitializationMode");
        if (get_outputs(inst, k) != fmi2OK) return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status model_do_step(Instance *inst, double t, double h) {
    ModelWork *w = inst->work;
    int j;
    if (JACOBI)
        for (j = 0; j < N_COMPONENTS; j++)
            if (set_inputs(inst, j) != fmi2OK) return fmi2Error;
    for (j = 0; j < N_COMPONENTS; j++) {
        const int k = SEQUENCE[j];
        if (!JACOBI && set_inputs(inst, k) != fmi2OK) return fmi2Error;
        if (w->n[k].do_step(w->n[k].c, t, h, fmi2True) > fmi2Warning) return failed(inst, k, "fmi2DoStep");
        if (!JACOBI && get_outputs(inst, k) != fmi2OK) return fmi2Error;
    }
    if (JACOBI)
        for (j = 0; j < N_COMPONENTS; j++)
            if (get_outputs(inst, j) != fmi2OK) return fmi2Error;
    return fmi2OK;
}
