"""Read an SSP 1.0 archive into the system description of a TOML system file (cosim/system_file.py).

    load_ssp("system.ssp", unpack_dir) -> SystemDescription

The archive's SystemStructure.ssd is translated into the TOML tables of a system file, which `parse_system`
then checks like any other (its text, stored in the results' metadata, is that translation):

    ssd:Component name="plant" source="resources/plant.fmu"   [fmus.plant] fmu = "<unpack_dir>/resources/plant.fmu"
        (a relative source is a member of the archive, extracted into unpack_dir; a file: URI a file on disk)
    ssd:ParameterBinding (.ssv in the archive or inline)       [fmus.plant] parameters = { name = value }
        on a component: names are its variables; on the system: "component.variable"; `prefix` is prepended;
        later bindings override earlier ones, system bindings override component ones (SSP 1.0, 5.3.4)
    ssd:Connection startElement.startConnector -> end...      [[connections]] from = "a.y", to = "b.u"
    ssd:DefaultExperiment startTime, stopTime                 [system] start_time (0), stop_time
    ssc:Annotation type="org.flexsat.system" (TOML)           [system] step, order, sequence; [fmus.X]
                                                              feedthrough; [scenario] [record] [rollback] [metrics]

Without the annotation the communication step is the smallest `stepSize` of the FMUs' default experiments.
Refused by name (SspError, before anything runs), because the master cannot honour them: nested systems, the
system's own connectors, signal dictionaries, components that are not FMUs (or ask for model exchange),
transformations on a connection (linear, boolean, integer, enumeration mappings), a connection between
connectors of different units, parameter mappings, enumeration or binary parameters, a parameter whose unit
differs from its variable's, a source URI that is neither in the archive nor a file: URI. Unlike SSP 1.0
(which ignores a parameter name that matches no variable), a binding to a missing variable is an error, named
by the coupling checks: a typo must not pass silently.
"""
from __future__ import annotations

import posixpath
import tomllib
import zipfile
from pathlib import Path
from urllib.parse import unquote, urlparse
from urllib.request import url2pathname

import tomli_w
from fmpy import read_model_description
from lxml import etree

from flexsat.cosim.system_file import SystemDescription, load_system, parse_system

from . import (ANNOTATED_FMU_KEYS, ANNOTATED_SECTIONS, ANNOTATED_SYSTEM_KEYS, ANNOTATION_TYPE, FMU_TYPE,
               NAMESPACES, PARAMETER_SET_TYPE, SSD_NAME, SspError, tag)

TRANSFORMATIONS = ("LinearTransformation", "BooleanMappingTransformation", "IntegerMappingTransformation",
                   "EnumerationMappingTransformation")
VALUE_TYPES = {"Real": float, "Integer": int, "Boolean": lambda text: text.strip() in ("true", "1"),
               "String": str}


def load_description(path, unpack_dir) -> SystemDescription:
    """The system description of a TOML system file, or of an SSP archive (`.ssp`) with its FMUs extracted into
    `unpack_dir`."""
    return load_ssp(path, unpack_dir) if Path(path).suffix == ".ssp" else load_system(path)


def load_ssp(path, unpack_dir) -> SystemDescription:
    """The system description of SSP archive `path`, its FMUs extracted into `unpack_dir` (see the module doc);
    SspError naming every problem of the archive, SystemDescriptionError for those of the translation."""
    path = Path(path)
    try:
        archive = zipfile.ZipFile(path)
    except (OSError, zipfile.BadZipFile) as exc:
        raise SspError(path, [f"cannot open the SSP archive: {getattr(exc, 'strerror', None) or exc}"]) from None
    with archive:
        reader = _SsdReader(path, archive, Path(unpack_dir))
        data = reader.system_data()
    if reader.problems:
        raise SspError(path, reader.problems)
    return parse_system(tomli_w.dumps(data), path)


