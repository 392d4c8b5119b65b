"""The ROM as a steppable plant block (core/block.py): ports in, noisy measurements out."""
from __future__ import annotations

import math

import numpy as np

from flexsat.core import ports
from flexsat.core.block import Block
from .kinematics import quaternion_multiply, rotation_vectors_to_quaternions
from flexsat.core.params import SatelliteParams
from .rom import CoupledROM


DEFAULT_MAX_STEP = 1e-2  # [s] ETDRK4 step bound: 5e-7 of the peak tip deflection from a 1 ms step (plant/rom.py)


class MeasurementModel:
    """Adds the sensor noise of `params.sensors` to exact plant signals, from one seeded generator.

    PZT sensor voltages get N(0, pzt_noise_std^2) [V]; the attitude is perturbed by a small rotation with
    N(0, attitude_noise_std^2) [rad] per axis; body rates get N(0, rate_noise_std^2) [rad/s].
    Tip deflections and modal coordinates (validation outputs) stay exact.

    Each measurement takes n + 6 standard normals (n sensors, then attitude, then rate). They are drawn BLOCK
    measurements at a time, one generator call filling a BLOCK x (n + 6) array row by row: the same stream as
    one call per measurement, and the same numbers, scaled and turned into rotations by the same operations
    (kinematics.rotation_vectors_to_quaternions is rotation_vector_to_quaternion row by row, bit for bit), at
    about a third of the per-measurement cost (bench/rom_plant_step.py).
    """

    BLOCK = 256                 # measurements drawn per generator call

    def __init__(self, params: SatelliteParams, seed: int | None = None):
        self.sensors = params.sensors
        self.rng = np.random.default_rng(seed)
        self._next, self._size = self.BLOCK, -1          # the first measurement draws a block

    def _refill(self, n: int) -> None:
        """The next BLOCK measurements' noise: sensor voltages, attitude rotations dq, body rates."""
        s = self.sensors
        z = self.rng.standard_normal((self.BLOCK, n + 6))
        self._sensor = s.pzt_noise_std * z[:, :n]
        self._rotation = rotation_vectors_to_quaternions(s.attitude_noise_std * z[:, n:n + 3])
        self._rate = s.rate_noise_std * z[:, n + 3:]
        self._next, self._size = 0, n

    def _take(self, n: int) -> int:
        """Row of the current block for the next measurement of n sensors (a new block when it is used up; n is
        the plant's sensor count, the same at every call)."""
        if self._next == self.BLOCK or self._size != n:
            self._refill(n)
        self._next += 1
        return self._next - 1

    def measure(self, sensor_v, quaternion, rate) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """sensor_v + sigma_pzt z_s, quaternion (x) dq(sigma_att z_a), rate + sigma_rate z_r."""
        k = self._take(len(sensor_v))
        return (sensor_v + self._sensor[k], quaternion_multiply(quaternion, self._rotation[k]),
                rate + self._rate[k])

    def add_to(self, y: np.ndarray, n: int) -> None:
        """`measure` in place on outputs y in core/ports.py order: n sensor voltages, q (4), omega (3), ..."""
        k = self._take(n)
        y[:n] += self._sensor[k]
        y[n + 4:n + 7] += self._rate[k]
        y[n:n + 4] = quaternion_multiply(y[n:n + 4], self._rotation[k])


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
            self._noise.add_to(y, self.model.n_pzt)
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
