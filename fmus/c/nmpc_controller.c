/* The NMPC of controllers/nmpc.py (LTV-MPC with its Kalman filter) as an FMI 2.0 co-simulation FMU
 * (scaffold: flexsat_fmi2.c). The same algorithm, step by step, in scaled control coordinates
 * (controllers/control_model.py, z = S^-1 [theta, W, omega, dW/dt], u = S_u^-1 [V, tau_w]):
 *
 * doStep(t, h) with the measurements y = [s, q, omega] sampled at t:
 * 1. Kalman update (controllers/estimator.py): y_m = [s, 2 sign(q0) q_vec, omega],
 *        K = P C^T (C P C^T + R)^-1,  z += K (y_m - C z - D u_held),  P = (I - K C) P (I - K C)^T + K R K^T.
 * 2. If there is no linearisation yet, relinearize_tol <= 0 or max |z - z_lin| > relinearize_tol: linearise the
 *    ROM at z (rom_linearize: CasADi's C of plant/rom_equations.py, exact Jacobians), reduce to the control
 *    state (dtheta/dt = q0 omega + 1/2 theta x omega), scale, discretise with a zero-order hold over the sample
 *    time (exp of [[A, B c], [0, 0]] dt) and condense the QP over the horizon (H, F, g0).
 * 3. QP: min 1/2 U^T H U + (F z + g0 + G_rate u_prev)^T U, lb <= U <= ub, by DAQP (compiled from its sdist)
 *    warm-started with the shifted working set of the last solution. A failed solve (DAQP exit flag != 1, a
 *    non-finite U, or a KKT residual above kkt_tol) is logged as a warning and the fallback acts: the shifted
 *    previous plan (at most NCTRL - 1 times in a row), then the saturated linear feedback u = sat(-K_lqr z).
 * 4. Command = sat(S_u u_0), held over [t, t + h); Kalman prediction over h with the linearisation held over h
 *    (the stored ZOH at the sample time, else a ZOH over h of the same continuous model):
 *        z = Ad z + Bd u + cd,  P = Ad P Ad^T + Q(h),  h_w -= tau_w h.
 * Counters (stats.*) and the largest KKT residual are local variables, counted as controllers/nmpc.py does.
 * Memory: everything a step needs is in ModelWork, allocated in fmi2Instantiate (DAQP's workspace included).
 */
#include <math.h>
#include <string.h>

#include "flexsat_fmi2.h"
#include "dense_linalg.h"
#include "api.h"
#include "utils.h"

#define NB (NU + 1)                          /* [B c] columns */
#define NIN_MAX (NB > ND ? NB : ND)          /* input columns of a ZOH */
#define NAUG_MAX (NZ + NIN_MAX)
#define MAX_ARGS 16

extern const double SAMPLE_TIME, KKT_TOL, INITIAL_VAR, DAQP_PRIMAL_TOL;

struct ModelWork {
    DAQPWorkspace *daqp;
    DAQPProblem qp;
    double qp_H[NQP * NQP], qp_f[NQP], qp_lb[NQP], qp_ub[NQP], qp_x[NQP], qp_lam[NQP], f[NQP];
    int sense[NQP];
    int hessian_loaded;                  /* qp_H is the H whose factorisation DAQP holds */
    /* linearisation */
    const double *arg[MAX_ARGS];
    double *res[MAX_ARGS];
    casadi_int_t *iw;
    double *w;
    double x_full[NXR], u0[NU], d0[ND], f_full[NXR];
    double A_nz[NXR * NXR], B_nz[NXR * NU], E_nz[NXR * ND], A_full[NXR * NXR], B_full[NXR * NU];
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
    double Q_sample[NZ * NZ], Q_other[NZ * NZ], Q_other_dt;       /* process noise Q(dt), a function of dt only */
    double held_Ad[NZ * NZ], held_BCd[NZ * NB], G_dist[NZ * ND];
};

/* Zero-order hold over dt of dz/dt = A z + B u (B n x m): Ad = exp(A dt), Bd = int_0^dt exp(A s) ds B, the top
 * block rows of exp([[A, B], [0, 0]] dt) (zoh_exponential: the bottom rows are never formed). */
