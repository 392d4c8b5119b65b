/* Small dense linear algebra for the C NMPC (see dense_linalg.h). */
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC optimize("O3")     /* vectorises mat_mul's column updates (the same operations per element, the same result) */
#endif
#include <math.h>
#include <string.h>

#include "dense_linalg.h"

void mat_mul(int m, int k, int n, const double *restrict A, int ta, const double *restrict B, int tb, double alpha,
             double beta, double *restrict C) {
    int i, j, l;
    for (j = 0; j < n; j++) {
        double *restrict c = C + (size_t)j * m;
        if (beta == 0.0)
            memset(c, 0, sizeof(double) * (size_t)m);
        else if (beta != 1.0)
            for (i = 0; i < m; i++) c[i] *= beta;
        if (!ta) {                                   /* C[:, j] += alpha A[:, l] op(B)[l, j], 4 columns at a time */
            for (l = 0; l + 3 < k; l += 4) {
                double b[4];
                int q;
                const double *restrict a0 = A + (size_t)l * m, *restrict a1 = a0 + m, *restrict a2 = a1 + m,
                                       *restrict a3 = a2 + m;
                for (q = 0; q < 4; q++) b[q] = alpha * (tb ? B[j + (size_t)(l + q) * n] : B[l + q + (size_t)j * k]);
                for (i = 0; i < m; i++) c[i] += a0[i] * b[0] + a1[i] * b[1] + a2[i] * b[2] + a3[i] * b[3];
            }
            for (; l < k; l++) {
                const double b = alpha * (tb ? B[j + (size_t)l * n] : B[l + (size_t)j * k]);
                const double *restrict a = A + (size_t)l * m;
                for (i = 0; i < m; i++) c[i] += a[i] * b;
            }
        } else {                                     /* C[i, j] += alpha A[:, i] . op(B)[:, j] */
            for (i = 0; i < m; i++) {
                const double *restrict a = A + (size_t)i * k;
                double s = 0.0;
                if (!tb) {
                    const double *restrict b = B + (size_t)j * k;
                    for (l = 0; l < k; l++) s += a[l] * b[l];
                } else {
                    for (l = 0; l < k; l++) s += a[l] * B[j + (size_t)l * n];
                }
                c[i] += alpha * s;
            }
        }
    }
}

int lu_solve(int n, double *A, int *pivots, int nrhs, double *B) {
    int i, j, k;
    for (k = 0; k < n; k++) {                        /* LU = P A, column k */
        int p = k;
        double big = fabs(A[k + (size_t)k * n]);
        for (i = k + 1; i < n; i++)
            if (fabs(A[i + (size_t)k * n]) > big) {
                big = fabs(A[i + (size_t)k * n]);
                p = i;
            }
        pivots[k] = p;
        if (!(big > 0.0) || !isfinite(big)) return -1;
        if (p != k)
            for (j = 0; j < n; j++) {
                const double t = A[k + (size_t)j * n];
                A[k + (size_t)j * n] = A[p + (size_t)j * n];
                A[p + (size_t)j * n] = t;
            }
        for (i = k + 1; i < n; i++) A[i + (size_t)k * n] /= A[k + (size_t)k * n];
        for (j = k + 1; j < n; j++) {
            const double a = A[k + (size_t)j * n];
            if (a == 0.0) continue;
            for (i = k + 1; i < n; i++) A[i + (size_t)j * n] -= A[i + (size_t)k * n] * a;
        }
    }
    for (j = 0; j < nrhs; j++) {
        double *b = B + (size_t)j * n;
        for (k = 0; k < n; k++)
            if (pivots[k] != k) {
                const double t = b[k];
                b[k] = b[pivots[k]];
                b[pivots[k]] = t;
            }
        for (k = 0; k < n; k++)                      /* L y = P b (unit lower) */
            for (i = k + 1; i < n; i++) b[i] -= A[i + (size_t)k * n] * b[k];
        for (k = n - 1; k >= 0; k--) {               /* U x = y */
            b[k] /= A[k + (size_t)k * n];
            for (i = 0; i < k; i++) b[i] -= A[i + (size_t)k * n] * b[k];
        }
    }
    return 0;
}

