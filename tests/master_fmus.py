"""Small FMUs for the master's tests, built in a temporary folder.

`build_test_fmus(folder)` builds, with pythonfmu (each slave script with its own module name, pythonfmu#228):

    mt_lag      dx/dt = -a x + b u, stepped exactly with u held: x+ = e^{-a h} x + b (1 - e^{-a h}) / a u;
                y = x; get/set state (x is a registered variable, so pythonfmu's default state holds it)
    mt_gain     u = -k y, computed in doStep from the input at the step start (a sampled controller)
    mt_nan      output y = number of steps taken, NaN from step `n_bad` on
    mt_stiff    mt_lag that discards every step longer than `h_max` (fmi2Discard); get/set state
    mt_awkward  needs a fixed step (canHandleVariableCommunicationStepSize false), refuses (discard) any time
                discontinuity or step other than `h`, has no state get/set, output NaN before its first step.
                No slave raises: an exception inside a pythonfmu 0.7.0 slave corrupts the interpreter's memory
                (segfaults later, in the garbage collector), so refusals return False.

`description_fmu(path, variables, dependencies, ...)` writes an FMU holding a modelDescription.xml (FMI 2 or 3) and
empty library files (enough for the system checks, which read model descriptions and archive listings only).
"""
from __future__ import annotations

import textwrap
import zipfile
from pathlib import Path

import fmpy
from pythonfmu import FmuBuilder

HEADER = "import math\nfrom pythonfmu import Fmi2Slave, Fmi2Causality, Fmi2Variability, Real, Integer\n"

LAG_BODY = '''
class {cls}(Fmi2Slave):
    def __init__(self, **kw):
        super().__init__(**kw)
        self.a, self.b, self.x0, self.h_max = 2.0, 1.0, 1.0, 1e9
        self.u, self.y = 0.0, 1.0
        for name in ("a", "b", "x0", "h_max"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def exit_initialization_mode(self):
        self.y = self.x0

    def do_step(self, t, h):
        if h > self.h_max * (1 + 1e-12):
            return False
        e = math.exp(-self.a * h)
        self.y = e * self.y + self.b * (1 - e) / self.a * self.u
        return True
'''

GAIN = HEADER + '''
class MtGain(Fmi2Slave):
    def __init__(self, **kw):
        super().__init__(**kw)
        self.k, self.y, self.u = 3.0, 0.0, 0.0
        self.register_variable(Real("k", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Real("y", causality=Fmi2Causality.input))
        self.register_variable(Real("u", causality=Fmi2Causality.output))

    def do_step(self, t, h):
        self.u = -self.k * self.y
        return True
'''

NAN = HEADER + '''
class MtNan(Fmi2Slave):
    def __init__(self, **kw):
        super().__init__(**kw)
        self.n_bad, self.count, self.y, self.u = 5, 0, 0.0, 0.0
        self.register_variable(Integer("n_bad", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.fixed))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, t, h):
        self.count += 1
        self.y = float("nan") if self.count >= self.n_bad else float(self.count)
        return True
'''

AWKWARD = HEADER + '''
class MtAwkward(Fmi2Slave):
    def __init__(self, **kw):
        super().__init__(**kw)
        self.h, self.time, self.stepped, self.value, self.u = 0.01, 0.0, False, 0.0, 0.0
        self.register_variable(Real("h", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output, getter=self._y))

    def _y(self):
        return self.value if self.stepped else float("nan")

    def setup_experiment(self, start_time, stop_time, tolerance):
        self.time = start_time

    def do_step(self, t, h):
        if t != self.time or h != self.h:
            return False   # (raising here would corrupt memory: pythonfmu 0.7.0's exception path)
        self.time = t + h
        self.stepped = True
        self.value = self.time + self.u
        return True
'''

SCRIPTS = {
    "mt_lag": (HEADER + LAG_BODY.format(cls="MtLag"), {"canGetAndSetFMUstate": True}),
    "mt_stiff": (HEADER + LAG_BODY.format(cls="MtStiff"), {"canGetAndSetFMUstate": True}),
    "mt_gain": (GAIN, {"canGetAndSetFMUstate": True}),
    "mt_nan": (NAN, {}),
    "mt_awkward": (AWKWARD, {"canHandleVariableCommunicationStepSize": False}),
}


