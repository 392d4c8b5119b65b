"""C FMUs (fmus/c/): the same outputs as the Python blocks, portable binaries, no Python at run time.

The FMUs are built once per session (and cached by source hash across sessions, fmus/c/build.py)."""
from __future__ import annotations

import dataclasses
import os
import re
import shutil
import subprocess
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from flexsat.controllers.closed_loop import simulate
from flexsat.controllers.pd import PDController
from flexsat.core.params import default_params
from flexsat.fmus.c import build as cbuild
from flexsat.fmus.c.build import FMI_HEADERS
from flexsat.fmus.c.catalog import build_c, c_fmu_names
from flexsat.plant.disturbances import DisturbanceSet, Impulse, RandomVibration, Sinusoid
from flexsat.plant.rom_plant import ROMPlant

from tests.c_hosts import CHOST, MINGW, NO_MINGW, NO_WINE, WINE, compile_host, fuzz_under_sanitizers, host_rows
from tests.fmu_block import FMUBlock

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None,
                                reason="gcc is not installed: the C FMUs cannot be built (apt-get install gcc)")

# The paper's three disturbances (section V.A) on beam 1's tip force port, 10 s.
PAPER_DISTURBANCES = {
    "random": RandomVibration("beam1.force1", std=0.1, bandwidth=5.0, duration=10.0, seed=4),
    "impulse": Impulse("beam1.force1", amplitude=20.0, start=0.1, duration=0.01),
    "sine": Sinusoid("beam1.force1", amplitude=1.0, frequency=2.0),
}


@pytest.fixture(scope="session")
def c_fmus(tmp_path_factory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("c_fmus")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)       # no mingw: linux64 only (tested below)
        return {name: build_c(name, out) for name in c_fmu_names()}


def _relative_error(a: np.ndarray, b: np.ndarray) -> float:
    """Largest |a - b| of each signal against that signal's range in b, over all signals."""
    scale = np.maximum(np.abs(b).max(axis=0), 1e-300)
    return float((np.abs(a - b).max(axis=0) / scale).max())


def test_c_fmus_validate_and_describe_every_variable(c_fmus):
    for name, path in c_fmus.items():
        assert validate_fmu(str(path)) == [], name
        md = read_model_description(str(path))
        assert md.generationTool.startswith("flexsat ") and md.version
        assert not md.coSimulation.needsExecutionTool and md.coSimulation.canGetAndSetFMUstate
        assert md.coSimulation.canSerializeFMUstate
        for v in md.modelVariables:
            assert v.description, f"{name}: {v.name} has no description"
            if v.type == "Real":
                assert v.unit, f"{name}: {v.name} has no unit"
        with zipfile.ZipFile(path) as z:
            xml = z.read("modelDescription.xml").decode()
            listed = {f"sources/{f}" for f in re.findall(r'<File name="([^"]+)"', xml)}
            files = set(z.namelist())
            assert listed and listed <= files
            assert f"binaries/linux64/{name}.so" in files
            assert not any(f.endswith(".py") for f in files)


def test_c_fmus_have_the_python_fmus_ports_and_parameter_names(c_fmus):
    p = default_params()
    plant = ROMPlant(p)
    pd = PDController(p)
    rom = FMUBlock(c_fmus["rom_plant"])
    ctrl = FMUBlock(c_fmus["pd_controller"])
    try:
        assert rom.input_names == plant.input_names and rom.output_names == plant.output_names
        assert rom.input_units == plant.input_units and rom.output_units == plant.output_units
        assert ctrl.input_names == pd.input_names and ctrl.output_names == pd.output_names
        settable = {v.name for v in rom.md.modelVariables if v.causality == "parameter"}
        assert {"max_step", "noise", "seed", "params.sensors.pzt_noise_std"} <= settable
        assert "params.hub.mass" not in settable
        constant = rom.by_name["params.hub.mass"]
        assert constant.variability == "constant" and float(constant.start) == p.hub.mass
        assert {"pzt_kd", "derivative_filter", "params.wheels.torque_max",
                "params.beams[1].patches[1].voltage_max"} <= {v.name for v in ctrl.md.modelVariables
                                                               if v.causality == "parameter"}
    finally:
        rom.close()
        ctrl.close()


