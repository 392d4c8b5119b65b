/* The numerical kernels of the NMPC (controllers/nmpc.py) and its Kalman filter (controllers/estimator.py) in C:
 * the one implementation that the NMPC C FMU (fmus/c/nmpc_controller.c) and the Python NMPC (through ctypes,
 * controllers/nmpc_native.py) both run. Column-major matrices; sizes from nmpc_sizes.h (generated from an
 * NMPCController: NZ control states, NU inputs (NPZT voltages + 3 wheel torques), NMEAS = NPZT + 6 measurements,
 * NXR ROM states, ND disturbances, NP ROM data, NPRED / NCTRL prediction / control horizon, NQP = NCTRL NU).
 * No allocation: the caller owns the work (NmpcWork) and every result buffer.
 *
 *   nmpc_linearize        [A | B c] of dz/dt ~= A z + B u + c at the scaled state z (ControlModel.continuous:
 *                         the ROM's exact Jacobians by rom_linearize, the exact theta kinematics, scaled)
 *   nmpc_zero_order_hold  Ad = exp(A dt), Bd = int_0^dt exp(A s) ds B (core/design_model.zero_order_hold)
 *   nmpc_condense         H, F, g0 of the condensed QP for one model over the horizon (NMPCController.condense)
 *   nmpc_kalman_update    the measurement update (KalmanEstimator.update)
 *   nmpc_kalman_predict   the time update z = Ad z + Bd u + cd, P = Ad P Ad^T + Q (KalmanEstimator.predict)
 *   nmpc_kkt_residual     the QP solution's KKT residual (controllers/qp.py kkt_residual)
 */
#ifndef FLEXSAT_NMPC_KERNELS_H
#define FLEXSAT_NMPC_KERNELS_H

#include "nmpc_sizes.h"
#include "dense_linalg.h"

typedef long long int casadi_int_t;
int rom_linearize(const double **arg, double **res, casadi_int_t *iw, double *w, int mem);
int rom_linearize_work(casadi_int_t *sz_arg, casadi_int_t *sz_res, casadi_int_t *sz_iw, casadi_int_t *sz_w);
const casadi_int_t *rom_linearize_sparsity_out(casadi_int_t i);

#define NB (NU + 1)                          /* [B c] columns */
#define NIN_MAX (NB > ND ? NB : ND)          /* input columns of a ZOH */
#define NAUG_MAX (NZ + NIN_MAX)
#define NMPC_MAX_ARGS 16

/* The design the kernels and the controller step work with (NMPCController's constant parts:
 * fmus/c/nmpc_controller_spec.py writes them as nmpc_data.c for the FMU; the Python NMPC passes its own arrays,
 * controllers/nmpc_native.py). */
typedef struct {
    const double *rom_p;           /* NP: ROM data vector (plant/rom_equations.py DataLayout) */
    const int *design_rows;        /* NZ - 3: ROM state rows kept by the control state (modal, rate, modal rate) */
    const double *state_scale;     /* NZ */
    const double *input_scale;     /* NU */
    const double *meas_c;          /* NMEAS x NZ: y = C z + D u_held (scaled) */
    const double *meas_d;          /* NMEAS x NU */
    const double *ky;              /* NZ x NZ: stage weight */
    const double *terminal;        /* NZ x NZ: DARE terminal weight */
    const double *input_weight;    /* NQP x NQP: sum E_j^T K_s E_j + Dif^T K_d Dif */
    /* the rest of the controller, for nmpc_step.h */
    const double *command_min;     /* NU: command bounds [V, N m] */
    const double *command_max;     /* NU */
    const double *lqr_gain;        /* NU x NZ: the fallback's u = sat(-K_lqr z) (scaled) */
    const double *rate_gradient;   /* NQP x NU: f += G_rate u_prev (the input-rate penalty) */
    const double *qp_lb;           /* NQP: QP bounds (scaled inputs) */
    const double *qp_ub;           /* NQP */
    const double *rest_a;          /* NZ x NZ: continuous A at rest (scaled), for the process noise */
    const double *dist_input;      /* NZ x ND: disturbance input matrix at rest (scaled) */
    const double *dist_var;        /* ND: disturbance variances per sample */
    const double *accel_per_time;  /* NZ: model-error acceleration std / scale (rates) [1/s] */
    double sample_time;            /* [s] */
    double kkt_tol;                /* largest KKT residual of an accepted solution */
    double initial_var;            /* initial estimate variance (scaled) */
    double daqp_primal_tol;        /* DAQP's primal tolerance */
} NmpcData;

