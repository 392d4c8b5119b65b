/* The NMPC sample (nmpc_step.h), in scaled control coordinates (controllers/control_model.py). */
#include <math.h>
#include <string.h>

#include "nmpc_step.h"
#include "utils.h"                   /* DAQP: daqp_update_ldp, DAQP_UPDATE_* */

#define ACTIVE 1                     /* DAQP constraint sense bits: in the working set, at the lower bound */
#define LOWER 2

enum { STEPS, SOLVES, SOLVER_FAILURES, FALLBACK_SHIFTED_PLAN, FALLBACK_LINEAR_FEEDBACK, LINEARIZATIONS };

long nmpc_step_work_bytes(void) { return (long)sizeof(NmpcStepWork); }
long nmpc_daqp_workspace_bytes(void) { return (long)sizeof(DAQPWorkspace); }
long nmpc_state_bytes(void) { return (long)sizeof(NmpcState); }

/* Q(dt) = G diag(sigma^2) G^T + diag(accel dt)^2, G the ZOH disturbance input over dt at rest
 * (KalmanEstimator.process_noise_over). */
static int process_noise(NmpcStepWork *wk, const NmpcData *d, double dt, double *Q) {
    int i, j, k;
    if (nmpc_zero_order_hold(&wk->kernels, d->rest_a, d->dist_input, ND, dt, wk->T1, wk->G_dist)) return -1;
    for (j = 0; j < NZ; j++)
        for (i = 0; i < NZ; i++) {
            double s = 0.0;
            for (k = 0; k < ND; k++) s += wk->G_dist[i + k * NZ] * d->dist_var[k] * wk->G_dist[j + k * NZ];
            Q[i + j * NZ] = s;
        }
    for (i = 0; i < NZ; i++) Q[i + i * NZ] += (d->accel_per_time[i] * dt) * (d->accel_per_time[i] * dt);
    return 0;
}

