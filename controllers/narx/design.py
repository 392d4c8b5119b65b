"""A default NARX-NND controller for a parameter set, trained in bounded time: data, LM training, discriminator.

    design_controller(params, out_dir, seed) -> Design(model_file, discriminator_file, metrics)

Deterministic for a given parameter set and seed (seeded records, weight initialisations and discriminator; torch
on one thread), and bounded: a fixed record length, a fixed number of candidates and fixed epoch limits (wall
time measured in docs/narx.md). Steps:

1. a training record of `duration` s on the ROM of `params` (data.collect's defaults: PZT multi-level
   excitation and sensor noise, without the tip random vibration that cannot be predicted from the inputs,
   docs/narx.md; seed `seed`), split 70/15/15;
2. `candidates` designs that differ in their training record and their weight initialisation: candidate k
   (k = 0 .. candidates - 1) trains (training.train, default configuration: lags 2/3, 10 ReLU; bounded epochs)
   on its own record of `duration` s (seed `seed + 1000 k`; candidate 0's is the record of step 1) with
   NARXConfig.seed = seed + 1000 k. Each is scored twice: its free-run NRMSE on its validation split (mean over
   the sensors, against the driven outputs; a diverging free run disqualifies it) and a **closed-loop check**
   (`closed_loop_check`): the frozen NARX inverse (CLOSED_LOOP_INVERSE) on the nominal ROM, `check_realizations`
   runs of `check_duration` s under the paper's disturbances (`paper_disturbances`; seeds derived from `seed`,
   not those of the tests' evaluations), the worst run's RMS tip of the worst beam. Kept: the candidate with the lowest closed-loop check: a low free-run
   error does not guarantee closed-loop damping, and the record, not only the initialisation, decides it
   (docs/narx.md, "Default design"). The test splits are not looked at (their NRMSE is reported for every
   candidate in the metrics file);
3. records of the two plants at the bounds of the design uncertainty set (beam stiffness x `mismatch_stiffness`,
   `mismatch_duration` s each, no twin): nnd.train_discriminator on them against the nominal validation split,
   and family.fit_family (the model family the online adaptation moves along, stored in the NND file).

The files are what the narx_controller FMU takes as resources (fmus/narx_fmu.py): MODEL_FILE, NND_FILE.
CLOSED_LOOP_INVERSE is the inverse-control setting used in closed loop (tests, validation and the FMU default).
"""
from __future__ import annotations

import copy
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from flexsat.core import metrics as core_metrics
from flexsat.core.params import SatelliteParams

from flexsat.controllers.closed_loop import closed_loop_tips

from .data import CollectSettings, collect, split
from .family import fit_family
from .inverse import InverseSettings
from .model import NARXConfig, NARXModel
from .nnd import NNDSettings, save_discriminator, train_discriminator
from .training import TrainSettings, train

MODEL_FILE, NND_FILE, METRICS_FILE = "narx_model.pt", "narx_nnd.pt", "narx_design.json"
# H = 20 samples held, effort 1 V^2, move penalty 100 V^2 (docs/narx.md: without it the inverse switches rail
# to rail and exploits model errors).
CLOSED_LOOP_INVERSE = InverseSettings(horizon=20, effort_weight=1.0, move_weight=100.0)


@dataclass
class DesignSettings:
    duration: float = 60.0                     # training record [s]
    candidates: int = 2                        # designs (record + initialisation); the best closed-loop check kept
    check_duration: float = 10.0               # [s] each closed-loop check run of a candidate on the nominal ROM
    check_realizations: int = 3                # disturbance and noise realisations of the check; the worst counts
    one_step_epochs: int = 60
    multistep_horizon: int = 60                # [samples]: one first-mode period (docs/narx.md, measured)
    multistep_epochs: int = 20
    mismatch_stiffness: list[float] = field(default_factory=lambda: [0.75, 1.25])   # lower, upper bound
    mismatch_duration: float = 20.0            # [s] per perturbed plant
    family_horizon: int = 60                   # [samples] multi-step horizon of the family's fine-tuning (as stage 2)
    family_epochs: int = 20

    def validate(self) -> None:
        if (not self.duration > 0 or not self.mismatch_duration > 0 or self.candidates < 1
                or not self.check_duration > 0 or self.check_realizations < 1):
            raise ValueError(f"NARX design settings: positive durations and at least one candidate: {self}")
        if len(self.mismatch_stiffness) != 2 or not self.mismatch_stiffness[0] < 1 < self.mismatch_stiffness[1]:
            raise ValueError(f"NARX design settings: mismatch_stiffness must be [lower < 1, upper > 1] (the bounds "
                             f"of the uncertainty set the adaptation's model family spans), got "
                             f"{self.mismatch_stiffness}")


