"""Build C FMUs (FMI 2.0 or 3.0 co-simulation, no Python at run time): `build_c_fmu(spec, out_dir) -> Path`.

Each FMU holds
    modelDescription.xml          ports, units and parameter names of the Python FMU of the same name
    sources/                      every C file (listed in <SourceFiles>) and header, so that a tool can compile it
    binaries/linux64/<name>.so    gcc
    binaries/win64/<name>.dll     x86_64-w64-mingw32-gcc (imports only KERNEL32 and msvcrt), when installed
    resources/                    data files the model reads at instantiation (the NARX network), if any

fmi_version=3 builds the FMI 3.0 FMU of the same model (an FMU has one fmiVersion, so it is a second FMU): the
same sources plus flexsat_fmi3.c (the FMI 3 calls on the FMI 2 scaffold) and fmi3_unsupported.c, its model
description and sources/buildDescription.xml from fmus/c/fmi3.py, binaries in binaries/x86_64-linux and
binaries/x86_64-windows.

The sources are the FMI scaffold (flexsat_fmi2.c), the model (rom_plant.c, pd_controller.c) and generated files:
model_config.h (sizes, GUID, value references), variables.c (names, kinds, starts, ranges) and, for the ROM,
rom_core.c (CasADi's C of plant/rom_equations.py, the one definition of the equations, via plant/rom_core.py)
and rom_data.c (the model data of the parameter set). The GUID is a hash of the sources, so an FMU built twice
from the same code and parameters is the same FMU.

Variables: what a user tunes (noise standard deviations and seed, step bound, initial state; gains and limits of
a controller) are parameters, settable before initialisation and range-checked; every other parameter of the
set is structural (it changes the model data) and appears as a constant with its value (`--config FILE`
builds an FMU for another satellite).
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import uuid
import warnings
import zipfile
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from xml.etree.ElementTree import Element, SubElement, indent, tostring

import fmpy

import flexsat
from . import fmi3
from .description import add_common, causality

HERE = Path(__file__).resolve().parent
FMI_HEADERS = Path(fmpy.__file__).parent / "c-code"
WARNINGS = ("-Wall", "-Wextra", "-Werror")
BIG = 1.7976931348623157e308
INT_MIN, INT_MAX = -2147483648, 2147483647


@dataclass(frozen=True)
class Toolchain:
    platform: str          # FMI platform folder
    compiler: str
    suffix: str
    flags: tuple[str, ...]
    package: str           # Debian package that provides the compiler


TOOLCHAINS = (
    Toolchain("linux64", "gcc", ".so", ("-shared", "-fPIC", "-fvisibility=hidden", "-O2", "-std=c99"), "gcc"),
    Toolchain("win64", "x86_64-w64-mingw32-gcc", ".dll",
              ("-shared", "-O2", "-std=c99", "-DSTATIC_LINKED", "-static-libgcc"), "gcc-mingw-w64-x86-64"),
)


class CFMUBuildError(RuntimeError):
    """A C FMU could not be built; the message names the FMU and the reason."""


class CompilerMissing(CFMUBuildError):
    """gcc is not installed (the CLI exits with status 2 and names the package to install)."""


@dataclass(frozen=True)
class Variable:
    """One FMI scalar variable. kind: input, output, parameter (fixed, settable before initialisation), tunable
    (a parameter settable while stepping too), local (a diagnostic the model updates, readable, never set) or
    constant."""
    name: str
    type: str              # "Real", "Integer", "Boolean"
    kind: str
    start: float | int | bool
    description: str
    unit: str | None = None
    minimum: float | None = None
    maximum: float | None = None
    discrete: bool = False  # Real output that changes only at communication points (a controller's command)


@dataclass
class ModelSpec:
    """What fmus/c/build.py needs to build one C FMU."""
    identifier: str
    description: str
    sources: tuple[str | Path, ...]     # static files (.c and .h): a name in fmus/c/, or the path of a
                                        # file of a lower layer (C that a Python module runs too)
    generated: dict[str, str]           # file name -> text (rom_core.c, rom_data.c, ...)
    variables: list[Variable]
    defines: dict[str, int | float | str]   # sizes, limits and value references for model_config.h
    model_header: str                   # the model's header, included by model_config.h
    resources: dict[str, bytes] = field(default_factory=dict)   # resources/<name>: read at instantiation
    fixed_step: bool = False            # the model takes only steps of its sample time
    fmu_state: bool = True              # get/set/serialize FMU state (false: refused, FLEXSAT_NO_FMU_STATE)


def _c_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _c_number(value: float) -> str:
    text = repr(float(value))
    return text if any(ch in text for ch in ".en") else text + ".0"


def _by_type(variables: list[Variable], kind: str) -> list[Variable]:
    return [v for v in variables if v.type == kind]


def value_references(variables: list[Variable]) -> dict[str, int]:
    """Value reference of each variable: its position among the variables of its type."""
    refs, counts = {}, {}
    for v in variables:
        refs[v.name] = counts.get(v.type, 0)
        counts[v.type] = refs[v.name] + 1
    return refs


def config_header(spec: ModelSpec, guid: str) -> str:
    lines = ["/* Generated by flexsat (fmus/c/build.py): sizes, GUID and value references of this FMU. */",
             "#ifndef FLEXSAT_MODEL_CONFIG_H", "#define FLEXSAT_MODEL_CONFIG_H",
             f"#define MODEL_IDENTIFIER_STRING {_c_string(spec.identifier)}",
             f"#define MODEL_GUID {_c_string(guid)}"]
    for kind in ("Real", "Integer", "Boolean"):
        lines.append(f"#define N_{kind.upper()} {len(_by_type(spec.variables, kind))}")
    lines += [f"#define {k} {v}" for k, v in spec.defines.items()]
    if not spec.fmu_state:
        lines.append("#define FLEXSAT_NO_FMU_STATE 1")
    lines += [f'#include "{spec.model_header}"', "#endif", ""]
    return "\n".join(lines)


def variables_source(variables: list[Variable]) -> str:
    kinds = {"input": "VAR_INPUT", "output": "VAR_OUTPUT", "parameter": "VAR_PARAMETER", "constant": "VAR_CONSTANT",
             "tunable": "VAR_TUNABLE", "local": "VAR_LOCAL"}
    out = ["/* Generated by flexsat (fmus/c/build.py): the variable table of this FMU, by value reference. */",
           '#include "flexsat_fmi2.h"', ""]
    reals = _by_type(variables, "Real")
    out.append("const RealVariable REAL_VARIABLES[STORE(N_REAL)] = {")
    for v in reals:
        lo = -BIG if v.minimum is None else v.minimum
        hi = BIG if v.maximum is None else v.maximum
        out.append(f"    {{{_c_string(v.name)}, {kinds[v.kind]}, {_c_number(v.start)}, {_c_number(lo)}, "
                   f"{_c_number(hi)}}},")
    out.append('    {"", VAR_CONSTANT, 0.0, 0.0, 0.0}' if not reals else "")
    out.append("};")
    ints = _by_type(variables, "Integer")
    out.append("const IntegerVariable INTEGER_VARIABLES[STORE(N_INTEGER)] = {")
    for v in ints:
        lo = INT_MIN if v.minimum is None else int(v.minimum)
        hi = INT_MAX if v.maximum is None else int(v.maximum)
        out.append(f"    {{{_c_string(v.name)}, {kinds[v.kind]}, {int(v.start)}, {lo}, {hi}}},")
    out.append('    {"", VAR_CONSTANT, 0, 0, 0}' if not ints else "")
    out.append("};")
    bools = _by_type(variables, "Boolean")
    out.append("const BooleanVariable BOOLEAN_VARIABLES[STORE(N_BOOLEAN)] = {")
    for v in bools:
        out.append(f"    {{{_c_string(v.name)}, {kinds[v.kind]}, {int(bool(v.start))}}},")
    out.append('    {"", VAR_CONSTANT, 0}' if not bools else "")
    out.append("};")
    return "\n".join(line for line in out if line != "") + "\n"


def model_description(spec: ModelSpec, guid: str, source_files: list[str]) -> str:
    root = Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": spec.identifier, "guid": guid, "description": spec.description,
        "author": "flexsat", "version": flexsat.__version__, "license": "MIT",
        "generationTool": f"flexsat {flexsat.__version__}",
        "generationDateAndTime": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "variableNamingConvention": "structured", "numberOfEventIndicators": "0"})
    cs = SubElement(root, "CoSimulation", {
        "modelIdentifier": spec.identifier, "needsExecutionTool": "false",
        "canHandleVariableCommunicationStepSize": "false" if spec.fixed_step else "true",
        "canInterpolateInputs": "false",
        "maxOutputDerivativeOrder": "0", "canRunAsynchronuously": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false", "canNotUseMemoryManagementFunctions": "false",
        "canGetAndSetFMUstate": str(spec.fmu_state).lower(), "canSerializeFMUstate": str(spec.fmu_state).lower(),
        "providesDirectionalDerivative": "false"})
    files = SubElement(cs, "SourceFiles")
    for name in source_files:
        SubElement(files, "File", name=name)
    add_common(root, spec.variables)
    variables = SubElement(root, "ModelVariables")
    refs = value_references(spec.variables)
    outputs = []
    for k, v in enumerate(spec.variables):
        attrs = {"name": v.name, "valueReference": str(refs[v.name]), "description": v.description, **causality(v)}
        if v.kind == "output":
            outputs.append(k + 1)
        node = SubElement(variables, "ScalarVariable", attrs)
        typed = {}
        if v.kind not in ("output", "local"):
            typed["start"] = ("true" if v.start else "false") if v.type == "Boolean" else (
                repr(float(v.start)) if v.type == "Real" else str(int(v.start)))
        if v.unit:
            typed["unit"] = v.unit
        if v.minimum is not None:
            typed["min"] = repr(float(v.minimum)) if v.type == "Real" else str(int(v.minimum))
        if v.maximum is not None:
            typed["max"] = repr(float(v.maximum)) if v.type == "Real" else str(int(v.maximum))
        SubElement(node, v.type, typed)
    structure = SubElement(root, "ModelStructure")
    for section in ("Outputs", "InitialUnknowns"):
        block = SubElement(structure, section)
        for index in outputs:
            SubElement(block, "Unknown", index=str(index), dependencies="")
    indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root, encoding="unicode") + "\n"


def available_toolchains() -> list[Toolchain]:
    """The toolchains installed here; raises CompilerMissing without gcc, warns without mingw."""
    found = [t for t in TOOLCHAINS if shutil.which(t.compiler)]
    if not any(t.platform == "linux64" for t in found):
        raise CompilerMissing("gcc is not installed: C FMUs need it (Debian/Ubuntu: apt-get install gcc; the win64 "
                              "binary also needs gcc-mingw-w64-x86-64)")
    missing = [t for t in TOOLCHAINS if t not in found]
    for t in missing:
        warnings.warn(f"{t.compiler} not found (Debian package {t.package}): the C FMUs get no {t.platform} binary",
                      RuntimeWarning, stacklevel=3)
    return found


def compile_binary(tool: Toolchain, sources: Path, target: Path, extra: tuple[str, ...] = ()) -> None:
    c_files = sorted(str(p) for p in sources.glob("*.c"))
    command = [tool.compiler, *tool.flags, *WARNINGS, *extra, f"-I{FMI_HEADERS}", f"-I{sources}",
               "-o", str(target), *c_files, "-lm"]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        raise CFMUBuildError(f"{tool.compiler} failed for {target.name}:\n{done.stderr[-4000:]}")


def stage_sources(spec: ModelSpec, folder: Path, fmi_version: int = 2) -> str:
    """Write every source of `spec` (and for FMI 3 the FMI 3 interface) into `folder`; returns the GUID (FMI 3:
    the instantiation token), a hash of the sources."""
    texts = {Path(name).name: (HERE / name).read_text() for name in spec.sources}
    texts.update(spec.generated)
    texts["variables.c"] = variables_source(spec.variables)
    if fmi_version == 3:
        texts["flexsat_fmi3.c"] = (HERE / "flexsat_fmi3.c").read_text()
        texts["fmi3_unsupported.c"] = fmi3.unsupported_source(texts["flexsat_fmi3.c"], "flexsat_fmi3_unsupported")
    digest = hashlib.sha256()
    for name in sorted(texts):
        digest.update(name.encode() + b"\0" + texts[name].encode() + b"\0")
    digest.update(repr((spec.defines, spec.fmu_state)).encode())
    guid = "{" + str(uuid.UUID(digest.hexdigest()[:32])) + "}"
    texts["model_config.h"] = config_header(spec, guid)
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in texts.items():
        (folder / name).write_text(text)
    return guid


def cache_dir() -> Path:
    """Built C FMUs by GUID (a hash of their sources) and platforms: $FLEXSAT_CACHE/c_fmus (~/.cache/flexsat)."""
    root = os.environ.get("FLEXSAT_CACHE")
    return (Path(root) if root else Path.home() / ".cache" / "flexsat") / "c_fmus"


def build_c_fmu(spec: ModelSpec, out_dir: str | Path, toolchains: list[Toolchain] | None = None,
                extra_flags: tuple[str, ...] = (), cache: bool = True, fmi_version: int = 2) -> Path:
    """Stage, compile for every toolchain and zip `spec` into out_dir/<identifier>.fmu.

    cache: reuse the binaries and sources built before from the same sources, flags and platforms (cache_dir());
    the resources (e.g. a retrained network) are added to the FMU afterwards and need no recompilation.
    fmi_version: 2 (FMI 2.0) or 3 (FMI 3.0) co-simulation.
    """
    if fmi_version not in (2, 3):
        raise CFMUBuildError(f"{spec.identifier}: FMI version {fmi_version!r}; C FMUs are built for FMI 2 or 3")
    toolchains = available_toolchains() if toolchains is None else toolchains
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f"{spec.identifier}.fmu"
    partial = target.with_suffix(".fmu.part")
    with tempfile.TemporaryDirectory(prefix="flexsat_cfmu_") as tmp:
        stage = Path(tmp)
        sources = stage / "sources"
        guid = stage_sources(spec, sources, fmi_version)
        writers = hashlib.sha256(Path(__file__).read_bytes() + Path(fmi3.__file__).read_bytes()).hexdigest()
        key = hashlib.sha256(repr((guid, extra_flags, [t.platform for t in toolchains], fmi_version, writers)
                                  ).encode()).hexdigest()[:20]   # writers: the description code is in the key
        cached = cache_dir() / f"{spec.identifier}_{key}.fmu"
        if cache and cached.is_file():
            shutil.copyfile(cached, partial)
        else:
            for tool in toolchains:
                folder = tool.platform if fmi_version == 2 else fmi3.PLATFORM_TUPLES[tool.platform]
                binary = stage / "binaries" / folder / f"{spec.identifier}{tool.suffix}"
                binary.parent.mkdir(parents=True, exist_ok=True)
                compile_binary(tool, sources, binary, extra_flags)
            c_files = sorted(p.name for p in sources.glob("*.c"))
            if fmi_version == 2:
                (stage / "modelDescription.xml").write_text(model_description(spec, guid, c_files))
            else:
                (stage / "modelDescription.xml").write_text(fmi3.model_description(
                    spec, guid, flexsat.__version__, datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")))
                (sources / "buildDescription.xml").write_text(fmi3.build_description(spec.identifier, c_files))
            with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as z:
                for path in sorted(stage.rglob("*")):
                    if path.is_file():
                        z.write(path, path.relative_to(stage).as_posix())
            if cache:
                cached.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(partial, cached.with_suffix(".part"))
                cached.with_suffix(".part").replace(cached)
    if spec.resources:
        with zipfile.ZipFile(partial, "a", zipfile.ZIP_DEFLATED) as z:
            for name, data in sorted(spec.resources.items()):
                z.writestr(f"resources/{name}", data)
    partial.replace(target)
    return target