int nmpc_step_init(NmpcStepWork *wk, DAQPWorkspace *daqp, casadi_int_t *iw, double *w, const NmpcData *d) {
    double setup_time = 0.0;
    int k;
    memset(wk, 0, sizeof *wk);
    nmpc_work_set(&wk->kernels, iw, w);
    wk->daqp = daqp;
    /* DAQP: a box QP of NQP variables (bounds only), set up once on H = I; the first solve writes the real H. */
    allocate_daqp_settings(daqp);
    for (k = 0; k < NQP; k++) {
        wk->qp_H[k + k * NQP] = 1.0;
        wk->qp_lb[k] = d->qp_lb[k];
        wk->qp_ub[k] = d->qp_ub[k];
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
    if (setup_daqp_main(&wk->qp, daqp, &setup_time, 0) < 0 || !daqp->settings) return -1;
    daqp->settings->primal_tol = d->daqp_primal_tol;
    wk->Q_other_dt = -1.0;
    return process_noise(wk, d, d->sample_time, wk->Q_sample);
}

void nmpc_step_free(NmpcStepWork *wk) {
    if (!wk->daqp) return;
    free_daqp_workspace(wk->daqp);
    free_daqp_ldp(wk->daqp);
    wk->daqp = NULL;
}

void nmpc_state_reset(NmpcState *s, const NmpcData *d) {
    int k;
    memset(s, 0, sizeof *s);
    for (k = 0; k < NZ; k++) s->P[k + k * NZ] = d->initial_var;
}

static double clip(double x, double lo, double hi) { return x < lo ? lo : (x > hi ? hi : x); }

/* The linearisation [A | B c] at the estimate (ControlModel.continuous), its ZOH over the sample time and the
 * condensed QP, into the state. */
static int linearize(NmpcStepWork *wk, const NmpcData *d, const NmpcOptions *o, NmpcState *s) {
    if (nmpc_linearize(&wk->kernels, d, s->z, s->h_w, s->Ac, s->BCc)) return -1;
    memcpy(s->point, s->z, sizeof s->point);
    memcpy(s->point_h_w, s->h_w, sizeof s->point_h_w);
    if (nmpc_zero_order_hold(&wk->kernels, s->Ac, s->BCc, NB, d->sample_time, s->Ad, s->BCd)) return -1;
    nmpc_condense(&wk->kernels, d, s->Ad, s->BCd, o->terminal_cost, s->H, s->F, s->g0);
    return 0;
}

/* DAQP's working set from the last solution's multipliers shifted along the control horizon (the last block
 * repeated): active at the upper bound for a positive multiplier, at the lower for a negative one. */
static void warm_start(NmpcStepWork *wk, const NmpcState *s) {
    int k;
    for (k = 0; k < NQP; k++) {
        const double lam = s->has_multipliers ? s->multipliers[k + NU < NQP ? k + NU : k] : 0.0;
        wk->sense[k] = lam > 0.0 ? ACTIVE : (lam < 0.0 ? (ACTIVE | LOWER) : 0);
    }
}

/* One DAQP solve of (s->H, wk->f) from the warm start; 1 for an accepted solution (in wk->qp_x, wk->qp_lam). */
static int solve_qp(NmpcStepWork *wk, const NmpcData *d, const NmpcOptions *o, NmpcState *s, NmpcStepInfo *info) {
    DAQPResult result;
    int k, flag, ok;
    memcpy(wk->qp_f, wk->f, sizeof wk->qp_f);
    wk->daqp->settings->iter_limit = o->iteration_limit;
    s->stats[SOLVES]++;
    info->residual = 0.0;
    memset(&result, 0, sizeof result);
    result.x = wk->qp_x;
    result.lam = wk->qp_lam;
    if (!wk->hessian_loaded || memcmp(wk->qp_H, s->H, sizeof wk->qp_H) != 0) {
        memcpy(wk->qp_H, s->H, sizeof wk->qp_H);
        warm_start(wk, s);
        flag = daqp_update_ldp(DAQP_UPDATE_Rinv | DAQP_UPDATE_v | DAQP_UPDATE_sense, wk->daqp, &wk->qp);
        wk->hessian_loaded = flag >= 0;
        if (flag < 0) {
            info->exitflag = flag;
            return 0;
        }
        daqp_solve(&result, wk->daqp);            /* dropped: completes the factorisation of this H */
    }
    warm_start(wk, s);
    flag = daqp_update_ldp(DAQP_UPDATE_v | DAQP_UPDATE_sense, wk->daqp, &wk->qp);
    if (flag < 0) {
        wk->hessian_loaded = 0;
        info->exitflag = flag;
        return 0;
    }
    daqp_solve(&result, wk->daqp);
    info->exitflag = result.exitflag;
    ok = result.exitflag == 1;
    for (k = 0; k < NQP && ok; k++) ok = isfinite(wk->qp_x[k]);
    if (ok) {
        info->residual = nmpc_kkt_residual(s->H, wk->f, wk->qp_x, d->qp_lb, d->qp_ub);
        if (isfinite(info->residual) && info->residual > s->max_kkt_residual) s->max_kkt_residual = info->residual;
        ok = info->residual <= d->kkt_tol;
    }
    return ok;
}

/* Time update over h with the command (physical units) and the linearisation held over h. */
static int kalman_predict(NmpcStepWork *wk, const NmpcData *d, NmpcState *s, double h) {
    const double *Ad = s->Ad, *BCd = s->BCd, *Q = wk->Q_sample;
    int i;
    if (fabs(h - d->sample_time) > 1e-12 * d->sample_time) {
        if (nmpc_zero_order_hold(&wk->kernels, s->Ac, s->BCc, NB, h, wk->held_Ad, wk->held_BCd)) return -1;
        if (h != wk->Q_other_dt) {
            if (process_noise(wk, d, h, wk->Q_other)) return -1;
            wk->Q_other_dt = h;
        }
        Ad = wk->held_Ad;
        BCd = wk->held_BCd;
        Q = wk->Q_other;
    }
    for (i = 0; i < NU; i++) s->u_held[i] = s->command[i] / d->input_scale[i];
    nmpc_kalman_predict(&wk->kernels, Ad, BCd, Q, s->u_held, s->z, s->P);
    for (i = 0; i < 3; i++) s->h_w[i] -= s->command[NPZT + i] * h;
    return 0;
}

/* The command when the QP was not solved: the shifted previous plan, at most NCTRL - 1 times in a row, then the
 * saturated linear feedback. */
static void fall_back(const NmpcData *d, NmpcState *s, double *u_scaled, NmpcStepInfo *info) {
    int i, j;
    s->stats[SOLVER_FAILURES]++;
    s->has_multipliers = 0;
    info->qp_failed = 1;
    if (s->has_plan && s->shifted < NCTRL - 1) {
        memmove(s->plan, s->plan + NU, sizeof(double) * (NQP - NU));
        s->shifted++;
        s->stats[FALLBACK_SHIFTED_PLAN]++;
        memcpy(u_scaled, s->plan, sizeof(double) * NU);
        return;
    }
    s->has_plan = 0;
    s->stats[FALLBACK_LINEAR_FEEDBACK]++;
    info->fallback_linear_feedback = 1;
    for (i = 0; i < NU; i++) {
        double v = 0.0;
        for (j = 0; j < NZ; j++) v -= d->lqr_gain[i + j * NU] * s->z[j];
        u_scaled[i] = clip(v, d->qp_lb[i], d->qp_ub[i]);
    }
}

NmpcStatus nmpc_step(NmpcStepWork *wk, const NmpcData *d, const NmpcOptions *o, NmpcState *s, const double *y,
                     double h, NmpcStepInfo *info) {
    double u_scaled[NU], distance = 0.0;
    int i, j;
    memset(info, 0, sizeof *info);
    if (nmpc_kalman_update(&wk->kernels, d, y, o->noise_var, s->u_held, s->z, s->P)) return NMPC_SINGULAR_INNOVATION;
    for (i = 0; i < NZ; i++)
        if (!isfinite(s->z[i])) return NMPC_ESTIMATE_NOT_FINITE;
    for (i = 0; i < NZ; i++) distance = fmax(distance, fabs(s->z[i] - s->point[i]));
    if (!s->has_model || o->relinearize_tol <= 0.0 || distance > o->relinearize_tol) {
        if (linearize(wk, d, o, s)) return NMPC_LINEARIZATION_NOT_FINITE;
        s->has_model = 1;
        s->stats[LINEARIZATIONS]++;
    }
    for (i = 0; i < NQP; i++) {                 /* f = F z + g0 + G_rate u_prev */
        double v = s->g0[i];
        for (j = 0; j < NZ; j++) v += s->F[i + j * NQP] * s->z[j];
        for (j = 0; j < NU; j++) v += d->rate_gradient[i + j * NQP] * (s->command[j] / d->input_scale[j]);
        wk->f[i] = v;
    }
    if (solve_qp(wk, d, o, s, info)) {
        memcpy(s->plan, wk->qp_x, sizeof s->plan);
        memcpy(s->multipliers, wk->qp_lam, sizeof s->multipliers);
        s->has_plan = s->has_multipliers = 1;
        s->shifted = 0;
        memcpy(u_scaled, s->plan, sizeof u_scaled);
    } else {
        fall_back(d, s, u_scaled, info);
    }
    for (i = 0; i < NU; i++)
        s->command[i] = clip(u_scaled[i] * d->input_scale[i], d->command_min[i], d->command_max[i]);
    for (i = 0; i < NU; i++)
        if (!isfinite(s->command[i])) return NMPC_COMMAND_NOT_FINITE;
    if (kalman_predict(wk, d, s, h)) return NMPC_LINEARIZATION_NOT_FINITE;
    s->stats[STEPS]++;
    return NMPC_OK;
}