@pytest.mark.parametrize("kind", list(PAPER_DISTURBANCES))
def test_c_rom_matches_the_python_rom_open_loop(c_fmus, kind):
    """10 s of each paper disturbance, noise off: every output within 1e-9 of its range."""
    p = default_params()
    dist = DisturbanceSet([PAPER_DISTURBANCES[kind]])
    python = simulate(ROMPlant(p, noise=False), None, 10.0, 0.01, dist)
    fmu = FMUBlock(c_fmus["rom_plant"], {"noise": False})
    try:
        c = simulate(fmu, None, 10.0, 0.01, dist)
    finally:
        fmu.close()
    tip = python.outputs[:, python.output_names.index("beam1.tip_deflection")]
    assert np.abs(tip).max() > 1e-4                 # the disturbance really moved the beam
    assert _relative_error(c.outputs, python.outputs) < 1e-9


@pytest.mark.parametrize("kind", list(PAPER_DISTURBANCES))
def test_c_rom_with_c_pd_matches_the_python_closed_loop(c_fmus, kind):
    p = default_params()
    dist = DisturbanceSet([PAPER_DISTURBANCES[kind]])
    x0 = ROMPlant(p).model.initial_state(modal=[0.01, 0, 0, -0.005, 0, 0], rate=[0.01, 0, 0])
    python = simulate(ROMPlant(p, initial_state=x0, noise=False), PDController(p), 10.0, 0.01, dist)
    start = {"noise": False, "initial.beam1.mode1": 0.01, "initial.beam2.mode1": -0.005, "initial.hub.rate_x": 0.01}
    plant, ctrl = FMUBlock(c_fmus["rom_plant"], start), FMUBlock(c_fmus["pd_controller"])
    try:
        c = simulate(plant, ctrl, 10.0, 0.01, dist)
    finally:
        plant.close()
        ctrl.close()
    assert np.abs(python.commands[:, :6]).max() > 1.0        # the controller acted
    assert _relative_error(c.outputs, python.outputs) < 1e-9
    assert _relative_error(c.commands, python.commands) < 1e-9


def _baseline(name: str):
    from flexsat.controllers.lqg import LQGController
    from flexsat.controllers.ppf import PPFController

    return {"lqg_controller": LQGController, "ppf_controller": PPFController}[name]


@pytest.mark.parametrize("name", ["lqg_controller", "ppf_controller"])
def test_c_baselines_match_the_python_controllers_and_are_fixed_step(c_fmus, name):
    """The C LQG and PPF (docs/baselines.md; their designs made by the Python controllers at build time) with the
    C ROM: the Python closed loop to round-off, through the bounds (20 N impulse: some commands saturate); another
    step length is refused."""
    p = default_params()
    dist = DisturbanceSet([PAPER_DISTURBANCES["impulse"]])
    python = simulate(ROMPlant(p, noise=False), _baseline(name)(p), 3.0, 0.01, dist)
    plant, ctrl = FMUBlock(c_fmus["rom_plant"], {"noise": False}), FMUBlock(c_fmus[name])
    try:
        c = simulate(plant, ctrl, 3.0, 0.01, dist)
        assert read_model_description(str(c_fmus[name])).coSimulation \
            .canHandleVariableCommunicationStepSize is False
        with pytest.raises(Exception):
            ctrl.step(3.0, 0.005, np.zeros(len(ctrl.input_names)))
    finally:
        plant.close()
        ctrl.close()
    assert np.any(np.abs(python.commands[:, :6]) >= 100.0)     # the bounds acted
    assert _relative_error(c.outputs, python.outputs) < 1e-9
    assert _relative_error(c.commands, python.commands) < 1e-9


