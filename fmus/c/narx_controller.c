/* The NARX controller (controllers/narx/controller.py, adaptation off) as an FMI 2.0 co-simulation FMU
 * (scaffold: flexsat_fmi2.c). The trained network is read at instantiation from resources/narx_model.bin
 * (controllers/narx/plain_format.py, docs/narx.md "Plain weight format"); no recompilation for a new model.
 *
 * doStep(t, h), h = the sample time, samples the measurements at t and outputs the command held over [t, t + h):
 *   lags      y(t), ..., y(t-dy+1) (the first measurement fills all of them), S(t-1), ..., S(t-ds+1)
 *   network   z_y(k+1) = W2 act(W1 phi(k) + b1) + b2, phi(k) = [z_y(k), ..., z_y(k-dy+1), z_S(k), ...,
 *             z_S(k-ds+1)], z_y = (y - mean_y) / std_y, z_S = (S - mean_S) / std_S, act = ReLU or tanh
 *   inverse   S(t) = argmin_{v_min <= S <= v_max} sum_{h=1..H} ||y_hat(t+h | S)||^2 + lambda ||S / S_max||^2
 *                    + lambda_d ||(S - S(t-1)) / S_max||^2,  S held over the horizon H, y_hat the network run
 *             in free-run mode; Gauss-Newton from S(t-1) (NARX_ITERATIONS iterations), each a bounded linear
 *             least-squares problem (box_lsq.c, the BVLS of SciPy's lsq_linear) and up to NARX_BACKTRACKS
 *             halvings towards the current iterate until the objective falls (else stop); y_hat and dy_hat/dS
 *             from one rollout with forward sensitivities: narx_inverse of controllers/narx/narx_network.c, the
 *             code the Python inverse runs too (controllers/narx/native.py)
 *   wheels    the attitude PD of controllers/pd.py with its PZT gains zero: the generated pd_law.c
 *   command   saturated to the voltage and torque limits; S(t) enters the input lags.
 *   NND       with resources/narx_nnd.bin: the discriminator's forward pass (nnd.py) on the window of the last
 *             m + H_c pairs every check_interval samples, into the local variable nnd_probability; no update
 *             follows (online adaptation is the Python FMU's)
 * Outputs are zero until the first step. The work memory is allocated once, at instantiation, for the largest
 * horizon (NARX_MAX_HORIZON): a step allocates nothing. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "flexsat_fmi2.h"
#include "narx_network.h"
#include "plain_arrays.h"

struct ModelWork {
    NarxNetwork net;         /* the network, its normalisation and the inverse's scratch (narx_network.h) */
    double *block;           /* the network's arrays and its scratch live in this one allocation */
    int has_nnd, window, check_interval, d_hidden;                    /* the discriminator, if given */
    double *f_mean, *f_std, *d_w1, *d_b1, *d_w2, d_b2, *free, *zs_window, *features;
    double *nnd_block;
    double pd_gains[5], pd_min[NPZT + 3], pd_max[NPZT + 3], pd_command[NPZT + 3], pd_has_prev, pd_h;
    const double *pd_arg[16];
    double *pd_res[16];
    casadi_int_t *pd_iw;
    double *pd_w;
};


static void join_path(const Instance *inst, const char *file, char *path, size_t size) {
    const size_t n = strlen(inst->resources);
    const int slash = n > 0 && (inst->resources[n - 1] == '/' || inst->resources[n - 1] == '\\');
    snprintf(path, size, "%s%s%s", inst->resources, slash ? "" : "/", file);
}

/* --- loading ------------------------------------------------------------------------------------------- */
static int take_vector(const PlainFile *f, const char *name, long n, double *out, int positive, char *error) {
    const long shape[1] = {n};
    const PlainArray *a = plain_array(f, name, PLAIN_FLOAT64, 1, shape, error);
    long k;
    if (!a) return 0;
    for (k = 0; k < n; k++) {
        out[k] = plain_float64(a, (size_t)k);
        if (!isfinite(out[k]) || (positive && !(out[k] > 0.0))) {
            snprintf(error, PLAIN_ERROR_BYTES, "array %s: element %ld is %g (expected finite%s)", name, k, out[k],
                     positive ? " and positive" : "");
            return 0;
        }
    }
    return 1;
}

