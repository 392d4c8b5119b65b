"""The coupling checks of a system description (cosim/system_file.py parses it), made before anything runs.

`check_system` resolves every FMU (cosim/resolve.py), reads its model description (fmpy) and checks the
coupling: unknown FMU or port, causality or type mismatch, an input driven twice, an input left unconnected
without a start value, an algebraic loop (a cycle of connections and direct feedthrough, from the outputs'
`dependencies` in the model structure; an output without that attribute depends on every input, as FMI defines
it; `feedthrough = "none"` declares an FMU whose outputs change only in doStep), rollback on an FMU that cannot
get/set its state; what the FMUs themselves allow (cosim/capabilities.py: a co-simulation interface, a binary
for this platform, scalar ports, integer ranges, step halving); and, for our FMUs, parameter overrides that the
parameter set rejects (a negative beam thickness is named with its rule here, before the first step). All
problems are collected and raised together in one SystemDescriptionError.
"""
from __future__ import annotations

import difflib
import fnmatch
import zipfile
from dataclasses import dataclass

from fmpy import read_model_description

from flexsat.core import params as parameters
from flexsat.core.schema import parse_toml
from . import capabilities
from .resolve import resolve_fmu
from .slave import type_category
from .system_file import SystemDescription, SystemDescriptionError, load_system, parse_system

__all__ = ["CheckedSystem", "Port", "SystemDescription", "SystemDescriptionError", "check_system",
           "feedthrough_inputs", "load_system", "parse_system"]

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
    paths, mds = _open_fmus(desc, fmu_dir, problems)
    if problems:
        raise SystemDescriptionError(where, problems)
    c = _Coupling(desc, mds, paths)
    c.check_parameters()
    c.check_connections()
    c.check_sources()
    c.check_undriven()
    c.problems += _algebraic_loops(desc, mds, c.connections)
    record = _record_ports(desc, mds, c.connections, c.sources, c.problems)
    c.problems += capabilities.capability_problems(desc, mds, paths, c.warnings)
    c.check_options()
    if c.problems:
        raise SystemDescriptionError(where, c.problems)
    return CheckedSystem(desc, paths, mds, c.connections, c.sources, record, c.warnings)


def _open_fmus(desc: SystemDescription, fmu_dir, problems: list) -> tuple[dict, dict]:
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
    return paths, mds


