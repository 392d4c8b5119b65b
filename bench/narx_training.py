"""Benchmark: NARX training by Levenberg-Marquardt against torch Adam, and the NARX controller's step time.

    /tmp/venv/bin/python bench/narx_training.py [--duration 60] [--adam-lr 1e-2] [--max-adam-seconds 300]

1. Same record, split, network (default configuration: lags 2/3, 10 ReLU) and initial weights. LM (lm.py)
   runs to its early stop; its best validation MSE is the target. Adam (full batch, the same loss) runs until
   its validation MSE reaches that target or a time limit. Printed: wall times, epochs, the ratio Adam / LM.
   Done for both training stages: series-parallel (one-step) loss from the initial weights, and the
   multi-step (30-step rollout) loss from the stage-1 weights.
2. Controller step time on a closed loop with the ROM (max_step 0.01, 20 s): the NARX inverse without
   adaptation, with adaptation on a changed plant (mean and worst step: a worst step contains an LM update),
   against the PD baseline's step measured in the same run.
"""
from __future__ import annotations

import argparse
import copy
import sys
import time


import numpy as np
import torch

from flexsat.controllers.narx.controller import NARXController
from flexsat.controllers.narx.data import CollectSettings, collect, split
from flexsat.controllers.narx.inverse import InverseSettings
from flexsat.controllers.narx.lm import LMSettings, train_lm
from flexsat.controllers.narx.model import NARXConfig, build
from flexsat.controllers.narx.nnd import train_discriminator
from flexsat.controllers.narx.training import TrainSettings, train
from flexsat.controllers.pd import PDController
from flexsat.plant.disturbances import DisturbanceSet, Impulse, RandomVibration
from flexsat.core.params import default_params
from flexsat.plant.rom_plant import ROMPlant


def adam_to_target(net, x, t, xv, tv, target, lr, max_seconds):
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    start, epochs = time.perf_counter(), 0
    while True:
        opt.zero_grad()
        loss = ((net(x) - t) ** 2).mean()
        loss.backward()
        opt.step()
        epochs += 1
        with torch.no_grad():
            val = float(((net(xv) - tv) ** 2).mean())
        elapsed = time.perf_counter() - start
        if val <= target or elapsed > max_seconds:
            return elapsed, epochs, val


def step_times(controller, params, duration=20.0):
    plant = ROMPlant(params, max_step=0.01, seed=1)
    dist = DisturbanceSet([Impulse("beam1.force1", 10.0, start=0.1),
                           RandomVibration("beam1.force1", 0.1, 5.0, duration=duration + 1, seed=3)])
    n_meas = len(controller.input_names)
    names = plant.input_names
    cmd_index = [names.index(n) for n in controller.output_names]
    dist_names = [n for n in names if n not in controller.output_names]
    dist_index = [names.index(n) for n in dist_names]
    u, y, times = np.zeros(len(names)), plant.outputs().copy(), []
    for k in range(int(duration / 0.01)):
        t = k * 0.01
        s = time.perf_counter()
        cmd = controller.step(t, 0.01, y[:n_meas])
        times.append(time.perf_counter() - s)
        u[cmd_index] = cmd
        u[dist_index] = dist.vector(t, dist_names)
        y = plant.step(t, 0.01, u)
    return np.array(times)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="record length [s]")
    ap.add_argument("--adam-lr", type=float, default=1e-2)
    ap.add_argument("--max-adam-seconds", type=float, default=300.0)
    args = ap.parse_args()
    torch.set_num_threads(1)
    params = default_params()
    data = collect(params, CollectSettings(duration=args.duration, seed=3, impulse_rate=0.0))
    tr, va, _ = split(data)

    model = build(tr, NARXConfig())
    x, t = model.training_pairs(tr)
    xv, tv = model.training_pairs(va)
    def compare(stage, module, x, t, xv, tv, jacobian=None):
        init = copy.deepcopy(model.net.state_dict())
        start = time.perf_counter()
        hist = train_lm(module, x, t, xv, tv, LMSettings(), jacobian=jacobian)
        t_lm = time.perf_counter() - start
        target = min(hist.val_mse)
        trained_state = copy.deepcopy(model.net.state_dict())
        model.net.load_state_dict(init)
        t_adam, epochs_adam, val_adam = adam_to_target(module, x, t, xv, tv, target, args.adam_lr,
                                                       args.max_adam_seconds)
        reached = val_adam <= target
        print(f"{stage}: {len(x)} samples, {sum(p.numel() for p in model.net.parameters())} weights")
        print(f"  LM   : {t_lm:8.2f} s, {len(hist.train_mse)} epochs, best validation MSE {target:.5g} (target)")
        print(f"  Adam : {t_adam:8.2f} s, {epochs_adam} epochs, validation MSE {val_adam:.5g}"
              f"{'' if reached else ' (time limit: target not reached)'}")
        print(f"  ratio Adam / LM time to the same validation MSE: {'>' if not reached else ''}{t_adam / t_lm:.2f}")
        model.net.load_state_dict(trained_state)

    compare("series-parallel (one-step) training", model.net, x, t, xv, tv)
    rollout = model.rollout(30)
    x_seg, t_seg = model.segment_pairs(tr, 30, 10)
    x_seg_val, t_seg_val = model.segment_pairs(va, 30, 10)
    compare("multi-step (30-step rollout) training from the LM stage-1 weights", rollout, x_seg, t_seg, x_seg_val,
            t_seg_val,
            rollout.value_and_jacobian)

    trained = train(tr, va, NARXConfig(), TrainSettings(one_step_epochs=60, multistep_epochs=30))
    inverse = InverseSettings(horizon=20, move_weight=100.0)
    stiff = [params.with_beam_stiffness(a) for a in (0.85, 1.15)]
    mismatch = [collect(p, CollectSettings(duration=20.0, seed=31 + k, impulse_rate=0.0, driven=False))
                for k, p in enumerate(stiff)]
    disc, mean, std, _ = train_discriminator(trained, va, mismatch)
    pd = step_times(PDController(params), params)
    fixed = step_times(NARXController(params, copy.deepcopy(trained), inverse), params)
    adaptive_controller = NARXController.with_adaptation(params, copy.deepcopy(trained), disc, mean, std,
                                                         inverse=inverse)
    adaptive = step_times(adaptive_controller, stiff[0])
    print("controller step time [ms] (closed loop with the ROM, 20 s; adaptive on a stiffness x0.85 plant)")
    for name, ts in (("PD (baseline)", pd), ("NARX, adaptation off", fixed), ("NARX-NND, adaptation on", adaptive)):
        print(f"  {name:26s} median {1e3 * np.median(ts):7.3f}  mean {1e3 * ts.mean():7.3f}  max {1e3 * ts.max():8.3f}"
              f"  (x{np.median(ts) / np.median(pd):.0f} PD median)")
    print(f"  (adaptive run: {adaptive_controller.adapter.updates} weight updates)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