static int take_matrix(const PlainFile *f, const char *name, long rows, long cols, double *out, char *error) {
    const long shape[2] = {rows, cols};
    const PlainArray *a = plain_array(f, name, PLAIN_FLOAT64, 2, shape, error);
    size_t k;
    if (!a) return 0;
    for (k = 0; k < a->count; k++) {
        out[k] = plain_float64(a, k);
        if (!isfinite(out[k])) {
            snprintf(error, PLAIN_ERROR_BYTES, "array %s: element %u is not finite", name, (unsigned)k);
            return 0;
        }
    }
    return 1;
}

static int take_integer(const PlainFile *f, const char *name, int lo, int hi, int *out, char *error) {
    const long shape[1] = {1};
    const PlainArray *a = plain_array(f, name, PLAIN_INT32, 1, shape, error);
    if (!a) return 0;
    *out = (int)plain_int32(a, 0);
    if (*out < lo || *out > hi) {
        snprintf(error, PLAIN_ERROR_BYTES, "%s = %d is outside [%d, %d]", name, *out, lo, hi);
        return 0;
    }
    return 1;
}

/* Shapes of the network in `f` (checked against this FMU's NPZT sensors and voltages and the limits). */
static int read_shapes(const PlainFile *f, ModelWork *w, char *error) {
    const long any[2] = {-1, -1};
    const PlainArray *hidden;
    if (strcmp(f->kind, "narx") != 0) {
        snprintf(error, PLAIN_ERROR_BYTES, "holds a \"%s\", not a NARX network (kind \"narx\")", f->kind);
        return 0;
    }
    if (!take_integer(f, "output_lags", 1, NARX_MAX_LAGS, &w->net.dy, error)) return 0;
    if (!take_integer(f, "input_lags", 1, NARX_MAX_LAGS, &w->net.ds, error)) return 0;
    if (!take_integer(f, "activation", 0, 1, &w->net.tanh_activation, error)) return 0;
    if (!(hidden = plain_array(f, "hidden.weight", PLAIN_FLOAT64, 2, any, error))) return 0;
    w->net.n_y = w->net.n_s = NPZT;
    w->net.n_in = w->net.dy * w->net.n_y + w->net.ds * w->net.n_s;
    w->net.hidden = (int)hidden->dims[0];
    if (w->net.hidden < 1 || w->net.hidden > NARX_MAX_HIDDEN) {
        snprintf(error, PLAIN_ERROR_BYTES, "%d hidden neurons, outside [1, %d]", w->net.hidden, NARX_MAX_HIDDEN);
        return 0;
    }
    if ((long)hidden->dims[1] != w->net.n_in) {
        snprintf(error, PLAIN_ERROR_BYTES, "hidden.weight has %u columns; output_lags %d x %d sensors + "
                 "input_lags %d x %d voltages need %d", (unsigned)hidden->dims[1], w->net.dy, NPZT, w->net.ds, NPZT,
                 w->net.n_in);
        return 0;
    }
    return 1;
}

/* The network's arrays and the inverse's scratch for the largest horizon, carved out of one allocation. */
static int allocate_arrays(Instance *inst, ModelWork *w) {
    NarxNetwork *net = &w->net;
    const size_t n = (size_t)net->n_s, ny = (size_t)net->n_y, hidden = (size_t)net->hidden;
    const size_t sizes[] = {ny, ny, n, n, hidden * (size_t)net->n_in, hidden, ny * hidden, ny};
    double **targets[] = {&net->y_mean, &net->y_std, &net->s_mean, &net->s_std, &net->w1, &net->b1, &net->w2,
                          &net->b2};
    size_t total = narx_scratch_doubles(net, NARX_MAX_HORIZON), k;
    double *p;
    casadi_int_t n_arg, n_res, n_iw, n_w;
    pd_law_work(&n_arg, &n_res, &n_iw, &n_w);
    if (n_arg > 16 || n_res > 16) return 0;
    w->pd_iw = (casadi_int_t *)inst->cb.allocateMemory((size_t)n_iw + 1, sizeof(casadi_int_t));
    w->pd_w = (double *)inst->cb.allocateMemory((size_t)n_w + 1, sizeof(double));
    if (!w->pd_iw || !w->pd_w) return 0;
    for (k = 0; k < sizeof sizes / sizeof sizes[0]; k++) total += sizes[k];
    w->block = (double *)inst->cb.allocateMemory(total, sizeof(double));
    net->lsq_int = (int *)inst->cb.allocateMemory(3 * n, sizeof(int));
    if (!w->block || !net->lsq_int) return 0;
    for (p = w->block, k = 0; k < sizeof sizes / sizeof sizes[0]; p += sizes[k], k++) *targets[k] = p;
    narx_carve_scratch(net, NARX_MAX_HORIZON, p);
    return 1;
}

