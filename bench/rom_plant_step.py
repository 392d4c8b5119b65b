"""Benchmark: one 10 ms step of the Python ROMPlant in-process (aim: at most 25 us), against its baselines.

    python bench/rom_plant_step.py

Per step, in CPU time of this process (other load on a shared machine does not enter), best of 5 runs of 2000
steps, for the default satellite (2 beams x 3 modes, 6 PZT patches):
    compiled    ROMPlant through the compiled core (plant/rom_core.py: CasADi's C of plant/rom_equations.py)
    evaluator   the same ROMPlant on CasADi's evaluator (no compiler): the baseline
    C step      the compiled ETDRK4 step alone (rom_step through ctypes), what the Python wrapper adds to
Printed: us per step with and without sensor noise, and the ratio evaluator / compiled.
"""
from __future__ import annotations

import time

import numpy as np

from flexsat.core.params import default_params
from flexsat.plant.rom_core import RomCore
from flexsat.plant.rom_plant import ROMPlant

STEPS = 2000


def per_step(fn, steps: int = STEPS, repeats: int = 5) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.process_time()
        for k in range(steps):
            fn(k)
        best = min(best, (time.process_time() - start) / steps)
    return best * 1e6


def plant_step(compiled: bool, noise: bool):
    plant = ROMPlant(default_params(), noise=noise)
    plant.model.core = RomCore(plant.model.dims, plant.model.core.p, compiled=compiled)
    plant.model._bound_step = None
    u = np.zeros(len(plant.input_names))
    u[0] = 10.0
    for k in range(100):                    # past RomCore.HOT_CALLS: the compiled functions are loaded
        plant.step(k * 0.01, 0.01, u)
    return lambda k: plant.step(k * 0.01, 0.01, u)


def main() -> None:
    rows = []
    for noise in (False, True):
        fast = per_step(plant_step(True, noise))
        slow = per_step(plant_step(False, noise), steps=200, repeats=3)
        rows.append((noise, fast, slow))
    plant = ROMPlant(default_params())
    plant.step(0.0, 0.01, np.zeros(len(plant.input_names)))       # binds the 10 ms operators
    core, x = plant.model.core, plant.x
    u, d = np.zeros(plant.model.n_u), np.zeros(plant.model.n_d)
    c_step = per_step(lambda k: core.step(x, u, d))
    print(f"{'noise':>6} {'compiled [us]':>14} {'evaluator [us]':>15} {'ratio':>7}")
    for noise, fast, slow in rows:
        print(f"{str(noise):>6} {fast:14.1f} {slow:15.1f} {slow / fast:7.1f}")
    print(f"C ETDRK4 step through ctypes alone: {c_step:.1f} us; aim for a ROMPlant step: <= 25 us")


if __name__ == "__main__":
    main()
