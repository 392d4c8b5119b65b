"""Solver paths for the condensed MPC problem, a dense box-constrained QP:

    minimise 1/2 x^T H x + f^T x    subject to  lb <= x <= ub,        H = H^T > 0.

KKT conditions (convex, so necessary and sufficient): with g = H x + f, for each i either lb_i < x_i < ub_i and
g_i = 0, or x_i = lb_i and g_i >= 0, or x_i = ub_i and g_i <= 0. Equivalently the natural residual
r = x - clip(x - g, lb, ub) vanishes; `kkt_residual` returns max |r| plus the bound violation.

Two paths, selected by name in the NMPC settings:
- "clarabel": cvxpy + Clarabel (interior point) on a problem built ONCE with parameters (DPP): the objective is
  1/2 ||L x||^2 + f^T x with L (upper Cholesky factor of H, H = L^T L) and f as cvxpy Parameters, so a solve
  only rewrites parameter values; no re-canonicalisation per step. The interior-point solution is polished on its
  active set (`polish`), which removes the ~1e-5 offsets from weakly active bounds.
- "daqp": DAQP (dual active-set, dense; Arnstrom et al., IEEE TAC 2022) with H, f and simple bounds, through one
  `daqp.Model` workspace. H is written only when it differs from the H the workspace holds (compared by value),
  which saves DAQP's 45 x 45 factorisation on the samples that reuse the linearisation (the NMPC C FMU does the
  same). A write of H is followed by one solve whose result is dropped: DAQP finishes its factorisation lazily
  in the first solve after a write, so without it a solve right after a write and one after a skipped write
  would differ in the last bits, and a rollback (which finds another H in the workspace and writes it) would
  not replay the commands bit for bit. f and the working set are written at every solve. Warm start:
  the working set of the previous sample's solution shifted along the control horizon, passed explicitly as
  DAQP's constraint sense (active at the upper bound for a positive multiplier, at the lower for a negative one),
  so a solve depends only on (H, f, warm start) and a rollback replays it exactly.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np


@dataclass
class QPResult:
    x: np.ndarray
    ok: bool                   # the solver reported an optimal solution
    solve_time: float          # wall time of the solver call [s]
    iterations: int = 0
    multipliers: np.ndarray = field(default_factory=lambda: np.zeros(0))
    message: str = ""


def kkt_residual(H, f, lb, ub, x) -> float:
    """max |x - clip(x - (H x + f), lb, ub)| + max bound violation: 0 exactly at the QP's minimiser."""
    x = np.asarray(x, float)
    natural = x - np.minimum(np.maximum(x - (H @ x + f), lb), ub)
    violation = max(0.0, float(np.max(lb - x)), float(np.max(x - ub)))
    return float(np.max(np.abs(natural))) + violation


def polish(H, f, lb, ub, x, tol: float = 1e-4) -> np.ndarray:
    """Active-set polish of an approximate minimiser (an interior-point x sits ~mu/lambda inside weakly active
    bounds): fix the variables within `tol` of a bound whose gradient pushes outward, solve H_FF x_F = -(f + H_FA
    x_A) on the free set F, and return the polished point if it is feasible and has the smaller KKT residual."""
    g = H @ x + f
    at_lb = (x - lb <= tol) & (g > 0)
    at_ub = (ub - x <= tol) & (g < 0)
    fixed = at_lb | at_ub
    y = np.where(at_lb, lb, np.where(at_ub, ub, x))
    free = ~fixed
    if np.any(free):
        y[free] = np.linalg.solve(H[np.ix_(free, free)], -(f[free] + H[np.ix_(free, fixed)] @ y[fixed]))
    if np.all(y >= lb - 1e-12) and np.all(y <= ub + 1e-12) and \
            kkt_residual(H, f, lb, ub, y) < kkt_residual(H, f, lb, ub, x):
        return np.clip(y, lb, ub)
    return x


class ClarabelQP:
    """cvxpy + Clarabel on a parameterised (DPP) box QP of fixed size n and fixed bounds."""

    name = "clarabel"

    def __init__(self, n: int, lb, ub, tolerance: float = 1e-10, gap_tolerance: float = 1e-12):
        import cvxpy as cp

        self._cp = cp
        self.x = cp.Variable(n)
        self.L = cp.Parameter((n, n))
        self.f = cp.Parameter(n)
        objective = cp.Minimize(0.5 * cp.sum_squares(self.L @ self.x) + self.f @ self.x)
        self.lb, self.ub = np.asarray(lb, float), np.asarray(ub, float)
        self.problem = cp.Problem(objective, [self.x >= self.lb, self.x <= self.ub])
        if not self.problem.is_dpp():
            raise RuntimeError("ClarabelQP: the parameterised problem is not DPP")
        # Duality-gap tolerance 1e-12, not 1e-10: a weakly active bound (multiplier ~3e-5) may otherwise stop at
        # slack ~1e-4 (slack x multiplier ~3e-9 is inside a 1e-10 relative gap on an objective ~10), outside
        # the polish window, leaving a 3e-5 KKT residual (docs/nmpc.md). Costs ~1 iteration.
        self.settings = dict(tol_gap_abs=gap_tolerance, tol_gap_rel=gap_tolerance, tol_feas=tolerance,
                             tol_ktratio=1e-8, max_iter=100)

    def solve(self, H, f, warm: np.ndarray | None = None) -> QPResult:
        cp = self._cp
        self.L.value = np.linalg.cholesky(H).T
        self.f.value = np.asarray(f, float)
        t0 = time.perf_counter()
        try:
            self.problem.solve(solver=cp.CLARABEL, **self.settings)
        except cp.error.SolverError as exc:
            return QPResult(np.full(len(f), np.nan), False, time.perf_counter() - t0, message=str(exc))
        ok = self.problem.status == cp.OPTIMAL and self.x.value is not None
        x = np.array(self.x.value, float) if self.x.value is not None else np.full(len(f), np.nan)
        if ok:
            x = polish(H, self.f.value, self.lb, self.ub, x)
        elapsed = time.perf_counter() - t0
        iters = self.problem.solver_stats.num_iters or 0
        return QPResult(x, ok, elapsed, iters, message=str(self.problem.status))


