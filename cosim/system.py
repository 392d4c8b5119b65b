"""The system description file (TOML) and every check made on it before anything runs (docs/cosim.md).

    [system]        name, start_time (0), stop_time, step (communication step), order ("gauss-seidel" |
                    "jacobi"), sequence (Gauss-Seidel order of the FMUs; default: the order of [fmus])
    [fmus.NAME]     fmu = "path/to/x.fmu" (relative to the file) or the name of one of ours ("rom_plant");
                    parameters = { var = value } (start values); feedthrough = "model" | "none"
    [[connections]] from = "plant.beam1.pzt1.sensor", to = "ctrl.beam1.pzt1.sensor"; or from = "plant",
                    to = "ctrl": every output of plant to the input of ctrl with the same name
    [scenario]      seed, [[scenario.sources]] (cosim/scenarios.py)
    [record]        variables = ["plant.*", ...] (fnmatch patterns over "fmu.variable"; default: every
                    output and every input the master drives)
    [rollback]      enabled, max_refinements, max_change = { "fmu.output" = bound }
    [metrics]       tip, commands, command_limits, settling_band, attitude, open_loop (cosim/metrics.py)

`load_system` parses and checks the structure; `check_system` reads every FMU's model description (fmpy) and
checks the coupling: unknown FMU or port, causality or type mismatch, an input driven twice, an input left
unconnected without a start value, an algebraic loop (a cycle of connections and direct feedthrough, from the
outputs' `dependencies` in the model structure; an output without that attribute depends on every input, as FMI
defines it; `feedthrough = "none"` declares an FMU whose outputs change only in doStep), rollback on an FMU
that cannot get/set its state; what the FMUs themselves allow (cosim/capabilities.py: a co-simulation
interface, a binary for this platform, scalar ports, integer ranges, step halving). All problems are collected
and raised together in one SystemDescriptionError.
"""
from __future__ import annotations

import difflib
import fnmatch
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from fmpy import read_model_description

from . import capabilities, scenarios
from .resolve import resolve_fmu
from .slave import type_category

ORDERS = ("gauss-seidel", "jacobi")
SECTIONS = {
    "system": {"name", "start_time", "stop_time", "step", "order", "sequence"},
    "fmus": None,
    "connections": None,
    "scenario": {"seed", "sources"},
    "record": {"variables"},
    "rollback": {"enabled", "max_refinements", "max_change"},
    "metrics": {"tip", "commands", "command_limits", "settling_band", "attitude", "open_loop"},
}
FMU_KEYS = {"fmu", "parameters", "feedthrough"}


class SystemDescriptionError(ValueError):
    """The system description is wrong; `problems` lists every problem found, each naming its culprit."""

    def __init__(self, source: str, problems: list[str]):
        self.problems = list(problems)
        lines = "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(f"{source}: {len(self.problems)} problem(s) in the system description:\n{lines}")


@dataclass
class FmuSpec:
    name: str
    ref: str                                  # path or name of one of ours, as written
    parameters: dict = field(default_factory=dict)
    feedthrough: str = "model"


@dataclass
class RollbackOptions:
    enabled: bool = False
    max_refinements: int = 3                  # a rejected step is redone as up to 2^max_refinements substeps
    max_change: dict = field(default_factory=dict)   # "fmu.output" -> largest accepted change per step


@dataclass
class MetricsOptions:
    tip: list | None = None                   # tip-deflection outputs [m]; default: recorded *.tip_deflection
    commands: list | None = None              # command outputs; default: recorded *.voltage outputs
    command_limits: list | None = None        # [lower, upper]; default: the variables' min/max
    settling_band: float = 1e-3               # [m]
    attitude: str | None = None               # quaternion prefix, e.g. "plant.hub.q" (q0..q3)
    open_loop: str | None = None              # the open-loop twin system file (relative to this file)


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


