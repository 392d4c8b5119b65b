"""Benchmark: the NMPC with an online-identified design model (controllers/adaptive_nmpc.py) against its frozen self.

    python bench/adaptive_nmpc.py [--plants 0.5,0.8,1,1.25] [--realisations 4] [--duration 30]
                                  [--narx-design DIR]

The design-time check (accepted_candidates) runs once; then, on the ROM with beam stiffness x p for each plant p,
the paper's disturbances of the NARX adaptation benchmark (controllers/closed_loop.py closed_loop_tips; realisation
j: vibration seeds 11 + 10 j, 12 + 10 j, sensor noise 1 + j), the adaptive controller and its frozen self (the
nominal NMPC, AdaptationSettings.enabled = False). Printed per plant and realisation: late RMS tip (worst beam,
second half) of both and their ratio, the candidates it switched to; per plant the mean ratio; and the CPU time
of a controller step (median, p95, max) of the adaptive controller against the frozen one measured in the same
runs (the baseline), with the 10 ms sample it must fit. With --narx-design DIR (a NARX-NND design folder:
narx_model.pt and narx_nnd.pt, e.g. `flexsat build-fmus --only narx_controller`'s narx_controller-design/) the same
for the NARX-NND's family adaptation as the identifier (controllers/narx/identifier.py) instead of the likelihood.
"""
from flexsat.core.blas import pin_blas_threads

pin_blas_threads()

import argparse     # noqa: E402
import time         # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from flexsat.controllers.adaptive_nmpc import AdaptationSettings, AdaptiveNMPC, accepted_candidates  # noqa: E402
from flexsat.controllers.closed_loop import closed_loop_tips    # noqa: E402
from flexsat.core import metrics                                # noqa: E402
from flexsat.core.params import default_params                  # noqa: E402

SAMPLE = 0.01   # [s]


class Timed:
    """A controller whose step's CPU time (of this thread) is recorded."""

    def __init__(self, controller):
        self.controller, self.times = controller, []

    def __getattr__(self, name):
        return getattr(self.controller, name)

    def step(self, t, dt, y):
        t0 = time.thread_time()
        u = self.controller.step(t, dt, y)
        self.times.append(time.thread_time() - t0)
        return u


def run(params, controller, plant, realisation, duration):
    timed = Timed(controller)
    seeds = (11 + 10 * realisation, 12 + 10 * realisation)
    tips = closed_loop_tips(params.with_beam_stiffness(plant), timed, duration, seeds, 1 + realisation)
    return metrics.tip_rms(tips[len(tips) // 2:]), timed.times


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plants", type=lambda s: [float(v) for v in s.split(",")], default=[0.5, 0.8, 1.0, 1.25])
    parser.add_argument("--realisations", type=int, default=4)
    parser.add_argument("--duration", type=float, default=30.0)
    parser.add_argument("--narx-design", type=Path, default=None)
    args = parser.parse_args()
    params = default_params()
    t0 = time.process_time()
    accepted = accepted_candidates(params)
    print(f"design-time check: candidates acting with their own NMPC {accepted} "
          f"({time.process_time() - t0:.1f} s CPU)")
    identifiers = {"likelihood": None}
    if args.narx_design is not None:
        from flexsat.controllers.narx.identifier import NARXFamilyIdentifier
        identifiers["NARX family"] = NARXFamilyIdentifier.factory(args.narx_design / "narx_model.pt",
                                                                  args.narx_design / "narx_nnd.pt")
    times = {"frozen": []} | {name: [] for name in identifiers}
    for p in args.plants:
        ratios = {name: [] for name in identifiers}
        for j in range(args.realisations):
            frozen, t_f = run(params, AdaptiveNMPC(params, adaptation=AdaptationSettings(enabled=False)), p, j,
                              args.duration)
            times["frozen"] += t_f
            for name, identifier in identifiers.items():
                ctrl = AdaptiveNMPC(params, adaptation=AdaptationSettings(accepted=accepted), identifier=identifier)
                adapted, t_a = run(params, ctrl, p, j, args.duration)
                times[name] += t_a
                ratios[name].append(adapted / frozen)
                moves = ", ".join(f"{f:g} at {t:.2f} s" for t, f in ctrl.switches) or "none"
                print(f"plant x{p:<5g} realisation {j} {name:11s}: late RMS tip frozen {frozen * 1e3:6.3f} mm, "
                      f"adaptive {adapted * 1e3:6.3f} mm, ratio {ratios[name][-1]:.3f}; candidate in force: {moves}; "
                      f"acting at the end x{ctrl.acting_factor:g}")
        for name, r in ratios.items():
            print(f"plant x{p:<5g} {name:11s} mean ratio adaptive / frozen {np.mean(r):.3f}")
    print("\ncontroller step, CPU of the thread:")
    base = np.median(times["frozen"])
    for name, t in times.items():
        us = np.asarray(t) * 1e6
        print(f"  {name:11s} median {np.median(us):7.1f} us   p95 {np.percentile(us, 95):7.1f} us   max "
              f"{us.max():8.1f} us   median / frozen {np.median(t) / base:5.2f}   max / sample "
              f"{us.max() * 1e-6 / SAMPLE:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