static int zero_order_hold(ModelWork *wk, const double *A, const double *B, int m, double dt, double *Ad,
                           double *Bd) {
    const int n = NZ;
    double norm = 0.0, scale[NIN_MAX];
    int i, j;
    for (j = 0; j < n; j++) {
        double column = 0.0;
        for (i = 0; i < n; i++) {
            wk->aug[i + j * n] = A[i + j * n] * dt;
            column += fabs(wk->aug[i + j * n]);
        }
        norm = fmax(norm, column);
    }
    /* The exponential's (1, 2) block is linear in the input columns: each is scaled to at most the 1-norm of
     * A dt (so that a large affine column does not add squarings) and the result scaled back. */
    for (j = 0; j < m; j++) {
        double column = 0.0;
        for (i = 0; i < n; i++) column += fabs(B[i + j * n] * dt);
        scale[j] = (column > norm && norm > 0.0) ? norm / column : 1.0;
        for (i = 0; i < n; i++) wk->aug[i + (n + j) * n] = B[i + j * n] * dt * scale[j];
    }
    if (zoh_exponential(n, m, wk->aug, wk->aug_exp, wk->expm_work, wk->expm_pivots)) return -1;
    memcpy(Ad, wk->aug_exp, sizeof(double) * n * n);
    for (j = 0; j < m; j++)
        for (i = 0; i < n; i++) Bd[i + j * n] = wk->aug_exp[i + (n + j) * n] / scale[j];
    return 0;
}

/* Q(dt) = G diag(sigma^2) G^T + diag(accel dt)^2, G the ZOH disturbance input over dt at rest. */
static int process_noise(ModelWork *wk, double dt, double *Q) {
    int i, j, k;
    if (zero_order_hold(wk, REST_A, DIST_INPUT, ND, dt, wk->T1, wk->G_dist)) return -1;
    for (j = 0; j < NZ; j++)
        for (i = 0; i < NZ; i++) {
            double s = 0.0;
            for (k = 0; k < ND; k++) s += wk->G_dist[i + k * NZ] * DIST_VAR[k] * wk->G_dist[j + k * NZ];
            Q[i + j * NZ] = s;
        }
    for (i = 0; i < NZ; i++) Q[i + i * NZ] += (ACCEL_PER_TIME[i] * dt) * (ACCEL_PER_TIME[i] * dt);
    return 0;
}

static void free_work(Instance *inst, ModelWork *wk) {
    if (wk->daqp) {
        free_daqp_workspace(wk->daqp);
        free_daqp_ldp(wk->daqp);
        inst->cb.freeMemory(wk->daqp);
    }
    if (wk->iw) inst->cb.freeMemory(wk->iw);
    if (wk->w) inst->cb.freeMemory(wk->w);
    inst->cb.freeMemory(wk);
}

ModelWork *model_alloc_work(Instance *inst) {
    casadi_int_t n_arg, n_res, n_iw, n_w;
    double setup_time = 0.0;
    ModelWork *wk;
    int k;
    rom_linearize_work(&n_arg, &n_res, &n_iw, &n_w);
    if (n_arg > MAX_ARGS || n_res > MAX_ARGS) return NULL;
    wk = (ModelWork *)inst->cb.allocateMemory(1, sizeof(ModelWork));
    if (!wk) return NULL;
    wk->iw = (casadi_int_t *)inst->cb.allocateMemory((size_t)n_iw + 1, sizeof(casadi_int_t));
    wk->w = (double *)inst->cb.allocateMemory((size_t)n_w + 1, sizeof(double));
    wk->daqp = (DAQPWorkspace *)inst->cb.allocateMemory(1, sizeof(DAQPWorkspace));
    if (!wk->iw || !wk->w || !wk->daqp) {
        free_work(inst, wk);
        return NULL;
    }
    /* DAQP: a box QP of NQP variables (bounds only), set up once on H = I; every solve updates H, f, sense. */
    allocate_daqp_settings(wk->daqp);
    for (k = 0; k < NQP; k++) {
        wk->qp_H[k + k * NQP] = 1.0;
        wk->qp_lb[k] = QP_LB[k];
        wk->qp_ub[k] = QP_UB[k];
    }
    wk->qp.n = wk->qp.m = wk->qp.ms = NQP;
    wk->qp.H = wk->qp_H;
    wk->qp.f = wk->qp_f;
    wk->qp.A = NULL;
    wk->qp.bupper = wk->qp_ub;
    wk->qp.blower = wk->qp_lb;
    wk->qp.sense = wk->sense;
    wk->qp.break_points = NULL;
    wk->qp.nh = 0;
    wk->qp.problem_type = 0;
    if (setup_daqp_main(&wk->qp, wk->daqp, &setup_time, 0) < 0 || !wk->daqp->settings) {
        free_work(inst, wk);
        return NULL;
    }
    wk->daqp->settings->primal_tol = DAQP_PRIMAL_TOL;
    if (process_noise(wk, SAMPLE_TIME, wk->Q_sample)) {
        free_work(inst, wk);
        return NULL;
    }
    wk->Q_other_dt = -1.0;
    return wk;
}

