"""Write a system file as an SSP 1.0 archive (the inverse of cosim/ssp/read.py).

    export_ssp("scenarios/pd_rom_impulse.toml", "pd.ssp", embed_fmus=True) -> ExportResult(path, notes)

The system is checked first (cosim/system.py: its FMUs resolved, ours built), then written as

    SystemStructure.ssd    one ssd:Component per FMU, named as in the file, with a connector for each scalar
                           input and output it exchanges (ssc:Real / Integer / Boolean, with the FMU's unit);
                           one ssd:Connection per coupled port pair (`from = "plant"` expanded to its ports);
                           the DefaultExperiment (startTime, stopTime); the flexsat annotation (cosim/ssp)
    resources/NAME.ssv     the FMU's parameters (start values) as an ssv:ParameterSet, bound to its component,
                           each typed as its variable (Real values written exactly, as Python's repr)
    resources/NAME.fmu     with `embed_fmus`; otherwise the component's source is the file: URI of the FMU

    resources/disturbance_FMU_VAR.fmu   the scenario's disturbance sources on input FMU.VAR as a C FMU
                           (fmus/c/disturbance_source_spec.py): a component whose one output, named VAR, is
                           connected to that input, so that any SSP importer applies the disturbance; its
                           random samples are tabulated up to the system's stop time. Built with gcc into the
                           FMU cache (cosim/resolve.py) and referenced from there unless `embed_fmus`

The annotation carries the step, stepping order (the source components last in the sequence: after a step they
hold the value at its end, which the plant then holds over the next step, the master's zero-order hold),
feedthrough declarations, the scenario's seed, the recorded variables (listed by name when there are sources,
so that the source components add no columns), rollback and metrics, so that `flexsat run` on the archive
reproduces the run of the system file exactly. `metrics.open_loop` (a second system file) is not carried: it
is named in the notes.
"""
from __future__ import annotations

import hashlib
import os
import re
import tempfile
import tomllib
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import tomli_w
from fmpy import read_model_description
from lxml import etree

import flexsat
from flexsat.cosim.capabilities import is_array
from flexsat.cosim.resolve import cache_dir
from flexsat.cosim.slave import type_category
from flexsat.cosim.system import CheckedSystem, check_system, load_system

from . import ANNOTATED_SECTIONS, ANNOTATION_TYPE, FLEXSAT, SSC, SSD, SSD_NAME, SSV, tag

CONNECTOR_TYPES = {"real": "Real", "integer": "Integer", "boolean": "Boolean"}


@dataclass
class SourceComponent:
    """The disturbance source FMU of one driven input: component `name` (file `path`), output `variable`."""
    name: str
    path: Path
    variable: object          # fmpy ModelVariable of its output (named as the input it drives)
    target: object            # the driven input (cosim.system.Port)


@dataclass
class ExportResult:
    path: Path
    notes: list[str] = field(default_factory=list)   # what a reader of the archive should know


def export_ssp(system_path, out_path, embed_fmus: bool = False, fmu_dir=None) -> ExportResult:
    """Check system file `system_path` and write it as the SSP archive `out_path` (see the module doc)."""
    checked = check_system(load_system(system_path), fmu_dir)
    desc = checked.description
    notes = []
    sources = source_components(checked, fmu_dir)
    annotation, dropped = annotation_toml(checked, sources)
    if dropped:
        notes.append(f"metrics.open_loop ({dropped!r}) is not exported: run the open-loop system on its own and "
                     "pass its folder to `flexsat run --reference`")
    for c in sources:
        notes.append(f"disturbance sources on {c.target.name}: component {c.name!r} (a C FMU; random samples up to "
                     f"t = {desc.stop_time:g} s)")
    members = {f"resources/{name}.ssv": parameter_set(name, spec.parameters, checked)
               for name, spec in desc.fmus.items() if spec.parameters}
    ssd = system_structure(checked, embed_fmus, annotation, sources)
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=out_path.parent, prefix=f".{out_path.name}-", suffix=".tmp")
    os.close(fd)
    try:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr(SSD_NAME, _xml_bytes(ssd))
            for member, tree in members.items():
                z.writestr(member, _xml_bytes(tree))
            if embed_fmus:
                for name in desc.fmus:
                    z.write(checked.paths[name], f"resources/{name}.fmu")
                for c in sources:
                    z.write(c.path, f"resources/{c.name}.fmu")
        os.replace(tmp, out_path)          # no half-written archive under the final name
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    return ExportResult(out_path, notes)


def exchanged_variables(checked: CheckedSystem, fmu: str) -> list:
    """The FMU's scalar inputs and outputs of a type the master exchanges: the component's connectors."""
    return [v for v in checked.model_descriptions[fmu].modelVariables
            if v.causality in ("input", "output") and type_category(v.type) in CONNECTOR_TYPES and not is_array(v)]


def source_components(checked: CheckedSystem, fmu_dir=None) -> list[SourceComponent]:
    """One disturbance source FMU per input the scenario drives (its sources summed, in the file's order),
    built into the FMU cache under a key of the sources, the unit and the stop time."""
    from flexsat.fmus.c.disturbance_source_spec import build_disturbance_source

    desc = checked.description
    by_port: dict[str, list] = {}
    for port, source in checked.sources:
        by_port.setdefault(port.name, []).append((port, source))
    components = []
    for full, entries in by_port.items():
        port = entries[0][0]
        name = re.sub(r"\W", "_", f"disturbance_{full}")
        while name in desc.fmus:
            name += "_source"
        unit = getattr(port.variable, "unit", None)
        sources = [s for _, s in entries]
        key = hashlib.sha256(repr((sources, unit, desc.stop_time)).encode()).hexdigest()[:12]
        path = build_disturbance_source(sources, cache_dir(fmu_dir) / f"disturbance_source-{key}",
                                        output=port.variable.name, unit=unit, stop_time=desc.stop_time)
        output = next(v for v in read_model_description(str(path)).modelVariables if v.causality == "output")
        components.append(SourceComponent(name, path, output, port))
    return components


