/* Bounded-variable least squares (box_lsq.h): the algorithm of Stark & Parker (1995, "Bounded-variable
 * least-squares: an algorithm and applications", Computational Statistics 10) in the form SciPy's lsq_linear
 * (method "bvls") runs it, so that the C NARX inverse gives the Python inverse's answer, including where that
 * implementation stops early:
 *
 * 1. x = unconstrained least-squares solution; returned if it lies in the box.
 * 2. Initialisation: variables beyond a bound are fixed there; the free ones are solved again; repeat until
 *    the free solution is feasible.
 * 3. Main loop, at most n passes: stop when the KKT violation max(g_i s_i over fixed i, |g_i| over free i)
 *    is below tol = 1e-10 (g = A^T (A x - b), s_i = -1 at the lower and +1 at the upper bound) or the last
 *    pass lowered the cost 0.5 ||A x - b||^2 by less than tol times the cost; else free the fixed variable with
 *    the largest g_i s_i and re-solve; while the free solution z leaves the box, move x towards z up to the
 *    first bound hit (x <- (1 - alpha) x + alpha z), fix that variable there and re-solve.
 *
 * Every subproblem min ||A_F z - (b - A_B x_B)|| over the free columns F is solved by Householder QR (accurate
 * to rounding for a full-rank A_F, as LAPACK's SVD-based lstsq that SciPy calls). No allocation: the caller
 * passes the workspace. */
#include <math.h>
#include <string.h>

#include "box_lsq.h"

#define BVLS_TOL 1e-10

unsigned long box_lsq_doubles(int m, int n) { return (unsigned long)m * (unsigned long)(n + 3) + 6ul * (unsigned long)n; }

typedef struct {
    const double *A, *b;
    int m, n;
    double *q;      /* m x n, column-major copy of the free columns, overwritten by QR */
    double *rhs;    /* m */
    double *r;      /* m: residual A x - b */
    double *bf;     /* m: b - A_B x_B */
    double *z;      /* n */
    double *g;      /* n: gradient A^T r */
    double *diag;   /* n: R's diagonal */
    double *xf;     /* n: x on the free set */
    double *xold;   /* n */
} Problem;

/* z[0..k) = argmin ||A[:, cols] z - rhs0||, rhs0 = p->bf. Returns 0 if rank deficient. */
static int solve_free(Problem *p, const int *cols, int k) {
    const int m = p->m;
    int i, j, c;
    double scale = 0.0;
    for (j = 0; j < k; j++)
        for (i = 0; i < m; i++) p->q[j * m + i] = p->A[i * p->n + cols[j]];
    memcpy(p->rhs, p->bf, sizeof(double) * (size_t)m);
    for (j = 0; j < k; j++) {
        double *v = &p->q[j * m];
        double norm = 0.0, alpha, vv;
        for (i = j; i < m; i++) norm += v[i] * v[i];
        norm = sqrt(norm);
        if (norm > scale) scale = norm;
        if (!(norm > 1e-13 * scale) || j >= m) return 0;
        alpha = v[j] > 0.0 ? -norm : norm;
        v[j] -= alpha;                               /* Householder vector v[j..m) */
        vv = 0.0;
        for (i = j; i < m; i++) vv += v[i] * v[i];
        for (c = j + 1; c < k; c++) {
            double *col = &p->q[c * m], s = 0.0;
            for (i = j; i < m; i++) s += v[i] * col[i];
            s = 2.0 * s / vv;
            for (i = j; i < m; i++) col[i] -= s * v[i];
        }
        {
            double s = 0.0;
            for (i = j; i < m; i++) s += v[i] * p->rhs[i];
            s = 2.0 * s / vv;
            for (i = j; i < m; i++) p->rhs[i] -= s * v[i];
        }
        p->diag[j] = alpha;
    }
    for (j = k - 1; j >= 0; j--) {
        double s = p->rhs[j];
        for (c = j + 1; c < k; c++) s -= p->q[c * m + j] * p->z[c];
        p->z[j] = s / p->diag[j];
    }
    return 1;
}

/* bf = b - A (x on the fixed set) */
static void fixed_rhs(Problem *p, const double *x, const int *on_bound) {
    int i, j;
    for (i = 0; i < p->m; i++) {
        double s = 0.0;
        for (j = 0; j < p->n; j++)
            if (on_bound[j]) s += p->A[i * p->n + j] * x[j];
        p->bf[i] = p->b[i] - s;
    }
}

/* r = A x - b, g = A^T r; returns the cost 0.5 r.r */
static double residual(Problem *p, const double *x) {
    int i, j;
    double cost = 0.0;
    for (i = 0; i < p->m; i++) {
        double s = 0.0;
        for (j = 0; j < p->n; j++) s += p->A[i * p->n + j] * x[j];
        p->r[i] = s - p->b[i];
        cost += p->r[i] * p->r[i];
    }
    for (j = 0; j < p->n; j++) {
        double s = 0.0;
        for (i = 0; i < p->m; i++) s += p->A[i * p->n + j] * p->r[i];
        p->g[j] = s;
    }
    return 0.5 * cost;
}

