"""A design model (flexsat.core.design_model.DesignModel, e.g. the coupled ROM) in the coordinates of
estimation and predictive control (scaled, minimal attitude). Uses only the design-model interface.

Control state (n_z = 6 + 2 n_q), each component divided by a typical magnitude (state scaling):

    z = S^-1 [theta (3), W (n_q), omega (3), dW/dt (n_q)],     u = S_u^-1 [V (n_pzt), tau_w (3)]

theta = 2 sign(q0) q_vec is the attitude error against the target attitude (identity), a minimal 3-component
replacement of the quaternion (plant.kinematics.attitude_error); its exact kinematics, for q0 > 0, are

    dtheta/dt = q0 omega + 1/2 theta x omega,      q0 = sqrt(1 - |theta|^2 / 4).

Measurements y = C z + D u_held: D the PZT sensors' quasi-static feedthrough of the truncated modes
(DesignModel.sensor_feedthrough) of the command held over the sample ending at the measurement.

Dropped from the ROM's state (other design models may not carry them): the hub position r (it feeds no other
equation: unobservable and irrelevant), the hub velocity v (it enters the other equations only through omega x v
terms, second order at small rates; the hub's translational reaction to the beams is kept, since M(W)^-1 couples
v-dot with the modes) and the wheel momentum h_w, which is not estimated but known: h_w(k+1) = h_w(k) - tau_w(k) dt
from the commands. All other rows are the design model's own (DesignModel.linearize), evaluated at v = 0 and the
given h_w.

Linearisation at z_bar (u enters affinely, so no input point is needed):

    dz/dt ~= A z + B u + c,     A = df/dz(z_bar), B = df/du(z_bar), c = f(z_bar, 0) - A z_bar,

discretised with a zero-order hold over dt (core.design_model.zero_order_hold, c as an extra constant input column):
z(k+1) = Ad z(k) + Bd u(k) + cd. This is exact for the affine model; the error against the nonlinear model is
second order in z - z_bar.

Scales S: theta 1e-3 rad, omega 1e-2 rad/s, dW/dt v_ref = 0.1 kg^0.5 m/s per mode and W v_ref / omega_s, so
that each mode's energy 1/2 (omega_s^2 W_s^2 + dW_s^2) reads 1/2 v_ref^2 (z_W^2 + z_dW^2) in scaled units; inputs
are scaled by their bounds (PZT voltage and wheel torque limits).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexsat.core.design_model import DesignModel, zero_order_hold
from flexsat.core.params import SatelliteParams
from flexsat.plant.kinematics import attitude_error, skew

ATTITUDE_SCALE = 1e-3     # [rad]
RATE_SCALE = 1e-2         # [rad/s]
MODAL_RATE_SCALE = 0.1    # [kg^0.5 m/s]


@dataclass
class DiscreteModel:
    """z(k+1) = Ad z(k) + Bd u(k) + cd in scaled units over one step dt [s], the ZOH of the linearisation
    dz/dt ~= A z + B u + c (`continuous` = (A, B, c)) at `point` (scaled) with wheel momentum h_w."""
    Ad: np.ndarray
    Bd: np.ndarray
    cd: np.ndarray
    point: np.ndarray
    h_w: np.ndarray
    dt: float
    continuous: tuple[np.ndarray, np.ndarray, np.ndarray]


class ControlModel:
    """Design-model <-> control coordinates, measurements, linearisation and ZOH discretisation (module docstring).

    Args:
        design: the model the controller is designed on (anything implementing DesignModel).
        params: the satellite's parameter set (input limits, sensor noise).
        dt: sample time [s].
    """

    def __init__(self, design: DesignModel, params: SatelliteParams, dt: float = 0.01):
        self.params = params
        self.dt = dt
        self.design = design
        nq = design.n_q
        self.n_q = nq
        self.n_z = 6 + 2 * nq
        self.n_u = design.n_u
        self.n_pzt = design.n_pzt
        if self.n_pzt != params.n_patches:
            raise ValueError(f"ControlModel: the design model has {self.n_pzt} PZT patches, the parameter set "
                             f"{params.n_patches}")
        self.theta = slice(0, 3)
        self.modal = slice(3, 3 + nq)
        self.rate = slice(3 + nq, 6 + nq)
        self.modal_rate = slice(6 + nq, 6 + 2 * nq)
        L = design.layout
        # Rows/columns of the design state that the control state keeps (theta replaces q).
        self._design_rows = np.r_[np.arange(L.modal.start, L.modal.stop), np.arange(L.rate.start, L.rate.stop),
                               np.arange(L.modal_rate.start, L.modal_rate.stop)]
        self.state_scale = np.concatenate([np.full(3, ATTITUDE_SCALE), MODAL_RATE_SCALE / design.modal_omega,
                                           np.full(3, RATE_SCALE), np.full(nq, MODAL_RATE_SCALE)])
        v_min, v_max = params.voltage_bounds()
        tau = params.wheels.torque_max
        self.input_min = np.concatenate([v_min, np.full(3, -tau)])
        self.input_max = np.concatenate([v_max, np.full(3, tau)])
        self.input_scale = np.maximum(np.abs(self.input_min), np.abs(self.input_max))
        self._state_ratio = self.state_scale[None, :] / self.state_scale[:, None]    # A_s = S^-1 A S
        self._input_ratio = self.input_scale[None, :] / self.state_scale[:, None]    # B_s = S^-1 B S_u

        # Scaled output maps: measurements y = [PZT sensor voltages, theta, omega], tip deflections.
        S = self.state_scale
        C = np.zeros((self.n_pzt + 6, self.n_z))
        C[: self.n_pzt, self.modal] = design.sensor_matrix
        C[self.n_pzt:self.n_pzt + 3, self.theta] = np.eye(3)
        C[self.n_pzt + 3:, self.rate] = np.eye(3)
        self.measurement_matrix = C * S
        # y = C z + D u_held: the PZT sensors' quasi-static feedthrough of the truncated modes (DesignModel), in
        # scaled inputs; u_held is the command held over the sample that ends at the measurement.
        D = np.zeros((self.n_pzt + 6, self.n_u))
        D[: self.n_pzt, : self.n_pzt] = design.sensor_feedthrough
        self.measurement_feedthrough = D * self.input_scale
        T = np.zeros((design.tip_matrix.shape[0], self.n_z))
        T[:, self.modal] = design.tip_matrix
        self.tip_matrix = T * S
        sensors = params.sensors
        self.measurement_noise_std = np.concatenate([np.full(self.n_pzt, sensors.pzt_noise_std),
                                                     np.full(3, sensors.attitude_noise_std),
                                                     np.full(3, sensors.rate_noise_std)])

    # --- coordinates -----------------------------------------------------------------------------------------
    def reduce(self, x) -> np.ndarray:
        """Scaled control state of a design-model state x."""
        L = self.design.layout
        z = np.concatenate([attitude_error(x[L.quaternion]), x[L.modal], x[L.rate], x[L.modal_rate]])
        return z / self.state_scale

    def full_state(self, z, h_w=None) -> np.ndarray:
        """Design-model state of a scaled control state (everything else zero: r = 0, v = 0; wheel momentum h_w)."""
        L = self.design.layout
        zp = np.asarray(z, float) * self.state_scale
        theta = zp[self.theta]
        x = np.zeros(L.size)
        x[L.quaternion] = np.concatenate([[np.sqrt(max(1.0 - theta @ theta / 4.0, 0.0))], theta / 2.0])
        x[L.modal], x[L.rate], x[L.modal_rate] = zp[self.modal], zp[self.rate], zp[self.modal_rate]
        if h_w is not None:
            x[L.wheel_momentum] = h_w
        return x

    def measurement(self, y) -> np.ndarray:
        """[sensor voltages, theta, omega] (physical units) from a measurement-port vector [s, q, omega]."""
        y = np.asarray(y, float)
        n = self.n_pzt
        return np.concatenate([y[:n], attitude_error(y[n:n + 4]), y[n + 4:n + 7]])

    # --- linearisation ---------------------------------------------------------------------------------------
    def continuous(self, z, h_w) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, c) of dz/dt ~= A z + B u + c at scaled state z (scaled units)."""
        x = self.full_state(z, h_w)
        f, A_full, B_full, _ = self.design.linearize(x, np.zeros(self.n_u))
        zp = np.asarray(z, float) * self.state_scale
        theta, omega = zp[self.theta], zp[self.rate]
        q0 = x[self.design.layout.quaternion][0]
        n, k = self.n_z, 3
        A = np.zeros((n, n))
        fz = np.empty(n)
        A[self.theta, self.theta] = -np.outer(omega, theta) / (4.0 * q0) - 0.5 * skew(omega)
        A[self.theta, self.rate] = q0 * np.eye(3) + 0.5 * skew(theta)
        fz[self.theta] = q0 * omega + 0.5 * skew(theta) @ omega
        rows = self._design_rows
        A[k:, k:] = A_full[rows][:, rows]
        fz[k:] = f[rows]
        B = np.zeros((n, self.n_u))
        B[k:] = B_full[rows]
        # Scale: z = S^-1 z_phys, u = S_u^-1 u_phys.
        A_s = A * self._state_ratio
        B_s = B * self._input_ratio
        f_s = fz / self.state_scale
        return A_s, B_s, f_s - A_s @ z

    def discrete(self, z, h_w, dt: float | None = None) -> DiscreteModel:
        """ZOH discretisation over dt (default: the sample time) of the linearisation at z (scaled)."""
        return self._hold(self.continuous(z, h_w), np.array(z, float), np.array(h_w, float),
                          self.dt if dt is None else dt)

    def resample(self, model: DiscreteModel, dt: float) -> DiscreteModel:
        """The same linearisation held over another step dt [s] (no new linearisation)."""
        return self._hold(model.continuous, model.point, model.h_w, dt)

    @staticmethod
    def _hold(continuous, point, h_w, dt: float) -> DiscreteModel:
        A, B, c = continuous
        Ad, BCd = zero_order_hold(A, np.column_stack([B, c]), dt)
        return DiscreteModel(Ad, BCd[:, :-1], BCd[:, -1], point, h_w, dt, continuous)

    def scale_input(self, u) -> np.ndarray:
        return np.asarray(u, float) / self.input_scale

    def unscale_input(self, u_scaled) -> np.ndarray:
        return np.asarray(u_scaled, float) * self.input_scale