# --- parsing ----------------------------------------------------------------------------------------------------
def load_system(path) -> SystemDescription:
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise SystemDescriptionError(str(path), [f"cannot read the file: {exc.strerror}"]) from exc
    return parse_system(text, path)


def parse_system(text: str, path: Path | None = None) -> SystemDescription:
    where = str(path) if path else "<system>"
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SystemDescriptionError(where, [f"not valid TOML: {exc}"]) from exc
    problems: list[str] = []
    for key in sorted(set(data) - set(SECTIONS)):
        problems.append(f"unknown section [{key}]; sections are {sorted(SECTIONS)}")
    for section, keys in SECTIONS.items():
        if keys is not None and section in data:
            if not isinstance(data[section], dict):
                problems.append(f"[{section}] must be a table")
                continue
            for key in sorted(set(data[section]) - keys):
                problems.append(f"[{section}]: unknown key {key!r}; allowed: {sorted(keys)}")

    system = data.get("system", {}) if isinstance(data.get("system"), dict) else {}
    start = _number(system, "start_time", 0.0, "system", problems)
    stop = _number(system, "stop_time", None, "system", problems)
    step = _number(system, "step", None, "system", problems)
    if step is not None and step <= 0:
        problems.append(f"system.step: must be positive, got {step}")
    if stop is not None and start is not None and stop <= start:
        problems.append(f"system.stop_time: must exceed start_time {start}, got {stop}")
    elif None not in (stop, start, step) and step > 0:
        n = (stop - start) / step
        if abs(n - round(n)) > 1e-9 * max(1.0, n):
            problems.append(f"system.stop_time: the run {stop - start} s is not a whole number of steps of "
                            f"{step} s (fixed-step master)")
    order = system.get("order", "gauss-seidel")
    if order not in ORDERS:
        problems.append(f"system.order: {order!r} is unknown; use one of {list(ORDERS)}")

    fmus = _parse_fmus(data.get("fmus"), problems)
    sequence = system.get("sequence", list(fmus))
    if not isinstance(sequence, list) or sorted(sequence) != sorted(fmus):
        problems.append(f"system.sequence: must list every FMU once, {sorted(fmus)}; got {sequence!r}")
        sequence = list(fmus)

    connections = []
    raw_connections = data.get("connections", [])
    if not isinstance(raw_connections, list):
        problems.append("connections: must be an array of tables [[connections]]")
        raw_connections = []
    for k, c in enumerate(raw_connections):
        if not isinstance(c, dict) or set(c) != {"from", "to"} or not all(isinstance(v, str) for v in c.values()):
            problems.append(f"connections[{k}]: needs exactly the string keys 'from' and 'to', got {c!r}")
            continue
        connections.append((c["from"], c["to"]))

    scenario = data.get("scenario", {}) if isinstance(data.get("scenario"), dict) else {}
    seed = scenario.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int):
        problems.append(f"scenario.seed: must be an integer, got {seed!r}")
        seed = 0
    sources, warnings = [], []
    for k, spec in enumerate(scenario.get("sources", [])):
        spec_problems = scenarios.check_source(k, spec) if isinstance(spec, dict) else [
            f"scenario.sources[{k}]: must be a table"]
        if spec_problems or None in (stop, step):
            problems += spec_problems
            continue
        try:
            source = scenarios.build_source(k, spec, stop, step, seed)
        except ValueError as exc:
            problems.append(str(exc))
            continue
        sources.append(source)
        warnings += scenarios.paper_range_warnings(k, source)

    record = data.get("record", {}).get("variables") if isinstance(data.get("record"), dict) else None
    if record is not None and not (isinstance(record, list) and all(isinstance(r, str) for r in record)):
        problems.append(f"record.variables: must be a list of names or patterns, got {record!r}")
        record = None

    rollback = _parse_rollback(data.get("rollback", {}), problems)
    metrics = _parse_metrics(data.get("metrics", {}), problems)
    if problems:
        raise SystemDescriptionError(where, problems)
    return SystemDescription(path=path, text=text, name=system.get("name", path.stem if path else "system"),
                             start_time=start, stop_time=stop, step=step, order=order, sequence=sequence,
                             fmus=fmus, connections=connections, scenario_seed=seed, sources=sources,
                             record=record, rollback=rollback, metrics=metrics, warnings=warnings)