static int read_network(const PlainFile *f, ModelWork *w, char *error) {
    NarxNetwork *net = &w->net;
    return take_vector(f, "y_mean", net->n_y, net->y_mean, 0, error)
        && take_vector(f, "y_std", net->n_y, net->y_std, 1, error)
        && take_vector(f, "s_mean", net->n_s, net->s_mean, 0, error)
        && take_vector(f, "s_std", net->n_s, net->s_std, 1, error)
        && take_matrix(f, "hidden.weight", net->hidden, net->n_in, net->w1, error)
        && take_vector(f, "hidden.bias", net->hidden, net->b1, 0, error)
        && take_matrix(f, "out.weight", net->n_y, net->hidden, net->w2, error)
        && take_vector(f, "out.bias", net->n_y, net->b2, 0, error);
}

/* resources/narx_nnd.bin, if present (else has_nnd = 0): the discriminator and the window it needs. */
static int read_discriminator(Instance *inst, ModelWork *w, const char *path, char *error) {
    const long any[2] = {-1, 2L * NPZT};
    unsigned char *bytes = NULL;
    size_t size = 0;
    PlainFile f;
    const PlainArray *hidden;
    FILE *probe = fopen(path, "rb");
    int ok, check_horizon = 0;
    if (!probe) return 1;                            /* no discriminator: nnd_probability stays 0 */
    fclose(probe);
    ok = plain_read_file(path, inst->cb.allocateMemory, &bytes, &size, error) && plain_parse(bytes, size, &f, error);
    if (ok && strcmp(f.kind, "nnd") != 0) {
        snprintf(error, PLAIN_ERROR_BYTES, "holds a \"%s\", not a discriminator (kind \"nnd\")", f.kind);
        ok = 0;
    }
    ok = ok && take_integer(&f, "check_horizon", 2, NARX_MAX_CHECK, &check_horizon, error)
         && take_integer(&f, "check_interval", 1, 1000000, &w->check_interval, error)
         && (hidden = plain_array(&f, "hidden.weight", PLAIN_FLOAT64, 2, any, error)) != NULL;
    if (ok) {
        const int lag = w->net.dy > w->net.ds ? w->net.dy : w->net.ds;
        const size_t ny = (size_t)w->net.n_y, L = (size_t)(lag + check_horizon);
        w->d_hidden = (int)hidden->dims[0];
        w->window = (int)L;
        if (w->d_hidden < 1 || w->d_hidden > NARX_MAX_HIDDEN) {
            snprintf(error, PLAIN_ERROR_BYTES, "%d hidden neurons, outside [1, %d]", w->d_hidden, NARX_MAX_HIDDEN);
            ok = 0;
        } else {
            const size_t dh = (size_t)w->d_hidden;
            w->nnd_block = (double *)inst->cb.allocateMemory(2 * 2 * ny + dh * 2 * ny + 2 * dh + L * ny
                                                             + L * (size_t)w->net.n_s + 2 * ny, sizeof(double));
            if (!w->nnd_block) {
                snprintf(error, PLAIN_ERROR_BYTES, "out of memory for the discriminator");
                ok = 0;
            } else {
                w->f_mean = w->nnd_block;
                w->f_std = w->f_mean + 2 * ny;
                w->d_w1 = w->f_std + 2 * ny;
                w->d_b1 = w->d_w1 + dh * 2 * ny;
                w->d_w2 = w->d_b1 + dh;
                w->free = w->d_w2 + dh;
                w->zs_window = w->free + L * ny;
                w->features = w->zs_window + L * (size_t)w->net.n_s;
                ok = take_vector(&f, "feature_mean", 2 * w->net.n_y, w->f_mean, 0, error)
                     && take_vector(&f, "feature_std", 2 * w->net.n_y, w->f_std, 1, error)
                     && take_matrix(&f, "hidden.weight", w->d_hidden, 2 * w->net.n_y, w->d_w1, error)
                     && take_vector(&f, "hidden.bias", w->d_hidden, w->d_b1, 0, error)
                     && take_matrix(&f, "out.weight", 1, w->d_hidden, w->d_w2, error)
                     && take_vector(&f, "out.bias", 1, &w->d_b2, 0, error);
            }
        }
    }
    if (bytes) inst->cb.freeMemory(bytes);
    w->has_nnd = ok;
    return ok;
}