def closed_loop_check(params: SatelliteParams, model: NARXModel, duration: float, seed: int,
                      realizations: int = 3, plant: SatelliteParams | None = None) -> float:
    """The design's closed-loop check of a candidate: the worst over `realizations` runs of the RMS tip [m]
    (core.metrics.tip_rms, worst beam) of the frozen NARX inverse (CLOSED_LOOP_INVERSE, attitude PD on the wheels)
    on the nominal ROM of `params` (or on the ROM of `plant`, e.g. a plant of the uncertainty set, the controller
    still built for `params`), each `duration` s under the paper's disturbances. Run j (j = 0, 1, ...) draws
    its random vibration and sensor noise from seeds derived from the design seed, seed + 10 j + 51, + 52
    (vibration at the two tips) and + 53 (noise). Several realisations, because a design can fall into a
    self-sustained oscillation under one disturbance realisation and not another (docs/narx.md: 6.2 to 21.8 mm
    over eight 10 s realisations for one design). `model` is not changed."""
    from .controller import NARXController

    runs = []
    for j in range(realizations):
        base = seed + 10 * j
        controller = NARXController(params, copy.deepcopy(model), CLOSED_LOOP_INVERSE)
        runs.append(core_metrics.tip_rms(closed_loop_tips(plant or params, controller, duration,
                                                          (base + 51, base + 52), base + 53)))
    return float(np.max(runs))          # a NaN run (a diverging loop) makes the check NaN: never selected


def mismatch_record(params: SatelliteParams, stiffness: float, seed: int, k: int, s: DesignSettings):
    """The design's record k of a perturbed plant (beam stiffness x `stiffness`): `s.mismatch_duration` s of
    data.collect's PZT excitation with sensor noise, no twin, seed `seed + 31 + k` (k = 0: the lower bound's)."""
    return collect(params.with_beam_stiffness(stiffness),
                   CollectSettings(duration=s.mismatch_duration, seed=seed + 31 + k, driven=False))


@dataclass
class Design:
    model_file: Path
    discriminator_file: Path
    metrics: dict


def design_controller(params: SatelliteParams, out_dir: str | Path, seed: int = 0,
                      settings: DesignSettings | None = None) -> Design:
    """Train the default NARX model and discriminator for `params`; write MODEL_FILE, NND_FILE and
    METRICS_FILE (test-split accuracy, discriminator accuracy, training times) into out_dir."""
    s = settings or DesignSettings()
    s.validate()
    torch.set_num_threads(1)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    settings = TrainSettings(one_step_epochs=s.one_step_epochs, multistep_horizon=s.multistep_horizon,
                             multistep_epochs=s.multistep_epochs)
    start = time.perf_counter()
    candidates, model, va, te, selected, best = [], None, None, None, None, float("inf")
    for k in range(s.candidates):
        tr_k, va_k, te_k = split(collect(params, CollectSettings(duration=s.duration, seed=seed + 1000 * k)))
        trial = train(tr_k, va_k, NARXConfig(seed=seed + 1000 * k), settings)
        validation = trial.evaluate(va_k)["free_run_nrmse_mean"]
        # a diverging free run (NaN, inf) is disqualified without its closed-loop check
        check = (closed_loop_check(params, trial, s.check_duration, seed, s.check_realizations)
                 if np.isfinite(validation) else float("nan"))
        candidates.append({"record_seed": seed + 1000 * k, "init_seed": trial.config.seed,
                           "validation_free_run_nrmse_mean": validation, "closed_loop_check_rms_tip_m": check,
                           "test_free_run_nrmse": trial.evaluate(te_k)["free_run_nrmse"]})
        if check < best:            # NaN never wins
            model, va, te, selected, best = trial, va_k, te_k, candidates[-1], check
    if model is None:
        raise RuntimeError(f"NARX design (seed {seed}): no candidate has a finite free run on its validation split "
                           f"and a finite closed-loop check: {candidates}")
    mismatch = [mismatch_record(params, a, seed, k, s) for k, a in enumerate(s.mismatch_stiffness)]
    nnd = NNDSettings()
    disc, mean, std, accuracy = train_discriminator(model, va, mismatch, nnd, seed=seed)
    family = fit_family(model, mismatch[0], mismatch[1], s.family_horizon, s.family_epochs)
    evaluation = model.evaluate(te)
    metrics = {"seed": seed, "settings": asdict(s), "selected_init_seed": model.config.seed,
               "selected_record_seed": selected["record_seed"], "candidates": candidates,
               "free_run_nrmse": evaluation["free_run_nrmse"], "one_step_mse": evaluation["one_step_mse"],
               "output_names": evaluation["output_names"], "discriminator_accuracy": accuracy,
               "training_seconds": time.perf_counter() - start}
    (out / METRICS_FILE).write_text(json.dumps(metrics, indent=2))
    return Design(model.save(out / MODEL_FILE),
                  save_discriminator(out / NND_FILE, disc, mean, std, nnd, family.as_tensors()), metrics)


def design_files(params: SatelliteParams, out_dir: str | Path, seed: int = 0) -> dict[str, Path]:
    """The design step of the narx_controller FMU (fmus/registry.py): `design_controller` with the default
    settings; {resource file name: path} of what the FMU needs."""
    design = design_controller(params, out_dir, seed)
    return {MODEL_FILE: design.model_file, NND_FILE: design.discriminator_file}
