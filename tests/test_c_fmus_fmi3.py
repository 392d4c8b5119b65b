"""FMI 3.0 builds of the C FMUs (fmus/c/build.py fmi_version=3, fmus/c/fmi3.py, fmus/c/flexsat_fmi3.c): valid,
described like the FMI 2 builds, and giving the FMI 2 builds' results exactly, through fmpy and through
`flexsat run`; bad input refused by name; random call sequences clean under ASan + UBSan; a plain C FMI 3 host
runs the linux binaries and, under Wine, the win64 DLLs."""
from __future__ import annotations

import re
import shutil
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu

from flexsat.fmus.c.catalog import build_c, c_fmu_names

from tests.c_hosts import MINGW, NO_MINGW, NO_WINE, WINE, fuzz_under_sanitizers, host_rows
from tests.test_c_fmus import HOST_RUNS, HOST_STEPS

ROOT = Path(__file__).resolve().parent.parent

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None,
                                reason="gcc is not installed: the C FMUs cannot be built (apt-get install gcc)")


def _build(out: Path, version: int) -> dict[str, Path]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)       # no mingw: linux64 only
        return {name: build_c(name, out / f"fmi{version}", fmi_version=version) for name in c_fmu_names()}


@pytest.fixture(scope="module")
def builds(tmp_path_factory) -> dict[int, dict[str, Path]]:
    out = tmp_path_factory.mktemp("c_fmus_fmi3")
    return {version: _build(out, version) for version in (2, 3)}


def test_fmi3_builds_validate_and_describe_what_the_fmi2_builds_do(builds):
    for name, path in builds[3].items():
        assert validate_fmu(str(path)) == [], name
        md3, md2 = read_model_description(str(path)), read_model_description(str(builds[2][name]))
        assert md3.fmiVersion == "3.0" and md3.generationTool.startswith("flexsat ") and md3.version
        assert md3.coSimulation.canGetAndSetFMUstate and md3.coSimulation.canSerializeFMUstate
        assert not md3.coSimulation.needsExecutionTool
        variables = [v for v in md3.modelVariables if v.causality != "independent"]
        assert [(v.name, v.causality, v.variability) for v in variables] == [
            (v.name, v.causality, v.variability) for v in md2.modelVariables]
        assert len({v.valueReference for v in md3.modelVariables}) == len(md3.modelVariables)   # one space
        for v in md3.modelVariables:
            assert v.description, f"{name}: {v.name} has no description"
            if v.type == "Float64":
                assert v.unit, f"{name}: {v.name} has no unit"
        with zipfile.ZipFile(path) as z:
            files = set(z.namelist())
            build = z.read("sources/buildDescription.xml").decode()
        listed = {f"sources/{f}" for f in re.findall(r'<SourceFile name="([^"]+)"', build)}
        assert listed == {f for f in files if f.startswith("sources/") and f.endswith(".c")}
        assert {"sources/flexsat_fmi3.c", "sources/fmi3_unsupported.c"} <= listed
        assert f"binaries/x86_64-linux/{name}.so" in files
        assert (f"binaries/x86_64-windows/{name}.dll" in files) == (MINGW is not None)
        assert not any(f.endswith(".py") for f in files)


def test_fmi3_and_fmi2_builds_simulate_identically_in_fmpy(builds):
    """fmpy.simulate_fmu of the ROM plant, sensor noise on (seeded), an initial deflection: every output equal."""
    start = {"initial.beam1.mode1": 0.02, "initial.hub.rate_x": 0.01, "seed": 3}
    runs = [simulate_fmu(str(builds[v]["rom_plant"]), stop_time=2.0, step_size=0.01, output_interval=0.01,
                         start_values=start) for v in (2, 3)]
    names = runs[0].dtype.names
    assert runs[1].dtype.names == names and len(runs[0]) == 201
    a, b = (np.array([list(row) for row in r[list(names)]]) for r in runs)
    assert np.abs(a[:, names.index("beam1.mode1")]).max() > 0.01
    assert np.array_equal(a, b)


def test_fmi3_and_fmi2_builds_give_the_same_flexsat_run(builds, tmp_path):
    """C ROM + C PD closed loop through the master (scenarios/pd_rom_impulse.toml, noise on): results.csv
    identical to the last digit for the FMI 2 and the FMI 3 pair."""
    from flexsat.app.cli import main

    text = (ROOT / "scenarios" / "pd_rom_impulse.toml").read_text().split("[metrics]")[0]
    text = text.replace("stop_time = 10.0", "stop_time = 2.0")
    tables = []
    for version in (2, 3):
        system = tmp_path / f"fmi{version}.toml"
        system.write_text(text.replace('fmu = "rom_plant"', f'fmu = "{builds[version]["rom_plant"]}"')
                          .replace('fmu = "pd_controller"', f'fmu = "{builds[version]["pd_controller"]}"'))
        assert main(["run", str(system), "--out", str(tmp_path / f"out{version}")]) == 0
        tables.append((tmp_path / f"out{version}" / "results.csv").read_text())
    assert tables[0] == tables[1]
    values = np.loadtxt(tables[0].splitlines()[1:], delimiter=",")
    header = tables[0].splitlines()[0].split(",")
    assert values.shape[0] == 201 and np.abs(values[:, header.index("ctrl.beam1.pzt1.voltage")]).max() > 1.0