def _component(elements, name: str, source: str, variables) -> etree._Element:
    component = etree.SubElement(elements, tag("ssd", "Component"), name=name, source=source)
    connectors = etree.SubElement(component, tag("ssd", "Connectors"))
    for v in variables:
        connector = etree.SubElement(connectors, tag("ssd", "Connector"), name=v.name, kind=v.causality)
        kind = etree.SubElement(connector, tag("ssc", CONNECTOR_TYPES[type_category(v.type)]))
        if getattr(v, "unit", None) and kind.tag == tag("ssc", "Real"):
            kind.set("unit", v.unit)
    return component


def system_structure(checked: CheckedSystem, embed_fmus: bool, annotation: str,
                     sources: list[SourceComponent] = ()):
    desc = checked.description
    root = etree.Element(tag("ssd", "SystemStructureDescription"), nsmap={"ssd": SSD, "ssc": SSC, "ssv": SSV},
                         version="1.0", name=desc.name, generationTool=f"flexsat {flexsat.__version__}")
    system = etree.SubElement(root, tag("ssd", "System"), name=desc.name)
    elements = etree.SubElement(system, tag("ssd", "Elements"))
    for name, spec in desc.fmus.items():
        source = f"resources/{name}.fmu" if embed_fmus else Path(checked.paths[name]).resolve().as_uri()
        component = _component(elements, name, source, exchanged_variables(checked, name))
        if spec.parameters:
            bindings = etree.SubElement(component, tag("ssd", "ParameterBindings"))
            etree.SubElement(bindings, tag("ssd", "ParameterBinding"), source=f"resources/{name}.ssv")
    for c in sources:
        _component(elements, c.name, f"resources/{c.name}.fmu" if embed_fmus else c.path.resolve().as_uri(),
                   [c.variable])
    pairs = [(a.fmu, a.variable.name, b.fmu, b.variable.name) for a, b in checked.connections]
    pairs += [(c.name, c.variable.name, c.target.fmu, c.target.variable.name) for c in sources]
    if pairs:
        connections = etree.SubElement(system, tag("ssd", "Connections"))
        for a, av, b, bv in pairs:
            etree.SubElement(connections, tag("ssd", "Connection"), startElement=a, startConnector=av,
                             endElement=b, endConnector=bv)
    etree.SubElement(root, tag("ssd", "DefaultExperiment"), startTime=repr(float(desc.start_time)),
                     stopTime=repr(float(desc.stop_time)))
    annotations = etree.SubElement(root, tag("ssd", "Annotations"))
    holder = etree.SubElement(annotations, tag("ssc", "Annotation"), type=ANNOTATION_TYPE)
    body = etree.SubElement(holder, tag("fs", "System"), nsmap={"fs": FLEXSAT})
    body.text = annotation
    return root


def annotation_toml(checked: CheckedSystem, sources: list[SourceComponent] = ()) -> tuple[str, str | None]:
    """The TOML of what SSP 1.0 cannot express (cosim/ssp), and the open-loop twin it leaves out (or None).
    With source components: they step last, the scenario keeps only its seed, the recorded variables are the
    system's, by name."""
    desc = checked.description
    raw = tomllib.loads(desc.text)
    data: dict = {"system": {"step": desc.step, "order": desc.order,
                             "sequence": list(desc.sequence) + [c.name for c in sources]}}
    feedthrough = {name: {"feedthrough": spec.feedthrough} for name, spec in desc.fmus.items()
                   if spec.feedthrough != "model"}
    if feedthrough:
        data["fmus"] = feedthrough
    data.update({key: raw[key] for key in ANNOTATED_SECTIONS if key in raw})
    if sources:
        data["scenario"] = {k: v for k, v in data["scenario"].items() if k != "sources"}
        data["record"] = {"variables": [p.name for p in checked.record]}
    dropped = data.get("metrics", {}).pop("open_loop", None)
    return tomli_w.dumps(data), dropped


def parameter_set(fmu: str, parameters: dict, checked: CheckedSystem):
    """The ssv:ParameterSet of one FMU's start values, each typed as its variable."""
    variables = {v.name: v for v in checked.model_descriptions[fmu].modelVariables}
    root = etree.Element(tag("ssv", "ParameterSet"), nsmap={"ssv": SSV, "ssc": SSC}, version="1.0", name=fmu)
    holder = etree.SubElement(root, tag("ssv", "Parameters"))
    for name, value in parameters.items():
        p = etree.SubElement(holder, tag("ssv", "Parameter"), name=name)
        category = type_category(variables[name].type)
        text = {"real": lambda x: repr(float(x)), "integer": lambda x: str(int(x)),
                "boolean": lambda x: "true" if x else "false", "string": str}[category](value)
        etree.SubElement(p, tag("ssv", {**CONNECTOR_TYPES, "string": "String"}[category]), value=text)
    return root


def _xml_bytes(tree) -> bytes:
    return etree.tostring(tree, xml_declaration=True, encoding="UTF-8", pretty_print=True)

