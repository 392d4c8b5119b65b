"""In-process closed loop of a plant block and a controller block, for design, tuning and tests.

The co-simulation master (cosim/) runs the same blocks as FMUs; this loop is its in-process counterpart:
at each sample k the controller reads the plant's measurements at t_k and its commands are held over
[t_k, t_k + dt) together with the disturbances evaluated at t_k.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexsat.core.block import Block
from flexsat.core.params import SatelliteParams
from flexsat.plant.disturbances import DisturbanceSet, Impulse, RandomVibration
from flexsat.plant.rom_plant import ROMPlant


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


def paper_disturbances(duration: float, seeds: tuple[int, int] = (11, 12)) -> DisturbanceSet:
    """The paper's disturbances (section V.A) of the long closed-loop runs: a 10 N tip impulse on beam 1 at 0.1 s,
    a -15 N one on beam 2 at duration / 2 (both for the parameter set's impulse duration), and random vibration of
    std 0.1 N band-limited to 5 Hz at both tips (generator seeds `seeds`)."""
    return DisturbanceSet([Impulse("beam1.force1", 10.0, start=0.1),
                           Impulse("beam2.force1", -15.0, start=duration / 2),
                           RandomVibration("beam1.force1", 0.1, 5.0, duration=duration + 1, seed=seeds[0]),
                           RandomVibration("beam2.force1", 0.1, 5.0, duration=duration + 1, seed=seeds[1])])


def closed_loop_tips(plant_params: SatelliteParams, controller, duration: float, seeds: tuple[int, int] = (11, 12),
                     plant_seed: int = 1) -> np.ndarray:
    """Tip deflections (samples x beams) [m] of `controller` on the ROM of `plant_params` (sensor noise seeded
    `plant_seed`) under paper_disturbances(duration, seeds), `duration` s at the 10 ms sample."""
    tr = simulate(ROMPlant(plant_params, max_step=0.01, seed=plant_seed), controller, duration, 0.01,
                  paper_disturbances(duration, seeds))
    return np.column_stack([tr.output(f"beam{i + 1}.tip_deflection") for i in range(len(plant_params.beams))])
