"""Recursive least squares with exponential forgetting, multi-output with one shared covariance.

Model y_k = Theta^T phi_k + e_k, Theta (n, m), regressor phi_k (n,), target y_k (m,). After each sample

    e     = y_k - Theta^T phi_k                       (a priori error)
    g     = P phi_k / (lambda + phi_k^T P phi_k)      (gain)
    Theta = Theta + g e^T
    P     = (P - g phi_k^T P) / lambda

With forgetting factor lambda = 1 and P_0 = I / delta this is exactly the regularised least-squares solution

    Theta_N = argmin_Theta  sum_k ||y_k - Theta^T phi_k||^2 + delta ||Theta - Theta_0||_F^2
            = (delta I + sum phi_k phi_k^T)^-1 (delta Theta_0 + sum phi_k y_k^T),

and with lambda < 1 the same with weights lambda^(N-k) on sample k and lambda^N on the prior (memory about
1 / (1 - lambda) samples). All outputs share phi, so one P (n x n) serves all m columns: O(n^2 + n m) per
sample. Forgetting with poor excitation lets P grow without bound (wind-up); `max_trace` bounds trace(P) by
scaling P down when it exceeds it (a constant-trace safeguard).
"""
from __future__ import annotations

import numpy as np


class RecursiveLeastSquares:
    """Args:
        theta: initial estimate Theta_0 (n, m) (copied).
        delta: prior weight (P_0 = I / delta).
        forgetting: lambda in (0, 1].
        max_trace: upper bound on trace(P) (None: unbounded).
    """

    def __init__(self, theta, delta: float = 1.0, forgetting: float = 1.0, max_trace: float | None = None):
        if not 0 < forgetting <= 1:
            raise ValueError(f"RLS: forgetting factor must be in (0, 1], got {forgetting}")
        if not delta > 0:
            raise ValueError(f"RLS: prior weight delta must be > 0, got {delta}")
        self.theta = np.array(theta, dtype=float, copy=True)
        if self.theta.ndim == 1:
            self.theta = self.theta[:, None]
        n = self.theta.shape[0]
        self.P = np.eye(n) / delta
        self.forgetting = float(forgetting)
        self.max_trace = max_trace

    def update(self, phi, y) -> np.ndarray:
        """One sample (phi (n,), y (m,)); returns the a priori error e (m,)."""
        phi = np.asarray(phi, dtype=float)
        e = np.asarray(y, dtype=float) - phi @ self.theta
        Pphi = self.P @ phi
        g = Pphi / (self.forgetting + phi @ Pphi)
        self.theta += np.outer(g, e)
        self.P -= np.outer(g, Pphi)
        self.P /= self.forgetting
        if self.max_trace is not None:
            trace = np.trace(self.P)
            if trace > self.max_trace:
                self.P *= self.max_trace / trace
        return e

    def get_state(self) -> dict:
        return {"theta": self.theta.copy(), "P": self.P.copy()}

    def set_state(self, state: dict) -> None:
        self.theta, self.P = state["theta"].copy(), state["P"].copy()