void model_free_work(Instance *inst) {
    if (!inst->work) return;
    free_work(inst, inst->work);
    inst->work = NULL;
}

static double clip(double x, double lo, double hi) { return x < lo ? lo : (x > hi ? hi : x); }

/* Scatter a CasADi output (compressed column storage) into a dense column-major matrix. */
static void densify(const casadi_int_t *sp, const double *nz, double *dense) {
    const casadi_int_t rows = sp[0], cols = sp[1], *colind = sp + 2, *row = sp + 3 + cols;
    casadi_int_t j, k;
    memset(dense, 0, sizeof(double) * (size_t)(rows * cols));
    for (j = 0; j < cols; j++)
        for (k = colind[j]; k < colind[j + 1]; k++) dense[row[k] + j * rows] = nz[k];
}

/* The continuous linearisation [A | B c] at the scaled state z with wheel momentum h_w (ControlModel.continuous),
 * its ZOH over the sample time and the condensed QP, into the state. */
static int linearize(Instance *inst, const double *z, const double *h_w) {
    ModelWork *wk = inst->work;
    ModelState *m = &inst->s.m;
    double zp[NZ], fz[NZ], q0, t2 = 0.0;
    const double *theta = zp, *omega = zp + 3 + NQ;
    int i, j;
    for (i = 0; i < NZ; i++) zp[i] = z[i] * STATE_SCALE[i];
    for (i = 0; i < 3; i++) t2 += theta[i] * theta[i];
    q0 = sqrt(fmax(1.0 - t2 / 4.0, 0.0));
    memset(wk->x_full, 0, sizeof wk->x_full);
    wk->x_full[X_QUATERNION] = q0;
    for (i = 0; i < 3; i++) wk->x_full[X_QUATERNION + 1 + i] = theta[i] / 2.0;
    for (i = 0; i < NZ - 3; i++) wk->x_full[DESIGN_ROWS[i]] = zp[3 + i];
    for (i = 0; i < 3; i++) wk->x_full[X_WHEEL_MOMENTUM + i] = h_w[i];
    wk->arg[0] = wk->x_full;
    wk->arg[1] = wk->u0;
    wk->arg[2] = wk->d0;
    wk->arg[3] = ROM_P;
    wk->res[0] = wk->f_full;
    wk->res[1] = wk->A_nz;
    wk->res[2] = wk->B_nz;
    wk->res[3] = wk->E_nz;
    if (rom_linearize(wk->arg, wk->res, wk->iw, wk->w, 0)) return -1;
    densify(rom_linearize_sparsity_out(1), wk->A_nz, wk->A_full);
    densify(rom_linearize_sparsity_out(2), wk->B_nz, wk->B_full);
    /* physical units first: attitude rows from the exact theta kinematics, the rest from the ROM's rows */
    memset(m->Ac, 0, sizeof m->Ac);
    memset(m->BCc, 0, sizeof m->BCc);
    {
        const double W[9] = {0.0, omega[2], -omega[1], -omega[2], 0.0, omega[0], omega[1], -omega[0], 0.0};
        const double Th[9] = {0.0, theta[2], -theta[1], -theta[2], 0.0, theta[0], theta[1], -theta[0], 0.0};
        for (j = 0; j < 3; j++)
            for (i = 0; i < 3; i++) {
                m->Ac[i + j * NZ] = -omega[i] * theta[j] / (4.0 * q0) - 0.5 * W[i + 3 * j];
                m->Ac[i + (3 + NQ + j) * NZ] = (i == j ? q0 : 0.0) + 0.5 * Th[i + 3 * j];
            }
        for (i = 0; i < 3; i++) {
            fz[i] = q0 * omega[i];
            for (j = 0; j < 3; j++) fz[i] += 0.5 * Th[i + 3 * j] * omega[j];
        }
    }
    for (i = 0; i < NZ - 3; i++) {
        const int r = DESIGN_ROWS[i];
        for (j = 0; j < NZ - 3; j++) m->Ac[(3 + i) + (3 + j) * NZ] = wk->A_full[r + DESIGN_ROWS[j] * NXR];
        for (j = 0; j < NU; j++) m->BCc[(3 + i) + j * NZ] = wk->B_full[r + j * NXR];
        fz[3 + i] = wk->f_full[r];
    }
    /* scaled: A_s = S^-1 A S, B_s = S^-1 B S_u, c = S^-1 f - A_s z */
    for (i = 0; i < NZ; i++) {
        double c = fz[i] / STATE_SCALE[i];
        for (j = 0; j < NZ; j++) {
            m->Ac[i + j * NZ] *= STATE_SCALE[j] / STATE_SCALE[i];
            c -= m->Ac[i + j * NZ] * z[j];
        }
        for (j = 0; j < NU; j++) m->BCc[i + j * NZ] *= INPUT_SCALE[j] / STATE_SCALE[i];
        m->BCc[i + NU * NZ] = c;
    }
    for (i = 0; i < NZ * NZ; i++)
        if (!isfinite(m->Ac[i])) return -1;
    for (i = 0; i < NZ * NB; i++)
        if (!isfinite(m->BCc[i])) return -1;
    memcpy(m->point, z, sizeof m->point);
    memcpy(m->point_h_w, h_w, sizeof m->point_h_w);
    return zero_order_hold(wk, m->Ac, m->BCc, NB, SAMPLE_TIME, m->Ad, m->BCd);
}

