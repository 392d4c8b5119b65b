"""Benchmark: SQP-style re-linearisation along the prediction (sqp_iterations) against one linearisation per sample.

Scenarios on the ROM plant with sensor noise (both controllers re-linearise every sample, relinearize_tol = 0):
the 20 N tip impulse, a 100 N tip impulse, and a 20 N impulse on a satellite spinning at an initial hub rate
about body x (the axis the beams' bending couples with), where the gyroscopic and centrifugal terms matter.
Prints tip RMS [mm], the closed-loop cost sum_k (w_tip |tip / tip_ref|^2 + u_s^T K_s u_s) dt / 2 (the MPC's
tip and input terms), the largest command and the median time per step.
Usage: python bench/nmpc_sqp.py [duration_s] [hub_rate_rad_s]
"""
from flexsat.core.blas import pin_blas_threads

pin_blas_threads()

import sys  # noqa: E402

import numpy as np

from flexsat.controllers.closed_loop import simulate
from flexsat.controllers.nmpc import NMPCController, NMPCSettings
from flexsat.controllers.tuning import impulse_disturbance, tip_rms
from flexsat.core.params import default_params
from flexsat.plant.rom import CoupledROM
from flexsat.plant.rom_plant import ROMPlant


def closed_loop_cost(tr, ctrl, params) -> float:
    w = ctrl.settings.weights
    tips = np.column_stack([tr.output(f"beam{i + 1}.tip_deflection") for i in range(len(params.beams))])
    u = tr.commands / ctrl.model.input_scale
    stage = w.tip * np.sum((tips / w.tip_ref) ** 2, axis=1) + np.einsum("ki,ij,kj->k", u, ctrl.Ks, u)
    return 0.5 * float(np.sum(stage)) * 0.01


def main(duration: float = 2.0, hub_rate: float = 0.3) -> None:
    params = default_params()
    rom = CoupledROM(params)
    scenarios = (("20 N impulse", 20.0, None), ("100 N impulse", 100.0, None),
                 (f"20 N, hub rate {hub_rate:g} rad/s (x)", 20.0, rom.initial_state(rate=[hub_rate, 0, 0])))
    for label, amplitude, x0 in scenarios:
        for iterations in (0, 1, 2):
            ctrl = NMPCController(params, NMPCSettings(relinearize_tol=0.0, sqp_iterations=iterations))
            tr = simulate(ROMPlant(params, initial_state=x0, seed=1), ctrl, duration, 0.01,
                          impulse_disturbance(params, amplitude))
            c = tr.commands
            within = np.all(c >= ctrl.command_min - 1e-12) and np.all(c <= ctrl.command_max + 1e-12)
            print(f"{label:30s} sqp_iterations {iterations}: tip RMS {tip_rms(tr, params) * 1e3:8.4f} mm   "
                  f"cost {closed_loop_cost(tr, ctrl, params):10.4f}   step median "
                  f"{np.median(ctrl.timings['step_time']) * 1e3:6.2f} ms   failures {ctrl.stats['solver_failures']}"
                  f"   bounds {'ok' if within else 'VIOLATED'}")


if __name__ == "__main__":
    main(*(float(a) for a in sys.argv[1:3]))
