"""A system of FMUs as one C FMU (fmus/c/closed_loop.c), for a tool that imports a single FMU (Simulink's FMU
Import block); cosim/closed_loop.py builds it from a system file.

    build_closed_loop(components, links, sequence, init_order, jacobi, out_path, description) -> Path

`components` are `NestedFMU(name, path, parameters)` (the FMU files, their system-file parameter values);
`links` are (source component, output, destination component, input) name tuples. The FMU holds every
component's FMU unpacked under resources/<name>/ and steps them as flexsat's master steps the system
(closed_loop.c). Its variables, each mapped to one nested variable, named "<component>.<variable>":

    outputs      every output of every component (Real)
    inputs       every input no link drives, with the component's start value
    parameters   every settable parameter (causality parameter, fixed or tunable), start value the system
                 file's, else the component's; set on the component before its initialisation

Only FMI 2.0 co-simulation FMUs with Real outputs and links, and binaries for this platform, are accepted.
"""
from __future__ import annotations

import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from fmpy import read_model_description

from .build import ModelSpec, Variable, build_c_fmu

STATIC_SOURCES = ("flexsat_fmi2.c", "flexsat_fmi2.h", "closed_loop.c", "closed_loop.h")
IDENTIFIER = "flexsat_closed_loop"


class ClosedLoopError(ValueError):
    """A system that cannot become one C FMU; the message names the component or variable."""


@dataclass
class NestedFMU:
    name: str
    path: Path
    parameters: dict = field(default_factory=dict)


def _unit(v) -> str | None:
    return getattr(v, "unit", None) or (v.declaredType.unit if v.declaredType is not None else None)


def _start(v, value):
    value = v.start if value is None else value
    if v.type == "Boolean":
        return value in (True, "true", "1", 1)
    if v.type == "Integer":
        return int(value or 0)
    return float(value or 0.0)


def closed_loop_spec(components: list[NestedFMU], links: list[tuple[str, str, str, str]], sequence: list[str],
                     init_order: list[str], jacobi: bool, description: str) -> ModelSpec:
    """The ModelSpec of the closed-loop FMU (see the module doc)."""
    index = {c.name: k for k, c in enumerate(components)}
    mds = {c.name: read_model_description(str(c.path)) for c in components}
    for c in components:
        md = mds[c.name]
        if md.fmiVersion != "2.0" or md.coSimulation is None:
            raise ClosedLoopError(f"component {c.name!r} ({c.path.name}): FMI {md.fmiVersion} "
                                  f"{'co-simulation' if md.coSimulation else 'model exchange'}; the closed-loop "
                                  "FMU nests FMI 2.0 co-simulation FMUs")
    driven = {(b, bv) for _, _, b, bv in links}
    variables, mapping = [], []                 # mapping[k]: (component index, nested vr) of variables[k]
    for c in components:
        for v in mds[c.name].modelVariables:
            name = f"{c.name}.{v.name}"
            what = f"{c.name}: {v.description or v.name}"
            if v.causality == "output":
                if v.type != "Real":
                    raise ClosedLoopError(f"{name}: a {v.type} output; the closed-loop FMU exchanges Real signals")
                variables.append(Variable(name, "Real", "output", 0.0, what, _unit(v),
                                          discrete=v.variability == "discrete"))
            elif v.causality == "input" and (c.name, v.name) not in driven:
                variables.append(Variable(name, v.type, "input", _start(v, None), what, _unit(v)))
            elif v.causality == "parameter" and v.variability in ("fixed", "tunable"):
                variables.append(Variable(name, v.type, "parameter", _start(v, c.parameters.get(v.name)), what,
                                          _unit(v), _number(v.min, v.type), _number(v.max, v.type)))
            else:
                continue
            mapping.append((index[c.name], v.valueReference))
    unknown = set(p for c in components for p in c.parameters) - {
        v.name for c in components for v in mds[c.name].modelVariables if v.causality == "parameter"}
    if unknown:
        raise ClosedLoopError(f"parameters {sorted(unknown)} are not settable parameters of their FMUs")
    refs = {}
    counts = {"Real": 0, "Integer": 0, "Boolean": 0}
    maps = {"Real": [], "Integer": [], "Boolean": []}
    for v, m in zip(variables, mapping):
        if v.type not in counts:
            raise ClosedLoopError(f"{v.name}: a {v.type} variable; the closed-loop FMU maps Real, Integer and "
                                  "Boolean ones")
        refs[v.name] = counts[v.type]
        counts[v.type] += 1
        maps[v.type].append(m)
    rows = []
    for a, av, b, bv in links:
        source = f"{a}.{av}"
        if source not in refs or next(v for v in variables if v.name == source).kind != "output":
            raise ClosedLoopError(f"link {a}.{av} -> {b}.{bv}: {source} is no output of a component")
        target = next((v for v in mds[b].modelVariables if v.name == bv), None)
        if target is None or target.causality != "input" or target.type != "Real":
            raise ClosedLoopError(f"link {a}.{av} -> {b}.{bv}: {b}.{bv} is no Real input")
        rows.append((refs[source], index[b], target.valueReference))
    defines = dict(N_COMPONENTS=len(components), N_LINKS=len(rows), JACOBI=int(jacobi))
    return ModelSpec(
        identifier=IDENTIFIER, description=description, sources=STATIC_SOURCES,
        generated={"closed_loop_data.c": _data_source(components, mds, rows, maps, sequence, init_order, index)},
        variables=variables, defines=defines, model_header="closed_loop.h", fmu_state=False)