/* Add the NU x NU block X (leading dimension ld) to H at block (a, b), and its transpose at (b, a) if a != b. */
static void add_block(double *H, int a, int b, const double *X, int ld) {
    int i, j;
    for (j = 0; j < NU; j++)
        for (i = 0; i < NU; i++) {
            H[(a * NU + i) + (size_t)(b * NU + j) * NQP] += X[i + j * ld];
            if (a != b) H[(b * NU + j) + (size_t)(a * NU + i) * NQP] += X[i + j * ld];
        }
}

/* The condensed QP (H, F, g0) of the stored ZOH model [Ad | Bd cd] held over the horizon, the cost of
 * NMPCController.condense (controllers/nmpc.py) computed by a backward recursion instead of the stacked products.
 * Inputs u_i, i = 0..NPRED-1, with u_i = U_min(i, L) (L = NCTRL - 1) and the affine column cd applied at every
 * stage; stage weights Q_i on z_(i+1) (K_y, P_f at the last stage when terminal_cost):
 *     P_i = Q_i + Ad^T P_(i+1) Ad (P_(NPRED-1) = Q_(NPRED-1)),  Y_i = P_i [Bd cd],
 *     Ysum_i = sum_(j >= i) (Ad^T)^(j-i) Y_j = Y_i + Ad^T Ysum_(i+1),
 * the Hessian of the free inputs (i <= j) Hfull_ij = (Ad^(j-i) Bd)^T P_j Bd, and from these
 *     H_ab = Hfull_ab (a <= b < L),  H_aL = sum_(j >= L) Hfull_aj = (Ad^(L-a) Bd)^T Ysum_L Bd-columns,
 *     H_LL = sum_(i >= L) (R_i + R_i^T - Hfull_ii),  R_i = sum_(j >= i) Hfull_ij = Bd^T Ysum_i Bd-columns,
 *     F_i = Bd^T P_i Ad^(i+1) (summed over i >= L for block L),
 *     g0_i = Bd^T Ysum_i cd-column + (P_i Bd)^T sum_(p=1..i) Ad^p cd (summed over i >= L for block L);
 * the same H, F, g0 as the stacked sums over the stages, in about half the operations. */
