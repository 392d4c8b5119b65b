"""A sweep file bound to its system files: every key resolved, the FMUs built once, the case documents.

    plan = make_plan("robustness.toml")     # SweepFileError / SystemDescriptionError before anything runs
    plan.cases                              # sampling.case_table
    plan.documents(case)                    # the case's system file (and open-loop twin) as TOML tables
    write_case_files(plan, case, folder)    # ... as files that `flexsat run` re-runs alone
    write_documents(folder, main, twin, references)   # the same on a worker, with its shipped FMUs

Keys (docs/sweeps.md, "What can vary"):

    FMU.VARIABLE                 any parameter (or settable start value) of an FMU instance of the system file;
                                 `[*]` stands for every index: plant.params.beams[*].youngs_modulus sets
                                 params.beams[1].youngs_modulus, params.beams[2].youngs_modulus, ...
    scenario.sources[N].FIELD    a field of the N-th [[scenario.sources]] table, counted from 1 like the FMU
                                 parameters (sources[*] = every source that has the field)
    scenario.seed                the scenario seed (else each case gets its derived seed, sampling.py)

A factor multiplies the nominal value: the value in the system file, else the FMU's start value, else the
source's default. The variations reach the open-loop twin (metrics.open_loop) wherever it has the same FMU
instance and variable or the same source, so the reductions compare like with like.

FMUs: check_system resolves every FMU once (ours are built into the cache of cosim/resolve.py under
`<name>-<source hash>`); `plan.shipment` maps each FMU's cache-relative path (ours: that same key; other files:
`file-<sha256>/<file name>`) to its bytes, for the workers (execution.py).
"""
from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import math
import re
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path

import tomli_w

from flexsat.cosim.resolve import cache_dir
from flexsat.cosim.ssp.read import load_description
from flexsat.cosim.system import CheckedSystem, check_system, load_system
from flexsat.cosim.system_file import SystemDescription

from .sampling import Case, case_table
from .spec import SweepFileError, SweepSpec, Variation, load_sweep

_SOURCE_KEY = re.compile(r"scenario\.sources\[(\d+|\*)\]\.(\w+)")
TWIN_FILE = "open_loop.toml"
SYSTEM_FILE = "system.toml"


@dataclass(frozen=True)
class Target:
    """One place a variation writes to: an FMU start value, a scenario source field or the scenario seed."""
    where: str                  # "fmu" | "source" | "seed"
    name: str                   # FMU instance | source index (0-based, as text) | ""
    field: str                  # FMI variable | source field | "seed"
    nominal: float | int | None
    category: str = "real"      # FMI type category of an FMU target


@dataclass
class BoundSystem:
    """One system file of the sweep, with its open-loop twin, resolved and checked."""
    checked: CheckedSystem
    data: dict                              # the TOML tables as written
    twin: CheckedSystem | None
    twin_data: dict | None
    shipped: dict = field(default_factory=dict)       # (document, fmu instance) -> cache-relative path
    targets: dict = field(default_factory=dict)       # (document, Variation.key) -> [Target]

    @property
    def name(self) -> str:
        return self.checked.description.name


@dataclass
class SweepPlan:
    spec: SweepSpec
    systems: list[BoundSystem]
    cases: list[Case]
    shipment: dict                          # cache-relative path -> FMU bytes
    fingerprint: str                        # changes with anything that changes a result

    def documents(self, case: Case) -> tuple[dict, dict | None]:
        """(system tables, twin tables or None) of `case`, FMU references as in the system file."""
        bound = self.systems[case.system]
        docs = {"main": copy.deepcopy(bound.data)}
        if bound.twin_data is not None:
            docs["twin"] = copy.deepcopy(bound.twin_data)
            docs["main"].setdefault("metrics", {})["open_loop"] = TWIN_FILE
        for doc, data in docs.items():
            seeded = False
            for variation in self.spec.variations:
                for target in bound.targets.get((doc, variation.key), []):
                    value = case.values[variation.column]
                    _write(data, target, value * target.nominal if variation.factor else value)
                    seeded |= target.where == "seed"
            if not seeded:
                data.setdefault("scenario", {})["seed"] = case.seed
            for full in self.spec.case_seeds:
                fmu, var = full.split(".", 1)
                if fmu in data.get("fmus", {}):
                    data["fmus"][fmu].setdefault("parameters", {})[var] = case.seed
            data.setdefault("system", {})["name"] = f"{data['system'].get('name', bound.name)}-case{case.id}"
        for doc, data in docs.items():
            checked = bound.checked if doc == "main" else bound.twin
            for fmu in data["fmus"]:
                data["fmus"][fmu]["fmu"] = _reference(checked, fmu)
        return docs["main"], docs.get("twin")

    def shipped_references(self, case: Case) -> dict:
        """(document, fmu instance) -> path relative to the FMU cache, for the workers."""
        return self.systems[case.system].shipped