@pytest.mark.parametrize("seed", range(3))
def test_the_pd_law_agrees_in_python_compiled_evaluated_and_in_the_c_fmu(c_fmus, seed):
    """One definition (controllers/pd_law.py), three paths: the Python controller on the compiled generated C, the
    same on CasADi's evaluator, and the C FMU; random gains, limits, measurements (both signs of q0, some
    saturating) and step sizes: all agree to 1e-12."""
    from flexsat.controllers.pd import PDGains
    from flexsat.controllers.pd_law import GAIN_NAMES, pd_law
    from flexsat.core.casadi_c import EvaluatedFunction, NativeFunction

    rng = np.random.default_rng(seed)
    p = default_params()
    gains = PDGains(*rng.uniform([0.0, 0.0, 0.0, 0.0, 0.005], [2.0, 3.0, 2.0, 3.0, 0.1]))
    v_max, tau = rng.uniform(5.0, 150.0, p.n_patches), rng.uniform(0.05, 1.0)
    v_min = -rng.uniform(5.0, 150.0, p.n_patches)
    compiled, evaluated = PDController(p, gains), PDController(p, gains)
    assert isinstance(compiled._law, NativeFunction)
    evaluated._law = EvaluatedFunction(pd_law(p.n_patches))
    for ctrl in (compiled, evaluated):
        ctrl.command_min = np.r_[v_min, np.full(3, -tau)]
        ctrl.command_max = np.r_[v_max, np.full(3, tau)]
    start = {n: getattr(gains, n) for n in GAIN_NAMES} | {"params.wheels.torque_max": tau}
    for k, (i, j, _) in enumerate(p.patches()):
        start[f"params.beams[{i + 1}].patches[{j + 1}].voltage_min"] = v_min[k]
        start[f"params.beams[{i + 1}].patches[{j + 1}].voltage_max"] = v_max[k]
    fmu = FMUBlock(c_fmus["pd_controller"], start)
    try:
        t, rows = 0.0, {"compiled": [], "evaluated": [], "fmu": []}
        for _ in range(200):
            y = np.r_[rng.normal(0.0, 30.0, p.n_patches), rng.normal(size=4), rng.normal(0.0, 0.2, 3)]
            dt = rng.uniform(0.001, 0.05)
            rows["compiled"].append(compiled.step(t, dt, y).copy())
            rows["evaluated"].append(evaluated.step(t, dt, y).copy())
            rows["fmu"].append(fmu.step(t, dt, y).copy())
            t += dt
    finally:
        fmu.close()
    a, b, c = (np.array(rows[k]) for k in ("compiled", "evaluated", "fmu"))
    saturated = np.isclose(np.abs(a), np.r_[v_max, np.full(3, tau)]) | np.isclose(a, np.r_[v_min, np.full(3, -tau)])
    assert saturated.any() and (~saturated).any()             # both branches of the saturation were taken
    assert np.abs(a - b).max() <= 1e-12 * np.abs(a).max()
    assert np.abs(a - c).max() <= 1e-12 * np.abs(a).max()


def test_a_c_rom_built_for_another_satellite_matches_its_python_rom(tmp_path):
    """--config: other dimensions (2 modes per beam) and data (hub mass, beam length) are built into the FMU."""
    p = default_params(n_modes=2)
    p.hub.mass = 50.0
    for b in p.beams:
        b.length = 0.8
        b.force_stations = [0.8]
        b.patches = [dataclasses.replace(pz, start=0.1 * k, end=0.1 * k + 0.1) for k, pz in enumerate(b.patches)]
    dist = DisturbanceSet([PAPER_DISTURBANCES["impulse"]])
    python = simulate(ROMPlant(p, noise=False), None, 2.0, 0.01, dist)
    fmu = FMUBlock(build_c("rom_plant", tmp_path, p), {"noise": False})
    try:
        assert float(fmu.by_name["params.hub.mass"].start) == 50.0
        assert "beam1.mode3" not in fmu.by_name and "beam1.mode2" in fmu.by_name
        c = simulate(fmu, None, 2.0, 0.01, dist)
    finally:
        fmu.close()
    assert _relative_error(c.outputs, python.outputs) < 1e-9


