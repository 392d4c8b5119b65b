/* exp(Z) and phi_1..3(Z) by scaling and squaring of a block exponential (see phi_functions.h). */
#include <math.h>
#include <string.h>

#include "phi_functions.h"

#define TAYLOR_DEGREE 18

/* C = A B for m x m column-major matrices. */
static void multiply(int m, const double *A, const double *B, double *C) {
    int i, j, k;
    memset(C, 0, sizeof(double) * (size_t)m * (size_t)m);
    for (j = 0; j < m; j++)
        for (k = 0; k < m; k++) {
            const double b = B[k + j * m];
            if (b == 0.0) continue;
            for (i = 0; i < m; i++) C[i + j * m] += A[i + k * m] * b;
        }
}

int phi_functions(int n, const double *Z, double *E, double *phi1, double *phi2, double *phi3, double *work) {
    const int m = 4 * n;
    const size_t mm = (size_t)m * (size_t)m;
    double *A = work, *T = work + mm, *tmp = work + 2 * mm;
    double norm = 0.0, scale;
    int i, j, k, squarings = 0;
    double *out[4];
    memset(A, 0, sizeof(double) * mm);
    for (j = 0; j < n; j++)
        for (i = 0; i < n; i++) {
            if (!isfinite(Z[i + j * n])) return -1;
            A[i + j * m] = Z[i + j * n];
        }
    for (k = 0; k < 3; k++)
        for (i = 0; i < n; i++) A[(k * n + i) + ((k + 1) * n + i) * m] = 1.0;
    for (j = 0; j < m; j++) {
        double column = 0.0;
        for (i = 0; i < m; i++) column += fabs(A[i + j * m]);
        if (column > norm) norm = column;
    }
    while (norm > 0.25) {
        norm *= 0.5;
        squarings++;
    }
    scale = ldexp(1.0, -squarings);
    for (i = 0; i < (int)mm; i++) A[i] *= scale;
    /* Horner: T = I + A (I + A/2 (I + A/3 (... (I + A/K)))) */
    memset(T, 0, sizeof(double) * mm);
    for (i = 0; i < m; i++) T[i + i * m] = 1.0;
    for (k = TAYLOR_DEGREE; k >= 1; k--) {
        multiply(m, A, T, tmp);
        for (i = 0; i < (int)mm; i++) T[i] = tmp[i] / k;
        for (i = 0; i < m; i++) T[i + i * m] += 1.0;
    }
    for (k = 0; k < squarings; k++) {
        multiply(m, T, T, tmp);
        memcpy(T, tmp, sizeof(double) * mm);
    }
    out[0] = E; out[1] = phi1; out[2] = phi2; out[3] = phi3;
    for (k = 0; k < 4; k++)
        for (j = 0; j < n; j++)
            for (i = 0; i < n; i++) out[k][i + j * n] = T[i + (k * n + j) * m];
    return 0;
}
