/* The ROM plant as an FMI 2.0 co-simulation FMU (scaffold: flexsat_fmi2.c).
 *
 * doStep(t, h): the ETDRK4 integrator of plant/integrators.py in n = ceil(h / max_step) equal steps with the
 * inputs held (zero-order hold), the operators exp(A0 hs), phi_k(A0 hs) computed here (phi_functions.c) for
 * each new step size hs and kept; each step is the generated rom_step. A doStep that would need more than
 * MAX_SUBSTEPS steps is refused. Outputs after the step: the generated
 * rom_outputs (PZT sensors S W + D_r V_held, quaternion, body rate, tip deflections, modal coordinates), then, if
 * `noise` is on, the measurement noise of plant/rom_plant.py MeasurementModel in the same draw order:
 *     sensor_j += sigma_pzt n_j;   q <- q (x) dq(sigma_att n),  dq(theta) = (cos(|theta|/2), sin(|theta|/2) theta/|theta|);
 *     omega += sigma_rate n,       n ~ N(0, 1) from flexsat_random.c.
 * No allocation after fmi2Instantiate.
 */
#include <math.h>
#include <string.h>

#include "flexsat_fmi2.h"
#include "phi_functions.h"

#define NOPS (7 * NX * NX)      /* [A0, E, E_half, half_phi1, f1, f2, f3], column-major (integrators.py) */
#define BLOCK(k) ((k) * NX * NX)
#define MAX_SUBSTEPS 100000     /* a longer doStep is refused (1000 s of simulated time at the default step) */

struct ModelWork {
    double ops[NOPS];
    double step_size;                         /* hs the operators hold, 0: none yet */
    double phi[4][NX * NX], phi_half[4][NX * NX];
    double expm_work[3 * 16 * NX * NX];
    double x_next[NX];
    double y[NY];
    const double *step_arg[64];
    double *step_res[64];
    const double *out_arg[64];
    double *out_res[64];
    casadi_int_t *iw;
    double *w;
};

static void *allocate(Instance *inst, size_t n, size_t size) { return inst->cb.allocateMemory(n, size); }

ModelWork *model_alloc_work(Instance *inst) {
    casadi_int_t sizes[2][4];
    ModelWork *work;
    size_t n_iw, n_w;
    rom_step_work(&sizes[0][0], &sizes[0][1], &sizes[0][2], &sizes[0][3]);
    rom_outputs_work(&sizes[1][0], &sizes[1][1], &sizes[1][2], &sizes[1][3]);
    if (sizes[0][0] > 64 || sizes[0][1] > 64 || sizes[1][0] > 64 || sizes[1][1] > 64) return NULL;
    work = (ModelWork *)allocate(inst, 1, sizeof(ModelWork));
    if (!work) return NULL;
    n_iw = (size_t)(sizes[0][2] > sizes[1][2] ? sizes[0][2] : sizes[1][2]) + 1;
    n_w = (size_t)(sizes[0][3] > sizes[1][3] ? sizes[0][3] : sizes[1][3]) + 1;
    work->iw = (casadi_int_t *)allocate(inst, n_iw, sizeof(casadi_int_t));
    work->w = (double *)allocate(inst, n_w, sizeof(double));
    if (!work->iw || !work->w) {
        if (work->iw) inst->cb.freeMemory(work->iw);
        if (work->w) inst->cb.freeMemory(work->w);
        inst->cb.freeMemory(work);
        return NULL;
    }
    memcpy(work->ops, ROM_A0, sizeof(double) * NX * NX);
    return work;
}

void model_free_work(Instance *inst) {
    if (!inst->work) return;
    inst->cb.freeMemory(inst->work->iw);
    inst->cb.freeMemory(inst->work->w);
    inst->cb.freeMemory(inst->work);
    inst->work = NULL;
}

/* The ETDRK4 operators for step size h (ETDRK4Operators.build in plant/integrators.py). */
static int build_operators(ModelWork *wk, double h) {
    double Z[NX * NX];
    int k;
    for (k = 0; k < NX * NX; k++) Z[k] = ROM_A0[k] * h;
    if (phi_functions(NX, Z, wk->phi[0], wk->phi[1], wk->phi[2], wk->phi[3], wk->expm_work)) return -1;
    for (k = 0; k < NX * NX; k++) Z[k] = ROM_A0[k] * (0.5 * h);
    if (phi_functions(NX, Z, wk->phi_half[0], wk->phi_half[1], wk->phi_half[2], wk->phi_half[3], wk->expm_work))
        return -1;
    for (k = 0; k < NX * NX; k++) {
        const double p1 = wk->phi[1][k], p2 = wk->phi[2][k], p3 = wk->phi[3][k];
        wk->ops[BLOCK(1) + k] = wk->phi[0][k];
        wk->ops[BLOCK(2) + k] = wk->phi_half[0][k];
        wk->ops[BLOCK(3) + k] = 0.5 * h * wk->phi_half[1][k];
        wk->ops[BLOCK(4) + k] = h * (p1 - 3.0 * p2 + 4.0 * p3);
        wk->ops[BLOCK(5) + k] = h * (p2 - 2.0 * p3);
        wk->ops[BLOCK(6) + k] = h * (4.0 * p3 - p2);
    }
    wk->step_size = h;
    return 0;
}

