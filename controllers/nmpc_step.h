/* The whole NMPC sample of controllers/nmpc.py in C: the Kalman update, the re-linearisation policy, the QP by
 * DAQP with its warm start and fallback chain, the command and the Kalman prediction. The one implementation
 * that the NMPC C FMU (fmus/c/nmpc_controller.c) and the Python NMPCController (through ctypes,
 * controllers/nmpc_native.py CompiledStep) run; the kernels it calls are nmpc_kernels.h's.
 *
 * nmpc_step(t, h, y), the measurements y = [s, q, omega] sampled at t, the command held over [t, t + h):
 * 1. Kalman update: y_m = [s, 2 sign(q0) q_vec, omega], K = P C^T (C P C^T + R)^-1, z += K (y_m - C z - D u_held),
 *    P = (I - K C) P (I - K C)^T + K R K^T.
 * 2. With no linearisation yet, relinearize_tol <= 0 or max |z - z_lin| > relinearize_tol: linearise the ROM at
 *    z, discretise with a zero-order hold over the sample time and condense the QP (H, F, g0).
 * 3. QP: min 1/2 U^T H U + (F z + g0 + G_rate u_prev)^T U, lb <= U <= ub, by DAQP warm-started with the
 *    working set of the last solution shifted along the control horizon. H goes into DAQP only when it is not
 *    the one DAQP holds, and a write of H is followed by one solve whose result is dropped (DAQP completes its
 *    factorisation in the first solve after a write; controllers/qp.py): a solve then depends only on (H, f,
 *    warm start), so a restored state replays its commands bit for bit. A failed solve (exit flag != 1, a
 *    non-finite U, or a KKT residual above kkt_tol) is counted and the fallback acts: the shifted previous plan
 *    (at most NCTRL - 1 times in a row), then the saturated linear feedback u = sat(-K_lqr z).
 * 4. Command = sat(S_u u_0); Kalman prediction over h with the linearisation held over h (the stored ZOH at the
 *    sample time, else a ZOH over h of the same continuous model, with the process noise Q(h)):
 *    z = Ad z + Bd u + cd, P = Ad P Ad^T + Q(h), h_w -= tau_w h.
 *
 * Memory: NmpcStepWork, DAQP's workspace and rom_linearize's work are the caller's, set up once by
 * nmpc_step_init (DAQP allocates its own arrays there with malloc; nmpc_step_free releases them); nothing is
 * allocated per step. NmpcState is plain data: copying its bytes saves and restores the controller.
 */
#ifndef FLEXSAT_NMPC_STEP_H
#define FLEXSAT_NMPC_STEP_H

#include "nmpc_kernels.h"
#include "api.h"                     /* DAQP (compiled from its sdist: core/daqp_source.py) */

#define NMPC_N_STATS 6               /* steps, solves, solver_failures, fallback_shifted_plan,
                                      * fallback_linear_feedback, linearizations (controllers/nmpc.py _COUNTERS) */

/* The controller's state: estimate, last command, plan, warm start, linearisation and its QP, counters. */
typedef struct {
    /* Kalman filter (controllers/estimator.py) */
    double z[NZ], P[NZ * NZ], h_w[3], u_held[NU];
    /* the controller (controllers/nmpc.py) */
    double command[NU];
    double plan[NQP], multipliers[NQP];
    int has_plan, has_multipliers, shifted, has_model;
    /* the current linearisation: point, wheel momentum, continuous [A | B c], its ZOH [Ad | Bd cd] over the
     * sample time, and its condensed QP H, F, g0 */
    double point[NZ], point_h_w[3];
    double Ac[NZ * NZ], BCc[NZ * NB], Ad[NZ * NZ], BCd[NZ * NB];
    double H[NQP * NQP], F[NQP * NZ], g0[NQP];
    int stats[NMPC_N_STATS];
    double max_kkt_residual;         /* largest KKT residual of an accepted QP solution */
} NmpcState;

/* What a caller may change between samples. */
typedef struct {
    double relinearize_tol;          /* scaled-state distance beyond which the ROM is re-linearised; <= 0: always */
    double noise_var[NMEAS];         /* R: measurement noise variances [s (V^2), theta (rad^2), omega (rad^2/s^2)] */
    int terminal_cost;               /* DARE terminal weight on the last stage (else K_y) */
    int iteration_limit;             /* DAQP's iteration limit */
} NmpcOptions;

/* How a sample went, for the caller's log. */
typedef enum {
    NMPC_OK = 0,
    NMPC_SINGULAR_INNOVATION,        /* the innovation covariance is singular (all sensor noise zero?) */
    NMPC_ESTIMATE_NOT_FINITE,        /* the Kalman estimate became non-finite */
    NMPC_LINEARIZATION_NOT_FINITE,   /* the linearisation at the estimate, or its hold over h, is not finite */
    NMPC_COMMAND_NOT_FINITE
} NmpcStatus;

typedef struct {
    int qp_failed;                   /* the QP was not solved: the fallback acted */
    int exitflag;                    /* DAQP's exit flag (or its update's, if negative) */
    double residual;                 /* the KKT residual of the solution (0 if DAQP failed) */
    int fallback_linear_feedback;    /* the fallback was the linear feedback (else the shifted plan) */
} NmpcStepInfo;

typedef struct {
    DAQPWorkspace *daqp;
    DAQPProblem qp;
    double qp_H[NQP * NQP], qp_f[NQP], qp_lb[NQP], qp_ub[NQP], qp_x[NQP], qp_lam[NQP], f[NQP];
    int sense[NQP];
    int hessian_loaded;              /* qp_H is the H whose factorisation DAQP holds */
    NmpcWork kernels;                /* linearisation, ZOH, condensing, Kalman filter */
    double Q_sample[NZ * NZ], Q_other[NZ * NZ], Q_other_dt;      /* process noise Q(dt), a function of dt only */
    double held_Ad[NZ * NZ], held_BCd[NZ * NB], G_dist[NZ * ND], T1[NZ * NZ];
} NmpcStepWork;

/* sizeof(NmpcStepWork), sizeof(DAQPWorkspace) and sizeof(NmpcState), for callers that allocate them as bytes. */
long nmpc_step_work_bytes(void);
long nmpc_daqp_workspace_bytes(void);
long nmpc_state_bytes(void);

/* wk set up for the design d: its kernels' rom_linearize work (iw: n_iw + 1 casadi_int_t, w: n_w + 1 doubles,
 * nmpc_rom_work), DAQP on the box of d (daqp: nmpc_daqp_workspace_bytes of zeroed memory) and Q at the sample
 * time; -1 if DAQP cannot be set up or Q is not finite (nmpc_step_free must still be called). */
int nmpc_step_init(NmpcStepWork *wk, DAQPWorkspace *daqp, casadi_int_t *iw, double *w, const NmpcData *d);

/* Releases what DAQP allocated in nmpc_step_init (not wk, daqp, iw, w themselves). */
void nmpc_step_free(NmpcStepWork *wk);

/* The state before the first sample: zero estimate, P = initial_var I, no plan, no linearisation, counters 0. */
void nmpc_state_reset(NmpcState *s, const NmpcData *d);

/* One sample (module comment): s->command is the command [V, N m] held over [t, t + h). */
NmpcStatus nmpc_step(NmpcStepWork *wk, const NmpcData *d, const NmpcOptions *o, NmpcState *s, const double *y,
                     double h, NmpcStepInfo *info);

#endif
