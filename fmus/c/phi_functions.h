/* exp(Z) and the phi-functions phi_k(Z) = sum_j Z^j / (j + k)!, k = 1..3, of a square matrix (ETDRK4,
 * plant/integrators.py), from the exponential of the block matrix [[Z, I, 0, 0], [0, 0, I, 0], [0, 0, 0, I], 0]
 * by scaling and squaring with a degree-18 Taylor polynomial at 1-norm <= 1/4 (truncation below 1e-27).
 * Matrices are column-major; `work` holds 3 (4 n)^2 doubles. Returns 0, or -1 for a non-finite Z.
 */
#ifndef FLEXSAT_PHI_FUNCTIONS_H
#define FLEXSAT_PHI_FUNCTIONS_H

int phi_functions(int n, const double *Z, double *E, double *phi1, double *phi2, double *phi3, double *work);

#endif
