"""In-process closed loop of a plant block and a controller block, for design, tuning and tests.

The co-simulation master (cosim/) runs the same blocks as FMUs; this loop is its in-process counterpart:
at each sample k the controller reads the plant's measurements at t_k and its commands are held over
[t_k, t_k + dt) together with the disturbances evaluated at t_k.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexsat.core.block import Block
from flexsat.plant.disturbances import DisturbanceSet


@dataclass
class Trajectory:
    time: np.ndarray               # (n + 1,) [s]
    outputs: np.ndarray            # (n + 1, n_y) plant outputs
    commands: np.ndarray           # (n + 1, n_u) commands held from each time (last row repeats)
    output_names: list[str]
    command_names: list[str]

    def output(self, name: str) -> np.ndarray:
        return self.outputs[:, self.output_names.index(name)]

    def command(self, name: str) -> np.ndarray:
        return self.commands[:, self.command_names.index(name)]


def simulate(plant: Block, controller: Block | None, duration: float, dt: float = 0.01,
             disturbances: DisturbanceSet | None = None) -> Trajectory:
    """Run plant (+ controller) for `duration` [s] at sample time dt; controller None = open loop."""
    disturbances = disturbances or DisturbanceSet()
    n = int(round(duration / dt))
    meas_index = [plant.output_names.index(name) for name in controller.input_names] if controller else []
    command_names = controller.output_names if controller else []
    cmd_index = [plant.input_names.index(name) for name in command_names]
    dist_names = [name for name in plant.input_names if name not in command_names]
    dist_index = [plant.input_names.index(name) for name in dist_names]

    y = plant.outputs().copy()
    outputs, commands, times = [y], [], [0.0]
    u = np.zeros(len(plant.input_names))
    for k in range(n):
        t = k * dt
        if controller is not None:
            cmd = controller.step(t, dt, y[meas_index])
            u[cmd_index] = cmd
            commands.append(cmd.copy())
        u[dist_index] = disturbances.vector(t, dist_names)
        y = plant.step(t, dt, u).copy()
        outputs.append(y)
        times.append((k + 1) * dt)
    commands.append(commands[-1] if commands else np.zeros(0))
    return Trajectory(np.array(times), np.array(outputs), np.array(commands).reshape(n + 1, -1),
                      list(plant.output_names), list(command_names))
