"""The ROM as a steppable plant block (core/block.py): ports in, noisy measurements out."""
from __future__ import annotations

import math

import numpy as np

from flexsat.core import ports
from flexsat.core.block import Block
from .kinematics import quaternion_multiply, rotation_vector_to_quaternion
from flexsat.core.params import SatelliteParams
from .rom import CoupledROM


DEFAULT_MAX_STEP = 1e-2  # [s] ETDRK4 step bound: 5e-7 of the peak tip deflection from a 1 ms step (plant/rom.py)


class MeasurementModel:
    """Adds the sensor noise of `params.sensors` to exact plant signals, from one seeded generator.

    PZT sensor voltages get N(0, pzt_noise_std^2) [V]; the attitude is perturbed by a small rotation with
    N(0, attitude_noise_std^2) [rad] per axis; body rates get N(0, rate_noise_std^2) [rad/s].
    Tip deflections and modal coordinates (validation outputs) stay exact.
    """

    def __init__(self, params: SatelliteParams, seed: int | None = None):
        self.sensors = params.sensors
        self.rng = np.random.default_rng(seed)

    def measure(self, sensor_v, quaternion, rate) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Draws n + 6 standard normals in one call (the same stream as n, 3 and 3 in turn): sensors, attitude,
        rate."""
        s, n = self.sensors, len(sensor_v)
        z = self.rng.standard_normal(n + 6)
        noisy_v = sensor_v + s.pzt_noise_std * z[:n]
        dq = rotation_vector_to_quaternion(s.attitude_noise_std * z[n:n + 3])
        noisy_q = quaternion_multiply(quaternion, dq)
        noisy_rate = rate + s.rate_noise_std * z[n + 3:]
        return noisy_v, noisy_q, noisy_rate


class ROMPlant(Block):
    """Coupled ROM plant with the ports of core/ports.py.

    PZT sensors read S W + D_r V (CoupledROM.sensor_voltages) and the tips T W + D_t V (CoupledROM.tip_deflections)
    with V the voltages held over the last step: the truncated modes' quasi-static response, as the truth plant
    shows it.

    Args:
        params: the satellite.
        initial_state: ROM state at t = 0 (default: at rest).
        max_step: integrator step bound [s] (ETDRK4, plant/rom.py).
        noise: False gives exact measurements (for tests and validation).
    """

    _state_attributes = ("x", "t", "_y", "_noise", "_voltages")

    def __init__(self, params: SatelliteParams, initial_state=None, max_step: float = DEFAULT_MAX_STEP, noise: bool = True,
                 seed: int | None = 0):
        self.params = params
        self.model = CoupledROM(params)
        self.max_step = max_step
        self.noise = noise
        self._initial = self.model.initial_state() if initial_state is None else np.asarray(initial_state, float)
        inputs, outputs = ports.plant_input_ports(params), ports.plant_output_ports(params)
        self.input_names, self.input_units = ports.names(inputs), [p.unit for p in inputs]
        self.output_names, self.output_units = ports.names(outputs), [p.unit for p in outputs]
        self._n_u = self.model.n_u
        self.reset(seed)

    def reset(self, seed: int | None = None) -> None:
        self.x = self._initial.copy()
        self.t = 0.0
        self._voltages = np.zeros(self.model.n_pzt)    # held PZT voltages (sensor feedthrough, plant/rom.py)
        self._noise = MeasurementModel(self.params, seed)
        self._y = self._measure()

    def _measure(self) -> np.ndarray:
        """Outputs in port order: the ROM's noise-free outputs (sensors, q, omega, tips, W), then the noise."""
        y = self.model.outputs(self.x, self._voltages)
        if self.noise:
            n = self.model.n_pzt
            y[:n], y[n:n + 4], y[n + 4:n + 7] = self._noise.measure(y[:n], y[n:n + 4], y[n + 4:n + 7])
        return y

    def step(self, t: float, dt: float, u) -> np.ndarray:
        u = np.asarray(u, dtype=float)
        self.x = self.model.integrate(self.x, u[: self._n_u], u[self._n_u:], dt, self.max_step)
        self._voltages = u[: self.model.n_pzt].copy()
        if not math.isfinite(self.x.sum()):                # NaN or Inf anywhere makes the sum non-finite
            raise FloatingPointError(f"ROM state became non-finite at t = {t + dt:.6g} s")
        self.t = t + dt
        self._y = self._measure()
        return self._y

    def outputs(self) -> np.ndarray:
        return self._y