def _number(table: dict, key: str, default, section: str, problems: list) -> float | None:
    value = table.get(key, default)
    if value is None:
        problems.append(f"{section}.{key}: missing (a number)")
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        problems.append(f"{section}.{key}: must be a finite number, got {value!r}")
        return None
    return float(value)


def _parse_fmus(raw, problems: list) -> dict[str, FmuSpec]:
    if not isinstance(raw, dict) or not raw:
        problems.append("[fmus]: at least one FMU is needed, e.g. [fmus.plant] fmu = \"plant.fmu\"")
        return {}
    fmus = {}
    for name, spec in raw.items():
        if not name.isidentifier():
            problems.append(f"fmus.{name}: an FMU instance name must be an identifier (no dots or spaces)")
            continue
        if not isinstance(spec, dict) or not isinstance(spec.get("fmu"), str):
            problems.append(f"fmus.{name}: needs fmu = \"path/to/file.fmu\" or the name of one of ours")
            continue
        for key in sorted(set(spec) - FMU_KEYS):
            problems.append(f"fmus.{name}: unknown key {key!r}; allowed: {sorted(FMU_KEYS)}")
        parameters = spec.get("parameters", {})
        if not isinstance(parameters, dict):
            problems.append(f"fmus.{name}.parameters: must be a table of start values")
            parameters = {}
        feedthrough = spec.get("feedthrough", "model")
        if feedthrough not in ("model", "none"):
            problems.append(f"fmus.{name}.feedthrough: {feedthrough!r} is unknown; use \"model\" or \"none\"")
        fmus[name] = FmuSpec(name, spec["fmu"], parameters, feedthrough)
    return fmus


def _parse_rollback(raw, problems: list) -> RollbackOptions:
    if not isinstance(raw, dict):
        return RollbackOptions()
    options = RollbackOptions(enabled=raw.get("enabled", False), max_refinements=raw.get("max_refinements", 3),
                              max_change=raw.get("max_change", {}))
    if not isinstance(options.enabled, bool):
        problems.append(f"rollback.enabled: must be true or false, got {options.enabled!r}")
    if isinstance(options.max_refinements, bool) or not isinstance(options.max_refinements, int) \
            or not 0 <= options.max_refinements <= 20:
        problems.append(f"rollback.max_refinements: must be an integer 0..20, got {options.max_refinements!r}")
    if not isinstance(options.max_change, dict) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0 for v in options.max_change.values()):
        problems.append(f"rollback.max_change: must map outputs to positive bounds, got {options.max_change!r}")
        options.max_change = {}
    return options


def _parse_metrics(raw, problems: list) -> MetricsOptions:
    if not isinstance(raw, dict):
        return MetricsOptions()
    options = MetricsOptions(**{k: v for k, v in raw.items() if k in SECTIONS["metrics"]})
    for key in ("tip", "commands"):
        value = getattr(options, key)
        if value is not None and not (isinstance(value, list) and all(isinstance(v, str) for v in value)):
            problems.append(f"metrics.{key}: must be a list of \"fmu.variable\" names, got {value!r}")
    limits = options.command_limits
    if limits is not None and not (isinstance(limits, list) and len(limits) == 2 and limits[0] < limits[1]):
        problems.append(f"metrics.command_limits: must be [lower, upper], got {limits!r}")
    if isinstance(options.settling_band, bool) or not isinstance(options.settling_band, (int, float)) \
            or options.settling_band <= 0:
        problems.append(f"metrics.settling_band: must be a positive number [m], got {options.settling_band!r}")
    return options


