"""Benchmark: the NARX controller step with the compiled inverse (the default) against the numpy / SciPy
reference, on the same recorded measurements.

    python bench/narx_inverse.py [--seconds 4]

Records a closed loop of the Python ROM and the Python NARX (adaptation off; a 20 N tip impulse and the paper's
random vibration; design.CLOSED_LOOP_INVERSE: H = 20, 3 Gauss-Newton iterations), then replays its
measurements through two controllers, each in CPU time of this thread (time.thread_time) per step:

    compiled    NARXInverse through narx_network.c (controllers/narx/native.py, the C FMU's code)
    reference   NARXInverse(compiled=False): numpy rollouts with forward sensitivities and SciPy's lsq_linear

median and p95 of each, the ratio reference / compiled of the medians and the largest difference of the two
controllers' commands. The trained network is the design cache's (cosim/resolve.cached_fmu, trained on first use).
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from flexsat.controllers.closed_loop import simulate
from flexsat.controllers.narx.controller import NARXController
from flexsat.controllers.narx.design import CLOSED_LOOP_INVERSE, MODEL_FILE
from flexsat.controllers.narx.inverse import NARXInverse
from flexsat.core.blas import pin_blas_threads
from flexsat.core.params import default_params
from flexsat.cosim.resolve import cached_fmu
from flexsat.plant.disturbances import DisturbanceSet, Impulse, RandomVibration
from flexsat.plant.rom_plant import ROMPlant


def replay(controller: NARXController, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(CPU seconds per step, commands) of `controller` stepped through the measurements y."""
    controller.reset()
    times, commands = [], []
    for k, yk in enumerate(y):
        start = time.thread_time()
        commands.append(controller.step(k * 0.01, 0.01, yk).copy())
        times.append(time.thread_time() - start)
    return np.array(times), np.array(commands)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=4.0, help="simulated seconds recorded (default 4)")
    args = parser.parse_args()
    pin_blas_threads()
    p = default_params()
    model = cached_fmu("narx_controller", p).design_dir / MODEL_FILE
    dist = DisturbanceSet([Impulse("beam1.force1", amplitude=20.0, start=0.1, duration=0.01),
                           RandomVibration("beam2.force1", std=0.1, bandwidth=5.0, duration=args.seconds, seed=4)])
    compiled = NARXController(p, model, CLOSED_LOOP_INVERSE)
    if not compiled.inverse.compiled:
        raise SystemExit("the compiled NARX inverse is not available (gcc missing?): nothing to compare")
    run = simulate(ROMPlant(p, seed=2), compiled, args.seconds, 0.01, dist)
    y = run.outputs[:-1, [run.output_names.index(n) for n in compiled.input_names]]
    reference = NARXController(p, model, CLOSED_LOOP_INVERSE)
    v_min, v_max = p.voltage_bounds()
    reference.inverse = NARXInverse(reference.model, v_min, v_max, CLOSED_LOOP_INVERSE, compiled=False)
    t_ref, u_ref = replay(reference, y)
    t_c, u_c = replay(compiled, y)
    print(f"NARX controller step, {len(y)} samples of a closed loop on the ROM (H = {CLOSED_LOOP_INVERSE.horizon}, "
          f"CPU time of this thread):")
    for label, t in (("reference (numpy, SciPy BVLS)", t_ref), ("compiled (narx_network.c)", t_c)):
        print(f"  {label:30s} median {1e6 * np.median(t):9.1f} us   p95 {1e6 * np.percentile(t, 95):9.1f} us")
    print(f"  ratio reference / compiled (medians): {np.median(t_ref) / np.median(t_c):.1f}x; "
          f"max |command difference| {np.abs(u_ref - u_c).max():.1e} V")


if __name__ == "__main__":
    main()