static double kkt_violation(const Problem *p, const int *on_bound) {
    int j;
    double worst = -INFINITY;
    for (j = 0; j < p->n; j++) {
        double v = on_bound[j] ? p->g[j] * on_bound[j] : fabs(p->g[j]);
        if (v > worst) worst = v;
    }
    return worst;
}

static int free_set(const int *on_bound, int n, int *cols) {
    int j, k = 0;
    for (j = 0; j < n; j++)
        if (!on_bound[j]) cols[k++] = j;
    return k;
}

int box_lsq(const double *A, const double *b, int m, int n, const double *lb, const double *ub, double *x,
            double *work, int *iwork) {
    Problem p;
    int *on_bound = iwork, *cols = iwork + n, *hits = iwork + 2 * n;
    int j, k, iteration = 0, max_iter, inside = 1, status = 0;
    double cost, optimality;
    p.A = A; p.b = b; p.m = m; p.n = n;
    p.q = work; p.rhs = p.q + (size_t)m * n; p.r = p.rhs + m; p.bf = p.r + m;
    p.z = p.bf + m; p.g = p.z + n; p.diag = p.g + n; p.xf = p.diag + n; p.xold = p.xf + n;
    /* 1. unconstrained */
    for (j = 0; j < n; j++) {
        on_bound[j] = 0;
        cols[j] = j;
    }
    memcpy(p.bf, b, sizeof(double) * (size_t)m);
    if (!solve_free(&p, cols, n)) return -1;
    memcpy(x, p.z, sizeof(double) * (size_t)n);
    for (j = 0; j < n; j++)
        if (!(x[j] >= lb[j] && x[j] <= ub[j])) inside = 0;
    if (inside) return 0;
    /* 2. initialisation */
    for (j = 0; j < n; j++) {
        if (x[j] <= lb[j]) {
            x[j] = lb[j];
            on_bound[j] = -1;
        }
        if (x[j] >= ub[j]) {
            x[j] = ub[j];
            on_bound[j] = 1;
        }
    }
    k = free_set(on_bound, n, cols);
    cost = residual(&p, x);
    while (k > 0) {
        int violated = 0;
        iteration++;
        fixed_rhs(&p, x, on_bound);
        if (!solve_free(&p, cols, k)) return -1;
        for (j = 0; j < k; j++) {
            const int c = cols[j];
            if (p.z[j] < lb[c]) {
                x[c] = lb[c];
                on_bound[c] = -1;
                violated = 1;
            } else if (p.z[j] > ub[c]) {
                x[c] = ub[c];
                on_bound[c] = 1;
                violated = 1;
            } else {
                x[c] = p.z[j];
            }
        }
        cost = residual(&p, x);
        if (!violated) break;
        k = free_set(on_bound, n, cols);
    }
    /* 3. main loop */
    max_iter = n + iteration;
    optimality = kkt_violation(&p, on_bound);
    for (; iteration < max_iter; iteration++) {
        int best = 0;
        double cost_new;
        if (optimality < BVLS_TOL) status = 1;
        if (status) break;
        for (j = 1; j < n; j++)
            if (p.g[j] * on_bound[j] > p.g[best] * on_bound[best]) best = j;
        on_bound[best] = 0;
        for (;;) {
            int n_low = 0, n_high = 0, first = -1;
            double alpha = INFINITY;
            k = free_set(on_bound, n, cols);
            for (j = 0; j < k; j++) p.xf[j] = x[cols[j]];
            memcpy(p.xold, p.xf, sizeof(double) * (size_t)k);
            fixed_rhs(&p, x, on_bound);
            if (!solve_free(&p, cols, k)) return -1;
            /* candidates in SciPy's order: those below their lower bounds first, then those above */
            for (j = 0; j < k; j++)
                if (p.z[j] < lb[cols[j]]) hits[n_low++] = j;
            for (j = 0; j < k; j++)
                if (p.z[j] > ub[cols[j]]) hits[n_low + n_high++] = j;
            for (j = 0; j < n_low + n_high; j++) {
                const int f = hits[j];
                const double bound = j < n_low ? lb[cols[f]] : ub[cols[f]];
                const double a = (bound - p.xf[f]) / (p.z[f] - p.xf[f]);
                if (a < alpha) {
                    alpha = a;
                    first = j;
                }
            }
            if (first < 0) {
                for (j = 0; j < k; j++) x[cols[j]] = p.z[j];
                break;
            }
            for (j = 0; j < k; j++) {
                p.xf[j] *= 1.0 - alpha;
                p.xf[j] += alpha * p.z[j];
                x[cols[j]] = p.xf[j];
            }
            on_bound[cols[hits[first]]] = first < n_low ? -1 : 1;
        }
        cost_new = residual(&p, x);
        if (cost - cost_new < BVLS_TOL * cost) status = 2;
        cost = cost_new;
        optimality = kkt_violation(&p, on_bound);
    }
    return iteration;
}