def build_test_fmus(folder: Path) -> dict[str, Path]:
    folder = Path(folder)
    src = folder / "src"
    src.mkdir(parents=True, exist_ok=True)
    paths = {}
    for name, (code, options) in SCRIPTS.items():
        script = src / f"{name}.py"
        script.write_text(code)
        paths[name] = Path(FmuBuilder.build_FMU(script, dest=folder / f"{name}.fmu", **options))
    return paths


def description_fmu(path: Path, variables: list[tuple], dependencies: dict | None = None,
                    can_get_set_state: bool = True, fmi_version: str = "2.0",
                    interfaces: tuple = ("CoSimulation",), binaries: tuple | None = None,
                    cosim_attributes: str = "", sources: bool = False) -> Path:
    """An FMU file with a modelDescription.xml and, for the checks that look for one, empty library files.

    variables: (name, causality, type, start or None[, dimensions]) with FMI 2 types (Real, Integer, String, ...)
    or, for fmi_version "3.x", FMI 3 types (Float64, Int64, ...; dimensions: a list of sizes); dependencies:
    output name -> list of input names (an output missing from the dict gets no `dependencies` attribute: it
    depends on every input). interfaces: CoSimulation, ModelExchange, ScheduledExecution. binaries: the
    platform folders to hold an empty `<modelIdentifier>.<ext>` file (default: this platform's, which the checks
    look for and never load). cosim_attributes: more XML attributes of <CoSimulation>, e.g.
    'fixedInternalStepSize="0.01"'; sources: add an (empty) sources/model.c.
    """
    fmi3 = fmi_version.startswith("3")
    dependencies = dependencies or {}
    rows, outputs = [], []
    for k, (name, causality, type_, start, *dims) in enumerate(variables, start=1):
        start_attr = f' start="{start}"' if start is not None else ""
        variability = ' variability="fixed"' if causality == "parameter" else (
            ' variability="discrete"' if fmi3 and type_ not in ("Float64", "Float32") else "")
        if fmi3:
            dimensions = "".join(f'<Dimension start="{n}"/>' for n in (dims[0] if dims else []))
            rows.append(f'<{type_} name="{name}" valueReference="{k}" causality="{causality}"{variability}'
                        f'{start_attr}>{dimensions}</{type_}>')
        else:
            rows.append(f'<ScalarVariable name="{name}" valueReference="{k}" causality="{causality}"'
                        f'{variability}><{type_}{start_attr}/></ScalarVariable>')
        if causality == "output":
            outputs.append((k, name))
    index = {name: k for k, (name, *_rest) in enumerate(variables, start=1)}
    unknowns = []
    for k, name in outputs:
        deps = dependencies.get(name)
        attr = "" if deps is None else f' dependencies="{" ".join(str(index[d]) for d in deps)}"'
        unknowns.append(f'<Output valueReference="{k}"{attr}/>' if fmi3 else f'<Unknown index="{k}"{attr}/>')
    state = "canGetAndSetFMUState" if fmi3 else "canGetAndSetFMUstate"
    elements = "".join(f'<{kind} modelIdentifier="{path.stem}" {state}="{str(can_get_set_state).lower()}"'
                       + (' canHandleVariableCommunicationStepSize="true" ' + cosim_attributes
                          if kind == "CoSimulation" else "")
                       + "/>" for kind in interfaces)
    token = "instantiationToken" if fmi3 else "guid"
    structure = "".join(unknowns) if fmi3 else f"<Outputs>{''.join(unknowns)}</Outputs>"
    xml = textwrap.dedent(f"""\
        <?xml version="1.0" encoding="UTF-8"?>
        <fmiModelDescription fmiVersion="{fmi_version}" modelName="{path.stem}" {token}="{{{path.stem}}}">
        {elements}
        <ModelVariables>{''.join(rows)}</ModelVariables>
        <ModelStructure>{structure}</ModelStructure>
        </fmiModelDescription>
        """)
    if binaries is None:
        binaries = (fmpy.platform_tuple if fmi3 else fmpy.platform,)
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("modelDescription.xml", xml)
        for folder in binaries:
            extension = {"win": ".dll", "dar": ".dylib"}.get(folder[:3], ".dll" if "windows" in folder else
                                                             ".dylib" if "darwin" in folder else ".so")
            z.writestr(f"binaries/{folder}/{path.stem}{extension}", b"")
        if sources:
            z.writestr("sources/model.c", b"")
    return path