def test_c_rom_noise_has_the_python_plants_statistics(c_fmus):
    p = default_params()
    fmu = FMUBlock(c_fmus["rom_plant"], {"seed": 7})
    try:
        n = 4000
        y = np.array([fmu.step(k * 0.01, 0.01, np.zeros(len(fmu.input_names))) for k in range(n)])
    finally:
        fmu.close()
    sensors = y[:, :6]                              # at rest: the sensors read pure noise
    s = p.sensors.pzt_noise_std
    assert abs(sensors.mean()) < 4 * s / np.sqrt(sensors.size)
    assert sensors.std() == pytest.approx(s, rel=0.02)
    rates = y[:, 10:13]
    assert rates.std() == pytest.approx(p.sensors.rate_noise_std, rel=0.04)
    # Seeded: the same seed gives the same record.
    again = FMUBlock(c_fmus["rom_plant"], {"seed": 7})
    try:
        assert np.array_equal(again.step(0.0, 0.01, np.zeros(len(again.input_names))), y[0])
    finally:
        again.close()


# --- portability -------------------------------------------------------------------------------------
HOST_RUNS = {
    "rom_plant": {"initial.beam1.mode1": 0.02, "seed": 3, "beam1.pzt1.voltage": 20.0},
    "pd_controller": {"beam1.pzt1.sensor": 0.3, "hub.q1": 0.01, "hub.q0": 0.99995, "pzt_kp": 0.2},
    "nmpc_controller": {"beam1.pzt1.sensor": 0.3, "hub.q1": 0.001, "hub.q0": 0.9999995, "hub.rate_x": 0.01,
                        "relinearize_tol": 0.5},
    "lqg_controller": {"beam1.pzt1.sensor": 0.3, "hub.q1": 0.001, "hub.q0": 0.9999995, "hub.rate_x": 0.01},
    "ppf_controller": {"beam1.pzt1.sensor": 0.3, "hub.q1": 0.001, "hub.q0": 0.9999995, "hub.rate_x": 0.01},
}


def _fmpy_run(path: Path, starts: dict, steps: int) -> np.ndarray:
    """Outputs after initialisation and after each step through fmpy, inputs of `starts` held."""
    inputs = {v.name for v in read_model_description(str(path)).modelVariables if v.causality == "input"}
    block = FMUBlock(path, {k: v for k, v in starts.items() if k not in inputs})
    try:
        u = np.array([starts.get(n, 0.0) for n in block.input_names])
        rows = [block.outputs()] + [block.step(j * 0.01, 0.01, u) for j in range(steps)]
    finally:
        block.close()
    return np.array(rows)


@pytest.fixture(scope="session")
def host() -> Path:
    """The plain C host (tests/chost/host.c), FMI 2, for linux64."""
    return compile_host()


HOST_STEPS = 50


@pytest.mark.parametrize("name", list(HOST_RUNS))
def test_a_plain_c_host_runs_each_c_fmu(c_fmus, host, tmp_path, name):
    """dlopen in a C program (no Python in that process) gives fmpy's outputs."""
    from_host = host_rows(c_fmus[name], tmp_path, HOST_RUNS[name], HOST_STEPS, host=host)
    from_fmpy = _fmpy_run(c_fmus[name], HOST_RUNS[name], HOST_STEPS)
    assert from_host.shape == from_fmpy.shape
    assert np.abs(from_host - from_fmpy).max() <= 1e-12 * np.abs(from_fmpy).max()
    assert np.abs(from_fmpy[-1]).max() > 0.0


def test_the_linux_binaries_need_no_python(c_fmus, tmp_path):
    for name, path in c_fmus.items():
        with zipfile.ZipFile(path) as z:
            lib = Path(z.extract(f"binaries/linux64/{name}.so", tmp_path))
        undefined = subprocess.run(["nm", "-D", "--undefined-only", str(lib)], capture_output=True, text=True,
                                   check=True).stdout
        symbols = [line.split()[-1] for line in undefined.splitlines() if line.strip()]
        assert not [s for s in symbols if re.match(r"_?Py", s)], name
        needed = subprocess.run(["objdump", "-p", str(lib)], capture_output=True, text=True, check=True).stdout
        libraries = set(re.findall(r"NEEDED\s+(\S+)", needed))
        assert libraries <= {"libm.so.6", "libc.so.6"}, libraries


@pytest.mark.skipif(MINGW is None, reason=NO_MINGW)
def test_the_win64_dlls_import_only_kernel32_and_msvcrt(c_fmus, tmp_path):
    for name, path in c_fmus.items():
        with zipfile.ZipFile(path) as z:
            dll = Path(z.extract(f"binaries/win64/{name}.dll", tmp_path))
        dump = subprocess.run(["x86_64-w64-mingw32-objdump", "-p", str(dll)], capture_output=True, text=True,
                              check=True).stdout
        assert set(re.findall(r"DLL Name: (\S+)", dump)) == {"KERNEL32.dll", "msvcrt.dll"}, name