static void free_work(Instance *inst, ModelWork *w) {
    if (!w) return;
    if (w->block) inst->cb.freeMemory(w->block);
    if (w->net.lsq_int) inst->cb.freeMemory(w->net.lsq_int);
    if (w->nnd_block) inst->cb.freeMemory(w->nnd_block);
    if (w->pd_iw) inst->cb.freeMemory(w->pd_iw);
    if (w->pd_w) inst->cb.freeMemory(w->pd_w);
    inst->cb.freeMemory(w);
}

ModelWork *model_alloc_work(Instance *inst) {
    char path[RESOURCE_PATH_BYTES + 64], error[PLAIN_ERROR_BYTES];
    unsigned char *bytes = NULL;
    size_t size = 0;
    PlainFile file;
    ModelWork *w;
    int ok;
    if (!inst->resources[0]) {
        fmu_log(inst, fmi2Error, "fmi2Instantiate: no resource location given: %s reads its trained network from "
                "resources/%s", MODEL_IDENTIFIER_STRING, NARX_MODEL_FILE);
        return NULL;
    }
    join_path(inst, NARX_MODEL_FILE, path, sizeof path);
    w = (ModelWork *)inst->cb.allocateMemory(1, sizeof(ModelWork));
    if (!w) return NULL;
    memset(w, 0, sizeof *w);
    ok = plain_read_file(path, inst->cb.allocateMemory, &bytes, &size, error) && plain_parse(bytes, size, &file, error)
         && read_shapes(&file, w, error);
    if (ok && !allocate_arrays(inst, w)) {
        snprintf(error, sizeof error, "out of memory for the network");
        ok = 0;
    }
    if (ok) ok = read_network(&file, w, error);
    if (bytes) inst->cb.freeMemory(bytes);
    if (ok) {
        join_path(inst, NARX_NND_FILE, path, sizeof path);
        ok = read_discriminator(inst, w, path, error);
    }
    if (!ok) {
        fmu_log(inst, fmi2Error, "fmi2Instantiate: %s: %s (written by controllers/narx/plain_format.py; "
                "docs/narx.md, \"Plain weight format\")", path, error);
        free_work(inst, w);
        return NULL;
    }
    return w;
}

void model_free_work(Instance *inst) {
    free_work(inst, inst->work);
    inst->work = NULL;
}

/* --- the discriminator (nnd.py, forward pass only) ------------------------------------------------------- */
/* p = sigmoid(V2 tanh(V1 fn + c1) + c2), fn = (f - mean_f) / std_f, from the window of the last m + H_c pairs:
 * f = [log10 mean_k zr_k^2 + 1e-12 (per sensor), log10 mean_k z_y,k^2 + 1e-12], zr = (y - y_free) / std_y with
 * y_free the network's free run over the window from its first m measured outputs, driven by the applied S. */