static void condense(Instance *inst) {
    ModelWork *wk = inst->work;
    ModelState *m = &inst->s.m;
    const size_t nn = (size_t)NZ * NZ, nb = (size_t)NZ * NB;
    const int L = NCTRL - 1;
    int s, i, j, a;
    /* Ad^s (s = 0..NPRED), Ad^s [Bd cd] and their partial sums (s = 0..NPRED-1) */
    memset(wk->powers, 0, sizeof(double) * nn);
    for (i = 0; i < NZ; i++) wk->powers[i + i * NZ] = 1.0;
    for (s = 0; s < NPRED; s++) {
        mat_mul(NZ, NZ, NZ, m->Ad, 0, wk->powers + s * nn, 0, 1.0, 0.0, wk->powers + (s + 1) * nn);
        if (s == 0)
            memcpy(wk->columns, m->BCd, sizeof(double) * nb);
        else
            mat_mul(NZ, NZ, NB, m->Ad, 0, wk->columns + (s - 1) * nb, 0, 1.0, 0.0, wk->columns + s * nb);
        for (i = 0; i < (int)nb; i++)
            wk->sums[s * nb + i] = wk->columns[s * nb + i] + (s > 0 ? wk->sums[(s - 1) * nb + i] : 0.0);
    }
    for (j = 0; j < NZ; j++)
        for (i = 0; i < NZ; i++) wk->AdT[i + j * NZ] = m->Ad[j + i * NZ];
    /* backward: P_s, Y_s, Ysum_s */
    memcpy(wk->Pm, inst->s.b[BVR_TERMINAL_COST] ? TERMINAL : KY, sizeof(double) * nn);
    for (s = NPRED - 1; s >= 0; s--) {
        double *Y = wk->Y + s * nb, *Ysum = wk->Ysum + s * nb;
        mat_mul(NZ, NZ, NB, wk->Pm, 0, m->BCd, 0, 1.0, 0.0, Y);
        memcpy(Ysum, Y, sizeof(double) * nb);
        if (s < NPRED - 1) mat_mul(NZ, NZ, NB, wk->AdT, 0, Ysum + nb, 0, 1.0, 1.0, Ysum);
        if (s > 0) {
            mat_mul(NZ, NZ, NZ, wk->Pm, 0, m->Ad, 0, 1.0, 0.0, wk->PA);
            memcpy(wk->Pm, KY, sizeof(double) * nn);
            mat_mul(NZ, NZ, NZ, wk->AdT, 0, wk->PA, 0, 1.0, 1.0, wk->Pm);
        }
    }
    memset(m->H, 0, sizeof m->H);
    memset(m->F, 0, sizeof m->F);
    memset(m->g0, 0, sizeof m->g0);
    for (a = 0; a < NCTRL; a++) {
        const int last = a == L;
        /* Hessian blocks (a, b), b >= a */
        for (j = a; j < L; j++) {                                   /* b = j < L */
            mat_mul(NU, NZ, NU, wk->columns + (j - a) * nb, 1, wk->Y + j * nb, 0, 1.0, 0.0, wk->blk);
            add_block(m->H, a, j, wk->blk, NU);
        }
        if (!last) {
            mat_mul(NU, NZ, NU, wk->columns + (L - a) * nb, 1, wk->Ysum + L * nb, 0, 1.0, 0.0, wk->blk);
            add_block(m->H, a, L, wk->blk, NU);
        } else {
            for (i = L; i < NPRED; i++) {                           /* R_i + R_i^T - Hfull_ii */
                mat_mul(NU, NZ, NU, m->BCd, 1, wk->Ysum + i * nb, 0, 1.0, 0.0, wk->blk);
                for (j = 0; j < NU * NU; j++) wk->blk2[j] = wk->blk[(j % NU) * NU + j / NU];
                mat_mul(NU, NZ, NU, m->BCd, 1, wk->Y + i * nb, 0, -1.0, 1.0, wk->blk);
                for (j = 0; j < NU * NU; j++) wk->blk[j] += wk->blk2[j];
                add_block(m->H, L, L, wk->blk, NU);
            }
        }
        /* F and g0 rows of block a: stage a, or stages L..NPRED-1 for the held block */
        for (i = a; i < (last ? NPRED : a + 1); i++) {
            const double *Y = wk->Y + i * nb;
            mat_mul(NU, NZ, NZ, Y, 1, wk->powers + (i + 1) * nn, 0, 1.0, 0.0, wk->blk);
            for (j = 0; j < NZ; j++)
                for (s = 0; s < NU; s++) m->F[(a * NU + s) + j * NQP] += wk->blk[s + j * NU];
            for (j = 0; j < NZ; j++) wk->v[j] = wk->sums[i * nb + NU * NZ + j] - m->BCd[NU * NZ + j];
            mat_mul(NU, NZ, 1, Y, 1, wk->v, 0, 1.0, 1.0, m->g0 + a * NU);
            mat_mul(NU, NZ, 1, m->BCd, 1, wk->Ysum + i * nb + NU * NZ, 0, 1.0, 1.0, m->g0 + a * NU);
        }
    }
    for (j = 0; j < NQP; j++)
        for (i = 0; i < j; i++) {
            const double h = 0.5 * (m->H[i + j * NQP] + m->H[j + i * NQP]);
            m->H[i + j * NQP] = m->H[j + i * NQP] = h;
        }
    for (i = 0; i < NQP * NQP; i++) m->H[i] += INPUT_WEIGHT[i];
}

