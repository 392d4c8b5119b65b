"""A default NARX-NND controller for a parameter set, trained in bounded time: data, LM training, discriminator.

    design_controller(params, out_dir, seed) -> Design(model_file, discriminator_file, metrics)

Deterministic for a given parameter set and seed (seeded records, weight initialisations and discriminator; torch
on one thread), and bounded: a fixed record length, a fixed number of candidates and fixed epoch limits (wall
time measured in docs/narx.md). Steps:

1. a training record of `duration` s on the ROM of `params` (data.collect's defaults: PZT multi-level
   excitation and sensor noise, without the tip random vibration that cannot be predicted from the inputs,
   docs/narx.md; seed `seed`), split 70/15/15;
2. `candidates` trainings (training.train, default configuration: lags 2/3, 10 ReLU; bounded epochs) that differ
   only in their weight initialisation (NARXConfig.seed = seed + 1000 k, k = 0 .. candidates - 1); kept: the one
   with the lowest free-run NRMSE on the validation split (mean over the sensors, against the driven outputs).
   The test split is not looked at (its NRMSE is reported for every candidate in the metrics file);
3. records of the two plants at the bounds of the design uncertainty set (beam stiffness x `mismatch_stiffness`,
   `mismatch_duration` s each, no twin): nnd.train_discriminator on them against the nominal validation split,
   and family.fit_family (the model family the online adaptation moves along, stored in the NND file).

The files are what the narx_controller FMU takes as resources (fmus/narx_fmu.py): MODEL_FILE, NND_FILE.
CLOSED_LOOP_INVERSE is the inverse-control setting used in closed loop (tests, validation and the FMU default).
"""
from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch

from flexsat.core.params import SatelliteParams

from .data import CollectSettings, collect, split
from .family import fit_family
from .inverse import InverseSettings
from .model import NARXConfig
from .nnd import NNDSettings, save_discriminator, train_discriminator
from .training import TrainSettings, train

MODEL_FILE, NND_FILE, METRICS_FILE = "narx_model.pt", "narx_nnd.pt", "narx_design.json"
# H = 20 samples held, effort 1 V^2, move penalty 100 V^2 (docs/narx.md: without it the inverse switches rail
# to rail and exploits model errors).
CLOSED_LOOP_INVERSE = InverseSettings(horizon=20, effort_weight=1.0, move_weight=100.0)


@dataclass
class DesignSettings:
    duration: float = 60.0                     # training record [s]
    candidates: int = 2                        # weight initialisations trained; the best on validation is kept
    one_step_epochs: int = 60
    multistep_horizon: int = 60                # [samples]: one first-mode period (docs/narx.md, measured)
    multistep_epochs: int = 20
    mismatch_stiffness: list[float] = field(default_factory=lambda: [0.75, 1.25])   # lower, upper bound
    mismatch_duration: float = 20.0            # [s] per perturbed plant
    family_horizon: int = 60                   # [samples] multi-step horizon of the family's fine-tuning (as stage 2)
    family_epochs: int = 20

    def validate(self) -> None:
        if not self.duration > 0 or not self.mismatch_duration > 0 or self.candidates < 1:
            raise ValueError(f"NARX design settings: positive durations and at least one candidate: {self}")
        if len(self.mismatch_stiffness) != 2 or not self.mismatch_stiffness[0] < 1 < self.mismatch_stiffness[1]:
            raise ValueError(f"NARX design settings: mismatch_stiffness must be [lower < 1, upper > 1] (the bounds "
                             f"of the uncertainty set the adaptation's model family spans), got "
                             f"{self.mismatch_stiffness}")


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
    data = collect(params, CollectSettings(duration=s.duration, seed=seed))
    tr, va, te = split(data)
    settings = TrainSettings(one_step_epochs=s.one_step_epochs, multistep_horizon=s.multistep_horizon,
                             multistep_epochs=s.multistep_epochs)
    start = time.perf_counter()
    candidates, model, best = [], None, float("inf")
    for k in range(s.candidates):
        trial = train(tr, va, NARXConfig(seed=seed + 1000 * k), settings)
        score = trial.evaluate(va)["free_run_nrmse_mean"]
        candidates.append({"init_seed": trial.config.seed, "validation_free_run_nrmse_mean": score,
                           "test_free_run_nrmse": trial.evaluate(te)["free_run_nrmse"]})
        if score < best:            # NaN (a diverging free run) never wins
            model, best = trial, score
    if model is None:
        raise RuntimeError(f"NARX design (seed {seed}): every candidate's free run diverged on the validation split")
    mismatch = [collect(params.with_beam_stiffness(a),
                        CollectSettings(duration=s.mismatch_duration, seed=seed + 31 + k, driven=False))
                for k, a in enumerate(s.mismatch_stiffness)]
    nnd = NNDSettings()
    disc, mean, std, accuracy = train_discriminator(model, va, mismatch, nnd, seed=seed)
    family = fit_family(model, mismatch[0], mismatch[1], s.family_horizon, s.family_epochs)
    evaluation = model.evaluate(te)
    metrics = {"seed": seed, "settings": asdict(s), "selected_init_seed": model.config.seed,
               "candidates": candidates,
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
