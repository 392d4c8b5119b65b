/* Small dense linear algebra for the NMPC kernels (nmpc_kernels.c) and the C LQG (column-major, no
 * allocation: the caller passes every buffer).
 *
 *   mat_mul(m, k, n, A, ta, B, tb, alpha, beta, C)   C = alpha op(A) op(B) + beta C, op(X) = X or X^T
 *                                                    (C is m x n, op(A) m x k, op(B) k x n; C must not
 *                                                    overlap A or B)
 *   lu_solve(n, A, pivots, nrhs, B)                   B <- A^-1 B by LU with partial pivoting (A overwritten,
 *                                                    the method of LAPACK's dgesv); -1 for a singular A
 *   zoh_exponential(n, m, M, E, work, pivots)        the top block rows [E11, E12] of exp([[M11, M12], [0, 0]])
 *                                                    (the zero-order hold's block matrix; M and E n x (n + m),
 *                                                    leading dimension n): scaling and squaring with the
 *                                                    degree-13 Pade approximant (Higham, SIAM J. Matrix Anal.
 *                                                    Appl. 26, 2005, as scipy.linalg.expm) of the block matrix,
 *                                                    every product and the solve done on the top block rows
 *                                                    only (the powers' bottom rows are zero, the approximant's
 *                                                    [0, b I], the result's [0, I]): about a third of the work
 *                                                    of the full (n + m) x (n + m) matrix; work holds
 *                                                    ZOH_WORK(n, m) doubles, pivots n ints; -1 for a
 *                                                    non-finite M
 */
#ifndef FLEXSAT_DENSE_LINALG_H
#define FLEXSAT_DENSE_LINALG_H

#define ZOH_WORK(n, m) (7 * (n) * ((n) + (m)))

void mat_mul(int m, int k, int n, const double *restrict A, int ta, const double *restrict B, int tb, double alpha,
             double beta, double *restrict C);
int lu_solve(int n, double *A, int *pivots, int nrhs, double *B);
int zoh_exponential(int n, int m, const double *M, double *E, double *work, int *pivots);

#endif
