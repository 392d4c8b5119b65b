"""The controller interface: measurements in, commands out, at a fixed sample time.

A controller is a `plant.block.Block` whose inputs are `plant.ports.measurement_ports` (PZT sensor voltages,
attitude quaternion, body rate) and whose outputs are `plant.ports.command_ports` (PZT voltages, wheel torques).
`step(t, dt, y)` takes the measurements sampled at t and returns the commands held over [t, t + dt), already
saturated to the limits of the parameter set.
"""
from __future__ import annotations

import numpy as np

from flexsat.core import ports
from flexsat.core.block import Block
from flexsat.core.params import SatelliteParams


class Controller(Block):
    """Base class: port names, limits and saturation from the parameter set; `outputs()` = last command."""

    sample_time: float = 0.01

    def __init__(self, params: SatelliteParams, sample_time: float = 0.01):
        self.params = params
        self.sample_time = sample_time
        meas, cmd = ports.measurement_ports(params), ports.command_ports(params)
        self.input_names, self.input_units = ports.names(meas), [p.unit for p in meas]
        self.output_names, self.output_units = ports.names(cmd), [p.unit for p in cmd]
        self.n_pzt = params.n_patches
        v_min, v_max = params.voltage_bounds()
        tau = params.wheels.torque_max
        self.command_min = np.concatenate([v_min, np.full(3, -tau)])
        self.command_max = np.concatenate([v_max, np.full(3, tau)])
        self._command = np.zeros(self.n_pzt + 3)

    def split_measurements(self, y) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(PZT sensor voltages [V], quaternion, body rate [rad/s])."""
        y = np.asarray(y, dtype=float)
        n = self.n_pzt
        return y[:n], y[n:n + 4], y[n + 4:n + 7]

    def saturate(self, command) -> np.ndarray:
        return np.minimum(np.maximum(command, self.command_min), self.command_max)     # np.clip, cheaper

    def outputs(self) -> np.ndarray:
        return self._command
