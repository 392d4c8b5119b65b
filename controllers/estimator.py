"""Kalman filter on a design model (the coupled ROM by default): the controller's view of the satellite from its
measurements only. Uses only the design-model interface (flexsat.core.design_model), through ControlModel.

Estimator state: the scaled control state of controllers/control_model.py,
z = S^-1 [theta (3), W (n_q), omega (3), dW/dt (n_q)] (minimal attitude error instead of the quaternion; hub
position and velocity dropped, wheel momentum known from the commands: h_w(k+1) = h_w(k) - tau_w(k) dt).

Measurements (never the modal coordinates): y = [PZT sensor voltages (n_pzt), theta_m (3), omega_m (3)] with
theta_m = 2 sign(q0) q_vec of the measured quaternion, so y = C z + D u_held + noise, C exact and constant, D the
PZT sensors' quasi-static feedthrough of the truncated modes (the design model's residual flexibility; without it the
collocated patches' own voltage reads as modal motion and the loop chatters on the truth plant, docs/nmpc.md),
u_held the command of the previous sample, R = diag(sigma_pzt^2, sigma_att^2, sigma_rate^2) from params.sensors.

Time-varying (extended) Kalman filter, discrete time, one sample dt:

    update    K = P C^T (C P C^T + R)^-1,  z+ = z- + K (y - C z- - D u_held),  P+ = (I - K C) P- (I - K C)^T + K R K^T
    predict   z- = Ad z+ + Bd u + cd,      P- = Ad P+ Ad^T + Q,      h_w- = h_w+ - tau_w dt

with (Ad, Bd, cd) the ZOH discretisation over the step dt of the design model linearised at the posterior estimate
z+ (the same linearisation the NMPC uses at that sample). The step dt is the one the block is stepped with (the
sample time unless a co-simulation master halves a step), so the estimate stays exact for the affine model:
two predictions over dt/2 equal one over dt. Process noise, the tuning parameters, for a step dt:

    Q = G diag(sigma_force^2 (point-force ports), sigma_load^2 (distributed loads), sigma_torque^2 (hub)) G^T
        + diag(sigma_accel dt)^2 on the scaled modal and hub rates,

G the ZOH disturbance input matrix over dt at rest (a random force held over each sample, as the plant applies
disturbances) and sigma_accel a modal acceleration noise for model error. The gain is time-varying; for a
constant model it converges to the steady-state (DARE) gain (tested).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import lapack

from flexsat.core.design_model import zero_order_hold

from .control_model import ControlModel, DiscreteModel


@dataclass
class EstimatorTuning:
    force_std: float = 5.0        # [N] per-sample random force at each beam force station (impulses)
    load_std: float = 0.5         # [N/m] per-sample random distributed load per beam
    torque_std: float = 0.01      # [N m] per-sample random hub torque
    accel_std: float = 1.0        # [(kg^0.5 m or rad)/s^2] model-error acceleration on modal and hub rates
    initial_std: float = 1.0      # initial standard deviation of every scaled state component


class KalmanEstimator:
    """Time-varying Kalman filter on the scaled control state (see module docstring)."""

    STATE = ("z", "P", "h_w", "u_held")    # what changes while it runs (get_state / set_state)

    def __init__(self, model: ControlModel, tuning: EstimatorTuning | None = None):
        self.model = model
        self.tuning = tuning or EstimatorTuning()
        t, m = self.tuning, model
        design = m.design
        for name in ("force_std", "load_std", "torque_std", "accel_std", "initial_std"):
            if not getattr(t, name) >= 0:
                raise ValueError(f"EstimatorTuning.{name}: must be >= 0, got {getattr(t, name)}")
        self._rest = m.continuous(np.zeros(m.n_z), np.zeros(3))[0]
        E = design.linearize(m.full_state(np.zeros(m.n_z)), np.zeros(m.n_u))[3]     # df/dd at rest
        self._disturbance_input = np.vstack([np.zeros((3, design.n_d)), E[m._design_rows] / m.state_scale[3:, None]])
        sig = np.full(design.n_d, t.torque_std)           # disturbance-port order (core/ports.py)
        sig[design.force_ports] = t.force_std
        sig[design.load_ports] = t.load_std
        self._disturbance_var = sig**2
        self._process_noise = {}
        self.process_noise = self.process_noise_over(m.dt)
        self.C = m.measurement_matrix
        self.D = m.measurement_feedthrough
        self.R = np.diag(m.measurement_noise_std**2)
        self._R_diag = m.measurement_noise_std**2
        self._eye = np.eye(m.n_z)
        self._kernels = None
        self.reset()

    def use_kernels(self, kernels) -> None:
        """Run the update, the prediction and the linearisation in compiled C (controllers/nmpc_native.py
        CompiledKernels, the NMPC C FMU's code) instead of numpy; the same equations (module docstring)."""
        self._kernels = kernels

    def process_noise_over(self, dt: float) -> np.ndarray:
        """Q for a step dt [s] (module docstring), computed once per step length."""
        if dt not in self._process_noise:
            m, t = self.model, self.tuning
            _, G = zero_order_hold(self._rest, self._disturbance_input, dt)
            accel = np.zeros(m.n_z)
            accel[m.rate] = t.accel_std * dt / m.state_scale[m.rate]
            accel[m.modal_rate] = t.accel_std * dt / m.state_scale[m.modal_rate]
            self._process_noise[dt] = (G * self._disturbance_var) @ G.T + np.diag(accel**2)
        return self._process_noise[dt]

    def get_state(self) -> dict:
        return {k: np.array(getattr(self, k)) for k in self.STATE}

    def set_state(self, state: dict) -> None:
        for k in self.STATE:
            setattr(self, k, np.array(state[k]))

    def reset(self, z0=None) -> None:
        m = self.model
        self.z = np.zeros(m.n_z) if z0 is None else np.asarray(z0, float).copy()
        self.P = np.eye(m.n_z) * self.tuning.initial_std**2
        self.h_w = np.zeros(3)
        self.u_held = np.zeros(m.n_u)      # scaled command held since the last prediction

    def update(self, y) -> np.ndarray:
        """Measurement update with a measurement-port vector y = [s, q, omega]; returns the posterior z."""
        if self._kernels is not None:
            self.z, self.P = self._kernels.kalman_update(y, self._R_diag, self.u_held, self.z, self.P)
            return self.z
        C, P = self.C, self.P
        innovation = self.model.measurement(y) - C @ self.z - self.D @ self.u_held
        CP = C @ P
        _, _, KT, info = lapack.dgesv(CP @ C.T + self.R, CP)   # (C P C^T + R)^-1 C P (np.linalg.solve's gesv)
        if info != 0:
            raise np.linalg.LinAlgError(f"KalmanEstimator.update: singular innovation covariance (gesv info {info})")
        K = KT.T
        self.z = self.z + K @ innovation
        IKC = self._eye - K @ C
        self.P = IKC @ P @ IKC.T + (K * self._R_diag) @ K.T
        return self.z

    def linearize(self, dt: float | None = None) -> DiscreteModel:
        """The ZOH model over dt (default: the sample time) linearised at the current estimate (shared with the
        NMPC)."""
        if self._kernels is not None:
            return self._kernels.discrete(self.z, self.h_w, self.model.dt if dt is None else dt)
        return self.model.discrete(self.z, self.h_w, dt)

    def predict(self, u, model: DiscreteModel | None = None) -> None:
        """Time update over one step `model.dt` [s] with the command u (physical units) held; `model` defaults
        to the linearisation at the current estimate over the sample time."""
        dm = model or self.linearize()
        u = np.asarray(u, float)
        self.u_held = self.model.scale_input(u)
        if self._kernels is not None:
            self.z, self.P = self._kernels.kalman_predict(dm, self.process_noise_over(dm.dt), self.u_held, self.z,
                                                          self.P)
        else:
            self.z = dm.Ad @ self.z + dm.Bd @ self.u_held + dm.cd
            self.P = dm.Ad @ self.P @ dm.Ad.T + self.process_noise_over(dm.dt)
        self.h_w = self.h_w - u[self.model.n_pzt:] * dm.dt

    def estimate(self) -> np.ndarray:
        """Current estimate in physical units [theta, W, omega, dW/dt]."""
        return self.z * self.model.state_scale