class _Coupling:
    """The checks between FMUs, collecting problems, the accepted connections and sources."""

    def __init__(self, desc: SystemDescription, mds: dict, paths: dict):
        self.desc, self.mds, self.paths = desc, mds, paths
        self.variables = {name: _variables(md) for name, md in mds.items()}
        self.problems: list[str] = []
        self.warnings = list(desc.warnings)
        self.connections: list = []
        self.sources: list = []
        self.driven: dict[str, str] = {}

    def lookup(self, full: str, what: str) -> Port | None:
        fmu, _, var = full.partition(".")
        if fmu not in self.variables:
            self.problems.append(f"{what}: unknown FMU {fmu!r} in {full!r}; FMUs are {sorted(self.variables)}")
            return None
        if var not in self.variables[fmu]:
            close = difflib.get_close_matches(var, list(self.variables[fmu]), n=3)
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            self.problems.append(f"{what}: FMU {fmu!r} has no variable {var!r}{hint}")
            return None
        port = Port(fmu, self.variables[fmu][var])
        if capabilities.is_array(port.variable):
            self.problems.append(f"{what}: {capabilities.array_problem(full, port.variable)}")
            return None
        return port

    def check_parameters(self) -> None:
        """Start values: settable, of the variable's type, and (our FMUs) accepted by the parameter set."""
        for name, spec in self.desc.fmus.items():
            ports = [(var, value, self.lookup(f"{name}.{var}", f"fmus.{name}.parameters"))
                     for var, value in spec.parameters.items()]
            found = [p for _, value, port in ports if port is not None
                     for p in _start_value_problems(port, value) + self._integer_problems(name, port, value)]
            self.problems += found
            flat = {var: value for var, value, port in ports if port is not None and var.startswith("params.")}
            if flat and not found:
                self.problems += _parameter_set_problems(name, self.paths[name], flat)

    def _integer_problems(self, name: str, port: Port, value) -> list[str]:
        """An integer start value that does not fit the variable's FMI type (Int32, UInt64, ...)."""
        if port.category != "integer" or not isinstance(value, int) or isinstance(value, bool):
            return []
        problem = capabilities.integer_value_problem(port.variable, value, self.mds[name])
        return [f"fmus.{name}.parameters: {problem}"] if problem else []

    def check_connections(self) -> None:
        for k, (src, dst) in enumerate(self.desc.connections):
            what = f"connections[{k}] ({src} -> {dst})"
            if "." not in src and "." not in dst:
                pairs = _match_by_name(src, dst, self.mds, self.variables, what, self.problems)
            else:
                pairs = [(self.lookup(src, what), self.lookup(dst, what))]
            for a, b in pairs:
                if a is not None and b is not None:
                    self._connect(a, b, what)

    def _connect(self, a: Port, b: Port, what: str) -> None:
        arrays = [p for p in (a, b) if capabilities.is_array(p.variable)]
        unexchanged = [p for p in (a, b) if p.category in ("string", "other")]
        if arrays:
            self.problems.append(f"{what}: {capabilities.array_problem(arrays[0].name, arrays[0].variable)}")
        elif a.variable.causality != "output":
            self.problems.append(f"{what}: causality mismatch: {a.name} is {a.variable.causality!r}, a "
                                 "connection must start at an output")
        elif b.variable.causality != "input":
            self.problems.append(f"{what}: causality mismatch: {b.name} is {b.variable.causality!r}, a "
                                 "connection must end at an input")
        elif unexchanged:
            self.problems.append(f"{what}: {unexchanged[0].name} is a {unexchanged[0].variable.type} port; the "
                                 "master exchanges Real, Integer and Boolean ports only")
        elif a.category != b.category:
            self.problems.append(f"{what}: type mismatch: {a.name} is {a.variable.type}, {b.name} is "
                                 f"{b.variable.type}")
        elif b.name in self.driven:
            self.problems.append(f"{what}: input {b.name} is already driven by {self.driven[b.name]}")
        else:
            if a.fmu == b.fmu:
                self.warnings.append(f"{what}: connects FMU {a.fmu!r} to itself")
            ua, ub = a.variable.unit, b.variable.unit
            if ua and ub and ua != ub:
                self.warnings.append(f"{what}: unit {ua!r} of {a.name} differs from {ub!r} of {b.name}")
            self.driven[b.name] = a.name
            self.connections.append((a, b))

    def check_sources(self) -> None:
        for k, source in enumerate(self.desc.sources):
            what = f"scenario.sources[{k}]"
            port = self.lookup(source.port, f"{what}.to")
            if port is None:
                continue
            if port.variable.causality != "input" or port.category != "real":
                self.problems.append(f"{what}.to: {port.name} must be a real input, it is a {port.variable.type} "
                                     f"{port.variable.causality}")
            elif port.name in self.driven and not self.driven[port.name].startswith("scenario"):
                self.problems.append(f"{what}: input {port.name} is already driven by {self.driven[port.name]}")
            else:                               # several sources on one input add up
                self.driven[port.name] = what
                self.sources.append((port, source))

    def check_undriven(self) -> None:
        """Inputs nobody drives need a start value."""
        for name, spec in self.desc.fmus.items():
            for v in self.mds[name].modelVariables:
                full = f"{name}.{v.name}"
                if v.causality == "input" and full not in self.driven and v.start is None \
                        and v.name not in spec.parameters:
                    self.problems.append(f"input {full} is not connected and has no start value")

    def check_options(self) -> None:
        for full in self.desc.rollback.max_change:
            port = self.lookup(full, "rollback.max_change")
            if port is not None and (port.variable.causality != "output" or port.category != "real"):
                self.problems.append(f"rollback.max_change: {full} must be a real output")
        m = self.desc.metrics
        for key in ("tip", "commands"):
            for full in getattr(m, key) or []:
                self.lookup(full, f"metrics.{key}")
        if m.attitude is not None:
            for k in range(4):
                self.lookup(f"{m.attitude}{k}", "metrics.attitude")


PARAMS_RESOURCE = "resources/flexsat_params.toml"     # the parameter set inside our FMUs (fmus/adapter.py)


def _parameter_set_problems(name: str, path, values: dict) -> list[str]:
    """The overrides `values` of the flat parameters "params.*" of our FMU `name` at `path`, applied to the
    parameter set it embeds: the rules they break, named (empty for another tool's FMU)."""
    from flexsat.fmus import parameters as flat_parameters
    try:
        with zipfile.ZipFile(path) as z:
            text = z.read(PARAMS_RESOURCE).decode()
    except (KeyError, OSError, zipfile.BadZipFile):
        return []
    try:
        base = parameters.from_dict(parse_toml(text, f"{path.name}:{PARAMS_RESOURCE}",
                                                          parameters.ParameterError))
        flat_parameters.apply(base, values)
    except parameters.ParameterError as exc:
        return [f"fmus.{name}.parameters: FMU {name!r} ({path.name}) rejects its parameter set: {exc}"]
    return []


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