def _number(value, kind: str):
    if value is None or kind == "Boolean":
        return None
    return float(value) if kind == "Real" else int(value)


def _c_string(text: str) -> str:
    return '"' + str(text).replace("\\", "\\\\").replace('"', '\\"') + '"'


def _data_source(components, mds, links, maps, sequence, init_order, index) -> str:
    out = ["/* Generated by flexsat (fmus/c/closed_loop_spec.py): the nested FMUs, the mappings, the links. */",
           '#include "flexsat_fmi2.h"', "", "const Component COMPONENTS[N_COMPONENTS] = {"]
    out += [f"    {{{_c_string(c.name)}, {_c_string(mds[c.name].coSimulation.modelIdentifier)}, "
            f"{_c_string(mds[c.name].guid)}}}," for c in components]
    out.append("};")
    out.append(f"const int SEQUENCE[N_COMPONENTS] = {{{', '.join(str(index[n]) for n in sequence)}}};")
    out.append(f"const int INIT_ORDER[N_COMPONENTS] = {{{', '.join(str(index[n]) for n in init_order)}}};")
    for kind, name in (("Real", "REAL_MAP"), ("Integer", "INTEGER_MAP"), ("Boolean", "BOOLEAN_MAP")):
        rows = [f"{{{k}, {vr}}}" for k, vr in maps[kind]] or ["{0, 0}"]
        out.append(f"const Mapping {name}[STORE(N_{kind.upper()})] = {{{', '.join(rows)}}};")
    rows = [f"{{{s}, {k}, {vr}}}" for s, k, vr in links] or ["{0, 0, 0}"]
    out.append(f"const Link LINKS[STORE(N_LINKS)] = {{{', '.join(rows)}}};")
    return "\n".join(out) + "\n"


def build_closed_loop(components: list[NestedFMU], links, sequence, init_order, jacobi: bool, out_path,
                      description: str, **options) -> Path:
    """Build the closed-loop FMU into `out_path` (see the module doc)."""
    import shutil
    import tempfile

    spec = closed_loop_spec(components, links, sequence, init_order, jacobi, description)
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="flexsat_loop_") as tmp:
        built = build_c_fmu(spec, tmp, **options)
        with zipfile.ZipFile(built, "a", zipfile.ZIP_DEFLATED) as z:
            for c in components:
                with zipfile.ZipFile(c.path) as nested:
                    for member in nested.infolist():
                        if not member.is_dir():
                            z.writestr(f"resources/{c.name}/{member.filename}", nested.read(member))
        partial = out_path.with_suffix(".fmu.part")
        shutil.copyfile(built, partial)
        partial.replace(out_path)
    return out_path