class _SsdReader:
    """One archive's translation, collecting the problems (each naming its SSD element)."""

    def __init__(self, path: Path, archive: zipfile.ZipFile, unpack_dir: Path):
        self.path, self.archive, self.unpack_dir = path, archive, unpack_dir
        self.members = set(archive.namelist())
        self.problems: list[str] = []
        self.model_descriptions: dict = {}       # component -> fmpy ModelDescription (None: unreadable)

    # --- the document ---------------------------------------------------------------------------------------
    def system_data(self) -> dict:
        root = self.xml(SSD_NAME, f"{SSD_NAME} (the system structure at the archive's root)")
        if root is None:
            return {}
        if root.tag != tag("ssd", "SystemStructureDescription"):
            self.problems.append(f"{SSD_NAME}: root element is {etree.QName(root).localname!r} in "
                                 f"{etree.QName(root).namespace!r}, expected SystemStructureDescription of SSP 1.0")
            return {}
        if not str(root.get("version", "")).startswith("1."):
            self.problems.append(f"{SSD_NAME}: version {root.get('version')!r} is not supported; expected SSP 1.x "
                                 "(the schemas fmpy ships)")
        system = root.find("ssd:System", NAMESPACES)
        if system is None:
            self.problems.append(f"{SSD_NAME}: no ssd:System element")
            return {}
        self.refuse_unsupported(system)
        components = system.findall("ssd:Elements/ssd:Component", NAMESPACES)
        fmus, connectors = {}, {}
        for c in components:
            name = c.get("name")
            fmus[name] = {"fmu": self.fmu_source(c), "parameters": {}}
            connectors[name] = {k.get("name"): k for k in c.findall("ssd:Connectors/ssd:Connector", NAMESPACES)}
        for c in components:
            for name, value in self.bindings(c, f"Component {c.get('name')!r}").items():
                fmus[c.get("name")]["parameters"][name] = value
        for full, value in self.bindings(system, f"System {system.get('name')!r}").items():
            component, _, variable = full.partition(".")
            if component not in fmus or not variable:
                self.problems.append(f"System {system.get('name')!r}: ParameterBinding names {full!r}, not "
                                     f"\"component.variable\" of a component {sorted(fmus)}")
            else:
                fmus[component]["parameters"][variable] = value
        connections = [c for c in (self.connection(x, connectors)
                                   for x in system.findall("ssd:Connections/ssd:Connection", NAMESPACES)) if c]
        extras = self.annotation(root)
        data = {"system": {"name": root.get("name") or system.get("name"), **self.experiment(root),
                           **extras.pop("system", {})}, "fmus": fmus, "connections": connections}
        for name, options in extras.pop("fmus", {}).items():
            if name not in fmus:
                self.problems.append(f"Annotation {ANNOTATION_TYPE}: fmus.{name} is no component of the SSD "
                                     f"{sorted(fmus)}")
            else:
                fmus[name].update(options)
        if "step" not in data["system"]:
            data["system"]["step"] = self.default_step()
        return {**data, **extras}

    def xml(self, member: str, what: str):
        if member not in self.members:
            self.problems.append(f"{what}: {member!r} is not in the archive")
            return None
        try:
            return etree.fromstring(self.archive.read(member))
        except etree.XMLSyntaxError as exc:
            self.problems.append(f"{member}: not well-formed XML: {exc}")
            return None

    def refuse_unsupported(self, system) -> None:
        name = system.get("name")
        for nested in system.findall("ssd:Elements/ssd:System", NAMESPACES):
            self.problems.append(f"System {name!r}: nested system {nested.get('name')!r} is not supported "
                                 "(the master couples FMUs of one level): flatten it into the top-level system")
        if system.find("ssd:SignalDictionaries", NAMESPACES) is not None or \
                system.find("ssd:Elements/ssd:SignalDictionaryReference", NAMESPACES) is not None:
            self.problems.append(f"System {name!r}: signal dictionaries are not supported: connect the "
                                 "components' connectors directly")
        own = [k.get("name") for k in system.findall("ssd:Connectors/ssd:Connector", NAMESPACES)]
        if own:
            self.problems.append(f"System {name!r}: the system's own connectors {own} are not supported (a "
                                 "top-level system has no outside to connect them to)")

    # --- components -----------------------------------------------------------------------------------------
    def fmu_source(self, component) -> str:
        """The path of the component's FMU (extracted from the archive, or a file: URI's file)."""
        name, source = component.get("name"), component.get("source", "")
        where = f"Component {name!r}"
        kind = component.get("type", FMU_TYPE)
        if kind != FMU_TYPE:
            self.problems.append(f"{where}: type {kind!r} is not supported; only FMUs ({FMU_TYPE})")
            return source
        if component.get("implementation", "any") not in ("any", "CoSimulation"):
            self.problems.append(f"{where}: implementation {component.get('implementation')!r} is not supported; "
                                 "the master runs co-simulation FMUs (implementation \"any\" or \"CoSimulation\")")
        uri = urlparse(source)
        if uri.scheme == "file" or (not uri.scheme and source.startswith("/")):
            path = Path(url2pathname(unquote(uri.path)))
            if not path.is_file():
                self.problems.append(f"{where}: source {source!r}: no FMU file {path}")
            return self.remember(name, str(path))
        if uri.scheme:
            self.problems.append(f"{where}: source {source!r}: only relative URIs (a member of the archive) and "
                                 "file: URIs are supported")
            return source
        member = posixpath.normpath(unquote(source))
        if member.startswith("../") or member not in self.members:
            fmus = sorted(m for m in self.members if m.endswith(".fmu"))
            self.problems.append(f"{where}: FMU {source!r} is missing from the archive (its FMUs: {fmus})")
            return source
        self.unpack_dir.mkdir(parents=True, exist_ok=True)
        return self.remember(name, self.archive.extract(member, self.unpack_dir))

    def remember(self, component: str, path: str) -> str:
        try:
            self.model_descriptions[component] = read_model_description(path, validate=False)
        except Exception:  # noqa: BLE001 - an unreadable FMU is reported by the coupling checks, by name
            self.model_descriptions[component] = None
        return str(Path(path).resolve())

    def variable_unit(self, component: str, variable: str) -> str | None:
        md = self.model_descriptions.get(component)
        v = next((v for v in md.modelVariables if v.name == variable), None) if md else None
        if v is None:
            return None
        return getattr(v, "unit", None) or (v.declaredType.unit if v.declaredType is not None else None)

    def default_step(self) -> float | None:
        steps = [md.defaultExperiment.stepSize for md in self.model_descriptions.values()
                 if md is not None and md.defaultExperiment is not None and md.defaultExperiment.stepSize]
        if not steps:
            self.problems.append(f"{SSD_NAME}: no communication step: SSP 1.0 has no element for it; give it in "
                                 f"the {ANNOTATION_TYPE} annotation (step = ...) or as a stepSize in an FMU's "
                                 "DefaultExperiment")
            return None
        return min(float(s) for s in steps)

    # --- parameters ----------------------------------------------------------------------------------------
    def bindings(self, element, where: str) -> dict:
        """{name (with the binding's prefix): value} of the element's bindings, later ones overriding."""
        values: dict = {}
        for k, b in enumerate(element.findall("ssd:ParameterBindings/ssd:ParameterBinding", NAMESPACES)):
            here = f"{where}: ParameterBinding {k + 1}" + (f" ({b.get('source')})" if b.get("source") else "")
            if b.find("ssd:ParameterMapping", NAMESPACES) is not None:
                self.problems.append(f"{here}: parameter mappings are not supported: name the parameters as the "
                                     "FMU's variables")
                continue
            if b.get("type", PARAMETER_SET_TYPE) != PARAMETER_SET_TYPE:
                self.problems.append(f"{here}: type {b.get('type')!r} is not supported; only {PARAMETER_SET_TYPE}"
                                     " (.ssv)")
                continue
            if b.get("sourceBase", "SSD") != "SSD":
                self.problems.append(f"{here}: sourceBase {b.get('sourceBase')!r} is not supported; only \"SSD\"")
                continue
            parameter_set = self.parameter_set(b, here)
            if parameter_set is not None:
                values.update(self.parameters(parameter_set, here, element, b.get("prefix", "")))
        return values

    def parameter_set(self, binding, where: str):
        source = binding.get("source")
        if source:
            member = posixpath.normpath(unquote(source))
            return self.xml(member, f"{where}: parameter set")
        inline = binding.find("ssd:ParameterValues/ssv:ParameterSet", NAMESPACES)
        if inline is None:
            self.problems.append(f"{where}: neither a source nor an inline ssv:ParameterSet")
        return inline

    def parameters(self, parameter_set, where: str, element, prefix: str) -> dict:
        """{prefix + name: value} of an ssv:ParameterSet bound to `element` (a component or the system)."""
        values = {}
        component = element.get("name") if element.tag == tag("ssd", "Component") else None
        for p in parameter_set.findall("ssv:Parameters/ssv:Parameter", NAMESPACES):
            name = prefix + p.get("name", "")
            value = next((v for v in p if etree.QName(v).localname in VALUE_TYPES), None)
            if value is None:
                kinds = [etree.QName(v).localname for v in p if isinstance(v.tag, str)]
                self.problems.append(f"{where}: parameter {name!r}: {kinds} values are not supported; only "
                                     f"{list(VALUE_TYPES)}")
                continue
            unit = value.get("unit")
            owner, variable = (component, name) if component else name.partition(".")[::2]
            declared = self.variable_unit(owner, variable) if unit else None
            if unit and declared and unit != declared:
                self.problems.append(f"{where}: parameter {name!r} in {unit!r} but the variable is in {declared!r}:"
                                     " unit conversions are not supported")
                continue
            try:
                values[name] = VALUE_TYPES[etree.QName(value).localname](value.get("value", ""))
            except ValueError:
                self.problems.append(f"{where}: parameter {name!r}: {value.get('value')!r} is not a "
                                     f"{etree.QName(value).localname}")
        return values

    # --- connections, experiment, annotation ---------------------------------------------------------------
    def connection(self, c, connectors: dict) -> dict | None:
        ends = [(c.get(f"{side}Element"), c.get(f"{side}Connector")) for side in ("start", "end")]
        text = " -> ".join(f"{e}.{k}" if e else k for e, k in ends)
        where = f"Connection {text}"
        found = True
        for element, connector in ends:
            if element is None:
                self.problems.append(f"{where}: a connection to the system's own connector {connector!r} is not "
                                     "supported")
                found = False
            elif element not in connectors:
                self.problems.append(f"{where}: unknown element {element!r}; components are {sorted(connectors)}")
                found = False
            elif connector not in connectors[element]:
                self.problems.append(f"{where}: unknown connector {connector!r} of {element!r}; its connectors are "
                                     f"{sorted(connectors[element])}")
                found = False
        for name in TRANSFORMATIONS:
            if c.find(f"ssc:{name}", NAMESPACES) is not None:
                self.problems.append(f"{where}: {name} is not supported (the master passes values unchanged): "
                                     "apply it inside an FMU")
                found = False
        if not found:
            return None
        units = [_connector_unit(connectors[e][k]) for e, k in ends]
        if None not in units and units[0] != units[1] and c.get("suppressUnitConversion") not in ("true", "1"):
            self.problems.append(f"{where}: {units[0]!r} to {units[1]!r} needs a unit conversion, which is not "
                                 "supported (or set suppressUnitConversion=\"true\")")
            return None
        return {"from": f"{ends[0][0]}.{ends[0][1]}", "to": f"{ends[1][0]}.{ends[1][1]}"}

    def experiment(self, root) -> dict:
        e = root.find("ssd:DefaultExperiment", NAMESPACES)
        stop = e.get("stopTime") if e is not None else None
        if stop is None:
            self.problems.append(f"{SSD_NAME}: DefaultExperiment stopTime: expected a stop time (the master runs a "
                                 "fixed span), found nothing")
            return {}
        return {"start_time": float(e.get("startTime", 0.0)), "stop_time": float(stop)}

    def annotation(self, root) -> dict:
        """The sections of the flexsat annotation (module doc), {} without one."""
        a = root.find(f"ssd:Annotations/ssc:Annotation[@type='{ANNOTATION_TYPE}']", NAMESPACES)
        body = a.find("fs:System", NAMESPACES) if a is not None else None
        if body is None:
            return {}
        where = f"Annotation {ANNOTATION_TYPE}"
        try:
            data = tomllib.loads(body.text or "")
        except tomllib.TOMLDecodeError as exc:
            self.problems.append(f"{where}: not valid TOML: {exc}")
            return {}
        allowed = {"system": ANNOTATED_SYSTEM_KEYS, "fmus": None, **{s: None for s in ANNOTATED_SECTIONS}}
        for key in list(data):
            if key not in allowed:
                self.problems.append(f"{where}: section [{key}] is not one the annotation carries "
                                     f"{sorted(allowed)} (the others come from the SSD)")
                data.pop(key)
        for key in set(data.get("system", {})) - set(ANNOTATED_SYSTEM_KEYS):
            self.problems.append(f"{where}: system.{key} comes from the SSD, not the annotation")
        for name, options in data.get("fmus", {}).items():
            for key in set(options) - set(ANNOTATED_FMU_KEYS):
                self.problems.append(f"{where}: fmus.{name}.{key} comes from the SSD, not the annotation")
        return data


def _connector_unit(connector) -> str | None:
    real = connector.find("ssc:Real", NAMESPACES)
    return real.get("unit") if real is not None else None
