/* flexsat C FMUs: the FMI 2.0 co-simulation scaffold (flexsat_fmi2.c) and the interface a model implements.
 *
 * The scaffold owns the FMI state machine, the variable store, range and finiteness checks, logging and the
 * whole-state get/set/serialise; a model (rom_plant.c, pd_controller.c) owns its equations. The generated
 * header model_config.h (fmus/c/build.py) fixes the variable tables, the GUID and the sizes.
 *
 * Variable store: r[] (Real), i[] (Integer), b[] (Boolean), indexed by value reference; each type has its own
 * value-reference space, as FMI 2.0 allows. Everything a step changes lives in FmuState, a plain struct without
 * pointers, so fmi2GetFMUstate is a copy and serialisation is the struct behind a header (magic, version,
 * size, GUID).
 */
#ifndef FLEXSAT_FMI2_H
#define FLEXSAT_FMI2_H

#include <stddef.h>
#include <stdint.h>

#include "fmi2Functions.h"

/* VAR_TUNABLE: a parameter settable while stepping too; VAR_LOCAL: a diagnostic the model writes (readable). */
enum VariableKind { VAR_INPUT, VAR_OUTPUT, VAR_PARAMETER, VAR_CONSTANT, VAR_TUNABLE, VAR_LOCAL };

typedef struct {
    const char *name;
    int kind;              /* VariableKind */
    double start, min, max;
} RealVariable;

typedef struct {
    const char *name;
    int kind;
    int start, min, max;
} IntegerVariable;

typedef struct {
    const char *name;
    int kind;
    int start;
} BooleanVariable;

#include "model_config.h"   /* MODEL_GUID, N_REAL, N_INTEGER, N_BOOLEAN, ModelState, sizes */

#define STORE(n) ((n) > 0 ? (n) : 1)   /* C has no empty arrays: a type without variables keeps one slot */

extern const RealVariable REAL_VARIABLES[STORE(N_REAL)];
extern const IntegerVariable INTEGER_VARIABLES[STORE(N_INTEGER)];
extern const BooleanVariable BOOLEAN_VARIABLES[STORE(N_BOOLEAN)];

enum Phase { PHASE_INSTANTIATED, PHASE_INITIALIZATION, PHASE_STEPPING, PHASE_TERMINATED, PHASE_ERROR };

typedef struct {
    int phase;
    double time;           /* end of the last completed step [s] */
    double r[STORE(N_REAL)];
    int i[STORE(N_INTEGER)];
    int b[STORE(N_BOOLEAN)];
    ModelState m;          /* the model's own state (model_config.h) */
} FmuState;

typedef struct ModelWork ModelWork;   /* the model's scratch memory, allocated once, never serialised */

#define RESOURCE_PATH_BYTES 4096

typedef struct {
    FmuState s;
    FmuState scratch;      /* a deserialised state under validation */
    ModelWork *work;
    fmi2CallbackFunctions cb;
    int logging;
    char name[128];
    char resources[RESOURCE_PATH_BYTES];   /* the FMU's resources/ folder as a file path, "" if none was given */
} Instance;

/* Logging through the environment's callback: errors and warnings always, the rest with debug logging on. */
void fmu_log(const Instance *inst, fmi2Status status, const char *format, ...);

/* x limited to [lo, hi]. */
static inline double fmu_clip(double x, double lo, double hi) { return x < lo ? lo : (x > hi ? hi : x); }

/* For a model discretised at its sample time [s] (a fixed-step FMU): 1 when doStep's h equals it to 1e-9
 * relative; otherwise 0 after logging "doStep(t, h): <model> runs only at its sample time ...". */
int fmu_fixed_step(const Instance *inst, double t, double h, double sample_time, const char *model);

/* Zero the model's own state and outputs r[first_output .. first_output + n_outputs - 1], the start of a run
 * for a model whose outputs are zero until its first step. */
void fmu_reset_model(Instance *inst, int first_output, int n_outputs);

/* A ModelWork allocated in one block through the environment's allocator, and its release (inst->work = NULL). */
ModelWork *fmu_alloc_work(Instance *inst, size_t size);
void fmu_free_work(Instance *inst);

/* Model hooks. Each returns fmi2OK or logs the reason and returns fmi2Error. model_alloc_work runs in
 * fmi2Instantiate (inst->resources is set) and returns NULL after logging why (out of memory, a missing or
 * malformed resource file). */
ModelWork *model_alloc_work(Instance *inst);
void model_free_work(Instance *inst);
fmi2Status model_exit_initialization(Instance *inst);     /* parameters -> initial state and outputs */
fmi2Status model_do_step(Instance *inst, double t, double h);

#endif
