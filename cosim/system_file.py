"""The system description file (TOML): its schema and its parsing (docs/cosim.md). The coupling checks, made on
the FMUs' model descriptions, are in cosim/system.py.

    [system]        name, start_time (0), stop_time, step (communication step), order ("gauss-seidel" |
                    "jacobi"), sequence (Gauss-Seidel order of the FMUs; default: the order of [fmus])
    [fmus.NAME]     fmu = "path/to/x.fmu" (relative to the file) or the name of one of ours ("rom_plant");
                    parameters = { var = value } (start values); feedthrough = "model" | "none"
    [[connections]] from = "plant.beam1.pzt1.sensor", to = "ctrl.beam1.pzt1.sensor"; or from = "plant",
                    to = "ctrl": every output of plant to the input of ctrl with the same name
    [scenario]      seed (an integer), [[scenario.sources]] (cosim/scenarios.py)
    [record]        variables = ["plant.*", ...] (fnmatch patterns over "fmu.variable"; default: every
                    output and every input the master drives)
    [rollback]      enabled, max_refinements (0..20), max_change = { "fmu.output" = bound > 0 }
    [metrics]       tip, commands, command_limits = [lower, upper], settling_band, attitude, open_loop
                    (cosim/runner.py)

The dataclasses below are the schema (core/schema.py): `parse_system` reports every problem of the file at
once (wrong types, unknown or missing keys, out-of-range numbers, broken TOML, scenario sources), each with
its field path, what it expects and what it found, in one SystemDescriptionError naming the file.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

from flexsat.core.schema import (POSITIVE, Checked, ConfigError, Length, Problem, Range, build, parse_toml, problem,
                                 read_text)

from . import scenarios

class SystemDescriptionError(ConfigError):
    """The system description is wrong; `problems` lists every problem found, each naming its culprit."""

    what = "system description"


class _Section(Checked):
    error = SystemDescriptionError
    source = "<system>"


@dataclass
class SystemSection(_Section):
    stop_time: float                          # [s]
    step: Annotated[float, POSITIVE]          # communication step [s]
    name: str | None = None
    start_time: float = 0.0                   # [s]
    order: Literal["gauss-seidel", "jacobi"] = "gauss-seidel"
    sequence: list[str] | None = None

    def rules(self):
        if self.stop_time <= self.start_time:
            yield problem("stop_time", f"a time after start_time = {self.start_time:g} s", self.stop_time)
            return
        n = (self.stop_time - self.start_time) / self.step
        if abs(n - round(n)) > 1e-9 * max(1.0, n):
            yield problem("stop_time", f"a whole number of steps of {self.step:g} s after start_time = "
                          f"{self.start_time:g} s (a fixed-step master)", self.stop_time)


@dataclass
class FmuSpec(_Section):
    ref: str = field(metadata={"key": "fmu"})  # path or name of one of ours, as written
    parameters: dict[str, Any] = field(default_factory=dict)   # start values, checked against the FMU
    feedthrough: Literal["model", "none"] = "model"
    name: str = field(default="", init=False)   # the instance name, from the table name [fmus.NAME]


@dataclass
class Connection(_Section):
    source: str = field(metadata={"key": "from"})
    target: str = field(metadata={"key": "to"})


@dataclass
class ScenarioSection(_Section):
    seed: int = 0
    sources: list[dict[str, Any]] = field(default_factory=list)   # checked by cosim/scenarios.py


@dataclass
class RecordSection(_Section):
    variables: list[str] | None = None


@dataclass
class RollbackOptions(_Section):
    enabled: bool = False
    max_refinements: Annotated[int, Range(0, 20)] = 3   # a rejected step is redone as up to 2^n substeps
    max_change: dict[str, Annotated[float, POSITIVE]] = field(default_factory=dict)   # "fmu.output" -> bound


@dataclass
class MetricsOptions(_Section):
    tip: list[str] | None = None              # tip-deflection outputs [m]; default: recorded *.tip_deflection
    commands: list[str] | None = None         # command outputs; default: recorded *.voltage outputs
    command_limits: Annotated[list[float], Length(2)] | None = None   # [lower, upper]; default: min/max
    settling_band: Annotated[float, POSITIVE] = 1e-3   # [m]
    attitude: str | None = None               # quaternion prefix, e.g. "plant.hub.q" (q0..q3)
    open_loop: str | None = None              # the open-loop twin system file (relative to this file)

    def rules(self):
        if self.command_limits is not None and not self.command_limits[0] < self.command_limits[1]:
            yield problem("command_limits", "[lower, upper] with lower < upper", self.command_limits)


@dataclass
class SystemFile(_Section):
    """The whole file, as the schema reads it."""
    system: SystemSection
    fmus: dict[str, FmuSpec]
    connections: list[Connection] = field(default_factory=list)
    scenario: ScenarioSection = field(default_factory=ScenarioSection)
    record: RecordSection = field(default_factory=RecordSection)
    rollback: RollbackOptions = field(default_factory=RollbackOptions)
    metrics: MetricsOptions = field(default_factory=MetricsOptions)

    def rules(self):
        if not self.fmus:
            yield Problem("fmus", 'at least one FMU, e.g. [fmus.plant] fmu = "plant.fmu"', "none")
        for name in self.fmus:
            if not name.isidentifier():
                yield problem(f"fmus.{name}", "an FMU instance name that is an identifier (no dots or spaces)",
                              name)
        sequence = self.system.sequence
        if sequence is not None and sorted(sequence) != sorted(self.fmus):
            yield problem("system.sequence", f"every FMU once, {sorted(self.fmus)}", sequence)


@dataclass
class SystemDescription:
    path: Path | None
    text: str                                 # the file as written (stored in the results' metadata)
    name: str
    start_time: float
    stop_time: float
    step: float
    order: str
    sequence: list[str]
    fmus: dict[str, FmuSpec]
    connections: list[tuple[str, str]]
    scenario_seed: int
    sources: list                             # plant.disturbances source objects, port = "fmu.variable"
    record: list[str] | None
    rollback: RollbackOptions
    metrics: MetricsOptions
    warnings: list[str] = field(default_factory=list)

    @property
    def n_steps(self) -> int:
        return int(round((self.stop_time - self.start_time) / self.step))

    @property
    def base_dir(self) -> Path:
        return self.path.parent if self.path else Path.cwd()


def load_system(path) -> SystemDescription:
    path = Path(path)
    return parse_system(read_text(path, SystemDescriptionError, "system file"), path)


def parse_system(text: str, path: Path | None = None) -> SystemDescription:
    """The system description of TOML `text` (read from `path`), every problem in one SystemDescriptionError."""
    where = str(path) if path else "<system>"
    data = parse_toml(text, where, SystemDescriptionError)
    problems: list[Problem] = []
    try:
        spec = build(SystemFile, data, where)
    except SystemDescriptionError as exc:
        problems += exc.items
        spec = None
    sources, warnings = _sources(data, spec, problems)
    if problems:
        raise SystemDescriptionError(where, problems)
    for name, fmu in spec.fmus.items():
        fmu.name = name
    s = spec.system
    return SystemDescription(
        path=path, text=text, name=s.name or (path.stem if path else "system"), start_time=s.start_time,
        stop_time=s.stop_time, step=s.step, order=s.order, sequence=s.sequence or list(spec.fmus),
        fmus=spec.fmus, connections=[(c.source, c.target) for c in spec.connections],
        scenario_seed=spec.scenario.seed, sources=sources, record=spec.record.variables, rollback=spec.rollback,
        metrics=spec.metrics, warnings=warnings)


def _sources(data: dict, spec: SystemFile | None, problems: list[Problem]) -> tuple[list, list[str]]:
    """The scenario's source objects, once the run's times and the seed are known (else only their own
    problems are reported)."""
    scenario = data.get("scenario")
    raw = scenario.get("sources") if isinstance(scenario, dict) else None
    if not isinstance(raw, list):
        return [], []
    seed = spec.scenario.seed if spec else 0
    step = spec.system.step if spec else _number(data, "step")
    run = scenarios.RunContext(step=step if step and step > 0 else None, seed=seed)
    built, found = scenarios.build_sources(raw, run)
    problems += found
    return built, [w for k, s in enumerate(built) for w in scenarios.paper_range_warnings(k, s)]


def _number(data: dict, key: str) -> float | None:
    value = data.get("system", {}).get(key) if isinstance(data.get("system"), dict) else None
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) \
        and math.isfinite(value) else None
