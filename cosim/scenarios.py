"""Disturbance scenarios of a system file: the kinds of plant/disturbances.py (`KINDS`) bound to FMU inputs.

A system file lists sources under `[[scenario.sources]]`; each drives one FMU input port (`to`), e.g.

    [[scenario.sources]]
    kind = "impulse"              # a key of plant.disturbances.KINDS: impulse | sine | random
    to = "plant.beam1.force1"     # an input of an FMU (the ROM's tip force station of beam 1)
    amplitude = 10.0              # [N]

The other keys are the fields of the kind's class, checked by its schema (types and ranges: an impulse's
`duration` > 0, a random source's `std` >= 0 and integer `seed`, ...); fields left out take the class's
defaults (those of core.params.DisturbanceParams where the paper leaves a value open: impulse duration
0.01 s, random std 0.1 N and bandwidth 5 Hz, sine 1 Hz and 0.5 N), or the run's (`run_defaults`): a random
source samples at the communication step and its `seed` defaults to `scenario.seed + k` (k its index in the
list). Values outside the paper's ranges (section V.A) give a warning, not an error. Sensor noise (std
0.05 V) is not a source here: the plant FMU adds it itself.
"""
from __future__ import annotations

from dataclasses import dataclass

from flexsat.core.schema import ConfigError, Problem, build, one_of, problem
from flexsat.plant.disturbances import KINDS


@dataclass(frozen=True)
class RunContext:
    """What a source may default to: the communication step [s] (None: unknown, the file has no valid step)
    and the scenario seed."""
    step: float | None
    seed: int = 0


def build_sources(raw: list, run: RunContext) -> tuple[list, list[Problem]]:
    """The source objects of the `[[scenario.sources]]` entries and the problems of the others; a source's
    `port` is its full target "fmu.variable"."""
    sources, problems = [], []
    for k, spec in enumerate(raw):
        try:
            sources.append(build_source(k, spec, run))
        except ConfigError as exc:
            problems += exc.items
    return sources, problems


def build_source(index: int, spec, run: RunContext):
    """One entry; raises ConfigError with its problems, paths under scenario.sources[index]."""
    where = f"scenario.sources[{index}]"
    if not isinstance(spec, dict):
        raise ConfigError("", [problem(where, "a table", spec)])
    kind = spec.get("kind")
    if not isinstance(kind, str) or kind not in KINDS:
        raise ConfigError("", [problem(f"{where}.kind", one_of(sorted(KINDS), kind),
                                       kind if "kind" in spec else None, None if "kind" in spec else "nothing")])
    cls = KINDS[kind]
    problems = []
    target = spec.get("to")
    if isinstance(target, str) and "." not in target:
        problems.append(problem(f"{where}.to", 'an FMU input as "fmu.variable"', target))
    options = {k: v for k, v in spec.items() if k != "kind"}
    for name, quantity in cls.run_defaults.items():
        if name not in options:
            value = {"step": run.step, "seed": run.seed + index}[quantity]
            if value is None:
                raise ConfigError("", problems + [Problem(f"{where}.{name}", f"a value (the run's {quantity} "
                                                                              "is not valid)")])
            options[name] = value
    try:
        source = build(cls, options, "", where)
    except ConfigError as exc:
        problems += exc.items
    if problems:
        raise ConfigError("", problems)
    return source


def paper_range_warnings(index: int, source) -> list[str]:
    warnings = []
    for name, low, high, unit in source.paper_ranges:
        value = abs(getattr(source, name))
        if not low - 1e-12 <= value <= high + 1e-12:
            span = f"{low} {unit}" if low == high else f"{low}-{high} {unit}"
            warnings.append(f"scenario.sources[{index}] ({source.kind} on {source.port}): {name} {value} {unit} "
                            f"is outside the paper's {span}")
    return warnings


def seeds(sources) -> dict[str, int]:
    """Seeds of the seeded sources, by target port (for the run metadata)."""
    return {s.port: int(s.seed) for s in sources if hasattr(s, "seed")}
