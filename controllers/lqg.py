"""LQG: a steady-state Kalman filter and an LQR on the design model discretised at rest, the actuator bounds
applied by saturation. It is the unconstrained, infinite-horizon limit of the NMPC (controllers/nmpc.py): the
same control model, the same stage cost, the same estimator tuning, no bounds in the design.

Model (controllers/control_model.py, scaled units): the design model (the coupled ROM by default) linearised at
rest and held over the sample dt (ZOH), z(k+1) = Ad z(k) + Bd u(k), measurements y = C z + D u_held + v.

LQR with the NMPC's weights (NMPCWeights, shared through nmpc.stage_weights): the stage cost
z^T K_y z + u^T K_s u + du^T K_d du with du = u(k) - u(k-1) needs the previous input in the state, so the LQR is
designed on the augmented state zeta = [z; u(k-1)]:

    zeta(k+1) = [[Ad, 0], [0, 0]] zeta(k) + [[Bd], [I]] u(k)
    J = sum zeta^T Q zeta + u^T R u + 2 zeta^T N u,   Q = blkdiag(K_y, K_d),  R = K_s + K_d,  N = [0; -K_d]
    P = DARE(A, B, Q, R, N),   u(k) = -K zeta(k),   K = (R + B^T P B)^-1 (B^T P A + N^T)

u(k-1) is the command actually applied (after saturation), so the controller knows the input it acted with.

Kalman filter (steady state, the NMPC estimator's process noise Q_w and measurement noise R_v,
controllers/estimator.py): the a priori covariance P_f = DARE(Ad^T, C^T, Q_w, R_v) and the gain
L = P_f C^T (C P_f C^T + R_v)^-1; each sample

    update    z = z- + L (y - C z- - D u(k-1))
    control   u(k) = sat(-K [z; u(k-1)])        (the voltage and wheel-torque bounds)
    predict   z- = Ad z + Bd u(k)

A linear time-invariant filter from y to u (no QP, no re-linearisation), so cheap: a few 20 x 20 products per
sample. How often the bounds act is measured on the run (core.metrics.saturation_fraction, reported by
`flexsat compare`). The design is at the sample time: a fixed-step block.
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import solve_discrete_are

from flexsat.core.design_model import DesignModel
from flexsat.core.params import SatelliteParams
from flexsat.plant.rom import CoupledROM

from .base import Controller
from .control_model import ControlModel
from .estimator import EstimatorTuning, KalmanEstimator
from .nmpc import NMPCWeights, stage_weights


def lqr_gain(Ad: np.ndarray, Bd: np.ndarray, Ky: np.ndarray, Ks: np.ndarray, Kd: np.ndarray) -> np.ndarray:
    """K (n_u, n_z + n_u) of u(k) = -K [z(k); u(k-1)] for the stage cost z^T K_y z + u^T K_s u + du^T K_d du."""
    n, m = Bd.shape
    A = np.zeros((n + m, n + m))
    A[:n, :n] = Ad
    B = np.vstack([Bd, np.eye(m)])
    Q = np.zeros((n + m, n + m))
    Q[:n, :n], Q[n:, n:] = Ky, Kd
    R = Ks + Kd
    N = np.vstack([np.zeros((n, m)), -Kd])
    P = solve_discrete_are(A, B, Q, R, s=N)
    return np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A + N.T)


def kalman_gain(Ad: np.ndarray, C: np.ndarray, Qw: np.ndarray, Rv: np.ndarray) -> np.ndarray:
    """The steady-state measurement-update gain L = P C^T (C P C^T + R)^-1, P = DARE(Ad^T, C^T, Q_w, R_v)."""
    P = solve_discrete_are(Ad.T, C.T, Qw, Rv)
    return np.linalg.solve(C @ P @ C.T + Rv, C @ P).T


class LQGController(Controller):
    """Steady-state Kalman filter + LQR on `design_model` (default: the coupled ROM of params), module docstring."""

    _state_attributes = ("_command", "_z_prior")
    fixed_step = True

    def __init__(self, params: SatelliteParams, weights: NMPCWeights | None = None,
                 estimator: EstimatorTuning | None = None, sample_time: float = 0.01,
                 design_model: DesignModel | None = None):
        super().__init__(params, sample_time)
        self.weights = weights or NMPCWeights()
        self.model = m = ControlModel(design_model or CoupledROM(params), params, sample_time)
        rest = m.discrete(np.zeros(m.n_z), np.zeros(3))
        self.Ad, self.Bd = rest.Ad, rest.Bd
        self.gain = lqr_gain(rest.Ad, rest.Bd, *stage_weights(m, self.weights))
        kf = KalmanEstimator(m, estimator)
        self.C, self.D = kf.C, kf.D
        self.kalman = kalman_gain(rest.Ad, kf.C, kf.process_noise, kf.R)
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self._command = np.zeros(self.n_u)
        self._z_prior = np.zeros(self.model.n_z)

    @property
    def n_u(self) -> int:
        return self.model.n_u

    def step(self, t: float, dt: float, y) -> np.ndarray:
        if abs(dt - self.sample_time) > 1e-9 * self.sample_time:
            raise ValueError(f"LQGController.step: dt = {dt!r} s, but the LQG is discretised at its sample time "
                             f"{self.sample_time} s (a fixed-step block)")
        m = self.model
        u_prev = m.scale_input(self._command)
        innovation = m.measurement(y) - self.C @ self._z_prior - self.D @ u_prev
        z = self._z_prior + self.kalman @ innovation
        self._command = self.saturate(m.unscale_input(-self.gain @ np.concatenate([z, u_prev])))
        self._z_prior = self.Ad @ z + self.Bd @ m.scale_input(self._command)
        return self._command