/* max |x - clip(x - (H x + f), lb, ub)| + the largest bound violation (controllers/qp.py kkt_residual). */
static double kkt_residual(const double *H, const double *f, const double *x) {
    double natural = 0.0, violation = 0.0;
    int i, j;
    for (i = 0; i < NQP; i++) {
        double g = f[i];
        for (j = 0; j < NQP; j++) g += H[i + j * NQP] * x[j];
        natural = fmax(natural, fabs(x[i] - clip(x[i] - g, QP_LB[i], QP_UB[i])));
        violation = fmax(violation, fmax(QP_LB[i] - x[i], x[i] - QP_UB[i]));
    }
    return natural + violation;
}

#define ACTIVE 1
#define LOWER 2

/* One DAQP solve of (H, f) warm-started from the shifted multipliers; returns 1 for an accepted solution. */
static int solve_qp(Instance *inst, const double *f, int *exitflag, double *residual) {
    ModelWork *wk = inst->work;
    ModelState *m = &inst->s.m;
    DAQPResult result;
    int k, flag, ok;
    /* H into DAQP only when it is not the one DAQP holds: its factorisation is a function of H alone, and the
     * working set is set from `sense` on every solve, so a solve depends only on (H, f, warm start) */
    const int new_hessian = !wk->hessian_loaded || memcmp(wk->qp_H, m->H, sizeof wk->qp_H) != 0;
    if (new_hessian) memcpy(wk->qp_H, m->H, sizeof wk->qp_H);
    memcpy(wk->qp_f, f, sizeof wk->qp_f);
    for (k = 0; k < NQP; k++) {
        const double lam = m->has_multipliers ? m->multipliers[k + NU < NQP ? k + NU : k] : 0.0;
        wk->sense[k] = lam > 0.0 ? ACTIVE : (lam < 0.0 ? (ACTIVE | LOWER) : 0);
    }
    wk->daqp->settings->iter_limit = inst->s.i[IVR_ITERATION_LIMIT];
    inst->s.i[IVR_STATS + 1]++;                               /* solves */
    *residual = 0.0;
    flag = daqp_update_ldp((new_hessian ? DAQP_UPDATE_Rinv : 0) | DAQP_UPDATE_v | DAQP_UPDATE_sense, wk->daqp,
                           &wk->qp);
    wk->hessian_loaded = flag >= 0;
    if (flag < 0) {
        *exitflag = flag;
        return 0;
    }
    memset(&result, 0, sizeof result);
    result.x = wk->qp_x;
    result.lam = wk->qp_lam;
    daqp_solve(&result, wk->daqp);
    *exitflag = result.exitflag;
    ok = result.exitflag == 1;
    for (k = 0; k < NQP && ok; k++) ok = isfinite(wk->qp_x[k]);
    if (ok) {
        *residual = kkt_residual(m->H, f, wk->qp_x);
        if (isfinite(*residual) && *residual > inst->s.r[VR_MAX_KKT_RESIDUAL])
            inst->s.r[VR_MAX_KKT_RESIDUAL] = *residual;
        ok = *residual <= KKT_TOL;
    }
    return ok;
}