@pytest.mark.skipif(MINGW is None, reason=NO_MINGW)
@pytest.mark.skipif(WINE is None, reason=NO_WINE)
@pytest.mark.parametrize("name", list(HOST_RUNS))
def test_the_win64_build_under_wine_gives_the_linux64_outputs(c_fmus, host, tmp_path, name):
    linux, win = host_rows(c_fmus[name], tmp_path, HOST_RUNS[name], HOST_STEPS, host=host, wine=True)
    assert np.abs(linux - win).max() <= 1e-12 * np.abs(linux).max()


# --- build-fmus --language c ------------------------------------------------------------------------------
def test_without_gcc_the_c_build_names_what_to_install_and_exits_2(monkeypatch, tmp_path, capsys):
    from flexsat.app.cli import main
    monkeypatch.setattr(cbuild.shutil, "which", lambda name: None)
    assert main(["build-fmus", "--out", str(tmp_path), "--language", "c"]) == 2
    err = capsys.readouterr().err
    assert "gcc is not installed" in err and "apt-get install gcc" in err
    assert not list(tmp_path.glob("*.fmu"))


def test_without_mingw_only_linux64_is_built_with_a_warning(monkeypatch):
    real = shutil.which
    monkeypatch.setattr(cbuild.shutil, "which", lambda name: None if "mingw" in name else real(name))
    with pytest.warns(RuntimeWarning, match="no win64 binary"):
        tools = cbuild.available_toolchains()
    assert [t.platform for t in tools] == ["linux64"]


# --- bad input ---------------------------------------------------------------------------------------------
def _error_message(block: FMUBlock, call) -> str:
    from fmpy.fmi1 import FMICallException
    block.messages.clear()
    with pytest.raises(FMICallException):
        call()
    return " ".join(block.messages)


def test_bad_parameters_and_inputs_are_refused_by_name(c_fmus):
    from fmpy.fmi2 import FMU2Slave
    from fmpy import extract
    rom = FMUBlock(c_fmus["rom_plant"])
    ctrl = FMUBlock(c_fmus["pd_controller"])
    try:
        ref = rom.by_name["beam1.force1"].valueReference
        assert "beam1.force1" in _error_message(rom, lambda: rom.fmu.setReal([ref], [float("nan")]))
        assert "beam1.force1" in _error_message(rom, lambda: rom.fmu.setReal([ref], [float("inf")]))
        ref = rom.by_name["params.sensors.pzt_noise_std"].valueReference
        text = _error_message(rom, lambda: rom.fmu.setReal([ref], [0.01]))       # fixed after initialisation
        assert "params.sensors.pzt_noise_std" in text and "fixed parameter" in text
        ref = rom.by_name["params.hub.mass"].valueReference
        assert "constant" in _error_message(rom, lambda: rom.fmu.setReal([ref], [3.0]))
        assert "value reference" in _error_message(rom, lambda: rom.fmu.getReal([10 ** 6]))
        # The instance stays usable after refused calls.
        rom.step(0.0, 0.01, np.zeros(len(rom.input_names)))
        assert "t = 0.01" in _error_message(rom, lambda: rom.fmu.doStep(0.5, 0.01))
        assert "step size" in _error_message(rom, lambda: rom.fmu.doStep(0.01, -0.01))
        assert "more than" in _error_message(rom, lambda: rom.fmu.doStep(0.01, 1e9))
    finally:
        rom.close()
        ctrl.close()
    # Before initialisation: ranges of settable parameters.
    for path, name, value, words in (
            (c_fmus["rom_plant"], "params.sensors.pzt_noise_std", -0.1, "out of its range"),
            (c_fmus["rom_plant"], "max_step", 0.0, "out of its range"),
            (c_fmus["pd_controller"], "params.beams[1].patches[1].voltage_max", -5.0, "out of its range"),
            (c_fmus["pd_controller"], "derivative_filter", -1.0, "out of its range")):
        md = read_model_description(str(path))
        unzip = extract(str(path))
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier)
        block = FMUBlock.__new__(FMUBlock)
        block.messages, block._keep = [], []
        fmu.instantiate(callbacks=FMUBlock._callbacks(block))
        ref = next(v.valueReference for v in md.modelVariables if v.name == name)
        block.fmu = fmu
        text = _error_message(block, lambda: fmu.setReal([ref], [value]))
        assert name in text and words in text
        fmu.freeInstance()
        shutil.rmtree(unzip, ignore_errors=True)