# --- the checked, resolved system -------------------------------------------------------------------------------
@dataclass(frozen=True)
class Port:
    fmu: str
    variable: object                          # fmpy ModelVariable

    @property
    def name(self) -> str:
        return f"{self.fmu}.{self.variable.name}"

    @property
    def category(self) -> str:
        return type_category(self.variable.type)


@dataclass
class CheckedSystem:
    description: SystemDescription
    paths: dict                               # fmu name -> Path of the .fmu
    model_descriptions: dict                  # fmu name -> fmpy ModelDescription
    connections: list                         # (source Port, target Port)
    sources: list                             # (target Port, source object)
    record: list                              # Ports to record, in column order
    warnings: list

    def port(self, full_name: str) -> Port:
        fmu, var = full_name.split(".", 1)
        return Port(fmu, _variables(self.model_descriptions[fmu])[var])

    def inputs(self, fmu: str) -> list:
        return [v for v in self.model_descriptions[fmu].modelVariables if v.causality == "input"]

    def outputs(self, fmu: str) -> list:
        return [v for v in self.model_descriptions[fmu].modelVariables if v.causality == "output"]


def _variables(md) -> dict:
    return {v.name: v for v in md.modelVariables}


def check_system(desc: SystemDescription, fmu_dir=None) -> CheckedSystem:
    """Resolve every FMU (building ours into `fmu_dir` if needed) and check the coupling; see the module doc."""
    where = str(desc.path) if desc.path else "<system>"
    problems: list[str] = []
    warnings = list(desc.warnings)
    paths, mds = {}, {}
    for name, spec in desc.fmus.items():
        try:
            paths[name] = resolve_fmu(spec.ref, desc.base_dir, fmu_dir)
            mds[name] = read_model_description(str(paths[name]), validate=False)
        except Exception as exc:  # noqa: BLE001 - any reason an FMU cannot be opened is reported by name
            problems.append(f"fmus.{name}: cannot use {spec.ref!r}: {exc}")
            continue
        problem = capabilities.interface_problem(mds[name]) or capabilities.binary_problem(paths[name], mds[name])
        if problem:
            problems.append(f"fmus.{name}: {paths[name].name} {problem}")
    if problems:
        raise SystemDescriptionError(where, problems)

    variables = {name: _variables(md) for name, md in mds.items()}

    def lookup(full: str, what: str) -> Port | None:
        fmu, _, var = full.partition(".")
        if fmu not in variables:
            problems.append(f"{what}: unknown FMU {fmu!r} in {full!r}; FMUs are {sorted(variables)}")
            return None
        if var not in variables[fmu]:
            close = difflib.get_close_matches(var, list(variables[fmu]), n=3)
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            problems.append(f"{what}: FMU {fmu!r} has no variable {var!r}{hint}")
            return None
        port = Port(fmu, variables[fmu][var])
        if capabilities.is_array(port.variable):
            problems.append(f"{what}: {capabilities.array_problem(full, port.variable)}")
            return None
        return port

    # Parameters (start values).
    for name, spec in desc.fmus.items():
        for var, value in spec.parameters.items():
            port = lookup(f"{name}.{var}", f"fmus.{name}.parameters")
            if port is not None:
                problems += _start_value_problems(port, value)
                if port.category == "integer" and isinstance(value, int) and not isinstance(value, bool):
                    problem = capabilities.integer_value_problem(port.variable, value, mds[name])
                    problems += [f"fmus.{name}.parameters: {problem}"] if problem else []

    # Connections.
    connections, driven = [], {}
    for k, (src, dst) in enumerate(desc.connections):
        what = f"connections[{k}] ({src} -> {dst})"
        if "." not in src and "." not in dst:
            pairs = _match_by_name(src, dst, mds, variables, what, problems)
        else:
            pairs = [(lookup(src, what), lookup(dst, what))]
        for a, b in pairs:
            if a is None or b is None:
                continue
            arrays = [p for p in (a, b) if capabilities.is_array(p.variable)]
            if arrays:
                problems.append(f"{what}: {capabilities.array_problem(arrays[0].name, arrays[0].variable)}")
                continue
            if a.variable.causality != "output":
                problems.append(f"{what}: causality mismatch: {a.name} is {a.variable.causality!r}, a "
                                "connection must start at an output")
                continue
            if b.variable.causality != "input":
                problems.append(f"{what}: causality mismatch: {b.name} is {b.variable.causality!r}, a "
                                "connection must end at an input")
                continue
            unexchanged = [p for p in (a, b) if p.category in ("string", "other")]
            if unexchanged:
                problems.append(f"{what}: {unexchanged[0].name} is a {unexchanged[0].variable.type} port; the "
                                "master exchanges Real, Integer and Boolean ports only")
                continue
            if a.category != b.category:
                problems.append(f"{what}: type mismatch: {a.name} is {a.variable.type}, {b.name} is "
                                f"{b.variable.type}")
                continue
            if b.name in driven:
                problems.append(f"{what}: input {b.name} is already driven by {driven[b.name]}")
                continue
            if a.fmu == b.fmu:
                warnings.append(f"{what}: connects FMU {a.fmu!r} to itself")
            ua, ub = a.variable.unit, b.variable.unit
            if ua and ub and ua != ub:
                warnings.append(f"{what}: unit {ua!r} of {a.name} differs from {ub!r} of {b.name}")
            driven[b.name] = a.name
            connections.append((a, b))

    # Scenario sources.
    sources = []
    for k, source in enumerate(desc.sources):
        what = f"scenario.sources[{k}]"
        port = lookup(source.port, what)
        if port is None:
            continue
        if port.variable.causality != "input" or port.category != "real":
            problems.append(f"{what}: {port.name} must be a real input, it is a {port.variable.type} "
                            f"{port.variable.causality}")
        elif port.name in driven and not driven[port.name].startswith("scenario"):
            problems.append(f"{what}: input {port.name} is already driven by {driven[port.name]}")
        else:                               # several sources on one input add up
            driven[port.name] = f"scenario.sources[{k}]"
            sources.append((port, source))

    # Inputs nobody drives need a start value.
    for name, spec in desc.fmus.items():
        for v in mds[name].modelVariables:
            full = f"{name}.{v.name}"
            if v.causality == "input" and full not in driven and v.start is None and v.name not in spec.parameters:
                problems.append(f"input {full} is not connected and has no start value")

    problems += _algebraic_loops(desc, mds, connections)
    record = _record_ports(desc, mds, connections, sources, problems)
    problems += capabilities.capability_problems(desc, mds, paths, warnings)
    for full in desc.rollback.max_change:
        port = lookup(full, "rollback.max_change")
        if port is not None and (port.variable.causality != "output" or port.category != "real"):
            problems.append(f"rollback.max_change: {full} must be a real output")
    m = desc.metrics
    for full in (m.tip or []) + (m.commands or []):
        lookup(full, "metrics")
    if m.attitude is not None:
        for k in range(4):
            lookup(f"{m.attitude}{k}", "metrics.attitude")
    if problems:
        raise SystemDescriptionError(where, problems)
    return CheckedSystem(desc, paths, mds, connections, sources, record, warnings)