def make_plan(path) -> SweepPlan:
    """Load and check the sweep file and its systems, build the FMUs once, draw the case table."""
    spec = load_sweep(path)
    where = str(spec.path)
    systems, problems = [], []
    for system_path in spec.systems:
        desc = _load(system_path)
        checked = check_system(desc)
        twin = twin_data = None
        if desc.metrics.open_loop:
            twin = check_system(load_system(desc.base_dir / desc.metrics.open_loop))
            twin_data = _tables(twin)
        systems.append(BoundSystem(checked, _tables(checked), twin, twin_data))
    for variation in spec.variations:
        found = False
        for bound in systems:
            for doc, checked in (("main", bound.checked), ("twin", bound.twin)):
                if checked is None:
                    continue
                targets, doc_problems = resolve_key(variation, checked)
                if doc == "main":
                    problems += [f"sweep.vary.\"{variation.key}\": {p} (in {checked.description.path})"
                                 for p in doc_problems]
                if targets:
                    bound.targets[(doc, variation.key)] = targets
                    found |= doc == "main"
        if not found and not any(variation.key in p for p in problems):
            problems.append(f"sweep.vary.\"{variation.key}\": matches nothing in "
                            f"{', '.join(str(b.checked.description.path) for b in systems)}")
    for full in spec.case_seeds:
        fmu, var = full.split(".", 1)
        if not any(_seedable(b.checked, fmu, var) for b in systems):
            problems.append(f"sweep.case_seeds: {full!r} is not an integer parameter of an FMU of the systems")
    if problems:
        raise SweepFileError(where, problems)
    shipment = {}
    for bound in systems:
        for doc, checked in (("main", bound.checked), ("twin", bound.twin)):
            for fmu, fmu_path in (checked.paths.items() if checked else []):
                relative = _cache_key(fmu_path)
                bound.shipped[(doc, fmu)] = relative
                shipment.setdefault(relative, fmu_path.read_bytes())
    cases = case_table(spec)
    fingerprint = _fingerprint(spec, systems, sorted(shipment), cases)
    return SweepPlan(spec, systems, cases, shipment, fingerprint)


def _load(path: Path) -> SystemDescription:
    """A system file, or an SSP archive whose FMUs are extracted once into the FMU cache, under the archive's
    hash (the case files name them there)."""
    if path.suffix != ".ssp":
        return load_system(path)
    return load_description(path, cache_dir() / f"ssp-{hashlib.sha256(path.read_bytes()).hexdigest()[:16]}")


def write_case_files(plan: SweepPlan, case: Case, folder) -> Path:
    """Write `case`'s system file (and its twin) into `folder` for `flexsat run`; the path of the system file."""
    main, twin = plan.documents(case)
    return write_documents(folder, main, twin, header=f"flexsat sweep {plan.spec.path}: case {case.id} "
                           f"(sample {case.sample}, grid point {case.grid_point}, seed {case.seed})")


