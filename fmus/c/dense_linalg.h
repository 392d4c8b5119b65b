/* Small dense linear algebra for the C NMPC (column-major, no allocation: the caller passes every buffer).
 *
 *   mat_mul(m, k, n, A, ta, B, tb, alpha, beta, C)   C = alpha op(A) op(B) + beta C, op(X) = X or X^T
 *                                                    (C is m x n, op(A) m x k, op(B) k x n; C must not
 *                                                    overlap A or B)
 *   lu_solve(n, A, pivots, nrhs, B)                   B <- A^-1 B by LU with partial pivoting (A overwritten,
 *                                                    the method of LAPACK's dgesv); -1 for a singular A
 *   matrix_exponential(n, A, E, work, pivots)        E = exp(A): scaling and squaring with the degree-13 Pade
 *                                                    approximant (Higham, SIAM J. Matrix Anal. Appl. 26, 2005,
 *                                                    the method of scipy.linalg.expm); work holds EXPM_WORK(n)
 *                                                    doubles, pivots n ints; -1 for a non-finite A
 */
#ifndef FLEXSAT_DENSE_LINALG_H
#define FLEXSAT_DENSE_LINALG_H

#define EXPM_WORK(n) (7 * (n) * (n))

void mat_mul(int m, int k, int n, const double *restrict A, int ta, const double *restrict B, int tb, double alpha,
             double beta, double *restrict C);
int lu_solve(int n, double *A, int *pivots, int nrhs, double *B);
int matrix_exponential(int n, const double *A, double *E, double *work, int *pivots);

#endif