def _start_value_problems(port: Port, value) -> list[str]:
    v = port.variable
    settable = v.causality in ("parameter", "input") or (v.initial in ("exact", "approx")
                                                         and v.variability != "constant")
    if not settable or v.variability == "constant":
        return [f"fmus.{port.fmu}.parameters: {v.name} is a {v.variability} {v.causality}; only parameters, "
                "inputs and variables with an exact or approximate start value can be set"]
    ok = {"real": isinstance(value, (int, float)) and not isinstance(value, bool),
          "integer": isinstance(value, int) and not isinstance(value, bool),
          "boolean": isinstance(value, bool), "string": isinstance(value, str)}.get(port.category, False)
    return [] if ok else [f"fmus.{port.fmu}.parameters: type mismatch: {v.name} is {v.type}, got {value!r}"]


def _match_by_name(src: str, dst: str, mds, variables, what: str, problems: list) -> list:
    for fmu in (src, dst):
        if fmu not in mds:
            problems.append(f"{what}: unknown FMU {fmu!r}; FMUs are {sorted(mds)}")
            return []
    pairs = [(Port(src, v), Port(dst, variables[dst][v.name])) for v in mds[src].modelVariables
             if v.causality == "output" and v.name in variables[dst]
             and variables[dst][v.name].causality == "input"]
    if not pairs:
        problems.append(f"{what}: no output of {src!r} has the name of an input of {dst!r}")
    return pairs


