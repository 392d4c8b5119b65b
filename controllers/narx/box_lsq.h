/* Bounded-variable least squares: x = argmin ||A x - b||^2 subject to lb <= x <= ub (box_lsq.c).
 *
 * The same answer as scipy.optimize.lsq_linear(A, b, bounds, method="bvls") with its defaults (tol = 1e-10,
 * max_iter = n), which the Python NARX inverse (controllers/narx/inverse.py) calls. */
#ifndef FLEXSAT_BOX_LSQ_H
#define FLEXSAT_BOX_LSQ_H

/* Doubles of workspace box_lsq needs for an m x n problem. */
unsigned long box_lsq_doubles(int m, int n);

/* A: m x n row-major, b: m, lb < ub: n. x: the solution (n). work: box_lsq_doubles(m, n) doubles, iwork: 3 n
 * ints. Returns the number of BVLS iterations (0: the unconstrained solution is feasible), or -1 if a
 * least-squares subproblem is rank deficient (x is then the last feasible iterate). */
int box_lsq(const double *A, const double *b, int m, int n, const double *lb, const double *ub, double *x,
            double *work, int *iwork);

#endif