typedef struct {
    /* rom_linearize */
    const double *arg[NMPC_MAX_ARGS];
    double *res[NMPC_MAX_ARGS];
    casadi_int_t *iw;              /* nmpc_rom_work(): n_iw casadi_int_t */
    double *w;                     /* and n_w doubles, owned by the caller */
    double x_full[NXR], u0[NU], d0[ND], f_full[NXR];
    double A_nz[NXR * NXR], B_nz[NXR * NU], E_nz[NXR * ND], A_full[NXR * NXR], B_full[NXR * NU];
    /* zero-order hold */
    double aug[NZ * NAUG_MAX], aug_exp[NZ * NAUG_MAX], expm_work[ZOH_WORK(NZ, NIN_MAX)];
    int expm_pivots[NZ];
    /* condensing */
    double powers[(NPRED + 1) * NZ * NZ], columns[NPRED * NZ * NB], sums[NPRED * NZ * NB];
    double AdT[NZ * NZ], Pm[NZ * NZ], PA[NZ * NZ], Y[NPRED * NZ * NB], Ysum[NPRED * NZ * NB];
    double blk[NU * NZ], blk2[NU * NU], v[NZ];
    /* Kalman filter */
    double y_m[NMEAS], innovation[NMEAS], CP[NMEAS * NZ], S[NMEAS * NMEAS], KT[NMEAS * NZ], K[NZ * NMEAS],
           KR[NZ * NMEAS];
    double T1[NZ * NZ], T2[NZ * NZ], zn[NZ];
    int pivots[NMEAS];
} NmpcWork;

/* sizeof(NmpcWork) (for a caller that allocates it as bytes) and rom_linearize's work sizes; -1 if
 * rom_linearize needs more than NMPC_MAX_ARGS arguments or results. */
long nmpc_work_bytes(void);
int nmpc_rom_work(long long *n_iw, long long *n_w);

/* wk's rom_linearize work: iw (n_iw + 1 casadi_int_t) and w (n_w + 1 doubles), owned by the caller. */
void nmpc_work_set(NmpcWork *wk, casadi_int_t *iw, double *w);

/* Zero-order hold over dt of dz/dt = A z + B u (B: NZ x m, m <= NIN_MAX); -1 for a non-finite exponential. */
int nmpc_zero_order_hold(NmpcWork *wk, const double *A, const double *B, int m, double dt, double *Ad, double *Bd);

/* Ac (NZ x NZ) and BCc = [B c] (NZ x NB) at the scaled state z with wheel momentum h_w [N m s]; -1 if rom_linearize
 * fails or the result is not finite. */
int nmpc_linearize(NmpcWork *wk, const NmpcData *d, const double *z, const double *h_w, double *Ac, double *BCc);

/* H (NQP x NQP), F (NQP x NZ), g0 (NQP) for the ZOH model [Ad | Bd cd] (BCd: NZ x NB) held over the horizon,
 * with the terminal weight at the last stage if terminal_cost, else K_y. */
void nmpc_condense(NmpcWork *wk, const NmpcData *d, const double *Ad, const double *BCd, int terminal_cost,
                   double *H, double *F, double *g0);

/* z, P updated with the measurement ports y = [s (NPZT), q (4), omega (3)], the noise variances R (NMEAS) and the
 * scaled command held since the last prediction u_held (NU); -1 for a singular innovation covariance. */
int nmpc_kalman_update(NmpcWork *wk, const NmpcData *d, const double *y, const double *R, const double *u_held,
                       double *z, double *P);

/* z = Ad z + Bd u_held + cd, P = Ad P Ad^T + Q, with [Bd cd] = BCd and u_held the scaled command (NU). */
void nmpc_kalman_predict(NmpcWork *wk, const double *Ad, const double *BCd, const double *Q, const double *u_held,
                         double *z, double *P);

/* max |x - clip(x - (H x + f), lb, ub)| + the largest bound violation, for the NQP x NQP QP (H symmetric);
 * HUGE_VAL if an element of x is not finite. */
double nmpc_kkt_residual(const double *H, const double *f, const double *x, const double *lb, const double *ub);

#endif