/* Pade-13 coefficients b_0..b_13 and the 1-norm bound theta_13 below which it is accurate to double precision. */
static const double PADE13[14] = {64764752532480000.0, 32382376266240000.0, 7771770303897600.0,
                                  1187353796428800.0,  129060195264000.0,   10559470521600.0,
                                  670442572800.0,      33522128640.0,       1323241920.0,
                                  40840800.0,          960960.0,            16380.0,
                                  182.0,               1.0};
#define THETA13 5.371920351148152

/* Top block rows (n x (n + m), leading dimension n) of X Y for block matrices X = [[X11, X12], [0, 0]] and
 * Y = [[Y11, Y12], [0, c I]]: [X11 Y11, X11 Y12 + c X12]. */
static void top_product(int n, int m, const double *X, const double *Y, double c, double *out) {
    int i;
    mat_mul(n, n, n + m, X, 0, Y, 0, 1.0, 0.0, out);
    if (c != 0.0)
        for (i = 0; i < n * m; i++) out[n * n + i] += c * X[n * n + i];
}

int zoh_exponential(int n, int m, const double *M, double *E, double *work, int *pivots) {
    const size_t nt = (size_t)n * (size_t)(n + m);
    double *As = work, *A2 = work + nt, *A4 = work + 2 * nt, *A6 = work + 3 * nt, *U = work + 4 * nt,
           *V = work + 5 * nt, *T = work + 6 * nt;
    const double *b = PADE13;
    double norm = 0.0, scale;
    int i, j, s = 0;
    size_t q;
    for (j = 0; j < n + m; j++) {                    /* the 1-norm of [[M11, M12], [0, 0]] */
        double column = 0.0;
        for (i = 0; i < n; i++) {
            if (!isfinite(M[i + (size_t)j * n])) return -1;
            column += fabs(M[i + (size_t)j * n]);
        }
        if (column > norm) norm = column;
    }
    if (norm > THETA13) s = (int)ceil(log2(norm / THETA13));
    scale = ldexp(1.0, -s);
    for (q = 0; q < nt; q++) As[q] = M[q] * scale;
    top_product(n, m, As, As, 0.0, A2);              /* every power has zero bottom rows */
    top_product(n, m, A2, A2, 0.0, A4);
    top_product(n, m, A4, A2, 0.0, A6);
    /* U = As [A6 (b13 A6 + b11 A4 + b9 A2) + b7 A6 + b5 A4 + b3 A2 + b1 I] */
    for (q = 0; q < nt; q++) T[q] = b[13] * A6[q] + b[11] * A4[q] + b[9] * A2[q];
    top_product(n, m, A6, T, 0.0, V);
    for (q = 0; q < nt; q++) V[q] += b[7] * A6[q] + b[5] * A4[q] + b[3] * A2[q];
    for (i = 0; i < n; i++) V[i + (size_t)i * n] += b[1];
    top_product(n, m, As, V, b[1], U);               /* V's bottom right block is b1 I */
    /* V = A6 (b12 A6 + b10 A4 + b8 A2) + b6 A6 + b4 A4 + b2 A2 + b0 I (bottom right b0 I) */
    for (q = 0; q < nt; q++) T[q] = b[12] * A6[q] + b[10] * A4[q] + b[8] * A2[q];
    top_product(n, m, A6, T, 0.0, V);
    for (q = 0; q < nt; q++) V[q] += b[6] * A6[q] + b[4] * A4[q] + b[2] * A2[q];
    for (i = 0; i < n; i++) V[i + (size_t)i * n] += b[0];
    /* (V - U) E = V + U with bottom rows [0, b0 I] on both sides: E = [[E11, E12], [0, I]],
     * (V - U)11 [E11, E12] = [(V + U)11, (V + U)12 - (V - U)12] */
    for (q = 0; q < nt; q++) {
        T[q] = V[q] - U[q];
        E[q] = V[q] + U[q];
    }
    for (q = (size_t)n * n; q < nt; q++) E[q] -= T[q];
    if (lu_solve(n, T, pivots, n + m, E)) return -1;
    for (i = 0; i < s; i++) {                        /* [[E11, E12], [0, I]]^2 = [[E11^2, E11 E12 + E12], [0, I]] */
        top_product(n, m, E, E, 1.0, T);
        memcpy(E, T, sizeof(double) * nt);
    }
    return 0;
}