def test_calls_out_of_order_and_a_wrong_guid_are_refused(c_fmus):
    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave
    path = c_fmus["rom_plant"]
    md = read_model_description(str(path))
    unzip = extract(str(path))
    try:
        block = FMUBlock.__new__(FMUBlock)
        block.messages, block._keep = [], []
        wrong = FMU2Slave(guid="{00000000-0000-0000-0000-000000000000}", unzipDirectory=unzip,
                          modelIdentifier="rom_plant")
        with pytest.raises(Exception, match="instantiate"):
            wrong.instantiate(callbacks=FMUBlock._callbacks(block))
        assert "GUID" in " ".join(block.messages)
        wrong.freeLibrary()
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier="rom_plant")
        fmu.instantiate(callbacks=FMUBlock._callbacks(block))
        block.fmu = fmu
        assert "instantiated state" in _error_message(block, lambda: fmu.doStep(0.0, 0.01))
        assert "instantiated state" in _error_message(block, lambda: fmu.exitInitializationMode())
        fmu.enterInitializationMode()
        assert "initialization mode" in _error_message(block, lambda: fmu.enterInitializationMode())
        fmu.freeInstance()
    finally:
        shutil.rmtree(unzip, ignore_errors=True)


def test_serialized_states_round_trip_and_foreign_or_damaged_ones_are_refused(c_fmus):
    u = np.zeros(0)
    rom = FMUBlock(c_fmus["rom_plant"], {"seed": 5})
    ctrl = FMUBlock(c_fmus["pd_controller"])
    try:
        u = np.zeros(len(rom.input_names))
        u[0] = 30.0
        for k in range(5):
            rom.step(k * 0.01, 0.01, u)
        blob = rom.fmu.serializeFMUstate(rom.fmu.getFMUstate())
        after = [rom.step((5 + k) * 0.01, 0.01, u) for k in range(5)]
        rom.fmu.setFMUstate(rom.fmu.deSerializeFMUstate(blob))
        again = [rom.step((5 + k) * 0.01, 0.01, u) for k in range(5)]
        assert np.array_equal(np.array(after), np.array(again))        # the noise generator is in the state
        foreign = ctrl.fmu.serializeFMUstate(ctrl.fmu.getFMUstate())
        assert "bytes" in _error_message(rom, lambda: rom.fmu.deSerializeFMUstate(foreign))
        assert "bytes" in _error_message(rom, lambda: rom.fmu.deSerializeFMUstate(blob[:-8]))
        damaged = bytearray(blob)
        damaged[0] ^= 0xFF
        assert "magic" in _error_message(rom, lambda: rom.fmu.deSerializeFMUstate(bytes(damaged)))
        damaged = bytearray(blob)
        damaged[4] += 1
        assert "version" in _error_message(rom, lambda: rom.fmu.deSerializeFMUstate(bytes(damaged)))
        damaged = bytearray(blob)
        damaged[20] ^= 0x01                                            # a GUID character
        assert "another FMU" in _error_message(rom, lambda: rom.fmu.deSerializeFMUstate(bytes(damaged)))
    finally:
        rom.close()
        ctrl.close()


@pytest.mark.parametrize("name", ["rom_plant", "pd_controller", "nmpc_controller", "lqg_controller",
                                  "ppf_controller"])
def test_random_call_sequences_under_asan_and_ubsan(c_fmus, tmp_path, name):
    """fuzz.c linked with the FMU's own sources: legal and illegal calls, no crash, no UB, no leak."""
    assert fuzz_under_sanitizers(c_fmus[name], tmp_path, seeds=4)[0] > 20    # the sequences did reach stepping


