"""Benchmark: how much the NMPC's damping depends on its design model's stiffness, and on the plant's.

    python bench/nmpc_design_mismatch.py [--plants 0.8,1,1.25] [--designs 0.6,0.7,0.8,0.9,1,1.1,1.25]
                                         [--realisations 4] [--duration 30]

For each plant stiffness factor p (the ROM with beam stiffness x p) and each design factor d, the default
NMPC designed on the ROM with beam stiffness x d (its Kalman filter, linearisation and QP) runs the closed loop
of the NARX adaptation benchmark (controllers/closed_loop.py closed_loop_tips: the paper's disturbances, 10 N
tip impulse at 0.1 s on beam 1, -15 N at half time on beam 2, random vibration 0.1 N at both tips, sensor
noise); realisation j draws the vibration from seeds (11 + 10 j, 12 + 10 j) and the noise from 1 + j.

Printed: the late RMS tip (worst beam, second half: after an adaptation period) [mm] per plant, design and
realisation, and per plant the mean over realisations of late(d) / late(d = 1), the nominal design's. The
matched design d = p is the best any adaptation of the NMPC's model to the plant could give if model accuracy
were what sets the damping: a design better than the nominal one on every plant (a row below 1 everywhere) is a
retuning, not an adaptation; an adaptation of the model earns its name only where the matched design beats the
nominal one on the perturbed plants and the nominal design is the best one on the nominal plant.
The baseline of each ratio is the nominal design's run of the same plant and realisation, measured in this run.
"""
from flexsat.core.blas import pin_blas_threads

pin_blas_threads()

import argparse     # noqa: E402

import numpy as np  # noqa: E402

from flexsat.controllers.closed_loop import closed_loop_tips     # noqa: E402
from flexsat.controllers.nmpc import NMPCController             # noqa: E402
from flexsat.core import metrics                                # noqa: E402
from flexsat.core.params import default_params                  # noqa: E402


def factors(text: str) -> list[float]:
    return [float(v) for v in text.split(",")]


def late_rms(plant_factor: float, design_factor: float, realisation: int, duration: float) -> float:
    """Late RMS tip [m] (worst beam, second half) of the NMPC designed at `design_factor` on the plant at
    `plant_factor`, realisation `realisation`."""
    params = default_params()
    controller = NMPCController(params.with_beam_stiffness(design_factor))
    seeds = (11 + 10 * realisation, 12 + 10 * realisation)
    tips = closed_loop_tips(params.with_beam_stiffness(plant_factor), controller, duration, seeds, 1 + realisation)
    return metrics.tip_rms(tips[len(tips) // 2:])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plants", type=factors, default=[0.8, 1.0, 1.25])
    parser.add_argument("--designs", type=factors, default=[0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.25])
    parser.add_argument("--realisations", type=int, default=4)
    parser.add_argument("--duration", type=float, default=30.0)
    args = parser.parse_args()
    designs = sorted(set(args.designs) | {1.0})
    print(f"NMPC late RMS tip [mm] (worst beam, second half of {args.duration:g} s), design factor d against "
          f"plant factor p, realisations 0..{args.realisations - 1}")
    for p in args.plants:
        late = np.array([[late_rms(p, d, j, args.duration) for j in range(args.realisations)] for d in designs])
        ratio = late / late[designs.index(1.0)]
        print(f"\nplant x{p:g}")
        for d, row, r in zip(designs, late, ratio):
            mark = "  (matched)" if np.isclose(d, p) else ""
            print(f"  design x{d:<5g} late " + " / ".join(f"{v * 1e3:6.3f}" for v in row)
                  + f" mm   / nominal design: " + " / ".join(f"{v:.3f}" for v in r)
                  + f"   mean {r.mean():.3f}{mark}")
        best = designs[int(np.argmin(ratio.mean(axis=1)))]
        print(f"  best design on average: x{best:g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
