"""Benchmark: CPU time of the truth plant block against a raw Exudyn `SolveSteps` loop of the same model.

For each configuration (planar, 3D) and mesh, one simulated second in 100 communication steps of 10 ms with a
50 V PZT voltage and a 1 N tip force held:

    raw     the same Exudyn model, solver and settings as TruthPlant builds, loads written once, then only
            `SolveSteps` per communication step (the baseline: what Exudyn itself costs);
    plant   `TruthPlant.step` (loads from the inputs, SolveSteps, all outputs read back, noise off).

Prints CPU seconds per simulated second (process time, so the load of other jobs counts little; the best of
`--repeats` runs, raw and plant alternating) and the ratio plant / raw, the figure docs/truth.md ("Cost") quotes
(target <= 1.2). A last column gives the ROM plant (plant/rom_plant.py) per simulated second measured the same
way, and the truth's ratio to it. BLAS is held to one thread (core/blas.py).

    python bench/truth_speed.py [--duration 1.0] [--repeats 3] [--elements 4 10 16] [--configurations planar 3d]
"""
from __future__ import annotations

from flexsat.core.blas import pin_blas_threads

pin_blas_threads()

import argparse    # noqa: E402
import sys         # noqa: E402
import time        # noqa: E402

from flexsat.core.params import default_params    # noqa: E402
from flexsat.plant.rom_plant import ROMPlant       # noqa: E402
from flexsat.plant.truth import DEFAULT_TIME_STEP, TruthPlant    # noqa: E402

INPUTS = {"beam1.pzt1.voltage": 50.0, "beam1.force1": 1.0}
DT = 0.01


def plant_seconds(make, duration: float, sizes: list | None = None) -> float:
    """CPU seconds per simulated second of `make().step` over `duration` (the model's ODE2 size appended to
    `sizes`)."""
    plant = make()
    u = plant.input_vector(INPUTS)
    n = int(round(duration / DT))
    start = time.process_time()
    for k in range(n):
        plant.step(k * DT, DT, u)
    seconds = (time.process_time() - start) / duration
    if sizes is not None:
        sizes.append(plant.model.mbs.systemData.ODE2Size())
    return seconds


def raw_seconds(make, duration: float) -> float:
    """The same model's Exudyn solver alone: loads set once, then SolveSteps per communication step."""
    plant = make()
    plant._set_loads(plant.input_vector(INPUTS), *plant.load_frame())
    mbs, solver, settings = plant.model.mbs, plant.solver, plant.settings
    it = solver.it
    n = int(round(duration / DT))
    start = time.process_time()
    for k in range(n):
        it.startTime, it.currentTime, it.endTime = k * DT, k * DT, (k + 1) * DT
        if not solver.SolveSteps(mbs, settings):
            raise RuntimeError("raw SolveSteps failed")
    return (time.process_time() - start) / duration


def best(fn, repeats: int) -> float:
    return min(fn() for _ in range(repeats))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=1.0, help="simulated seconds per run")
    ap.add_argument("--repeats", type=int, default=3, help="runs per case (the best counts)")
    ap.add_argument("--time-step", type=float, default=DEFAULT_TIME_STEP, help="truth integrator step [s]")
    ap.add_argument("--elements", type=int, nargs="+", default=[4, 10, 16], help="elements per beam")
    ap.add_argument("--configurations", nargs="+", default=["planar", "3d"], choices=["planar", "3d"])
    args = ap.parse_args(argv)
    params = default_params()
    rom = best(lambda: plant_seconds(lambda: ROMPlant(params, noise=False), args.duration), args.repeats)
    print(f"ROM plant: {rom:.4f} CPU s per simulated second (best of {args.repeats})")
    print(f"{'configuration':>13} {'elements':>8} {'coords':>6} {'raw [s/s]':>10} {'plant [s/s]':>11} "
          f"{'plant/raw':>9} {'x ROM':>7}")
    worst = 0.0
    for configuration in args.configurations:
        for n in args.elements:
            def make():
                return TruthPlant(params, elements_per_beam=n, time_step=args.time_step, noise=False,
                                  configuration=configuration)
            raw, plant, sizes = float("inf"), float("inf"), []
            for _ in range(args.repeats):                      # alternate, so both see the same load
                raw = min(raw, raw_seconds(make, args.duration))
                plant = min(plant, plant_seconds(make, args.duration, sizes))
            coords = sizes[-1]
            worst = max(worst, plant / raw)
            print(f"{configuration:>13} {n:>8} {coords:>6} {raw:>10.4f} {plant:>11.4f} {plant / raw:>9.3f} "
                  f"{plant / rom:>7.1f}")
    print(f"worst plant / raw: {worst:.3f} (target <= 1.2)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
