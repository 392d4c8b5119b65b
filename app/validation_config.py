"""Configuration of `flexsat validate`: which runs, how long, and the pass/fail tolerances (defaults below).

A TOML file may override any field. The dataclasses below are its schema (core/schema.py): `load_config`
checks the whole file, and the parameter set it names, before the first run starts, and reports every
problem (unknown or missing keys, wrong types, out-of-range numbers) with its field path in one ConfigError
naming the file:

    params = "sat.toml"              # satellite parameter set (default: Table I, core/params.py; relative to this file)
    rom_stiffness_factor = 1.0       # E of the ROM's beams x factor: a deliberately wrong ROM fails the checks
    truth_elements = 10              # ANCF elements per beam of the truth plant
    step = 0.01                      # communication step = controller sample time [s]
    open_loop_duration = 4.0         # [s]
    closed_loop_duration = 4.0       # [s]
    controllers = ["pd_pareto", "nmpc", "narx"]   # registered controllers (flexsat.fmus.registry; NARX-NND:
                                           # trained on the ROM first; PD: the PD tuned on its effort, the PD
                                           # of the paper's figure pairs; "pd", the swept-best PD that bangs at
                                           # its bounds, by name)
    seed = 1                         # sensor noise and random disturbances
    validity_amplitudes = [5.0, 20.0, 50.0, 100.0, 200.0, 400.0]   # [N] impulses for the ROM's validity limit
    settling_fraction = 0.1          # settling band as a fraction of the open-loop peak tip deflection
    [amplitudes]                     # small and large amplitude of each disturbance run (a table given
                                     # here replaces the whole default set)
    impulse = [5.0, 20.0]            # [N] for `impulse_duration` at the tip of beam 1
    sine = [0.2, 1.0]                # [N] at `sine_frequency`
    random = [0.1, 1.0]              # [N] standard deviation, band-limited to 5 Hz
    [tolerances]
    ...                              # see `Tolerances`
    [truth_perturbation]             # the model-uncertainty case (a table given here replaces these defaults)
    youngs_modulus = 0.8             # x E of every beam        (the ROM and every controller stay nominal)
    density = 1.0                    # x rho of every beam
    hub_inertia = 0.8                # x the hub's inertia tensor
    d31 = 0.9                        # x d31 of every patch
    damping = 1.0                    # x the damping ratio of every beam
    [rom_perturbation]               # the same factors on the ROM (and the controllers designed on it), all 1 by
    d31 = 1.05                       # default: a deliberately wrong ROM, e.g. a 5 % PZT gain error
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated

from flexsat.core import params as parameters
from flexsat.core import schema
from flexsat.core.schema import POSITIVE, Checked, Choice, Length, Range
from flexsat.fmus import registry

KNOWN_SCENARIOS = ("impulse", "sine", "random")


def _registered_controllers() -> list[str]:
    return list(registry.controllers())


class ConfigError(schema.ConfigError):
    """A validation configuration is malformed; the message names the file and the key."""

    what = "validation configuration"


class _Config(Checked):
    error = ConfigError
    source = "<validation configuration>"


Positive = Annotated[float, POSITIVE]
Percent = Annotated[float, POSITIVE]


@dataclass
class Tolerances(_Config):
    """Defaults from the study of docs/validation.md (each check failed by a named perturbation)."""
    rom_clamped_frequency_error_percent: Percent = 0.05    # ROM vs Euler-Bernoulli, bare beams (modes kept)
    truth_clamped_frequency_error_percent: Percent = 0.1   # truth vs Euler-Bernoulli, bare beams
    clamped_frequency_gap_percent: Percent = 0.2          # ROM vs truth with patches, clamped beams, kept modes
    free_frequency_gap_percent: Percent = 0.2             # ROM vs truth with patches, free-floating hub, kept modes
    open_loop_tip_nrmse_small: Positive = 0.03            # ROM vs truth tip deflection at small amplitude
    pzt_static_gap_percent: Percent = 1.0                 # ROM vs truth static tip per volt, each patch of beam 1
    closed_loop_rms_gap_percent: Percent = 12.0           # |RMS tip (truth) / RMS tip (ROM) - 1| per controller
    closed_loop_min_reduction_percent: Annotated[float, Range(0.0, 100.0)] = 15.0   # RMS tip reduction vs
                                                          # open loop, on both truth plants


@dataclass
class ParameterFactors(_Config):
    """Factors on a parameter set: `truth_perturbation` (the model-uncertainty case, the paper's Figs. 7-8: the
    designs run on a plant that differs from their model) and `rom_perturbation` (a deliberately wrong ROM)."""
    youngs_modulus: Positive = 1.0
    density: Positive = 1.0
    hub_inertia: Positive = 1.0
    d31: Positive = 1.0
    damping: Positive = 1.0

    def apply(self, params: parameters.SatelliteParams) -> parameters.SatelliteParams:
        """The perturbed parameter set (a copy; `params` is unchanged)."""
        beams = [dataclasses.replace(
            b, youngs_modulus=b.youngs_modulus * self.youngs_modulus, density=b.density * self.density,
            damping_ratio=b.damping_ratio * self.damping,
            patches=[dataclasses.replace(p, d31=p.d31 * self.d31) for p in b.patches]) for b in params.beams]
        hub = dataclasses.replace(params.hub, inertia=[[self.hub_inertia * v for v in row] for row in params.hub.inertia])
        return params.replace(beams=beams, hub=hub)

    def describe(self) -> str:
        return ", ".join(f"{name} x {getattr(self, name):g}" for name in
                         ("youngs_modulus", "density", "hub_inertia", "d31", "damping") if getattr(self, name) != 1.0)


@dataclass
class ValidationConfig(_Config):
    params: str | None = None
    rom_stiffness_factor: Positive = 1.0
    truth_elements: Annotated[int, Range(1, 200)] = 10
    step: Positive = 0.01
    open_loop_duration: Positive = 4.0
    closed_loop_duration: Positive = 4.0
    controllers: list[Annotated[str, Choice(_registered_controllers)]] = field(
        default_factory=lambda: ["pd_pareto", "nmpc", "narx"])
    seed: Annotated[int, Range(0)] = 1
    amplitudes: dict[str, Annotated[list[Positive], Length(2)]] = field(default_factory=lambda: {
        "impulse": [5.0, 20.0], "sine": [0.2, 1.0], "random": [0.1, 1.0]})
    validity_amplitudes: Annotated[list[Positive], Length(minimum=1)] = field(
        default_factory=lambda: [5.0, 20.0, 50.0, 100.0, 200.0, 400.0])  # [N]
    settling_fraction: Annotated[float, Range(0.0, 1.0, open_low=True)] = 0.1   # settling band: this fraction
                                                          # of the open-loop peak tip deflection
    tolerances: Tolerances = field(default_factory=Tolerances)
    # The perturbed truth: a 20 % softer beam, 20 % less hub inertia and 10 % less piezoelectric coupling.
    truth_perturbation: ParameterFactors = field(
        default_factory=lambda: ParameterFactors(youngs_modulus=0.8, hub_inertia=0.8, d31=0.9))
    rom_perturbation: ParameterFactors = field(default_factory=ParameterFactors)

    def rules(self):
        if not self.amplitudes:
            yield schema.Problem("amplitudes", "a table of scenario = [small, large]", "an empty table")
        for key, (small, large) in self.amplitudes.items():
            if key not in KNOWN_SCENARIOS:
                yield schema.problem(f"amplitudes.{key}", "a scenario, " + schema.one_of(KNOWN_SCENARIOS, key),
                                     found="an unknown key")
            elif not small <= large:
                yield schema.problem(f"amplitudes.{key}", "[small, large] with small <= large", [small, large])
        if self.step > min(self.open_loop_duration, self.closed_loop_duration):
            yield schema.problem("step", "a step shorter than the runs", self.step)

    def reduced(self) -> "ValidationConfig":
        """A shorter run of the same checks (CI): 2 s runs, small amplitudes only where that suffices."""
        return dataclasses.replace(self, open_loop_duration=min(self.open_loop_duration, 2.0),
                                   closed_loop_duration=min(self.closed_loop_duration, 2.0))


def load_config(path: str | Path | None) -> ValidationConfig:
    """The configuration of TOML file `path` (None: the defaults), its parameter set checked too."""
    if path is None:
        return ValidationConfig()
    data = schema.read_toml(path, ConfigError, "validation configuration")
    return config_from_dict(data, base=Path(path).parent, source=path)


def config_from_dict(data: dict, base: Path = Path("."), source: str | Path = "<validation configuration>"
                     ) -> ValidationConfig:
    """The configuration of plain data (a table given for `amplitudes` replaces the whole default set);
    the parameter file it names is resolved against `base` and loaded, so that its problems show now."""
    cfg = schema.build(ValidationConfig, data, source)
    if cfg.params is not None:
        cfg.params = str((Path(base) / cfg.params).resolve())
        parameters.load(cfg.params)              # ParameterError naming that file, before any run
    return cfg
