"""Configuration of `flexsat compare` (docs/compare.md): which controllers, which disturbances, how long, and the
robustness sweep. A TOML file may override any field; the dataclasses below are its schema (core/schema.py),
checked whole, with the parameter set it names, before anything runs:

    params = "sat.toml"              # satellite parameter set (default: Table I; relative to this file)
    controllers = ["pd", "pd_pareto", "ppf", "lqg", "nmpc", "narx", "adaptive_nmpc"]   # registered (fmus/registry.py)
    duration = 30.0                  # [s] every run (long enough for NARX-NND's adaptation window, 10 s)
    step = 0.01                      # communication step = controller sample time [s]
    truth_elements = 10              # ANCF elements per beam of the truth plant
    seed = 1                         # sensor noise, random disturbances, the NARX design
    settling_fraction = 0.1          # settling band: this fraction of the open-loop peak tip deflection
    [disturbances]                   # the paper's three (Section V.A), at beam 1's tip force station
    impulse = 10.0                   # [N] for params.disturbances.impulse_duration (paper: 5-20 N)
    sine = 1.0                       # [N] at params.disturbances.sine_frequency (paper: 0.2-1 N, 0.5-2 Hz)
    random = 0.1                     # [N] standard deviation, band-limited white noise (paper: 0.1, 5 Hz)
    [truth_perturbation]             # the perturbed truth (ValidationConfig's, the model-uncertainty case)
    youngs_modulus = 0.8
    hub_inertia = 0.8
    d31 = 0.9
    [sweep]                          # robustness over the uncertainty set (cosim/sweep on Dask)
    samples = 8                      # Latin-hypercube samples of the factors, the same for every controller
    disturbance = "impulse"          # the disturbance of the sweep's runs
    duration = 30.0                  # [s] (default: `duration`)
    workers = 2                      # local Dask worker processes (default: the core count)
    scheduler = "tcp://host:8786"    # or an existing Dask cluster

The uncertainty set: each factor of `truth_perturbation` that is not 1 drawn uniformly between 1 (nominal) and
its value (E in [0.8, 1], hub inertia in [0.8, 1], d31 in [0.9, 1] by default); the perturbed truth is its corner.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Literal

from flexsat.core import params as parameters
from flexsat.core import schema
from flexsat.core.schema import POSITIVE, Checked, Choice, Length, Range
from flexsat.fmus import registry

from .validation_config import KNOWN_SCENARIOS, ParameterFactors, ValidationConfig

Positive = Annotated[float, POSITIVE]
DEFAULT_CONTROLLERS = ["pd", "pd_pareto", "ppf", "lqg", "nmpc", "narx", "adaptive_nmpc"]


class ConfigError(schema.ConfigError):
    what = "compare configuration"


class _Config(Checked):
    error = ConfigError
    source = "<compare configuration>"


def _registered_controllers() -> list[str]:
    return list(registry.controllers())


@dataclass
class SweepSettings(_Config):
    samples: Annotated[int, Range(1)] = 8
    disturbance: Literal["impulse", "sine", "random"] = "impulse"
    duration: Positive | None = None
    workers: Annotated[int, Range(1)] | None = None
    scheduler: str | None = None


@dataclass
class CompareConfig(_Config):
    params: str | None = None
    controllers: Annotated[list[Annotated[str, Choice(_registered_controllers)]], Length(minimum=1)] = field(
        default_factory=lambda: list(DEFAULT_CONTROLLERS))
    duration: Positive = 30.0
    step: Positive = 0.01
    truth_elements: Annotated[int, Range(1, 200)] = 10
    seed: Annotated[int, Range(0)] = 1
    settling_fraction: Annotated[float, Range(0.0, 1.0, open_low=True)] = 0.1
    disturbances: dict[str, Positive] = field(default_factory=lambda: {"impulse": 10.0, "sine": 1.0,
                                                                       "random": 0.1})
    truth_perturbation: ParameterFactors = field(
        default_factory=lambda: ValidationConfig().truth_perturbation)
    sweep: SweepSettings = field(default_factory=SweepSettings)

    def rules(self):
        if not self.disturbances:
            yield schema.Problem("disturbances", "a table of scenario = amplitude", "an empty table")
        for key in self.disturbances:
            if key not in KNOWN_SCENARIOS:
                yield schema.problem(f"disturbances.{key}", "a scenario, " + schema.one_of(KNOWN_SCENARIOS, key),
                                     found="an unknown key")
        if self.sweep.disturbance not in self.disturbances:
            yield schema.problem("sweep.disturbance", "one of the disturbances run", self.sweep.disturbance)
        if self.step > min(self.duration, self.sweep_duration):
            yield schema.problem("step", "a step shorter than the runs", self.step)

    @property
    def sweep_duration(self) -> float:
        return self.duration if self.sweep.duration is None else self.sweep.duration

    def validation_config(self) -> ValidationConfig:
        """The validation configuration whose machinery (FMUs, runs, report sections) the comparison reuses."""
        return ValidationConfig(params=self.params, truth_elements=self.truth_elements, step=self.step,
                                closed_loop_duration=self.duration, open_loop_duration=self.duration,
                                controllers=list(self.controllers), seed=self.seed,
                                settling_fraction=self.settling_fraction,
                                truth_perturbation=self.truth_perturbation)

    def reduced(self) -> "CompareConfig":
        """The CI form (FLEXSAT_REDUCED=1): 2 s runs, the impulse only, a sweep of 2 samples; every controller."""
        first = "impulse" if "impulse" in self.disturbances else next(iter(self.disturbances))
        return dataclasses.replace(
            self, duration=min(self.duration, 2.0), disturbances={first: self.disturbances[first]},
            sweep=dataclasses.replace(self.sweep, samples=min(self.sweep.samples, 2), disturbance=first,
                                      duration=min(self.sweep_duration, 2.0)))


def load_config(path: str | Path | None) -> CompareConfig:
    """The configuration of TOML file `path` (None: the defaults), its parameter set checked too."""
    if path is None:
        return CompareConfig()
    data = schema.read_toml(path, ConfigError, "compare configuration")
    cfg = schema.build(CompareConfig, data, path)
    if cfg.params is not None:
        cfg.params = str((Path(path).parent / cfg.params).resolve())
        parameters.load(cfg.params)
    return cfg
