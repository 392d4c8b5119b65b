/* The NARX network and its inverse in C (narx_network.c): the one implementation that the C FMU
 * (fmus/c/narx_controller.c) and the Python controller (controllers/narx/inverse.py, through ctypes,
 * controllers/narx/native.py) both run.
 *
 * Network (controllers/narx/model.py): z_y(k+1) = W2 act(W1 phi(k) + b1) + b2, phi(k) = [z_y(k), ...,
 * z_y(k-dy+1), z_S(k), ..., z_S(k-ds+1)], z_y = (y - mean_y) / std_y, z_S = (S - mean_S) / std_S, act = ReLU or
 * tanh; W1 (hidden x n_in) and W2 (n_y x hidden) row-major, as torch stores them. */
#ifndef FLEXSAT_NARX_NETWORK_H
#define FLEXSAT_NARX_NETWORK_H

typedef struct {
    int n_y, n_s, dy, ds, hidden, n_in, tanh_activation;
    double *y_mean, *y_std, *s_mean, *s_std, *w1, *b1, *w2, *b2;      /* the network and its normalisation */
    double *zy, *zs_past, *zs_now, *ylist, *phi, *act, *slope;        /* rollout scratch */
    double *sens, *d_a;                                               /* its sensitivities to S */
    double *G, *Gc, *y0, *yc, *A, *b, *S, *cand, *reg, *move, *lsq;   /* inverse scratch */
    int *lsq_int;                                                     /* 3 n_s ints */
} NarxNetwork;

/* Doubles of scratch the network's shapes (n_y, n_s, dy, ds, hidden, n_in set) need for horizons up to H. */
unsigned long narx_scratch_doubles(const NarxNetwork *w, int max_horizon);

/* Points the scratch arrays (zy .. lsq) into `scratch` (narx_scratch_doubles(w, max_horizon) doubles). */
void narx_carve_scratch(NarxNetwork *w, int max_horizon, double *scratch);

/* w->act = act(W1 phi + b1) and w->slope = act'(W1 phi + b1) for the regressors w->phi. */
void narx_hidden_layer(NarxNetwork *w);

/* z_y(k+1)[o] = (W2 act + b2)[o] */
double narx_output(const NarxNetwork *w, int o);

/* S(t) into w->S: argmin_{lo <= S <= hi} sum_{h=1..H} ||y_hat(t+h | S)||^2 + effort_weight ||S / S_max||^2
 * + move_weight ||(S - prev) / S_max||^2 (controllers/narx/inverse.py) by `iterations` Gauss-Newton steps from
 * clip(prev), each a bounded least-squares problem (box_lsq.c) and up to `backtracks` halvings towards the
 * current iterate until the objective falls (else stop). y_lags: dy x n_y, newest first [V]; s_past:
 * (ds - 1) x n_s, newest first [V]. Returns 0 if a least-squares subproblem was rank deficient. */
int narx_inverse(NarxNetwork *w, const double *y_lags, const double *s_past, const double *prev, int H,
                 const double *lo, const double *hi, double effort_weight, double move_weight, int iterations,
                 int backtracks);

/* narx_inverse for a caller without the struct (ctypes): shape = {n_y, n_s, dy, ds, hidden, tanh_activation, H,
 * iterations, backtracks}; network = {y_mean, y_std, s_mean, s_std, w1, b1, w2, b2}; scratch:
 * narx_scratch_doubles doubles for horizon H, iscratch: 3 n_s ints; S: the command (n_s) [V]. Returns as
 * narx_inverse. */
int narx_inverse_command(const int *shape, double *const *network, const double *y_lags, const double *s_past,
                         const double *prev, const double *lo, const double *hi, double effort_weight,
                         double move_weight, double *scratch, int *iscratch, double *S);

/* narx_scratch_doubles for the shapes and horizon of `shape` (as narx_inverse_command's). */
unsigned long narx_scratch_doubles_for(const int *shape);

#endif
