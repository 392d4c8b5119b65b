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
#include "api.h"
#include "utils.h"

extern const double SAMPLE_TIME, KKT_TOL, INITIAL_VAR, DAQP_PRIMAL_TOL;

struct ModelWork {
    DAQPWorkspace *daqp;
    DAQPProblem qp;
    double qp_H[NQP * NQP], qp_f[NQP], qp_lb[NQP], qp_ub[NQP], qp_x[NQP], qp_lam[NQP], f[NQP];
    int sense[NQP];
    int hessian_loaded;                  /* qp_H is the H whose factorisation DAQP holds */
    NmpcWork kernels;                    /* linearisation, ZOH, condensing, Kalman filter (nmpc_kernels.h) */
    NmpcData data;                       /* the design they work with: this FMU's nmpc_data.c */
    double Q_sample[NZ * NZ], Q_other[NZ * NZ], Q_other_dt;       /* process noise Q(dt), a function of dt only */
    double held_Ad[NZ * NZ], held_BCd[NZ * NB], G_dist[NZ * ND], T1[NZ * NZ];
};

/* Q(dt) = G diag(sigma^2) G^T + diag(accel dt)^2, G the ZOH disturbance input over dt at rest. */
static int process_noise(ModelWork *wk, double dt, double *Q) {
    int i, j, k;
    if (nmpc_zero_order_hold(&wk->kernels, REST_A, DIST_INPUT, ND, dt, wk->T1, wk->G_dist)) return -1;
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
    if (wk->kernels.iw) inst->cb.freeMemory(wk->kernels.iw);
    if (wk->kernels.w) inst->cb.freeMemory(wk->kernels.w);
    inst->cb.freeMemory(wk);
}

ModelWork *model_alloc_work(Instance *inst) {
    long long n_iw, n_w;
    double setup_time = 0.0;
    ModelWork *wk;
    int k;
    if (nmpc_rom_work(&n_iw, &n_w)) return NULL;
    wk = (ModelWork *)inst->cb.allocateMemory(1, sizeof(ModelWork));
    if (!wk) return NULL;
    wk->kernels.iw = (casadi_int_t *)inst->cb.allocateMemory((size_t)n_iw + 1, sizeof(casadi_int_t));
    wk->kernels.w = (double *)inst->cb.allocateMemory((size_t)n_w + 1, sizeof(double));
    wk->daqp = (DAQPWorkspace *)inst->cb.allocateMemory(1, sizeof(DAQPWorkspace));
    wk->data.rom_p = ROM_P;
    wk->data.design_rows = DESIGN_ROWS;
    wk->data.state_scale = STATE_SCALE;
    wk->data.input_scale = INPUT_SCALE;
    wk->data.meas_c = MEAS_C;
    wk->data.meas_d = MEAS_D;
    wk->data.ky = KY;
    wk->data.terminal = TERMINAL;
    wk->data.input_weight = INPUT_WEIGHT;
    if (!wk->kernels.iw || !wk->kernels.w || !wk->daqp) {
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

/* The continuous linearisation [A | B c] at the scaled state z with wheel momentum h_w (ControlModel.continuous),
 * its ZOH over the sample time and the condensed QP, into the state. */
static int linearize(Instance *inst, const double *z, const double *h_w) {
    ModelWork *wk = inst->work;
    ModelState *m = &inst->s.m;
    if (nmpc_linearize(&wk->kernels, &wk->data, z, h_w, m->Ac, m->BCc)) return -1;
    memcpy(m->point, z, sizeof m->point);
    memcpy(m->point_h_w, h_w, sizeof m->point_h_w);
    if (nmpc_zero_order_hold(&wk->kernels, m->Ac, m->BCc, NB, SAMPLE_TIME, m->Ad, m->BCd)) return -1;
    nmpc_condense(&wk->kernels, &wk->data, m->Ad, m->BCd, inst->s.b[BVR_TERMINAL_COST], m->H, m->F, m->g0);
    return 0;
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
        *residual = nmpc_kkt_residual(m->H, f, wk->qp_x, QP_LB, QP_UB);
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
    double R[NMEAS];
    int i;
    for (i = 0; i < NPZT; i++) R[i] = inst->s.r[VR_PZT_NOISE_STD] * inst->s.r[VR_PZT_NOISE_STD];
    for (i = 0; i < 3; i++) {
        R[NPZT + i] = inst->s.r[VR_ATTITUDE_NOISE_STD] * inst->s.r[VR_ATTITUDE_NOISE_STD];
        R[NPZT + 3 + i] = inst->s.r[VR_RATE_NOISE_STD] * inst->s.r[VR_RATE_NOISE_STD];
    }
    return nmpc_kalman_update(&wk->kernels, &wk->data, y, R, m->u_held, m->z, m->P);
}

/* Time update over h with the command u (physical units) and the linearisation held over h. */
static int kalman_predict(Instance *inst, const double *u, double h) {
    ModelWork *wk = inst->work;
    ModelState *m = &inst->s.m;
    const double *Ad = m->Ad, *BCd = m->BCd, *Q = wk->Q_sample;
    int i;
    if (fabs(h - SAMPLE_TIME) > 1e-12 * SAMPLE_TIME) {
        if (nmpc_zero_order_hold(&wk->kernels, m->Ac, m->BCc, NB, h, wk->held_Ad, wk->held_BCd)) return -1;
        if (h != wk->Q_other_dt) {
            if (process_noise(wk, h, wk->Q_other)) return -1;
            wk->Q_other_dt = h;
        }
        Ad = wk->held_Ad;
        BCd = wk->held_BCd;
        Q = wk->Q_other;
    }
    for (i = 0; i < NU; i++) m->u_held[i] = u[i] / INPUT_SCALE[i];
    nmpc_kalman_predict(&wk->kernels, Ad, BCd, Q, m->u_held, m->z, m->P);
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