ACTIVE, LOWER = 1, 2          # DAQP constraint sense bits: in the working set, at the lower bound
DAQP_PRIMAL_TOL = 1e-10       # DAQP's primal tolerance (the C step and the C FMU use it too)
DAQP_ITERATION_LIMIT = 1000   # and its default iteration limit (NMPCSettings.qp_iteration_limit)


class DaqpQP:
    """DAQP on (H, f) with simple bounds in one reused workspace; warm start = the working set of `warm`
    (multipliers: > 0 upper bound active, < 0 lower bound active)."""

    name = "daqp"

    def __init__(self, n: int, lb, ub, tolerance: float = DAQP_PRIMAL_TOL,
                 iteration_limit: int = DAQP_ITERATION_LIMIT):
        import daqp

        self._daqp = daqp
        self.lb = np.asarray(lb, float)
        self.ub = np.asarray(ub, float)
        self._A = np.zeros((0, n))
        self._cold = np.zeros(n, dtype=np.int32)
        self.settings = dict(primal_tol=tolerance, iter_limit=iteration_limit)
        self._model = None
        self._held_H = None                                 # the H whose factorisation the workspace holds
        self._setup_arrays = self._update_arrays = ()

    def set_iteration_limit(self, limit: int) -> None:
        """DAQP's iteration limit from the next solve on (a solve that reaches it fails)."""
        self.settings["iter_limit"] = int(limit)
        if self._model is not None:
            self._model.settings = {"iter_limit": int(limit)}

    def _working_set(self, warm) -> np.ndarray:
        if warm is None or len(warm) != len(self._cold):
            return self._cold
        return np.where(warm > 0, ACTIVE, np.where(warm < 0, ACTIVE | LOWER, 0)).astype(np.int32)

    def _load(self, H, f, sense) -> int:
        """H into the workspace (set up on the first call), then one solve whose result is dropped: every solve
        that counts then starts from a workspace that has solved with this H (module docstring)."""
        if self._model is None:
            self._model = self._daqp.Model()
            flag = self._model.setup(H, f, self._A, self.ub, self.lb, sense)[0]
            self._model.settings = self._model.settings | self.settings
        else:
            flag = self._model.update(H=H, f=f, sense=sense)
        # The workspace points into the arrays it is set up or updated with: they live as long as it holds them.
        self._held_H, self._setup_arrays = H, (f, sense)
        if flag >= 0:
            self._model.solve()
        return flag

    def solve(self, H, f, warm: np.ndarray | None = None) -> QPResult:
        H = np.ascontiguousarray(H, dtype=float)
        f = np.ascontiguousarray(f, dtype=float)
        sense = self._working_set(warm).copy()              # DAQP writes its working set into `sense`
        t0 = time.perf_counter()
        flag = 0
        if self._model is None or (H is not self._held_H and not np.array_equal(H, self._held_H)):
            flag = self._load(H, f, sense.copy())
        if flag >= 0:
            self._update_arrays = (f, sense)                # alive until the next update replaces them
            flag = self._model.update(f=f, sense=sense)
        if flag < 0:                                        # e.g. H not positive definite: start afresh next time
            self._model = self._held_H = None
            return QPResult(np.full(len(f), np.nan), False, time.perf_counter() - t0, message=f"setup exitflag {flag}")
        x, _, flag, info = self._model.solve()
        elapsed = time.perf_counter() - t0
        return QPResult(np.asarray(x, float), flag == 1, elapsed, int(info["iterations"]),
                        np.asarray(info["lam"], float), message=f"exitflag {flag}")


SOLVERS = {"clarabel": ClarabelQP, "daqp": DaqpQP}


def make_solver(name: str, n: int, lb, ub):
    """The solver path `name` ("clarabel" or "daqp") for a box QP of size n."""
    if name not in SOLVERS:
        raise ValueError(f"unknown QP solver {name!r}; choose one of {sorted(SOLVERS)}")
    return SOLVERS[name](n, lb, ub)