def feedthrough_inputs(md, output, mode: str = "model") -> set[str]:
    """Names of the inputs that `output` depends on directly (FMI: no `dependencies` = all inputs)."""
    if mode == "none":
        return set()
    inputs = {v.name for v in md.modelVariables if v.causality == "input"}
    for unknown in md.outputs:
        if unknown.variable is output:
            if unknown.dependencies is None:
                return inputs
            return {d.name for d in unknown.dependencies if d.name in inputs}
    return inputs


def _algebraic_loops(desc: SystemDescription, mds, connections) -> list[str]:
    """Cycles of connections (output -> input) and direct feedthrough (input -> output in one FMU)."""
    graph: dict[str, list[str]] = {}
    for a, b in connections:
        graph.setdefault(a.name, []).append(b.name)
    connected_inputs = {b.name for _, b in connections}
    for name, md in mds.items():
        for v in md.modelVariables:
            if v.causality == "output":
                for inp in feedthrough_inputs(md, v, desc.fmus[name].feedthrough):
                    if f"{name}.{inp}" in connected_inputs:
                        graph.setdefault(f"{name}.{inp}", []).append(f"{name}.{v.name}")
    problems, state, stack, reported = [], {}, [], set()

    def visit(node: str) -> None:
        state[node] = "open"
        stack.append(node)
        for nxt in graph.get(node, []):
            if state.get(nxt) == "open":
                cycle = stack[stack.index(nxt):] + [nxt]
                key = frozenset(cycle)
                if key not in reported:
                    reported.add(key)
                    problems.append("algebraic loop (direct feedthrough cycle): " + " -> ".join(cycle) +
                                    "; break it with an FMU without direct feedthrough, or declare "
                                    "feedthrough = \"none\" for an FMU whose outputs change only in doStep")
            elif nxt not in state:
                visit(nxt)
        stack.pop()
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node)
    return problems


def _record_ports(desc, mds, connections, sources, problems: list) -> list[Port]:
    exchangeable = [Port(name, v) for name, md in mds.items() for v in md.modelVariables
                    if v.causality in ("input", "output") and type_category(v.type) in ("real", "integer",
                                                                                          "boolean")
                    and not capabilities.is_array(v)]
    arrays = {f"{name}.{v.name}": v for name, md in mds.items() for v in md.modelVariables
              if v.causality in ("input", "output") and capabilities.is_array(v)}
    for pattern in desc.record or []:
        if pattern in arrays:
            problems.append(f"record.variables: {capabilities.array_problem(pattern, arrays[pattern])}")
    if desc.record is None:
        driven = {b.name for _, b in connections} | {p.name for p, _ in sources}
        return [p for p in exchangeable if p.variable.causality == "output" or p.name in driven]
    chosen, seen = [], set()
    for pattern in desc.record:
        hits = [p for p in exchangeable if fnmatch.fnmatchcase(p.name, pattern)]
        if not hits:
            problems.append(f"record.variables: {pattern!r} matches no input or output")
        for p in hits:
            if p.name not in seen:
                seen.add(p.name)
                chosen.append(p)
    return chosen