static void quaternion_multiply(const double *a, const double *b, double *out) {
    out[0] = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3];
    out[1] = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2];
    out[2] = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1];
    out[3] = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0];
}

static void rotation_vector_quaternion(const double *theta, double *q) {
    const double angle = sqrt(theta[0] * theta[0] + theta[1] * theta[1] + theta[2] * theta[2]);
    int k;
    if (angle < 1e-12) {
        const double norm = sqrt(1.0 + 0.25 * angle * angle);
        q[0] = 1.0 / norm;
        for (k = 0; k < 3; k++) q[k + 1] = 0.5 * theta[k] / norm;
    } else {
        q[0] = cos(0.5 * angle);
        for (k = 0; k < 3; k++) q[k + 1] = sin(0.5 * angle) * theta[k] / angle;
    }
}

/* Outputs of the current state into the variable store, with noise if enabled; an error names a non-finite one. */
static fmi2Status compute_outputs(Instance *inst) {
    ModelWork *wk = inst->work;
    ModelState *m = &inst->s.m;
    double *y = &inst->s.r[VR_OUTPUT0];
    int k;
    wk->out_arg[0] = m->x;
    wk->out_arg[1] = m->v_held;
    wk->out_arg[2] = ROM_P;
    wk->out_res[0] = y;
    rom_outputs(wk->out_arg, wk->out_res, wk->iw, wk->w, 0);
    if (inst->s.b[BVR_NOISE]) {
        double theta[3], dq[4], q[4];
        const double s_att = inst->s.r[VR_ATTITUDE_NOISE_STD], s_rate = inst->s.r[VR_RATE_NOISE_STD];
        for (k = 0; k < NPZT; k++) y[k] += inst->s.r[VR_PZT_NOISE_STD] * normal_draw(&m->noise);
        for (k = 0; k < 3; k++) theta[k] = s_att * normal_draw(&m->noise);
        rotation_vector_quaternion(theta, dq);
        quaternion_multiply(&y[NPZT], dq, q);
        memcpy(&y[NPZT], q, sizeof q);
        for (k = 0; k < 3; k++) y[NPZT + 4 + k] += s_rate * normal_draw(&m->noise);
    }
    for (k = 0; k < NY; k++)
        if (!isfinite(y[k])) {
            fmu_log(inst, fmi2Error, "output %s is not finite (noise standard deviations of %g, %g, %g)",
                    REAL_VARIABLES[VR_OUTPUT0 + k].name, inst->s.r[VR_PZT_NOISE_STD],
                    inst->s.r[VR_ATTITUDE_NOISE_STD], inst->s.r[VR_RATE_NOISE_STD]);
            return fmi2Error;
        }
    return fmi2OK;
}

fmi2Status model_exit_initialization(Instance *inst) {
    ModelState *m = &inst->s.m;
    const double *x0 = &inst->s.r[VR_X0];
    double norm = 0.0;
    int k;
    for (k = 0; k < 4; k++) norm += x0[3 + k] * x0[3 + k];
    if (!(norm > 1e-24)) {
        fmu_log(inst, fmi2Error, "the initial quaternion initial.hub.q0..q3 is zero: it must be a rotation");
        return fmi2Error;
    }
    memcpy(m->x, x0, sizeof m->x);
    for (k = 0; k < 4; k++) m->x[3 + k] /= sqrt(norm);
    memset(m->v_held, 0, sizeof m->v_held);
    normal_seed(&m->noise, (uint64_t)(int64_t)inst->s.i[IVR_SEED]);
    return compute_outputs(inst);
}

fmi2Status model_do_step(Instance *inst, double t, double h) {
    ModelWork *wk = inst->work;
    ModelState *m = &inst->s.m;
    const double *u = &inst->s.r[VR_INPUT0], *d = &inst->s.r[VR_INPUT0 + NU];
    const double max_step = inst->s.r[VR_MAX_STEP];
    const double substeps = ceil(h / max_step - 1e-9);
    int n, j, k;
    double hs;
    if (!(max_step > 0.0) || !(substeps <= MAX_SUBSTEPS)) {
        fmu_log(inst, fmi2Error, "doStep(%g, %g): more than %d integrator steps of max_step = %g in one "
                "communication step", t, h, MAX_SUBSTEPS, max_step);
        return fmi2Error;
    }
    n = substeps < 1.0 ? 1 : (int)substeps;
    hs = h / n;
    if (hs != wk->step_size && build_operators(wk, hs)) {
        fmu_log(inst, fmi2Error, "doStep(%g, %g): the integrator operators are not finite", t, h);
        return fmi2Error;
    }
    wk->step_arg[0] = m->x;
    wk->step_arg[1] = u;
    wk->step_arg[2] = d;
    wk->step_arg[3] = ROM_P;
    wk->step_arg[4] = wk->ops;
    wk->step_res[0] = wk->x_next;
    for (j = 0; j < n; j++) {
        rom_step(wk->step_arg, wk->step_res, wk->iw, wk->w, 0);
        for (k = 0; k < NX; k++)
            if (!isfinite(wk->x_next[k])) {
                fmu_log(inst, fmi2Error, "doStep(%g, %g): the ROM state became non-finite", t, h);
                return fmi2Error;
            }
        memcpy(m->x, wk->x_next, sizeof m->x);
    }
    memcpy(m->v_held, u, sizeof m->v_held);
    return compute_outputs(inst);
}