def write_documents(folder, main: dict, twin: dict | None, references: dict | None = None, header: str = "") -> Path:
    """Write a case's system tables (and its twin, as TWIN_FILE next to it) into `folder`; the system file.

    `references` maps (document, FMU instance) to the .fmu to use instead of the references in the tables
    (a worker's shipped copies)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for doc, data in (("main", main), ("twin", twin)):
        if data is None:
            continue
        if references is not None:
            data = copy.deepcopy(data)
            for fmu in data["fmus"]:
                data["fmus"][fmu]["fmu"] = str(references[(doc, fmu)])
        text = (f"# {header}\n" if header else "") + tomli_w.dumps(data)
        (folder / (SYSTEM_FILE if doc == "main" else TWIN_FILE)).write_text(text)
    return folder / SYSTEM_FILE


def resolve_key(variation: Variation, checked: CheckedSystem) -> tuple[list[Target], list[str]]:
    """The targets of one vary key in one checked system, and the problems found (see the module doc)."""
    key, desc = variation.key, checked.description
    if key == "scenario.seed":
        problems = [] if variation.draw.is_grid and all(isinstance(v, int) and not isinstance(v, bool)
                                                        for v in variation.draw.args) and not variation.factor \
            else ["the scenario seed takes a list of integers, { values = [1, 2, 3] }"]
        return ([Target("seed", "", "seed", desc.scenario_seed, "integer")] if not problems else []), problems
    match = _SOURCE_KEY.fullmatch(key)
    if match:
        index, name = match.groups()
        n = len(desc.sources)
        if index != "*" and not 1 <= int(index) <= n:
            return [], [f"the system has {n} [[scenario.sources]] table(s); sources are counted from 1"]
        picks = range(n) if index == "*" else [int(index) - 1]
        fields = {k: _source_fields(desc.sources[k]) for k in picks}
        targets = [Target("source", str(k), name, getattr(desc.sources[k], name), fields[k][name])
                   for k in picks if name in fields[k]]
        if not targets:
            return [], [f"no source has a field {name!r}; fields: {sorted({f for k in picks for f in fields[k]})}"]
        problems = []
        for category in sorted({t.category for t in targets}):
            problems += _value_problems(variation, category)
        return targets, problems
    if key.startswith("scenario."):
        return [], ["scenario keys are scenario.seed and scenario.sources[N].FIELD"]
    fmu, _, pattern = key.partition(".")
    if fmu not in checked.model_descriptions:
        return [], []                   # another system's (or the twin's) FMU: no target here
    regex = re.compile(re.escape(pattern).replace(r"\*", r"\d+"))
    spec = desc.fmus[fmu]
    targets = []
    for v in checked.model_descriptions[fmu].modelVariables:
        if regex.fullmatch(v.name) and (v.causality == "parameter" or (
                v.causality == "input" or v.initial in ("exact", "approx")) and v.variability != "constant"):
            nominal = spec.parameters.get(v.name, v.start)
            category = checked.port(f"{fmu}.{v.name}").category
            targets.append(Target("fmu", fmu, v.name, _number(nominal, category), category))
    if not targets:
        return [], [f"FMU {fmu!r} ({spec.ref}) has no parameter matching {pattern!r}"]
    problems = []
    for category in sorted({t.category for t in targets}):
        problems += _value_problems(variation, category)
    if variation.factor and any(t.nominal is None for t in targets):
        problems.append("a factor needs a nominal value; the variable has no start value")
    return targets, problems


def _value_problems(variation: Variation, category: str) -> list[str]:
    if category == "real":
        bad = variation.draw.is_grid and not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                 for v in variation.draw.args)
        return ["a real variable takes numbers"] if bad else []
    if variation.factor or not variation.draw.is_grid:
        return [f"a {category} variable takes a list of values, {{ values = [...] }}, not a distribution or "
                "a factor"]
    python_type = {"integer": int, "boolean": bool, "string": str}[category]
    if not all(type(v) is python_type for v in variation.draw.args):
        return [f"a {category} variable takes {python_type.__name__} values, got {list(variation.draw.args)}"]
    return []


def _write(data: dict, target: Target, value) -> None:
    if target.where == "seed":
        data.setdefault("scenario", {})["seed"] = int(value)
    elif target.where == "source":
        data["scenario"]["sources"][int(target.name)][target.field] = \
            float(value) if target.category == "real" else int(value)
    else:
        value = float(value) if target.category == "real" else value
        data["fmus"][target.name].setdefault("parameters", {})[target.field] = value


def _tables(checked: CheckedSystem) -> dict:
    return tomllib.loads(checked.description.text)


def _source_fields(source) -> dict[str, str]:
    """The fields of a source object that a sweep may set, with their category ("real" | "integer")."""
    hints = typing.get_type_hints(type(source))
    return {f.name: "integer" if hints[f.name] is int else "real" for f in dataclasses.fields(source)
            if f.init and f.name != "port" and hints[f.name] in (int, float)}


def _number(value, category: str):
    if value is None:
        return None
    if category == "real":
        return float(value)
    if category == "integer":
        return int(value)
    return value


def _seedable(checked: CheckedSystem, fmu: str, var: str) -> bool:
    md = checked.model_descriptions.get(fmu)
    return md is not None and any(v.name == var and v.causality == "parameter" and v.type == "Integer"
                                  for v in md.modelVariables)


def _reference(checked: CheckedSystem, fmu: str) -> str:
    ref = checked.description.fmus[fmu].ref
    return ref if not ref.endswith(".fmu") else str(checked.paths[fmu].resolve())


def _cache_key(fmu_path: Path) -> str:
    """The FMU's path relative to the cache: ours keep resolve.py's `<name>-<hash>/<name>.fmu`."""
    fmu_path = Path(fmu_path).resolve()
    if fmu_path.parent.parent == cache_dir().resolve():
        return f"{fmu_path.parent.name}/{fmu_path.name}"
    digest = hashlib.sha256(fmu_path.read_bytes()).hexdigest()[:16]
    return f"file-{digest}/{fmu_path.name}"


def _fingerprint(spec: SweepSpec, systems: list[BoundSystem], fmus: list[str], cases: list[Case]) -> str:
    h = hashlib.sha256(spec.text.encode())
    for bound in systems:
        h.update(bound.checked.description.text.encode())
        h.update((bound.twin.description.text if bound.twin else "").encode())
    h.update(json.dumps(fmus).encode())
    h.update(json.dumps([[c.system, c.sample, c.grid_point, c.seed, list(c.values.values())] for c in cases],
                        default=lambda x: x if not isinstance(x, float) or math.isfinite(x) else str(x)).encode())
    return h.hexdigest()[:16]