/* Measurement update of the Kalman filter with the measurement ports y = [s, q, omega]. */
static int kalman_update(Instance *inst, const double *y) {
    ModelWork *wk = inst->work;
    ModelState *m = &inst->s.m;
    const double sign = y[NPZT] < 0.0 ? -1.0 : 1.0;
    double R[NMEAS];
    int i, j;
    for (i = 0; i < NPZT; i++) R[i] = inst->s.r[VR_PZT_NOISE_STD] * inst->s.r[VR_PZT_NOISE_STD];
    for (i = 0; i < 3; i++) {
        R[NPZT + i] = inst->s.r[VR_ATTITUDE_NOISE_STD] * inst->s.r[VR_ATTITUDE_NOISE_STD];
        R[NPZT + 3 + i] = inst->s.r[VR_RATE_NOISE_STD] * inst->s.r[VR_RATE_NOISE_STD];
    }
    memcpy(wk->y_m, y, sizeof(double) * NPZT);
    for (i = 0; i < 3; i++) {
        wk->y_m[NPZT + i] = 2.0 * sign * y[NPZT + 1 + i];
        wk->y_m[NPZT + 3 + i] = y[NPZT + 4 + i];
    }
    memcpy(wk->innovation, wk->y_m, sizeof wk->innovation);
    mat_mul(NMEAS, NZ, 1, MEAS_C, 0, m->z, 0, -1.0, 1.0, wk->innovation);
    mat_mul(NMEAS, NU, 1, MEAS_D, 0, m->u_held, 0, -1.0, 1.0, wk->innovation);
    mat_mul(NMEAS, NZ, NZ, MEAS_C, 0, m->P, 0, 1.0, 0.0, wk->CP);
    mat_mul(NMEAS, NZ, NMEAS, wk->CP, 0, MEAS_C, 1, 1.0, 0.0, wk->S);
    for (i = 0; i < NMEAS; i++) wk->S[i + i * NMEAS] += R[i];
    memcpy(wk->KT, wk->CP, sizeof wk->KT);
    if (lu_solve(NMEAS, wk->S, wk->pivots, NZ, wk->KT)) return -1;      /* K^T = (C P C^T + R)^-1 C P */
    for (j = 0; j < NMEAS; j++)
        for (i = 0; i < NZ; i++) {
            wk->K[i + j * NZ] = wk->KT[j + i * NMEAS];
            wk->KR[i + j * NZ] = wk->K[i + j * NZ] * R[j];
        }
    mat_mul(NZ, NMEAS, 1, wk->K, 0, wk->innovation, 0, 1.0, 1.0, m->z);
    /* P = (I - K C) P (I - K C)^T + K R K^T */
    mat_mul(NZ, NMEAS, NZ, wk->K, 0, MEAS_C, 0, -1.0, 0.0, wk->T1);
    for (i = 0; i < NZ; i++) wk->T1[i + i * NZ] += 1.0;
    mat_mul(NZ, NZ, NZ, wk->T1, 0, m->P, 0, 1.0, 0.0, wk->T2);
    mat_mul(NZ, NZ, NZ, wk->T2, 0, wk->T1, 1, 1.0, 0.0, m->P);
    mat_mul(NZ, NMEAS, NZ, wk->KR, 0, wk->K, 1, 1.0, 1.0, m->P);
    return 0;
}

/* Time update over h with the command u (physical units) and the linearisation held over h. */
static int kalman_predict(Instance *inst, const double *u, double h) {
    ModelWork *wk = inst->work;
    ModelState *m = &inst->s.m;
    const double *Ad = m->Ad, *BCd = m->BCd, *Q = wk->Q_sample;
    int i;
    if (fabs(h - SAMPLE_TIME) > 1e-12 * SAMPLE_TIME) {
        if (zero_order_hold(wk, m->Ac, m->BCc, NB, h, wk->held_Ad, wk->held_BCd)) return -1;
        if (h != wk->Q_other_dt) {
            if (process_noise(wk, h, wk->Q_other)) return -1;
            wk->Q_other_dt = h;
        }
        Ad = wk->held_Ad;
        BCd = wk->held_BCd;
        Q = wk->Q_other;
    }
    for (i = 0; i < NU; i++) m->u_held[i] = u[i] / INPUT_SCALE[i];
    memcpy(wk->zn, BCd + NU * NZ, sizeof wk->zn);
    mat_mul(NZ, NZ, 1, Ad, 0, m->z, 0, 1.0, 1.0, wk->zn);
    mat_mul(NZ, NU, 1, BCd, 0, m->u_held, 0, 1.0, 1.0, wk->zn);
    memcpy(m->z, wk->zn, sizeof m->z);
    mat_mul(NZ, NZ, NZ, Ad, 0, m->P, 0, 1.0, 0.0, wk->T1);
    mat_mul(NZ, NZ, NZ, wk->T1, 0, Ad, 1, 1.0, 0.0, m->P);
    for (i = 0; i < NZ * NZ; i++) m->P[i] += Q[i];
    for (i = 0; i < 3; i++) m->h_w[i] -= u[NPZT + i] * h;
    return 0;
}

fmi2Status model_exit_initialization(Instance *inst) {
    ModelState *m = &inst->s.m;
    int k;
    if (!inst->s.b[BVR_FAST_SOLVER]) {
        fmu_log(inst, fmi2Error, "fast_solver = false selects cvxpy + Clarabel, which only the Python "
                "nmpc_controller FMU has (flexsat build-fmus --only nmpc_controller); this C FMU solves with DAQP");
        return fmi2Error;
    }
    memset(m, 0, sizeof *m);
    for (k = 0; k < NZ; k++) m->P[k + k * NZ] = INITIAL_VAR;
    for (k = 0; k < NU; k++) inst->s.r[VR_OUTPUT0 + k] = 0.0;
    for (k = 0; k < N_STATS; k++) inst->s.i[IVR_STATS + k] = 0;
    inst->s.r[VR_MAX_KKT_RESIDUAL] = 0.0;
    return fmi2OK;
}

