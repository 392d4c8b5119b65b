"""Benchmark: the NARX-NND adaptation mechanisms on the perturbed ROM, their damping and their cost per step.

    python bench/narx_adaptation.py [--seed 1] [--stiffness 0.8] [--duration 30] [--design-dir DIR]
                                    [--realisations N] [--members A,B,..] [--jitter REL --draws N]
                                    [--member-check STIFFNESS] [--tuned-on STIFFNESS] [--iterations N]
                                    [--move-weight LAMBDA_D] [--only NAME,..]

One default design (controllers/narx/design.py, seed `--seed`; reused from --design-dir if it holds one) and,
on the ROM with beam stiffness x `--stiffness` (the model-uncertainty case; the design stays nominal), the same
closed loop (the paper's disturbances: 10 N tip impulse at 0.1 s on beam 1, -15 N at half time on beam 2,
random vibration 0.1 N / 5 Hz at both tips, sensor noise) for each mechanism:

    frozen         no adaptation (the reference: its step time is the baseline of the ratios below)
    family         the default: alpha along the design's model family by prediction error (family.py)
    output RLS     RLS with forgetting on the output layer, one-step error, gated (output_rls.py)
    LM window 1000 the earlier NND: windowed multi-step LM of all weights, 10 s window (nnd.py)
    LM window 300  the same with a 3 s window (fills within the run)
    member a       (--members) the family member theta(a) fixed from t = 0, no adaptation: what choosing alpha
                   can give at best
    jitter r #d    (--jitter, --draws) the frozen design with its weights x (1 + r N(0, 1)), draw d: how much one
                   realisation's RMS tip moves for a model change far below any adaptation's (the spread a
                   single-run comparison has to clear)
    tuned on xk    (--tuned-on k) theta_0 fine-tuned as the family's members are (family.fine_tune, the design's
                   settings) on a record of the plant x k (the design's record length and seed of its lower
                   member's record), fixed from t = 0: with k = --stiffness, the best a member can be on that
                   plant (a diagnosis: it uses the test plant)

--iterations N, --move-weight LAMBDA_D: every controller's inverse with N Gauss-Newton iterations and the move
weight LAMBDA_D [V^2] instead of CLOSED_LOOP_INVERSE's (not --member-check's: that is the design's check).

Realisation j = 0 .. N-1 (--realisations) draws the random vibration from seeds (11 + 10 j, 12 + 10 j) and the
sensor noise from 1 + j; j = 0 is the scenario of tests/test_narx.py. Printed per realisation and mechanism: RMS
tip (worst beam) over the whole run and after the adaptation period (the second half), the late RMS against the
frozen one of the same realisation, alpha (family), the number of updates, and the controller's step time
(median, mean, max, and max against the 10 ms sample and against the frozen controller's median measured in the
same run); then per mechanism the mean late ratio over the realisations.

--member-check STIFFNESS: the design-time validation of the family (no closed loop on the --stiffness plant):
the design's closed-loop check (design.closed_loop_check: worst of 3 x 10 s, seeds of the design) of theta(0)
and of the members theta(-1) (STIFFNESS < 1) or theta(1) (> 1) and the --members on the ROM of stiffness
x STIFFNESS, a bound of the design uncertainty set.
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

from flexsat.controllers.closed_loop import closed_loop_tips
from flexsat.controllers.narx.controller import NARXController
from flexsat.controllers.narx.design import (CLOSED_LOOP_INVERSE, MODEL_FILE, NND_FILE, DesignSettings,
                                             closed_loop_check, design_controller,
                                             mismatch_record)
from flexsat.controllers.narx.family import FamilyAdapter, fine_tune, load_family
from flexsat.controllers.narx.lm import FlatParameters
from flexsat.controllers.narx.model import NARXModel
from flexsat.controllers.narx.nnd import OnlineAdapter, load_discriminator
from flexsat.controllers.narx.output_rls import OutputLayerRLS
from flexsat.core import metrics
from flexsat.core.params import default_params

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


def realisation_seeds(j: int) -> tuple[tuple[int, int], int]:
    """(random-vibration seeds, sensor-noise seed) of realisation j (module docstring; j = 0: the tests')."""
    return (11 + 10 * j, 12 + 10 * j), 1 + j


def closed_loop(plant_params, controller, duration, realisation=0):
    """(RMS tip over the run, over its second half) [m], worst beam: the tests' scenario (closed_loop.closed_loop_tips)
    in realisation `realisation`."""
    vibration, noise = realisation_seeds(realisation)
    tips = closed_loop_tips(plant_params, timed(controller), duration, vibration, noise)
    return metrics.tip_rms(tips), metrics.tip_rms(tips[len(tips) // 2:])


def with_weights(model, theta):
    """`model` with its flat weight vector set to `theta` (returned for chaining)."""
    FlatParameters(model.net).set(theta)
    return model


def jittered(theta, rel, draw):
    """theta x (1 + rel N(0, 1)), elementwise, from generator seed 100 + draw."""
    g = torch.Generator().manual_seed(100 + draw)
    return theta * (1 + rel * torch.randn(theta.shape, generator=g, dtype=theta.dtype))


def member_check(params, folder, family, seed, stiffness, members):
    """The design-time validation of the family members (module docstring, --member-check) of the design of
    seed `seed`."""
    s = DesignSettings()
    plant = params.with_beam_stiffness(stiffness)
    print(f"design-time check of family members on the ROM with beam stiffness x{stiffness} (worst of "
          f"{s.check_realizations} x {s.check_duration} s, the design's seeds) [mm]")
    for alpha in [0.0, -1.0 if stiffness < 1 else 1.0, *members]:
        model = with_weights(NARXModel.load(folder / MODEL_FILE), family.theta(alpha))
        check = closed_loop_check(params, model, s.check_duration, seed, s.check_realizations, plant)
        print(f"  alpha {alpha:+.2f}: {1e3 * check:.3f}", flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1, help="design seed (1: the validation's default)")
    ap.add_argument("--stiffness", type=float, default=0.8, help="beam stiffness factor of the plant")
    ap.add_argument("--duration", type=float, default=30.0, help="closed-loop run [s]")
    ap.add_argument("--design-dir", type=Path, default=None, help="reuse (or write) the design here")
    ap.add_argument("--realisations", type=int, default=1, help="disturbance and noise realisations")
    ap.add_argument("--members", type=str, default="", help="fixed family members alpha, comma-separated")
    ap.add_argument("--jitter", type=float, default=0.0, help="relative weight perturbation of the frozen design")
    ap.add_argument("--draws", type=int, default=3, help="perturbation draws with --jitter")
    ap.add_argument("--member-check", type=float, default=None, metavar="STIFFNESS",
                    help="only the design-time check of the family members on this plant")
    ap.add_argument("--tuned-on", type=float, default=None, metavar="STIFFNESS",
                    help="add theta_0 fine-tuned on a record of this plant, fixed from t = 0")
    ap.add_argument("--iterations", type=int, default=CLOSED_LOOP_INVERSE.iterations,
                    help="Gauss-Newton iterations of the inverse")
    ap.add_argument("--move-weight", type=float, default=CLOSED_LOOP_INVERSE.move_weight,
                    help="move weight lambda_d of the inverse [V^2]")
    ap.add_argument("--only", type=str, default="", help="mechanisms to run (names as printed), comma-separated")
    args = ap.parse_args()
    try:
        members = [float(a) for a in args.members.split(",") if a.strip()]
    except ValueError:
        ap.error(f"--members: comma-separated numbers expected, got {args.members!r}")
    if args.realisations < 1 or args.draws < 1 or args.jitter < 0 or args.iterations < 1 or args.move_weight < 0:
        ap.error("--realisations, --draws and --iterations must be >= 1, --jitter and --move-weight >= 0")
    inverse = dataclasses.replace(CLOSED_LOOP_INVERSE, iterations=args.iterations, move_weight=args.move_weight)
    torch.set_num_threads(1)
    params = default_params()
    folder = args.design_dir or Path(tempfile.mkdtemp(prefix="narx_adaptation_"))
    if not (folder / MODEL_FILE).exists():
        start = time.perf_counter()
        design_controller(params, folder, args.seed)
        print(f"design (seed {args.seed}) {time.perf_counter() - start:.1f} s -> {folder}")
    disc, mean, std, nnd = load_discriminator(folder / NND_FILE)
    family = load_family(folder / NND_FILE)
    if args.member_check is not None:
        member_check(params, folder, family, args.seed, args.member_check, members)
        return 0

    def fresh():
        return NARXModel.load(folder / MODEL_FILE)

    mechanisms = {
        "frozen": lambda m: None,
        "family (default)": lambda m: FamilyAdapter(m, family, disc, mean, std),
        "output-layer RLS": lambda m: OutputLayerRLS(m, disc, mean, std),
        "LM window 1000": lambda m: OnlineAdapter(m, disc, mean, std, nnd),
        "LM window 300": lambda m: OnlineAdapter(m, disc, mean, std, dataclasses.replace(nnd, window=300)),
    }
    weights = {f"member {a:+.2f}": family.theta(a) for a in members}
    theta_0 = FlatParameters(fresh().net).get()
    weights.update({f"jitter {args.jitter:g} #{d}": jittered(theta_0, args.jitter, d)
                    for d in range(args.draws if args.jitter > 0 else 0)})
    if args.tuned_on is not None:
        d = DesignSettings()
        record = mismatch_record(params, args.tuned_on, args.seed, 0, d)
        weights[f"tuned on x{args.tuned_on:g}"] = fine_tune(fresh(), record, d.family_horizon, d.family_epochs)
    mechanisms.update({name: (lambda m: None) for name in weights})
    only = [n.strip() for n in args.only.split(",") if n.strip()]
    unknown = [n for n in only if n not in mechanisms]
    if unknown:
        ap.error(f"--only: unknown mechanism(s) {unknown}; known: {list(mechanisms)}")
    selected = ["frozen"] + [n for n in mechanisms if n != "frozen" and (not only or n in only)]
    plant = params.with_beam_stiffness(args.stiffness)
    print(f"ROM with beam stiffness x{args.stiffness}, {args.duration} s, design seed {args.seed}, inverse {inverse}; "
          f"RMS tip [mm] (worst beam), step time [ms]")
    print(f"{'real.':5s} {'mechanism':18s} {'RMS all':>8s} {'RMS late':>8s} {'late/frozen':>11s} {'alpha':>6s} "
          f"{'updates':>7s} {'median':>7s} {'mean':>7s} {'max':>7s} {'max/10ms':>8s} {'median/frozen':>13s} "
          f"{'max/frozen':>10s}")
    ratios = {name: [] for name in selected}
    for j in range(args.realisations):
        frozen_median = frozen_late = None
        for name in selected:
            model = fresh() if name not in weights else with_weights(fresh(), weights[name])
            adapter = mechanisms[name](model)
            controller = NARXController(params, model, inverse, adapter=adapter)
            full, late = closed_loop(plant, controller, args.duration, j)
            ts = np.array(controller.step_times)
            median = float(np.median(ts))
            frozen_median, frozen_late = frozen_median or median, frozen_late or late
            ratios[name].append(late / frozen_late)
            print(f"{j:5d} {name:18s} {1e3 * full:8.3f} {1e3 * late:8.3f} {late / frozen_late:11.3f} "
                  f"{getattr(adapter, 'alpha', float('nan')):6.2f} {getattr(adapter, 'updates', 0):7d} "
                  f"{1e3 * median:7.3f} {1e3 * ts.mean():7.3f} {1e3 * ts.max():7.2f} {ts.max() / SAMPLE:8.2f} "
                  f"{median / frozen_median:13.2f} {ts.max() / frozen_median:10.1f}", flush=True)
    print(f"late RMS / frozen over {args.realisations} realisation(s): " +
          ", ".join(f"{name} {np.mean(r):.3f} [{min(r):.3f}, {max(r):.3f}]" for name, r in ratios.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