static double discriminator(ModelWork *w, const ModelState *m) {
    const int ny = w->net.n_y, n = w->net.n_s, L = w->window, lag = w->net.dy > w->net.ds ? w->net.dy : w->net.ds;
    int i, j, k, o;
    double x;
    for (k = 0; k < L; k++)
        for (i = 0; i < ny; i++)
            w->free[k * ny + i] = (m->nnd_y[k * NPZT + i] - w->net.y_mean[i]) / w->net.y_std[i];
    for (k = 0; k < L; k++)
        for (i = 0; i < n; i++)
            w->zs_window[k * n + i] = (m->nnd_s[k * NPZT + i] - w->net.s_mean[i]) / w->net.s_std[i];
    for (k = lag - 1; k < L - 1; k++) {             /* free[k + 1] from free[k], ..., and S(k), ... */
        for (j = 0; j < w->net.dy; j++)
            memcpy(&w->net.phi[j * ny], &w->free[(k - j) * ny], sizeof(double) * (size_t)ny);
        for (j = 0; j < w->net.ds; j++)
            memcpy(&w->net.phi[w->net.dy * ny + j * n], &w->zs_window[(k - j) * n], sizeof(double) * (size_t)n);
        narx_hidden_layer(&w->net);
        for (o = 0; o < ny; o++) w->free[(k + 1) * ny + o] = narx_output(&w->net, o);
    }
    for (o = 0; o < ny; o++) {
        double r2 = 0.0, y2 = 0.0;
        for (k = lag; k < L; k++) {
            const double y = m->nnd_y[k * NPZT + o], free = w->free[k * ny + o] * w->net.y_std[o] + w->net.y_mean[o];
            const double zr = (y - free) / w->net.y_std[o], zy = (y - w->net.y_mean[o]) / w->net.y_std[o];
            r2 += zr * zr;
            y2 += zy * zy;
        }
        w->features[o] = log10(r2 / (L - lag) + 1e-12);
        w->features[ny + o] = log10(y2 / (L - lag) + 1e-12);
    }
    for (i = 0; i < 2 * ny; i++) w->features[i] = (w->features[i] - w->f_mean[i]) / w->f_std[i];
    x = w->d_b2;
    for (k = 0; k < w->d_hidden; k++) {
        double a = w->d_b1[k];
        for (i = 0; i < 2 * ny; i++) a += w->d_w1[k * 2 * ny + i] * w->features[i];
        x += w->d_w2[k] * tanh(a);
    }
    return 1.0 / (1.0 + exp(-x));
}

/* The pair (y(t), S(t-1)) into the window (row k: y(k) and the S(k) applied after it; the newest S unknown,
 * zero); every check_interval pairs once the window is full, the discriminator's probability. */
static void observe(Instance *inst, const double *y) {
    ModelWork *w = inst->work;
    ModelState *m = &inst->s.m;
    const size_t row = sizeof(double) * NPZT, L = (size_t)w->window;
    memcpy(&m->nnd_s[(L - 1) * NPZT], m->command, row);
    memmove(m->nnd_y, &m->nnd_y[NPZT], (L - 1) * row);
    memmove(m->nnd_s, &m->nnd_s[NPZT], (L - 1) * row);
    memcpy(&m->nnd_y[(L - 1) * NPZT], y, row);
    memset(&m->nnd_s[(L - 1) * NPZT], 0, row);
    if (m->nnd_count < 2147483647) m->nnd_count++;
    if (m->nnd_count >= w->window && m->nnd_count % w->check_interval == 0)
        inst->s.r[VR_NND_PROBABILITY] = discriminator(w, m);
}

/* --- FMI hooks ----------------------------------------------------------------------------------------- */
/* Settings a step relies on; a restored or deserialised state is checked too. */
static int settings_ok(Instance *inst, double *lo, double *hi) {
    const double *r = inst->s.r;
    const int H = inst->s.i[VR_HORIZON];
    int k;
    if (H < 1 || H > NARX_MAX_HORIZON) {
        fmu_log(inst, fmi2Error, "horizon = %d is outside [1, %d]", H, NARX_MAX_HORIZON);
        return 0;
    }
    if (!(r[VR_EFFORT_WEIGHT] >= 0.0) || !(r[VR_MOVE_WEIGHT] >= 0.0)) {
        fmu_log(inst, fmi2Error, "effort_weight and move_weight must be >= 0");
        return 0;
    }
    for (k = 0; k < NPZT; k++) {
        lo[k] = r[VR_VOLTAGE_MIN[k]];
        hi[k] = r[VR_VOLTAGE_MAX[k]];
        if (!(lo[k] < hi[k])) {
            fmu_log(inst, fmi2Error, "%s must be below %s", REAL_VARIABLES[VR_VOLTAGE_MIN[k]].name,
                    REAL_VARIABLES[VR_VOLTAGE_MAX[k]].name);
            return 0;
        }
    }
    return 1;
}

fmi2Status model_exit_initialization(Instance *inst) {
    double lo[NPZT], hi[NPZT];
    if (!settings_ok(inst, lo, hi)) return fmi2Error;
    fmu_reset_model(inst, VR_OUTPUT0, NPZT + 3);
    inst->s.r[VR_NND_PROBABILITY] = 0.0;
    return fmi2OK;
}