fmi2Status model_do_step(Instance *inst, double t, double h) {
    ModelWork *wk = inst->work;
    ModelState *m = &inst->s.m;
    int *stats = &inst->s.i[IVR_STATS];       /* steps, solves, solver_failures, shifted plan, linear feedback, lin. */
    const double tol = inst->s.r[VR_RELINEARIZE_TOL];
    double u_scaled[NU], distance = 0.0, residual;
    int i, j, exitflag;
    if (kalman_update(inst, &inst->s.r[VR_INPUT0])) {
        fmu_log(inst, fmi2Error, "doStep(%g, %g): singular innovation covariance in the Kalman update (are all "
                "params.sensors.* noise standard deviations zero?)", t, h);
        return fmi2Error;
    }
    for (i = 0; i < NZ; i++)
        if (!isfinite(m->z[i])) {
            fmu_log(inst, fmi2Error, "doStep(%g, %g): the Kalman estimate became non-finite (measurements far out "
                    "of range?)", t, h);
            return fmi2Error;
        }
    for (i = 0; i < NZ; i++) distance = fmax(distance, fabs(m->z[i] - m->point[i]));
    if (!m->has_model || tol <= 0.0 || distance > tol) {
        if (linearize(inst, m->z, m->h_w)) {
            fmu_log(inst, fmi2Error, "doStep(%g, %g): the linearisation at the estimate is not finite", t, h);
            return fmi2Error;
        }
        condense(inst);
        m->has_model = 1;
        stats[5]++;
    }
    for (i = 0; i < NQP; i++) {                 /* f = F z + g0 + G_rate u_prev */
        double s = m->g0[i];
        for (j = 0; j < NZ; j++) s += m->F[i + j * NQP] * m->z[j];
        for (j = 0; j < NU; j++) s += RATE_GRADIENT[i + j * NQP] * (m->command[j] / INPUT_SCALE[j]);
        wk->f[i] = s;
    }
    if (solve_qp(inst, wk->f, &exitflag, &residual)) {
        memcpy(m->plan, wk->qp_x, sizeof m->plan);
        memcpy(m->multipliers, wk->qp_lam, sizeof m->multipliers);
        m->has_plan = m->has_multipliers = 1;
        m->shifted = 0;
        memcpy(u_scaled, m->plan, sizeof u_scaled);
    } else {
        stats[2]++;
        m->has_multipliers = 0;
        if (m->has_plan && m->shifted < NCTRL - 1) {
            memmove(m->plan, m->plan + NU, sizeof(double) * (NQP - NU));
            m->shifted++;
            stats[3]++;
            memcpy(u_scaled, m->plan, sizeof u_scaled);
        } else {
            m->has_plan = 0;
            stats[4]++;
            for (i = 0; i < NU; i++) {
                double s = 0.0;
                for (j = 0; j < NZ; j++) s -= LQR_GAIN[i + j * NU] * m->z[j];
                u_scaled[i] = clip(s, QP_LB[i], QP_UB[i]);
            }
        }
        fmu_log(inst, fmi2Warning, "doStep(%g, %g): QP not solved (DAQP exit flag %d, KKT residual %g, tolerance "
                "%g); fallback: %s", t, h, exitflag, residual, KKT_TOL,
                m->has_plan ? "the shifted previous plan" : "saturated linear feedback -K_lqr z");
    }
    for (i = 0; i < NU; i++) m->command[i] = clip(u_scaled[i] * INPUT_SCALE[i], COMMAND_MIN[i], COMMAND_MAX[i]);
    if (kalman_predict(inst, m->command, h)) {
        fmu_log(inst, fmi2Error, "doStep(%g, %g): the linearisation held over the step is not finite", t, h);
        return fmi2Error;
    }
    for (i = 0; i < NU; i++) {
        if (!isfinite(m->command[i])) {
            fmu_log(inst, fmi2Error, "doStep(%g, %g): command %s is not finite", t, h,
                    REAL_VARIABLES[VR_OUTPUT0 + i].name);
            return fmi2Error;
        }
        inst->s.r[VR_OUTPUT0 + i] = m->command[i];
    }
    stats[0]++;
    return fmi2OK;
}
