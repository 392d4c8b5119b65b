/* The NMPC's numerical kernels (nmpc_kernels.h), in scaled control coordinates (controllers/control_model.py,
 * z = S^-1 [theta, W, omega, dW/dt], u = S_u^-1 [V, tau_w]). */
#include <math.h>
#include <string.h>

#include "nmpc_kernels.h"

long nmpc_work_bytes(void) { return (long)sizeof(NmpcWork); }

void nmpc_work_set(NmpcWork *wk, casadi_int_t *iw, double *w) {
    wk->iw = iw;
    wk->w = w;
}

int nmpc_rom_work(long long *n_iw, long long *n_w) {
    casadi_int_t n_arg, n_res, iw, w;
    rom_linearize_work(&n_arg, &n_res, &iw, &w);
    *n_iw = iw;
    *n_w = w;
    return (n_arg > NMPC_MAX_ARGS || n_res > NMPC_MAX_ARGS) ? -1 : 0;
}

/* The top block rows of exp([[A, B], [0, 0]] dt) (zoh_exponential: the bottom rows are never formed). */
int nmpc_zero_order_hold(NmpcWork *wk, const double *A, const double *B, int m, double dt, double *Ad, double *Bd) {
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

/* Scatter a CasADi output (compressed column storage) into a dense column-major matrix. */
static void densify(const casadi_int_t *sp, const double *nz, double *dense) {
    const casadi_int_t rows = sp[0], cols = sp[1], *colind = sp + 2, *row = sp + 3 + cols;
    casadi_int_t j, k;
    memset(dense, 0, sizeof(double) * (size_t)(rows * cols));
    for (j = 0; j < cols; j++)
        for (k = colind[j]; k < colind[j + 1]; k++) dense[row[k] + j * rows] = nz[k];
}

int nmpc_linearize(NmpcWork *wk, const NmpcData *d, const double *z, const double *h_w, double *Ac, double *BCc) {
    double zp[NZ], fz[NZ], q0, t2 = 0.0;
    const double *theta = zp, *omega = zp + 3 + NQ;
    int i, j;
    for (i = 0; i < NZ; i++) zp[i] = z[i] * d->state_scale[i];
    for (i = 0; i < 3; i++) t2 += theta[i] * theta[i];
    q0 = sqrt(fmax(1.0 - t2 / 4.0, 0.0));
    memset(wk->x_full, 0, sizeof wk->x_full);
    memset(wk->u0, 0, sizeof wk->u0);
    memset(wk->d0, 0, sizeof wk->d0);
    wk->x_full[X_QUATERNION] = q0;
    for (i = 0; i < 3; i++) wk->x_full[X_QUATERNION + 1 + i] = theta[i] / 2.0;
    for (i = 0; i < NZ - 3; i++) wk->x_full[d->design_rows[i]] = zp[3 + i];
    for (i = 0; i < 3; i++) wk->x_full[X_WHEEL_MOMENTUM + i] = h_w[i];
    wk->arg[0] = wk->x_full;
    wk->arg[1] = wk->u0;
    wk->arg[2] = wk->d0;
    wk->arg[3] = d->rom_p;
    wk->res[0] = wk->f_full;
    wk->res[1] = wk->A_nz;
    wk->res[2] = wk->B_nz;
    wk->res[3] = wk->E_nz;
    if (rom_linearize(wk->arg, wk->res, wk->iw, wk->w, 0)) return -1;
    densify(rom_linearize_sparsity_out(1), wk->A_nz, wk->A_full);
    densify(rom_linearize_sparsity_out(2), wk->B_nz, wk->B_full);
    /* physical units first: attitude rows from the exact theta kinematics, the rest from the ROM's rows */
    memset(Ac, 0, sizeof(double) * NZ * NZ);
    memset(BCc, 0, sizeof(double) * NZ * NB);
    {
        const double W[9] = {0.0, omega[2], -omega[1], -omega[2], 0.0, omega[0], omega[1], -omega[0], 0.0};
        const double Th[9] = {0.0, theta[2], -theta[1], -theta[2], 0.0, theta[0], theta[1], -theta[0], 0.0};
        for (j = 0; j < 3; j++)
            for (i = 0; i < 3; i++) {
                Ac[i + j * NZ] = -omega[i] * theta[j] / (4.0 * q0) - 0.5 * W[i + 3 * j];
                Ac[i + (3 + NQ + j) * NZ] = (i == j ? q0 : 0.0) + 0.5 * Th[i + 3 * j];
            }
        for (i = 0; i < 3; i++) {
            fz[i] = q0 * omega[i];
            for (j = 0; j < 3; j++) fz[i] += 0.5 * Th[i + 3 * j] * omega[j];
        }
    }
    for (i = 0; i < NZ - 3; i++) {
        const int r = d->design_rows[i];
        for (j = 0; j < NZ - 3; j++) Ac[(3 + i) + (3 + j) * NZ] = wk->A_full[r + d->design_rows[j] * NXR];
        for (j = 0; j < NU; j++) BCc[(3 + i) + j * NZ] = wk->B_full[r + j * NXR];
        fz[3 + i] = wk->f_full[r];
    }
    /* scaled: A_s = S^-1 A S, B_s = S^-1 B S_u, c = S^-1 f - A_s z */
    for (i = 0; i < NZ; i++) {
        double c = fz[i] / d->state_scale[i];
        for (j = 0; j < NZ; j++) {
            Ac[i + j * NZ] *= d->state_scale[j] / d->state_scale[i];
            c -= Ac[i + j * NZ] * z[j];
        }
        for (j = 0; j < NU; j++) BCc[i + j * NZ] *= d->input_scale[j] / d->state_scale[i];
        BCc[i + NU * NZ] = c;
    }
    for (i = 0; i < NZ * NZ; i++)
        if (!isfinite(Ac[i])) return -1;
    for (i = 0; i < NZ * NB; i++)
        if (!isfinite(BCc[i])) return -1;
    return 0;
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

/* The cost of NMPCController.condense (controllers/nmpc.py) by a backward recursion instead of the stacked
 * products. Inputs u_i, i = 0..NPRED-1, with u_i = U_min(i, L) (L = NCTRL - 1) and the affine column cd applied at
 * every stage; stage weights Q_i on z_(i+1) (K_y, P_f at the last stage when terminal_cost):
 *     P_i = Q_i + Ad^T P_(i+1) Ad (P_(NPRED-1) = Q_(NPRED-1)),  Y_i = P_i [Bd cd],
 *     Ysum_i = sum_(j >= i) (Ad^T)^(j-i) Y_j = Y_i + Ad^T Ysum_(i+1),
 * the Hessian of the free inputs (i <= j) Hfull_ij = (Ad^(j-i) Bd)^T P_j Bd, and from these
 *     H_ab = Hfull_ab (a <= b < L),  H_aL = sum_(j >= L) Hfull_aj = (Ad^(L-a) Bd)^T Ysum_L Bd-columns,
 *     H_LL = sum_(i >= L) (R_i + R_i^T - Hfull_ii),  R_i = sum_(j >= i) Hfull_ij = Bd^T Ysum_i Bd-columns,
 *     F_i = Bd^T P_i Ad^(i+1) (summed over i >= L for block L),
 *     g0_i = Bd^T Ysum_i cd-column + (P_i Bd)^T sum_(p=1..i) Ad^p cd (summed over i >= L for block L);
 * the same H, F, g0 as the stacked sums over the stages, in about half the operations. */
void nmpc_condense(NmpcWork *wk, const NmpcData *d, const double *Ad, const double *BCd, int terminal_cost,
                   double *H, double *F, double *g0) {
    const size_t nn = (size_t)NZ * NZ, nb = (size_t)NZ * NB;
    const int L = NCTRL - 1;
    int s, i, j, a;
    /* Ad^s (s = 0..NPRED), Ad^s [Bd cd] and their partial sums (s = 0..NPRED-1) */
    memset(wk->powers, 0, sizeof(double) * nn);
    for (i = 0; i < NZ; i++) wk->powers[i + i * NZ] = 1.0;
    for (s = 0; s < NPRED; s++) {
        mat_mul(NZ, NZ, NZ, Ad, 0, wk->powers + s * nn, 0, 1.0, 0.0, wk->powers + (s + 1) * nn);
        if (s == 0)
            memcpy(wk->columns, BCd, sizeof(double) * nb);
        else
            mat_mul(NZ, NZ, NB, Ad, 0, wk->columns + (s - 1) * nb, 0, 1.0, 0.0, wk->columns + s * nb);
        for (i = 0; i < (int)nb; i++)
            wk->sums[s * nb + i] = wk->columns[s * nb + i] + (s > 0 ? wk->sums[(s - 1) * nb + i] : 0.0);
    }
    for (j = 0; j < NZ; j++)
        for (i = 0; i < NZ; i++) wk->AdT[i + j * NZ] = Ad[j + i * NZ];
    /* backward: P_s, Y_s, Ysum_s */
    memcpy(wk->Pm, terminal_cost ? d->terminal : d->ky, sizeof(double) * nn);
    for (s = NPRED - 1; s >= 0; s--) {
        double *Y = wk->Y + s * nb, *Ysum = wk->Ysum + s * nb;
        mat_mul(NZ, NZ, NB, wk->Pm, 0, BCd, 0, 1.0, 0.0, Y);
        memcpy(Ysum, Y, sizeof(double) * nb);
        if (s < NPRED - 1) mat_mul(NZ, NZ, NB, wk->AdT, 0, Ysum + nb, 0, 1.0, 1.0, Ysum);
        if (s > 0) {
            mat_mul(NZ, NZ, NZ, wk->Pm, 0, Ad, 0, 1.0, 0.0, wk->PA);
            memcpy(wk->Pm, d->ky, sizeof(double) * nn);
            mat_mul(NZ, NZ, NZ, wk->AdT, 0, wk->PA, 0, 1.0, 1.0, wk->Pm);
        }
    }
    memset(H, 0, sizeof(double) * NQP * NQP);
    memset(F, 0, sizeof(double) * NQP * NZ);
    memset(g0, 0, sizeof(double) * NQP);
    for (a = 0; a < NCTRL; a++) {
        const int last = a == L;
        /* Hessian blocks (a, b), b >= a */
        for (j = a; j < L; j++) {                                   /* b = j < L */
            mat_mul(NU, NZ, NU, wk->columns + (j - a) * nb, 1, wk->Y + j * nb, 0, 1.0, 0.0, wk->blk);
            add_block(H, a, j, wk->blk, NU);
        }
        if (!last) {
            mat_mul(NU, NZ, NU, wk->columns + (L - a) * nb, 1, wk->Ysum + L * nb, 0, 1.0, 0.0, wk->blk);
            add_block(H, a, L, wk->blk, NU);
        } else {
            for (i = L; i < NPRED; i++) {                           /* R_i + R_i^T - Hfull_ii */
                mat_mul(NU, NZ, NU, BCd, 1, wk->Ysum + i * nb, 0, 1.0, 0.0, wk->blk);
                for (j = 0; j < NU * NU; j++) wk->blk2[j] = wk->blk[(j % NU) * NU + j / NU];
                mat_mul(NU, NZ, NU, BCd, 1, wk->Y + i * nb, 0, -1.0, 1.0, wk->blk);
                for (j = 0; j < NU * NU; j++) wk->blk[j] += wk->blk2[j];
                add_block(H, L, L, wk->blk, NU);
            }
        }
        /* F and g0 rows of block a: stage a, or stages L..NPRED-1 for the held block */
        for (i = a; i < (last ? NPRED : a + 1); i++) {
            const double *Y = wk->Y + i * nb;
            mat_mul(NU, NZ, NZ, Y, 1, wk->powers + (i + 1) * nn, 0, 1.0, 0.0, wk->blk);
            for (j = 0; j < NZ; j++)
                for (s = 0; s < NU; s++) F[(a * NU + s) + j * NQP] += wk->blk[s + j * NU];
            for (j = 0; j < NZ; j++) wk->v[j] = wk->sums[i * nb + NU * NZ + j] - BCd[NU * NZ + j];
            mat_mul(NU, NZ, 1, Y, 1, wk->v, 0, 1.0, 1.0, g0 + a * NU);
            mat_mul(NU, NZ, 1, BCd, 1, wk->Ysum + i * nb + NU * NZ, 0, 1.0, 1.0, g0 + a * NU);
        }
    }
    for (j = 0; j < NQP; j++)
        for (i = 0; i < j; i++) {
            const double h = 0.5 * (H[i + j * NQP] + H[j + i * NQP]);
            H[i + j * NQP] = H[j + i * NQP] = h;
        }
    for (i = 0; i < NQP * NQP; i++) H[i] += d->input_weight[i];
}

/* K = P C^T (C P C^T + R)^-1, z += K (y_m - C z - D u_held), P = (I - K C) P (I - K C)^T + K R K^T, with
 * y_m = [s, 2 sign(q0) q_vec, omega]. */
int nmpc_kalman_update(NmpcWork *wk, const NmpcData *d, const double *y, const double *R, const double *u_held,
                       double *z, double *P) {
    const double sign = y[NPZT] < 0.0 ? -1.0 : 1.0;
    int i, j;
    memcpy(wk->y_m, y, sizeof(double) * NPZT);
    for (i = 0; i < 3; i++) {
        wk->y_m[NPZT + i] = 2.0 * sign * y[NPZT + 1 + i];
        wk->y_m[NPZT + 3 + i] = y[NPZT + 4 + i];
    }
    memcpy(wk->innovation, wk->y_m, sizeof wk->innovation);
    mat_mul(NMEAS, NZ, 1, d->meas_c, 0, z, 0, -1.0, 1.0, wk->innovation);
    mat_mul(NMEAS, NU, 1, d->meas_d, 0, u_held, 0, -1.0, 1.0, wk->innovation);
    mat_mul(NMEAS, NZ, NZ, d->meas_c, 0, P, 0, 1.0, 0.0, wk->CP);
    mat_mul(NMEAS, NZ, NMEAS, wk->CP, 0, d->meas_c, 1, 1.0, 0.0, wk->S);
    for (i = 0; i < NMEAS; i++) wk->S[i + i * NMEAS] += R[i];
    memcpy(wk->KT, wk->CP, sizeof wk->KT);
    if (lu_solve(NMEAS, wk->S, wk->pivots, NZ, wk->KT)) return -1;      /* K^T = (C P C^T + R)^-1 C P */
    for (j = 0; j < NMEAS; j++)
        for (i = 0; i < NZ; i++) {
            wk->K[i + j * NZ] = wk->KT[j + i * NMEAS];
            wk->KR[i + j * NZ] = wk->K[i + j * NZ] * R[j];
        }
    mat_mul(NZ, NMEAS, 1, wk->K, 0, wk->innovation, 0, 1.0, 1.0, z);
    mat_mul(NZ, NMEAS, NZ, wk->K, 0, d->meas_c, 0, -1.0, 0.0, wk->T1);
    for (i = 0; i < NZ; i++) wk->T1[i + i * NZ] += 1.0;
    mat_mul(NZ, NZ, NZ, wk->T1, 0, P, 0, 1.0, 0.0, wk->T2);
    mat_mul(NZ, NZ, NZ, wk->T2, 0, wk->T1, 1, 1.0, 0.0, P);
    mat_mul(NZ, NMEAS, NZ, wk->KR, 0, wk->K, 1, 1.0, 1.0, P);
    return 0;
}

void nmpc_kalman_predict(NmpcWork *wk, const double *Ad, const double *BCd, const double *Q, const double *u_held,
                         double *z, double *P) {
    int i;
    memcpy(wk->zn, BCd + NU * NZ, sizeof wk->zn);
    mat_mul(NZ, NZ, 1, Ad, 0, z, 0, 1.0, 1.0, wk->zn);
    mat_mul(NZ, NU, 1, BCd, 0, u_held, 0, 1.0, 1.0, wk->zn);
    memcpy(z, wk->zn, sizeof wk->zn);
    mat_mul(NZ, NZ, NZ, Ad, 0, P, 0, 1.0, 0.0, wk->T1);
    mat_mul(NZ, NZ, NZ, wk->T1, 0, Ad, 1, 1.0, 0.0, P);
    for (i = 0; i < NZ * NZ; i++) P[i] += Q[i];
}

static double clip(double x, double lo, double hi) { return x < lo ? lo : (x > hi ? hi : x); }

double nmpc_kkt_residual(const double *H, const double *f, const double *x, const double *lb, const double *ub) {
    double natural = 0.0, violation = 0.0;
    int i, j;
    for (i = 0; i < NQP; i++)
        if (!isfinite(x[i])) return HUGE_VAL;
    for (i = 0; i < NQP; i++) {
        double g = f[i];
        for (j = 0; j < NQP; j++) g += H[i + j * NQP] * x[j];
        natural = fmax(natural, fabs(x[i] - clip(x[i] - g, lb[i], ub[i])));
        violation = fmax(violation, fmax(lb[i] - x[i], x[i] - ub[i]));
    }
    return natural + violation;
}
