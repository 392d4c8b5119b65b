"""Benchmark: the NARX-NND adaptation mechanisms on the perturbed ROM, their damping and their cost per step.

    python bench/narx_adaptation.py [--seed 1] [--stiffness 0.8] [--duration 30] [--design-dir DIR]

One default design (controllers/narx/design.py, seed `--seed`; reused from --design-dir if it holds one) and,
on the ROM with beam stiffness x `--stiffness` (the model-uncertainty case; the design stays nominal), the same
closed loop (the paper's disturbances: 10 N tip impulse at 0.1 s on beam 1, -15 N at half time on beam 2,
random vibration 0.1 N / 5 Hz at both tips, sensor noise; one seed) for each mechanism:

    frozen         no adaptation (the reference: its step time is the baseline of the ratios below)
    family         the default: alpha along the design's model family by prediction error (family.py)
    output RLS     RLS with forgetting on the output layer, one-step error, gated (output_rls.py)
    LM window 1000 the earlier NND: windowed multi-step LM of all weights, 10 s window (nnd.py)
    LM window 300  the same with a 3 s window (fills within the run)

Printed per mechanism: RMS tip (worst beam) over the whole run and after the adaptation period (the second
half), the number of updates, and the controller's step time (median, mean, max, and max against the 10 ms
sample and against the frozen controller's median measured in the same run).
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from flexsat.controllers.closed_loop import simulate
from flexsat.controllers.narx.controller import NARXController
from flexsat.controllers.narx.design import CLOSED_LOOP_INVERSE, MODEL_FILE, NND_FILE, design_controller
from flexsat.controllers.narx.family import FamilyAdapter, load_family
from flexsat.controllers.narx.model import NARXModel
from flexsat.controllers.narx.nnd import OnlineAdapter, load_discriminator
from flexsat.controllers.narx.output_rls import OutputLayerRLS
from flexsat.core import metrics
from flexsat.core.params import default_params
from flexsat.plant.disturbances import DisturbanceSet, Impulse, RandomVibration
from flexsat.plant.rom_plant import ROMPlant

SAMPLE = 0.01      # [s]


def timed(controller):
    """Record the wall time of every `step` call in controller.step_times."""
    controller.step_times = []
    inner = controller.step

    def step(t, dt, y):
        start = time.perf_counter()
        out = inner(t, dt, y)
        controller.step_times.append(time.perf_counter() - start)
        return out
    controller.step = step
    return controller


def closed_loop(plant_params, controller, duration):
    dist = DisturbanceSet([Impulse("beam1.force1", 10.0, start=0.1),
                           Impulse("beam2.force1", -15.0, start=duration / 2),
                           RandomVibration("beam1.force1", 0.1, 5.0, duration=duration + 1, seed=11),
                           RandomVibration("beam2.force1", 0.1, 5.0, duration=duration + 1, seed=12)])
    tr = simulate(ROMPlant(plant_params, max_step=SAMPLE, seed=1), timed(controller), duration, SAMPLE, dist)
    tips = np.column_stack([tr.output(f"beam{i}.tip_deflection") for i in (1, 2)])
    return metrics.tip_rms(tips), metrics.tip_rms(tips[len(tips) // 2:])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1, help="design seed (1: the validation's default)")
    ap.add_argument("--stiffness", type=float, default=0.8, help="beam stiffness factor of the plant")
    ap.add_argument("--duration", type=float, default=30.0, help="closed-loop run [s]")
    ap.add_argument("--design-dir", type=Path, default=None, help="reuse (or write) the design here")
    args = ap.parse_args()
    torch.set_num_threads(1)
    params = default_params()
    folder = args.design_dir or Path(tempfile.mkdtemp(prefix="narx_adaptation_"))
    if not (folder / MODEL_FILE).exists():
        start = time.perf_counter()
        design_controller(params, folder, args.seed)
        print(f"design (seed {args.seed}) {time.perf_counter() - start:.1f} s -> {folder}")
    disc, mean, std, nnd = load_discriminator(folder / NND_FILE)
    family = load_family(folder / NND_FILE)

    def fresh():
        return NARXModel.load(folder / MODEL_FILE)

    mechanisms = {
        "frozen": lambda m: None,
        "family (default)": lambda m: FamilyAdapter(m, family, disc, mean, std),
        "output-layer RLS": lambda m: OutputLayerRLS(m, disc, mean, std),
        "LM window 1000": lambda m: OnlineAdapter(m, disc, mean, std, nnd),
        "LM window 300": lambda m: OnlineAdapter(m, disc, mean, std, dataclasses.replace(nnd, window=300)),
    }
    plant = params.with_beam_stiffness(args.stiffness)
    print(f"ROM with beam stiffness x{args.stiffness}, {args.duration} s, design seed {args.seed}; "
          f"RMS tip [mm] (worst beam), step time [ms]")
    print(f"{'mechanism':18s} {'RMS all':>8s} {'RMS late':>8s} {'updates':>7s} {'median':>7s} {'mean':>7s} "
          f"{'max':>7s} {'max/10ms':>8s} {'median/frozen':>13s} {'max/frozen':>10s}")
    frozen_median = None
    for name, make in mechanisms.items():
        model = fresh()
        adapter = make(model)
        controller = NARXController(params, model, CLOSED_LOOP_INVERSE, adapter=adapter)
        full, late = closed_loop(plant, controller, args.duration)
        ts = np.array(controller.step_times)
        median = float(np.median(ts))
        frozen_median = frozen_median or median
        print(f"{name:18s} {1e3 * full:8.3f} {1e3 * late:8.3f} {getattr(adapter, 'updates', 0):7d} "
              f"{1e3 * median:7.3f} {1e3 * ts.mean():7.3f} {1e3 * ts.max():7.2f} {ts.max() / SAMPLE:8.2f} "
              f"{median / frozen_median:13.2f} {ts.max() / frozen_median:10.1f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