class _Messages:
    def __init__(self):
        self.text: list[str] = []

    def __call__(self, env, status, category, message):
        self.text.append(message.decode())

    def last(self) -> str:
        return " ".join(self.text)


def _slave(path: Path, messages: _Messages, token: str | None = None, event_mode: bool = False) -> FMU3Slave:
    md = read_model_description(str(path))
    fmu = FMU3Slave(guid=token or md.guid, unzipDirectory=extract(str(path)),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="fmi3test")
    fmu.instantiate(logMessage=messages, eventModeUsed=event_mode)
    return fmu


def test_fmi3_bad_input_and_unsupported_calls_are_refused_by_name(builds):
    from fmpy.fmi1 import FMICallException

    path = builds[3]["rom_plant"]
    md = read_model_description(str(path))
    refs = {v.name: v.valueReference for v in md.modelVariables}
    for token, event_mode, words in (("{00000000-0000-0000-0000-000000000000}", False, "does not match"),
                                     (None, True, "no event mode")):
        messages = _Messages()
        with pytest.raises(Exception, match="instantiate"):
            _slave(path, messages, token, event_mode)
        assert words in messages.last()
    messages = _Messages()
    fmu = _slave(path, messages)
    try:
        def refused(call) -> str:
            messages.text.clear()
            with pytest.raises(FMICallException):
                call()
            return messages.last()

        assert "instantiated state" in refused(lambda: fmu.doStep(0.0, 0.01))
        assert "params.sensors.pzt_noise_std" in refused(
            lambda: fmu.setFloat64([refs["params.sensors.pzt_noise_std"]], [-1.0]))
        assert "not a variable of this type" in refused(lambda: fmu.setFloat64([refs["seed"]], [1.0]))
        fmu.setInt32([refs["seed"]], [9])
        fmu.setBoolean([refs["noise"]], [False])
        fmu.enterInitializationMode(startTime=0.0)
        assert fmu.getInt32([refs["seed"]]) == [9] and fmu.getBoolean([refs["noise"]]) == [False]
        fmu.exitInitializationMode()
        assert "beam1.force1" in refused(lambda: fmu.setFloat64([refs["beam1.force1"]], [float("nan")]))
        assert "params.hub.mass" in refused(lambda: fmu.setFloat64([refs["params.hub.mass"]], [3.0]))
        assert "fmi3EnterEventMode is not supported" in refused(lambda: fmu.enterEventMode())
        fmu.setFloat64([refs["beam1.force1"]], [5.0])
        fmu.doStep(0.0, 0.01)
        state = fmu.getFMUState()
        blob = fmu.serializeFMUState(state)
        first = fmu.getFloat64([refs["beam1.tip_deflection"]])
        fmu.doStep(0.01, 0.01)
        after = fmu.getFloat64([refs["beam1.tip_deflection"]])
        fmu.setFMUState(fmu.deserializeFMUState(blob))
        assert fmu.getFloat64([refs["beam1.tip_deflection"]]) == first
        fmu.doStep(0.01, 0.01)
        assert fmu.getFloat64([refs["beam1.tip_deflection"]]) == after and after != first
        assert "bytes" in refused(lambda: fmu.deserializeFMUState(blob[:-8]))
        fmu.freeFMUState(state)
        fmu.terminate()
    finally:
        fmu.freeInstance()


@pytest.mark.parametrize("name", ["rom_plant", "pd_controller"])
def test_random_fmi3_call_sequences_under_asan_and_ubsan(builds, tmp_path, name):
    steps, restores = fuzz_under_sanitizers(builds[3][name], tmp_path, seeds=4, program="fuzz3.c")
    assert steps > 20 and restores > 0                 # the sequences did reach stepping and rollback


@pytest.mark.parametrize("name", list(HOST_RUNS))
def test_a_plain_c_fmi3_host_runs_each_fmi3_build_and_the_win64_dll_under_wine(builds, tmp_path, name):
    """tests/chost/host.c compiled as an FMI 3 host (-DHOST_FMI3: fmi3InstantiateCoSimulation with the resource
    folder's path, Float64 / Int32 / Boolean start values) runs the x86_64-linux binary: the rows of the FMI 2 build
    in the FMI 2 host, to the last digit; its x86_64-windows DLL under Wine (the win64 FMI 3 host) gives the linux
    outputs to 1e-12 of their range."""
    fmi2 = host_rows(builds[2][name], tmp_path / "fmi2", HOST_RUNS[name], HOST_STEPS)
    if MINGW is None or WINE is None:
        fmi3 = host_rows(builds[3][name], tmp_path / "fmi3", HOST_RUNS[name], HOST_STEPS, fmi_version=3)
        assert np.array_equal(fmi3, fmi2)
        pytest.skip(NO_MINGW if MINGW is None else NO_WINE)
    fmi3, win = host_rows(builds[3][name], tmp_path / "fmi3", HOST_RUNS[name], HOST_STEPS, fmi_version=3, wine=True)
    assert np.array_equal(fmi3, fmi2)
    assert np.abs(fmi2[-1]).max() > 0.0
    assert np.abs(win - fmi3).max() <= 1e-12 * np.abs(fmi3).max()