@pytest.mark.parametrize("name", ["rom_plant", "pd_controller", "nmpc_controller"])
def test_no_heap_allocation_while_stepping(c_fmus, tmp_path, name):
    """alloc_probe.c linked with the FMU's sources counts malloc, calloc and realloc (through the FMI callbacks
    or directly, as DAQP's code in the NMPC would) over 200 steps with state restores: none after instantiation."""
    with zipfile.ZipFile(c_fmus[name]) as z:
        z.extractall(tmp_path)
    exe = tmp_path / "probe"
    sources = sorted(str(p) for p in (tmp_path / "sources").glob("*.c"))
    subprocess.run(["gcc", "-std=c99", "-O0", *cbuild.WARNINGS, f"-I{FMI_HEADERS}", f"-I{tmp_path / 'sources'}",
                    "-Wl,--wrap=malloc,--wrap=calloc,--wrap=realloc", "-o", str(exe),
                    str(CHOST / "alloc_probe.c"), *sources, "-lm"], check=True)
    done = subprocess.run([str(exe), "200"], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    words = done.stdout.split()
    assert words[0::2] == ["instantiate", "allocations", "steps"]
    at_instantiation, while_stepping, steps = map(int, words[1::2])
    assert at_instantiation > 0                     # the counting sees the FMU's allocations
    assert while_stepping == 0 and steps == 200


@pytest.fixture(scope="session")
def fmpy_only_python() -> Path:
    """A virtual environment with fmpy (from the package index) and without flexsat; kept between sessions."""
    folder = Path(os.environ.get("FLEXSAT_CACHE", Path.home() / ".cache" / "flexsat")) / "venv-fmpy-only"
    python = folder / "bin" / "python"
    probe = [str(python), "-c", "import fmpy, importlib.util; assert importlib.util.find_spec('flexsat') is None"]
    if not (python.exists() and subprocess.run(probe, capture_output=True, cwd="/").returncode == 0):
        shutil.rmtree(folder, ignore_errors=True)
        subprocess.run(["python3", "-m", "venv", str(folder)], check=True)
        done = subprocess.run([str(python), "-m", "pip", "install", "-q", "fmpy"], capture_output=True, text=True)
        assert done.returncode == 0, f"pip install fmpy into a fresh venv failed:\n{done.stderr[-2000:]}"
        subprocess.run(probe, check=True, cwd="/")
    return python


def fmpy_only_rows(python: Path, path: Path, folder: Path, starts: dict, input_literal: str = "None") -> np.ndarray:
    """fmpy.simulate_fmu of `path` for 0.5 s (steps of 0.01 s) in the Python `python` (no flexsat there), start
    values `starts`, input `input_literal` (Python source of a structured array); the result rows."""
    script = (f"import numpy as np\nfrom fmpy import simulate_fmu\n"
              f"r = simulate_fmu({str(path)!r}, stop_time=0.5, step_size=0.01, output_interval=0.01, "
              f"start_values={starts!r}, input={input_literal})\n"
              f"np.save({str(folder / 'out.npy')!r}, np.array([list(row) for row in r]))\n")
    done = subprocess.run([str(python), "-c", script], capture_output=True, text=True, cwd=folder,
                          env={"PATH": "/usr/bin:/bin", "HOME": str(folder)})
    assert done.returncode == 0, done.stderr[-2000:]
    rows = np.load(folder / "out.npy")
    assert rows.shape[0] == 51 and np.all(np.isfinite(rows))
    return rows


@pytest.mark.parametrize("name", list(HOST_RUNS))
def test_fmpy_without_flexsat_runs_each_c_fmu(c_fmus, fmpy_only_python, tmp_path, name):
    path = c_fmus[name]
    inputs = {v.name for v in read_model_description(str(path)).modelVariables if v.causality == "input"}
    starts = {k: v for k, v in HOST_RUNS[name].items() if k not in inputs}
    rows = fmpy_only_rows(fmpy_only_python, path, tmp_path, starts)
    if name == "rom_plant":
        mode = read_model_description(str(path))
        names = ["time"] + [v.name for v in mode.modelVariables if v.causality == "output"]
        assert np.abs(rows[:, names.index("beam1.mode1")]).max() > 0.01    # the initial deflection rings
