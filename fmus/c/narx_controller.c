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
 *             from one rollout with forward sensitivities, as inverse.py (NARXInverse.response):
 *             dz(k+1)/dS = W2 diag(act'(a(k))) W1 dphi(k)/dS, act' = [a > 0] (ReLU) or 1 - tanh^2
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

#include "box_lsq.h"
#include "flexsat_fmi2.h"
#include "plain_arrays.h"

struct ModelWork {
    int n_y, n_s, dy, ds, hidden, n_in, tanh_activation;
    double *y_mean, *y_std, *s_mean, *s_std, *w1, *b1, *w2, *b2;      /* the network and its normalisation */
    double *zy, *zs_past, *zs_now, *ylist, *phi, *act, *slope;        /* rollout scratch */
    double *sens, *d_a, *dz;                                          /* its sensitivities to S */
    double *G, *Gc, *y0, *yc, *A, *b, *S, *cand, *reg, *move, *lsq;   /* inverse scratch */
    int *lsq_int;
    double *block;           /* every array above lives in this one allocation */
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
    if (!take_integer(f, "output_lags", 1, NARX_MAX_LAGS, &w->dy, error)) return 0;
    if (!take_integer(f, "input_lags", 1, NARX_MAX_LAGS, &w->ds, error)) return 0;
    if (!take_integer(f, "activation", 0, 1, &w->tanh_activation, error)) return 0;
    if (!(hidden = plain_array(f, "hidden.weight", PLAIN_FLOAT64, 2, any, error))) return 0;
    w->n_y = w->n_s = NPZT;
    w->n_in = w->dy * w->n_y + w->ds * w->n_s;
    w->hidden = (int)hidden->dims[0];
    if (w->hidden < 1 || w->hidden > NARX_MAX_HIDDEN) {
        snprintf(error, PLAIN_ERROR_BYTES, "%d hidden neurons, outside [1, %d]", w->hidden, NARX_MAX_HIDDEN);
        return 0;
    }
    if ((long)hidden->dims[1] != w->n_in) {
        snprintf(error, PLAIN_ERROR_BYTES, "hidden.weight has %u columns; output_lags %d x %d sensors + "
                 "input_lags %d x %d voltages need %d", (unsigned)hidden->dims[1], w->dy, NPZT, w->ds, NPZT,
                 w->n_in);
        return 0;
    }
    return 1;
}

/* Carves every array of the work memory out of one allocation. */
static int allocate_arrays(Instance *inst, ModelWork *w) {
    const int n = w->n_s, ny = w->n_y, H = NARX_MAX_HORIZON, rows = NARX_MAX_HORIZON * NPZT + 2 * NPZT;
    const size_t sizes[] = {
        (size_t)ny, (size_t)ny, (size_t)n, (size_t)n, (size_t)w->hidden * w->n_in, (size_t)w->hidden,
        (size_t)ny * w->hidden, (size_t)ny,
        (size_t)w->dy * ny, (size_t)NARX_MAX_LAGS * n, (size_t)n, (size_t)w->dy * ny, (size_t)w->n_in,
        (size_t)w->hidden, (size_t)w->hidden,
        (size_t)w->dy * ny * n, (size_t)w->hidden * n, (size_t)ny * n,
        (size_t)H * ny * n, (size_t)H * ny * n, (size_t)H * ny, (size_t)H * ny, (size_t)rows * n, (size_t)rows,
        (size_t)n, (size_t)n, (size_t)n, (size_t)n, (size_t)box_lsq_doubles(rows, n)};
    double **targets[] = {&w->y_mean, &w->y_std, &w->s_mean, &w->s_std, &w->w1, &w->b1, &w->w2, &w->b2,
                          &w->zy, &w->zs_past, &w->zs_now, &w->ylist, &w->phi, &w->act, &w->slope,
                          &w->sens, &w->d_a, &w->dz,
                          &w->G, &w->Gc, &w->y0, &w->yc, &w->A, &w->b, &w->S, &w->cand, &w->reg, &w->move,
                          &w->lsq};
    size_t total = 0, k;
    double *p;
    casadi_int_t n_arg, n_res, n_iw, n_w;
    pd_law_work(&n_arg, &n_res, &n_iw, &n_w);
    if (n_arg > 16 || n_res > 16) return 0;
    w->pd_iw = (casadi_int_t *)inst->cb.allocateMemory((size_t)n_iw + 1, sizeof(casadi_int_t));
    w->pd_w = (double *)inst->cb.allocateMemory((size_t)n_w + 1, sizeof(double));
    if (!w->pd_iw || !w->pd_w) return 0;
    if (sizeof sizes / sizeof sizes[0] != sizeof targets / sizeof targets[0]) return 0;
    for (k = 0; k < sizeof sizes / sizeof sizes[0]; k++) total += sizes[k];
    w->block = (double *)inst->cb.allocateMemory(total, sizeof(double));
    w->lsq_int = (int *)inst->cb.allocateMemory(3 * (size_t)n, sizeof(int));
    if (!w->block || !w->lsq_int) return 0;
    for (p = w->block, k = 0; k < sizeof sizes / sizeof sizes[0]; p += sizes[k], k++) *targets[k] = p;
    return 1;
}

static int read_network(const PlainFile *f, ModelWork *w, char *error) {
    return take_vector(f, "y_mean", w->n_y, w->y_mean, 0, error) && take_vector(f, "y_std", w->n_y, w->y_std, 1, error)
        && take_vector(f, "s_mean", w->n_s, w->s_mean, 0, error) && take_vector(f, "s_std", w->n_s, w->s_std, 1, error)
        && take_matrix(f, "hidden.weight", w->hidden, w->n_in, w->w1, error)
        && take_vector(f, "hidden.bias", w->hidden, w->b1, 0, error)
        && take_matrix(f, "out.weight", w->n_y, w->hidden, w->w2, error)
        && take_vector(f, "out.bias", w->n_y, w->b2, 0, error);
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
        const size_t ny = (size_t)w->n_y, L = (size_t)((w->dy > w->ds ? w->dy : w->ds) + check_horizon);
        w->d_hidden = (int)hidden->dims[0];
        w->window = (int)L;
        if (w->d_hidden < 1 || w->d_hidden > NARX_MAX_HIDDEN) {
            snprintf(error, PLAIN_ERROR_BYTES, "%d hidden neurons, outside [1, %d]", w->d_hidden, NARX_MAX_HIDDEN);
            ok = 0;
        } else {
            const size_t dh = (size_t)w->d_hidden;
            w->nnd_block = (double *)inst->cb.allocateMemory(2 * 2 * ny + dh * 2 * ny + 2 * dh + L * ny
                                                             + L * (size_t)w->n_s + 2 * ny, sizeof(double));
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
                w->features = w->zs_window + L * (size_t)w->n_s;
                ok = take_vector(&f, "feature_mean", 2 * w->n_y, w->f_mean, 0, error)
                     && take_vector(&f, "feature_std", 2 * w->n_y, w->f_std, 1, error)
                     && take_matrix(&f, "hidden.weight", w->d_hidden, 2 * w->n_y, w->d_w1, error)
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
    if (w->lsq_int) inst->cb.freeMemory(w->lsq_int);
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

/* --- the network --------------------------------------------------------------------------------------- */
/* w->act = act(W1 phi + b1) and w->slope = act'(W1 phi + b1) for the regressors w->phi. */
static void hidden_layer(ModelWork *w) {
    int i, k;
    for (k = 0; k < w->hidden; k++) {
        const double *row = &w->w1[k * w->n_in];
        double a = 0.0;
        for (i = 0; i < w->n_in; i++) a += row[i] * w->phi[i];
        a += w->b1[k];
        if (w->tanh_activation) {
            w->act[k] = tanh(a);
            w->slope[k] = 1.0 - w->act[k] * w->act[k];
        } else {
            w->act[k] = a > 0.0 ? a : 0.0;
            w->slope[k] = a > 0.0 ? 1.0 : 0.0;
        }
    }
}

/* z_y(k+1)[o] = (W2 act + b2)[o] */
static double output(const ModelWork *w, int o) {
    const double *row = &w->w2[o * w->hidden];
    double a = 0.0;
    int k;
    for (k = 0; k < w->hidden; k++) a += row[k] * w->act[k];
    return a + w->b2[o];
}

/* Predicted outputs y[h n_y + o] [V], h = 0..H-1, for `command` [V] held over the horizon, and their derivatives
 * G[(h n_y + o) n_s + i] = dy/dS_i [V/V], from the normalised lags w->zy (newest first) and w->zs_past
 * (chronological, ds - 1 rows). */
static void response(ModelWork *w, const double *command, int H, double *y, double *G) {
    const int ny = w->n_y, n = w->n_s, dy = w->dy, ds = w->ds, n_lag = dy * ny;
    int h, i, j, k, o;
    for (i = 0; i < n; i++) w->zs_now[i] = (command[i] - w->s_mean[i]) / w->s_std[i];
    memcpy(w->ylist, w->zy, sizeof(double) * (size_t)n_lag);
    memset(w->sens, 0, sizeof(double) * (size_t)(n_lag * n));
    for (h = 0; h < H; h++) {
        memcpy(w->phi, w->ylist, sizeof(double) * (size_t)n_lag);
        for (j = 0; j < ds; j++)                     /* slot j holds S(t + h - j): held if h - j >= 0 */
            memcpy(&w->phi[n_lag + j * n], h - j >= 0 ? w->zs_now : &w->zs_past[(h + ds - 1 - j) * n],
                   sizeof(double) * (size_t)n);
        hidden_layer(w);
        for (k = 0; k < w->hidden; k++) {
            const double *row = &w->w1[k * w->n_in];
            for (i = 0; i < n; i++) {
                double d = 0.0, held = 0.0;
                for (j = 0; j < n_lag; j++) d += row[j] * w->sens[j * n + i];
                for (j = 0; j <= h && j < ds; j++) held += row[n_lag + j * n + i];
                w->d_a[k * n + i] = w->slope[k] * (d + held / w->s_std[i]);
            }
        }
        /* the new output and its sensitivity become the newest lag */
        memmove(&w->ylist[ny], w->ylist, sizeof(double) * (size_t)(n_lag - ny));
        memmove(&w->sens[ny * n], w->sens, sizeof(double) * (size_t)((n_lag - ny) * n));
        for (o = 0; o < ny; o++) {
            const double *row = &w->w2[o * w->hidden];
            w->ylist[o] = output(w, o);
            y[h * ny + o] = w->ylist[o] * w->y_std[o] + w->y_mean[o];
            for (i = 0; i < n; i++) {
                double d = 0.0;
                for (k = 0; k < w->hidden; k++) d += row[k] * w->d_a[k * n + i];
                w->sens[o * n + i] = d;
                G[(h * ny + o) * n + i] = d * w->y_std[o];
            }
        }
    }
}

/* --- the discriminator (nnd.py, forward pass only) ------------------------------------------------------- */
/* p = sigmoid(V2 tanh(V1 fn + c1) + c2), fn = (f - mean_f) / std_f, from the window of the last m + H_c pairs:
 * f = [log10 mean_k zr_k^2 + 1e-12 (per sensor), log10 mean_k z_y,k^2 + 1e-12], zr = (y - y_free) / std_y with
 * y_free the network's free run over the window from its first m measured outputs, driven by the applied S. */
static double discriminator(ModelWork *w, const ModelState *m) {
    const int ny = w->n_y, n = w->n_s, L = w->window, lag = w->dy > w->ds ? w->dy : w->ds;
    int i, j, k, o;
    double x;
    for (k = 0; k < L; k++)
        for (i = 0; i < ny; i++) w->free[k * ny + i] = (m->nnd_y[k * NPZT + i] - w->y_mean[i]) / w->y_std[i];
    for (k = 0; k < L; k++)
        for (i = 0; i < n; i++) w->zs_window[k * n + i] = (m->nnd_s[k * NPZT + i] - w->s_mean[i]) / w->s_std[i];
    for (k = lag - 1; k < L - 1; k++) {             /* free[k + 1] from free[k], ..., and S(k), ... */
        for (j = 0; j < w->dy; j++) memcpy(&w->phi[j * ny], &w->free[(k - j) * ny], sizeof(double) * (size_t)ny);
        for (j = 0; j < w->ds; j++)
            memcpy(&w->phi[w->dy * ny + j * n], &w->zs_window[(k - j) * n], sizeof(double) * (size_t)n);
        hidden_layer(w);
        for (o = 0; o < ny; o++) w->free[(k + 1) * ny + o] = output(w, o);
    }
    for (o = 0; o < ny; o++) {
        double r2 = 0.0, y2 = 0.0;
        for (k = lag; k < L; k++) {
            const double y = m->nnd_y[k * NPZT + o], free = w->free[k * ny + o] * w->y_std[o] + w->y_mean[o];
            const double zr = (y - free) / w->y_std[o], zy = (y - w->y_mean[o]) / w->y_std[o];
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

static double objective(const ModelWork *w, const double *S, const double *y, int rows, const double *prev) {
    double e = 0.0, effort = 0.0, move = 0.0;
    int k;
    for (k = 0; k < rows; k++) e += y[k] * y[k];
    for (k = 0; k < w->n_s; k++) {
        const double a = w->reg[k] * S[k], d = w->move[k] * (S[k] - prev[k]);
        effort += a * a;
        move += d * d;
    }
    return e + effort + move;
}

/* S(t) into w->S (inverse.py NARXInverse.command); 0 if a least-squares subproblem was rank deficient. */
static int inverse(ModelWork *w, const ModelState *m, int H, const double *lo, const double *hi,
                   double effort_weight, double move_weight) {
    const int n = w->n_s, ny = w->n_y, rows = H * ny, m_rows = rows + 2 * n;
    const double *prev = m->command;
    double cost, *swap;
    int i, j, r, iteration;
    for (j = 0; j < w->dy; j++)
        for (i = 0; i < ny; i++) w->zy[j * ny + i] = (m->y_lags[j * ny + i] - w->y_mean[i]) / w->y_std[i];
    for (j = 0; j < w->ds - 1; j++)                  /* chronological: row j is S(t-(ds-1-j)) */
        for (i = 0; i < n; i++)
            w->zs_past[j * n + i] = (m->s_past[(w->ds - 2 - j) * n + i] - w->s_mean[i]) / w->s_std[i];
    for (i = 0; i < n; i++) {
        const double s_max = fmax(fabs(lo[i]), fabs(hi[i]));
        w->reg[i] = sqrt(effort_weight) / s_max;
        w->move[i] = sqrt(move_weight) / s_max;
        w->S[i] = fmu_clip(prev[i], lo[i], hi[i]);
    }
    response(w, w->S, H, w->y0, w->G);
    cost = objective(w, w->S, w->y0, rows, prev);
    for (iteration = 0; iteration < NARX_ITERATIONS; iteration++) {
        int accepted = 0, halvings;
        double c_cost = 0.0;
        memset(w->A, 0, sizeof(double) * (size_t)m_rows * n);
        for (r = 0; r < rows; r++) {
            double gs = 0.0;
            for (i = 0; i < n; i++) {
                w->A[r * n + i] = w->G[r * n + i];
                gs += w->G[r * n + i] * w->S[i];
            }
            w->b[r] = gs - w->y0[r];
        }
        for (i = 0; i < n; i++) {
            w->A[(rows + i) * n + i] = w->reg[i];
            w->b[rows + i] = 0.0;
            w->A[(rows + n + i) * n + i] = w->move[i];
            w->b[rows + n + i] = w->move[i] * prev[i];
        }
        if (box_lsq(w->A, w->b, m_rows, n, lo, hi, w->cand, w->lsq, w->lsq_int) < 0) return 0;
        for (halvings = 0; halvings < NARX_BACKTRACKS; halvings++) {
            response(w, w->cand, H, w->yc, w->Gc);
            c_cost = objective(w, w->cand, w->yc, rows, prev);
            if (c_cost < cost) {
                accepted = 1;
                break;
            }
            for (i = 0; i < n; i++) w->cand[i] = 0.5 * (w->cand[i] + w->S[i]);
        }
        if (!accepted) break;
        memcpy(w->S, w->cand, sizeof(double) * (size_t)n);
        swap = w->y0; w->y0 = w->yc; w->yc = swap;
        swap = w->G; w->G = w->Gc; w->Gc = swap;
        cost = c_cost;
    }
    return 1;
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
        for (k = 0; k < w->dy; k++) memcpy(&m->y_lags[k * NPZT], s, sizeof(double) * NPZT);
        m->started = 1;
    } else {
        memmove(&m->y_lags[NPZT], m->y_lags, sizeof(double) * (size_t)((w->dy - 1) * NPZT));
        memcpy(m->y_lags, s, sizeof(double) * NPZT);
    }
    if (w->has_nnd) observe(inst, s);
    if (!inverse(w, m, inst->s.i[VR_HORIZON], lo, hi, r[VR_EFFORT_WEIGHT], r[VR_MOVE_WEIGHT])) {
        fmu_log(inst, fmi2Error, "doStep(%g, %g): the inverse's least-squares problem is rank deficient (set "
                "effort_weight > 0)", t, h);
        return fmi2Error;
    }
    if (!attitude(inst, lo, hi)) return fmi2Error;
    for (k = 0; k < NPZT; k++) command[k] = fmu_clip(w->S[k], lo[k], hi[k]);
    for (k = NPZT; k < NPZT + 3; k++) command[k] = fmu_clip(w->pd_command[k], -r[VR_TORQUE_MAX], r[VR_TORQUE_MAX]);
    for (k = 0; k < NPZT + 3; k++)
        if (!isfinite(command[k])) {
            fmu_log(inst, fmi2Error, "doStep(%g, %g): command %s is not finite", t, h,
                    REAL_VARIABLES[VR_OUTPUT0 + k].name);
            return fmi2Error;
        }
    if (w->ds > 1) {
        memmove(&m->s_past[NPZT], m->s_past, sizeof(double) * (size_t)((w->ds - 2) * NPZT));
        memcpy(m->s_past, command, sizeof(double) * NPZT);
    }
    memcpy(m->command, command, sizeof command);
    memcpy(&r[VR_OUTPUT0], command, sizeof command);
    return fmi2OK;
}
