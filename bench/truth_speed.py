"""Benchmark: wall time of the truth plant per simulated second, against real time and the ROM plant.

For 4, 8, 16, 32 elements per beam, planar and 3D configurations, one simulated second in 100 communication steps of 10 ms, inputs: a 50 V PZT voltage and a
1 N tip force held. Prints wall seconds per simulated second (the real-time factor; < 1 is faster than real
time) and the ratio to the ROM plant (plant/rom_plant.py) measured in the same run, the named baseline.

    /tmp/venv/bin/python bench/truth_speed.py [--duration 1.0] [--time-step 1e-3]
"""
from __future__ import annotations

import argparse
import sys
import time


from flexsat.core.params import default_params
from flexsat.plant.rom_plant import ROMPlant
from flexsat.plant.truth import DEFAULT_TIME_STEP, TruthPlant

INPUTS = {"beam1.pzt1.voltage": 50.0, "beam1.force1": 1.0}


def wall_per_simulated_second(plant, duration: float, dt: float = 0.01) -> float:
    u = plant.input_vector(INPUTS)
    n = int(round(duration / dt))
    start = time.perf_counter()
    for k in range(n):
        plant.step(k * dt, dt, u)
    return (time.perf_counter() - start) / duration


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=1.0, help="simulated seconds per case")
    ap.add_argument("--time-step", type=float, default=DEFAULT_TIME_STEP, help="truth integrator step [s]")
    args = ap.parse_args(argv)
    params = default_params()
    rom = wall_per_simulated_second(ROMPlant(params, noise=False), args.duration)
    print(f"baseline ROM plant: {rom:.4f} s wall per simulated second")
    print(f"{'configuration':>13} {'elements':>8} {'coords':>6} {'wall/sim [s/s]':>14} {'x ROM':>7}")
    for configuration in ("planar", "3d"):
        for n in (4, 8, 16, 32):
            plant = TruthPlant(params, elements_per_beam=n, time_step=args.time_step, noise=False,
                               configuration=configuration)
            wall = wall_per_simulated_second(plant, args.duration)
            coords = plant.model.mbs.systemData.ODE2Size()
            print(f"{configuration:>13} {n:>8} {coords:>6} {wall:>14.4f} {wall / rom:>7.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