/* The attitude PD's command (pd_law, PZT gains zero) into w->pd_command; its sensor memory updated. */
static int attitude(Instance *inst, const double *lo, const double *hi) {
    ModelWork *w = inst->work;
    ModelState *m = &inst->s.m;
    const double gains[5] = {0.0, 0.0, NARX_ATTITUDE_KP, NARX_ATTITUDE_KD, NARX_DERIVATIVE_FILTER};
    double s_prev[NPZT], s_rate[NPZT];
    int k;
    memcpy(w->pd_gains, gains, sizeof gains);
    for (k = 0; k < NPZT; k++) {
        w->pd_min[k] = lo[k];
        w->pd_max[k] = hi[k];
    }
    for (k = NPZT; k < NPZT + 3; k++) {
        w->pd_min[k] = -inst->s.r[VR_TORQUE_MAX];
        w->pd_max[k] = inst->s.r[VR_TORQUE_MAX];
    }
    w->pd_has_prev = m->pd_has_prev ? 1.0 : 0.0;
    w->pd_h = NARX_SAMPLE_TIME;
    w->pd_arg[0] = &inst->s.r[VR_INPUT0];
    w->pd_arg[1] = m->pd_s_prev;
    w->pd_arg[2] = m->pd_s_rate;
    w->pd_arg[3] = &w->pd_has_prev;
    w->pd_arg[4] = w->pd_gains;
    w->pd_arg[5] = w->pd_min;
    w->pd_arg[6] = w->pd_max;
    w->pd_arg[7] = &w->pd_h;
    w->pd_res[0] = w->pd_command;
    w->pd_res[1] = s_prev;
    w->pd_res[2] = s_rate;
    if (pd_law(w->pd_arg, w->pd_res, w->pd_iw, w->pd_w, 0) != 0) return 0;
    memcpy(m->pd_s_prev, s_prev, sizeof s_prev);
    memcpy(m->pd_s_rate, s_rate, sizeof s_rate);
    m->pd_has_prev = 1;
    return 1;
}

fmi2Status model_do_step(Instance *inst, double t, double h) {
    ModelState *m = &inst->s.m;
    ModelWork *w = inst->work;
    double *r = inst->s.r;
    const double *s = &r[VR_INPUT0];
    double lo[NPZT], hi[NPZT], command[NPZT + 3];
    int k;
    if (!fmu_fixed_step(inst, t, h, NARX_SAMPLE_TIME, "the NARX model")) return fmi2Error;
    if (!settings_ok(inst, lo, hi)) return fmi2Error;
    if (!m->started) {
        for (k = 0; k < w->net.dy; k++) memcpy(&m->y_lags[k * NPZT], s, sizeof(double) * NPZT);
        m->started = 1;
    } else {
        memmove(&m->y_lags[NPZT], m->y_lags, sizeof(double) * (size_t)((w->net.dy - 1) * NPZT));
        memcpy(m->y_lags, s, sizeof(double) * NPZT);
    }
    if (w->has_nnd) observe(inst, s);
    if (!narx_inverse(&w->net, m->y_lags, m->s_past, m->command, inst->s.i[VR_HORIZON], lo, hi,
                      r[VR_EFFORT_WEIGHT], r[VR_MOVE_WEIGHT], NARX_ITERATIONS, NARX_BACKTRACKS)) {
        fmu_log(inst, fmi2Error, "doStep(%g, %g): the inverse's least-squares problem is rank deficient (set "
                "effort_weight > 0)", t, h);
        return fmi2Error;
    }
    if (!attitude(inst, lo, hi)) return fmi2Error;
    for (k = 0; k < NPZT; k++) command[k] = fmu_clip(w->net.S[k], lo[k], hi[k]);
    for (k = NPZT; k < NPZT + 3; k++) command[k] = fmu_clip(w->pd_command[k], -r[VR_TORQUE_MAX], r[VR_TORQUE_MAX]);
    for (k = 0; k < NPZT + 3; k++)
        if (!isfinite(command[k])) {
            fmu_log(inst, fmi2Error, "doStep(%g, %g): command %s is not finite", t, h,
                    REAL_VARIABLES[VR_OUTPUT0 + k].name);
            return fmi2Error;
        }
    if (w->net.ds > 1) {
        memmove(&m->s_past[NPZT], m->s_past, sizeof(double) * (size_t)((w->net.ds - 2) * NPZT));
        memcpy(m->s_past, command, sizeof(double) * NPZT);
    }
    memcpy(m->command, command, sizeof command);
    memcpy(&r[VR_OUTPUT0], command, sizeof command);
    return fmi2OK;
}
