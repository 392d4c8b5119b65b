"""Disturbance scenarios of a system file: the paper's sources (plant/disturbances.py) bound to FMU inputs.

A system file lists sources under `[[scenario.sources]]`; each drives one FMU input port (`to`), e.g.

    [[scenario.sources]]
    kind = "impulse"              # impulse | sine | random
    to = "plant.beam1.force1"     # an input of an FMU (the ROM's tip force station of beam 1)
    amplitude = 10.0              # [N]

Keys are the fields of the source classes in plant/disturbances.py; fields left out take the defaults of
`plant.params.DisturbanceParams` (impulse duration 0.01 s, random std 0.1 N and bandwidth 5 Hz, sine 1 Hz
and 0.5 N). A random source's `seed` defaults to `scenario.seed + k` (k its index in the list), its table
covers the whole run at the communication step. Values outside the paper's ranges (section V.A) give a
warning, not an error. Sensor noise (std 0.05 V) is not a source here: the plant FMU adds it itself.
"""
from __future__ import annotations

import dataclasses

from flexsat.plant.disturbances import Impulse, RandomVibration, Sinusoid
from flexsat.core.params import DisturbanceParams

KINDS = {"impulse": Impulse, "sine": Sinusoid, "random": RandomVibration}

# The paper's ranges (section V.A): (field, low, high, unit) per kind.
PAPER_RANGES = {
    "impulse": [("amplitude", 5.0, 20.0, "N")],
    "sine": [("amplitude", 0.2, 1.0, "N"), ("frequency", 0.5, 2.0, "Hz")],
    "random": [("std", 0.1, 0.1, "N"), ("bandwidth", 5.0, 5.0, "Hz")],
}


def source_fields(kind: str) -> list[str]:
    """The keys a source of this kind accepts besides `kind` and `to`."""
    return [f.name for f in dataclasses.fields(KINDS[kind]) if f.init and f.name != "port"]


def _defaults(kind: str, stop_time: float, step: float, seed: int) -> dict:
    d = DisturbanceParams()
    return {"impulse": {"duration": d.impulse_duration},
            "sine": {"amplitude": d.sine_amplitude, "frequency": d.sine_frequency},
            "random": {"std": d.random_std, "bandwidth": d.random_bandwidth, "duration": stop_time,
                       "sample_time": step, "seed": seed}}[kind]


def check_source(index: int, spec: dict) -> list[str]:
    """Problems of one `[[scenario.sources]]` entry (before any FMU is read)."""
    where = f"scenario.sources[{index}]"
    kind = spec.get("kind")
    if kind not in KINDS:
        return [f"{where}: kind {kind!r} is unknown; use one of {sorted(KINDS)}"]
    problems = []
    if not isinstance(spec.get("to"), str) or "." not in spec.get("to", ""):
        problems.append(f"{where}: 'to' must name an FMU input as \"fmu.variable\", got {spec.get('to')!r}")
    allowed = set(source_fields(kind)) | {"kind", "to"}
    for key in sorted(set(spec) - allowed):
        problems.append(f"{where}: unknown key {key!r} for a {kind} source; allowed: {sorted(allowed)}")
    for key, value in spec.items():
        if key not in ("kind", "to") and key in allowed and (isinstance(value, bool)
                                                               or not isinstance(value, (int, float))):
            problems.append(f"{where}.{key}: must be a number, got {value!r}")
    if kind == "impulse" and "amplitude" not in spec:
        problems.append(f"{where}: an impulse needs an 'amplitude' [N] (paper: 5-20 N)")
    return problems


def build_source(index: int, spec: dict, stop_time: float, step: float, scenario_seed: int):
    """The source object of one entry (checked with `check_source` first); its `port` is the full target."""
    kind = spec["kind"]
    options = _defaults(kind, stop_time, step, scenario_seed + index)
    options.update({k: v for k, v in spec.items() if k not in ("kind", "to")})
    if kind == "random":
        options["seed"] = int(options["seed"])
    try:
        return KINDS[kind](port=spec["to"], **options)
    except (ValueError, TypeError) as exc:
        raise ValueError(f"scenario.sources[{index}]: {exc}") from exc


def paper_range_warnings(index: int, source) -> list[str]:
    kind = next(k for k, cls in KINDS.items() if isinstance(source, cls))
    warnings = []
    for name, low, high, unit in PAPER_RANGES[kind]:
        value = abs(getattr(source, name))
        if not low - 1e-12 <= value <= high + 1e-12:
            span = f"{low} {unit}" if low == high else f"{low}-{high} {unit}"
            warnings.append(f"scenario.sources[{index}] ({kind} on {source.port}): {name} {value} {unit} is "
                            f"outside the paper's {span}")
    return warnings


def seeds(sources) -> dict[str, int]:
    """Seeds of the random sources, by target port (for the run metadata)."""
    return {s.port: int(s.seed) for s in sources if isinstance(s, RandomVibration)}
