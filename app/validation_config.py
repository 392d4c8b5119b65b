"""Configuration of `flexsat validate`: which runs, how long, and the pass/fail tolerances (defaults below).

A TOML file may override any field; unknown keys are rejected by name:

    params = "sat.toml"              # satellite parameter set (default: Table I, plant/params.py)
    rom_stiffness_factor = 1.0       # E of the ROM's beams x factor: a deliberately wrong ROM fails the checks
    truth_elements = 10              # ANCF elements per beam of the truth plant
    step = 0.01                      # communication step = controller sample time [s]
    open_loop_duration = 4.0         # [s]
    closed_loop_duration = 4.0       # [s]
    controllers = ["pd", "nmpc", "narx"]   # registered controllers (flexsat.fmus.registry; NARX-NND: trained on
                                           # the ROM first)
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
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

from flexsat.core.params import read_toml
from flexsat.fmus import registry


class ConfigError(ValueError):
    """A validation configuration is malformed; the message names the key."""


@dataclass
class Tolerances:
    rom_clamped_frequency_error_percent: float = 0.05    # ROM vs Euler-Bernoulli (modes kept)
    truth_clamped_frequency_error_percent: float = 0.1   # truth vs Euler-Bernoulli, first three modes
    free_frequency_gap_percent: float = 1.0             # ROM vs truth, free-floating hub, first four modes
    open_loop_tip_nrmse_small: float = 0.1              # ROM vs truth tip deflection at small amplitude
    closed_loop_rms_gap_percent: float = 10.0           # |RMS tip (truth) / RMS tip (ROM) - 1| per controller
    closed_loop_min_reduction_percent: float = 10.0     # RMS tip reduction vs open loop, on the truth plant


@dataclass
class ValidationConfig:
    params: str | None = None
    rom_stiffness_factor: float = 1.0
    truth_elements: int = 10
    step: float = 0.01
    open_loop_duration: float = 4.0
    closed_loop_duration: float = 4.0
    controllers: list[str] = field(default_factory=lambda: ["pd", "nmpc", "narx"])
    seed: int = 1
    amplitudes: dict[str, list[float]] = field(default_factory=lambda: {
        "impulse": [5.0, 20.0], "sine": [0.2, 1.0], "random": [0.1, 1.0]})
    validity_amplitudes: list[float] = field(default_factory=lambda: [5.0, 20.0, 50.0, 100.0, 200.0, 400.0])  # [N]
    settling_fraction: float = 0.1   # settling band: this fraction of the open-loop peak tip deflection
    tolerances: Tolerances = field(default_factory=Tolerances)

    def reduced(self) -> "ValidationConfig":
        """A shorter run of the same checks (CI): 2 s runs, small amplitudes only where that suffices."""
        return dataclasses.replace(self, open_loop_duration=min(self.open_loop_duration, 2.0),
                                   closed_loop_duration=min(self.closed_loop_duration, 2.0))


KNOWN_SCENARIOS = ("impulse", "sine", "random")


def load_config(path: str | Path | None) -> ValidationConfig:
    if path is None:
        return ValidationConfig()
    data = read_toml(path, ConfigError, "validation configuration")
    return config_from_dict(data, base=Path(path).parent)


def config_from_dict(data: dict, base: Path = Path(".")) -> ValidationConfig:
    names = {f.name for f in dataclasses.fields(ValidationConfig)}
    for key in data:
        if key not in names:
            raise ConfigError(f"{key}: unknown key (known: {sorted(names)})")
    data = dict(data)
    tol = data.pop("tolerances", {})
    tol_names = {f.name for f in dataclasses.fields(Tolerances)}
    for key in tol:
        if key not in tol_names:
            raise ConfigError(f"tolerances.{key}: unknown key (known: {sorted(tol_names)})")
    amplitudes = data.pop("amplitudes", ValidationConfig().amplitudes)   # a table replaces the default set
    if not isinstance(amplitudes, dict) or not amplitudes:
        raise ConfigError("amplitudes: expected a table of scenario = [small, large]")
    for key, value in amplitudes.items():
        if key not in KNOWN_SCENARIOS:
            raise ConfigError(f"amplitudes.{key}: unknown scenario (known: {list(KNOWN_SCENARIOS)})")
        if not (isinstance(value, list) and len(value) == 2 and all(isinstance(v, (int, float)) for v in value)):
            raise ConfigError(f"amplitudes.{key}: expected [small, large], got {value!r}")
        amplitudes[key] = [float(v) for v in value]
    known = list(registry.controllers())
    for key in data.get("controllers", []):
        if key not in known:
            raise ConfigError(f"controllers: unknown controller {key!r} (known: {known})")
    if data.get("params") is not None:
        data["params"] = str((base / data["params"]).resolve())
    try:
        cfg = ValidationConfig(**data, amplitudes=amplitudes, tolerances=Tolerances(**tol))
    except TypeError as exc:
        raise ConfigError(str(exc)) from None
    for name in ("step", "open_loop_duration", "closed_loop_duration", "rom_stiffness_factor", "settling_fraction"):
        value = getattr(cfg, name)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or value <= 0:
            raise ConfigError(f"{name}: must be a positive number, got {value!r}")
    return cfg
