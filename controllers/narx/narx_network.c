/* The NARX network's rollout with forward sensitivities and its inverse (narx_network.h), as
 * controllers/narx/inverse.py documents them:
 *
 *   y_hat and dy_hat/dS from one rollout of the command S held over the horizon,
 *       dz(k+1)/dS = W2 diag(act'(a(k))) W1 dphi(k)/dS,  act' = [a > 0] (ReLU) or 1 - tanh^2;
 *   Gauss-Newton: min ||[G; diag(reg); diag(move)] S - [G S_k - y_hat; 0; move prev]||^2 within the box
 *       (box_lsq.c, the BVLS of SciPy's lsq_linear), then backtracking halvings towards S_k while the true
 *       objective does not fall.
 * No allocation: the caller passes the scratch memory. */
#include <math.h>
#include <string.h>

#include "box_lsq.h"
#include "narx_network.h"

static double clip(double x, double lo, double hi) { return x < lo ? lo : (x > hi ? hi : x); }

/* Sizes of the scratch arrays, in the order of NarxNetwork's fields zy .. lsq. */
static void scratch_sizes(const NarxNetwork *w, int H, unsigned long *sizes) {
    const unsigned long n = (unsigned long)w->n_s, ny = (unsigned long)w->n_y, h = (unsigned long)H;
    const unsigned long rows = h * ny + 2 * n, dyny = (unsigned long)w->dy * ny, hid = (unsigned long)w->hidden;
    const unsigned long s[] = {dyny, (unsigned long)(w->ds > 1 ? w->ds - 1 : 1) * n, n, dyny, (unsigned long)w->n_in,
                               hid, hid, dyny * n, hid * n,
                               h * ny * n, h * ny * n, h * ny, h * ny, rows * n, rows, n, n, n, n,
                               box_lsq_doubles((int)rows, w->n_s)};
    memcpy(sizes, s, sizeof s);
}

#define N_SCRATCH 20

unsigned long narx_scratch_doubles(const NarxNetwork *w, int max_horizon) {
    unsigned long sizes[N_SCRATCH], total = 0;
    int k;
    scratch_sizes(w, max_horizon, sizes);
    for (k = 0; k < N_SCRATCH; k++) total += sizes[k];
    return total;
}

void narx_carve_scratch(NarxNetwork *w, int max_horizon, double *scratch) {
    double **targets[N_SCRATCH] = {&w->zy, &w->zs_past, &w->zs_now, &w->ylist, &w->phi, &w->act, &w->slope,
                                   &w->sens, &w->d_a, &w->G, &w->Gc, &w->y0, &w->yc, &w->A, &w->b, &w->S,
                                   &w->cand, &w->reg, &w->move, &w->lsq};
    unsigned long sizes[N_SCRATCH];
    int k;
    scratch_sizes(w, max_horizon, sizes);
    for (k = 0; k < N_SCRATCH; scratch += sizes[k], k++) *targets[k] = scratch;
}

void narx_hidden_layer(NarxNetwork *w) {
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

double narx_output(const NarxNetwork *w, int o) {
    const double *row = &w->w2[o * w->hidden];
    double a = 0.0;
    int k;
    for (k = 0; k < w->hidden; k++) a += row[k] * w->act[k];
    return a + w->b2[o];
}

/* Predicted outputs y[h n_y + o] [V], h = 0..H-1, for `command` [V] held over the horizon, and their derivatives
 * G[(h n_y + o) n_s + i] = dy/dS_i [V/V], from the normalised lags w->zy (newest first) and w->zs_past
 * (chronological, ds - 1 rows). */
static void response(NarxNetwork *w, const double *command, int H, double *y, double *G) {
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
        narx_hidden_layer(w);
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
            w->ylist[o] = narx_output(w, o);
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

static double objective(const NarxNetwork *w, const double *S, const double *y, int rows, const double *prev) {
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

int narx_inverse(NarxNetwork *w, const double *y_lags, const double *s_past, const double *prev, int H,
                 const double *lo, const double *hi, double effort_weight, double move_weight, int iterations,
                 int backtracks) {
    const int n = w->n_s, ny = w->n_y, rows = H * ny, m_rows = rows + 2 * n;
    double cost, *swap;
    int i, j, r, iteration;
    for (j = 0; j < w->dy; j++)
        for (i = 0; i < ny; i++) w->zy[j * ny + i] = (y_lags[j * ny + i] - w->y_mean[i]) / w->y_std[i];
    for (j = 0; j < w->ds - 1; j++)                  /* chronological: row j is S(t-(ds-1-j)) */
        for (i = 0; i < n; i++)
            w->zs_past[j * n + i] = (s_past[(w->ds - 2 - j) * n + i] - w->s_mean[i]) / w->s_std[i];
    for (i = 0; i < n; i++) {
        const double s_max = fmax(fabs(lo[i]), fabs(hi[i]));
        w->reg[i] = sqrt(effort_weight) / s_max;
        w->move[i] = sqrt(move_weight) / s_max;
        w->S[i] = clip(prev[i], lo[i], hi[i]);
    }
    response(w, w->S, H, w->y0, w->G);
    cost = objective(w, w->S, w->y0, rows, prev);
    for (iteration = 0; iteration < iterations; iteration++) {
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
        for (halvings = 0; halvings < backtracks; halvings++) {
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

static void set_shapes(NarxNetwork *w, const int *shape) {
    memset(w, 0, sizeof *w);
    w->n_y = shape[0];
    w->n_s = shape[1];
    w->dy = shape[2];
    w->ds = shape[3];
    w->hidden = shape[4];
    w->tanh_activation = shape[5];
    w->n_in = w->dy * w->n_y + w->ds * w->n_s;
}

unsigned long narx_scratch_doubles_for(const int *shape) {
    NarxNetwork w;
    set_shapes(&w, shape);
    return narx_scratch_doubles(&w, shape[6]);
}

int narx_inverse_command(const int *shape, double *const *network, const double *y_lags, const double *s_past,
                         const double *prev, const double *lo, const double *hi, double effort_weight,
                         double move_weight, double *scratch, int *iscratch, double *S) {
    NarxNetwork w;
    int ok;
    set_shapes(&w, shape);
    w.y_mean = network[0];
    w.y_std = network[1];
    w.s_mean = network[2];
    w.s_std = network[3];
    w.w1 = network[4];
    w.b1 = network[5];
    w.w2 = network[6];
    w.b2 = network[7];
    w.lsq_int = iscratch;
    narx_carve_scratch(&w, shape[6], scratch);
    ok = narx_inverse(&w, y_lags, s_past, prev, shape[6], lo, hi, effort_weight, move_weight, shape[7], shape[8]);
    memcpy(S, w.S, sizeof(double) * (size_t)w.n_s);
    return ok;
}
