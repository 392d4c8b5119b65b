"""The NARX controller as a C FMU (fmus/c/narx_controller.c): the Python controller's commands, the Python FMU's
ports, the network read from resources/narx_model.bin, portable binaries, no Python at run time.

The trained network comes from the design cache that `flexsat demo` and the other tests use
(cosim/resolve.cached_fmu: the narx_controller design, keyed by the sources, the parameters and the seed)."""
from __future__ import annotations

import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from flexsat.app.validation_config import ValidationConfig
from flexsat.controllers.closed_loop import simulate
from flexsat.controllers.narx.controller import NARXController
from flexsat.controllers.narx.design import CLOSED_LOOP_INVERSE, MODEL_FILE
from flexsat.controllers.narx.model import NARXModel
from flexsat.controllers.narx.plain_format import read_arrays, write_discriminator, write_model
from flexsat.core.params import default_params
from flexsat.cosim.resolve import cached_fmu
from flexsat.fmus.c.build import CFMUBuildError
from flexsat.fmus.c.catalog import build_c
from flexsat.plant.disturbances import DisturbanceSet, Impulse, RandomVibration
from flexsat.plant.rom_plant import ROMPlant

from tests.conftest import REDUCED
from tests.fmu_block import FMUBlock
from tests.c_hosts import MINGW, NO_MINGW, NO_WINE, WINE, fuzz_under_sanitizers, host_rows
from tests.test_c_fmus import (_fmpy_run, fmpy_only_python, fmpy_only_rows,  # noqa: F401
                               host)        # fixtures: the plain C host, a venv without flexsat

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None,
                                reason="gcc is not installed: the C FMUs cannot be built (apt-get install gcc)")


@pytest.fixture(scope="session")
def narx_design() -> dict[str, Path]:
    """The design `flexsat demo` and `flexsat validate` use (their seed), so that the demo's test finds it cached."""
    entry = cached_fmu("narx_controller", default_params(), ValidationConfig().seed)
    return {"python_fmu": entry.path, **{f.name: f for f in entry.design_dir.iterdir()}}


@pytest.fixture(scope="session")
def c_narx(narx_design, tmp_path_factory) -> Path:
    return build_c("narx_controller", tmp_path_factory.mktemp("c_narx"), design=narx_design)


@pytest.fixture(scope="session")
def closed_loop(narx_design):
    """A closed-loop recording: Python ROM (noise on) + Python NARX (adaptation off), a 20 N tip impulse and the
    paper's random vibration; returns (controller inputs per step, commands per step)."""
    p = default_params()
    controller = NARXController(p, narx_design[MODEL_FILE], CLOSED_LOOP_INVERSE)
    dist = DisturbanceSet([Impulse("beam1.force1", amplitude=20.0, start=0.1, duration=0.01),
                           RandomVibration("beam2.force1", std=0.1, bandwidth=5.0, duration=10.0, seed=4)])
    run = simulate(ROMPlant(p, seed=2), controller, 1.0 if REDUCED else 2.0, 0.01, dist)
    index = [run.output_names.index(n) for n in controller.input_names]
    return run.outputs[:-1, index], run.commands[:-1]


def test_c_narx_validates_and_has_the_python_fmus_ports_options_and_parameters(c_narx, narx_design):
    assert validate_fmu(str(c_narx)) == []
    c, py = read_model_description(str(c_narx)), read_model_description(str(narx_design["python_fmu"]))
    assert not c.coSimulation.needsExecutionTool and c.coSimulation.canGetAndSetFMUstate
    assert c.coSimulation.canSerializeFMUstate and not c.coSimulation.canHandleVariableCommunicationStepSize
    cv, pv = {v.name: v for v in c.modelVariables}, {v.name: v for v in py.modelVariables}
    for causality in ("input", "output"):
        names = [v.name for v in py.modelVariables if v.causality == causality]
        assert [v.name for v in c.modelVariables if v.causality == causality] == names
        assert [cv[n].unit for n in names] == [pv[n].unit for n in names]
    assert set(pv) <= set(cv)                          # every parameter name of the Python FMU
    for name in ("horizon", "effort_weight", "move_weight"):
        assert cv[name].causality == "parameter" and cv[name].type == pv[name].type
        assert (cv[name].unit, cv[name].description) == (pv[name].unit, pv[name].description)
        assert float(cv[name].start) == float(pv[name].start)
    assert cv["nnd_probability"].causality == "local" and "no update" in cv["nnd_probability"].description
    adaptation = cv["adaptation"]
    assert adaptation.variability == "constant" and adaptation.start in (False, "false")
    assert "Python narx_controller FMU" in adaptation.description and "adaptation is off" in c.description
    assert cv["params.beams[1].patches[1].voltage_max"].causality == "parameter"
    assert cv["params.hub.mass"].variability == "constant"
    for v in c.modelVariables:
        assert v.description, v.name
        if v.type == "Real":
            assert v.unit, v.name
    with zipfile.ZipFile(c_narx) as z:
        files = set(z.namelist())
    listed = {f"sources/{n}" for n in _source_files(c_narx)}
    assert listed <= files and "sources/narx_controller.c" in listed and "sources/box_lsq.c" in listed
    assert {"resources/narx_model.bin", "binaries/linux64/narx_controller.so"} <= files
    assert not any(f.endswith((".py", ".pt")) for f in files)


def _source_files(path: Path) -> list[str]:
    with zipfile.ZipFile(path) as z:
        return re.findall(r'<File name="([^"]+)"', z.read("modelDescription.xml").decode())


def test_the_weight_file_holds_the_trained_network_exactly(narx_design, tmp_path):
    model = NARXModel.load(narx_design[MODEL_FILE])
    kind, arrays = read_arrays(write_model(model, tmp_path / "m.bin"))
    assert kind == "narx" and arrays["output_lags"][0] == model.config.output_lags
    for name, value in model.net.state_dict().items():
        assert np.array_equal(arrays[name], value.numpy()), name
    assert np.array_equal(arrays["y_std"], model.norm.y_std) and arrays["input_lags"][0] == model.config.input_lags
    from flexsat.controllers.narx.nnd import load_discriminator
    disc, mean, std, nnd = load_discriminator(narx_design["narx_nnd.pt"])
    kind, arrays = read_arrays(write_discriminator(tmp_path / "d.bin", disc, mean, std, nnd))
    assert kind == "nnd" and arrays["check_horizon"][0] == nnd.check_horizon
    assert np.array_equal(arrays["feature_std"], std) and np.array_equal(arrays["out.weight"], disc.out.weight.detach())


def _python_step(controller: NARXController, y_history: np.ndarray, c_commands: np.ndarray, k: int) -> np.ndarray:
    """The Python controller's step k from the C FMU's state after step k - 1: the output lags from the recorded
    measurements, the input lags and the previous command from the C FMU's own outputs."""
    controller.reset()
    c = controller.model.config
    n = controller.n_pzt
    if k > 0:
        lags = [y_history[max(k - 1 - j, 0), :n] for j in range(c.output_lags)]
        controller._y_lags = np.array(lags)
        controller._started = True
        controller._command = c_commands[k - 1].copy()
        controller._s_past = np.array([c_commands[k - 1 - j, :n] if k - 1 - j >= 0 else np.zeros(n)
                                       for j in range(c.input_lags - 1)])
    return controller.step(k * 0.01, 0.01, y_history[k])


def test_c_narx_gives_the_python_controllers_commands_on_a_recorded_closed_loop(c_narx, narx_design, closed_loop):
    """The recorded measurements replayed into the C FMU: its commands against the recorded ones and, each step,
    against the Python controller's command from the same state (the same lags and previous command): within
    1e-9 of the command range (measured: 3.6e-12 V step by step).

    Step by step because the inverse, replayed without its plant, amplifies any difference in its own past
    commands (measured: about x3 per step). Before inverse.py took its Jacobian exactly (forward sensitivities)
    this was 5e-8 (4.8e-6 V): forward differences of 1e-3 V turned rounding in the last bit into that."""
    measurements, python_commands = closed_loop
    fmu = FMUBlock(c_narx)
    try:
        c = np.array([fmu.step(k * 0.01, 0.01, measurements[k]) for k in range(len(measurements))])
    finally:
        fmu.close()
    controller = NARXController(default_params(), narx_design[MODEL_FILE], CLOSED_LOOP_INVERSE)
    reference = np.array([_python_step(controller, measurements, c, k) for k in range(len(measurements))])
    scale = np.abs(reference).max(axis=0)
    assert scale[:6].min() > 10.0                              # the PZT voltages really acted
    assert np.all(np.abs(reference[:, 6:]).max(axis=0) > 0)    # and the wheels
    error = np.abs(c - reference).max(axis=0)
    print("C NARX vs Python NARX: max |difference| per command [V, N m]", error)
    assert (error / scale).max() < 1e-9
    # Replayed as a whole, the C FMU reproduces the recorded closed loop's commands too (measured: 7e-10 V).
    assert (np.abs(c - python_commands).max(axis=0) / scale).max() < 1e-9


def test_the_c_discriminator_gives_the_python_nnd_probability(c_narx, narx_design, closed_loop):
    """nnd_probability of the C FMU against OnlineAdapter.probability of the Python controller with adaptation on,
    over a replay shorter than the adaptation window (so that no update can happen: the same commands)."""
    from flexsat.controllers.narx.nnd import load_discriminator
    measurements, python_commands = closed_loop
    disc, mean, std, nnd = load_discriminator(narx_design["narx_nnd.pt"])
    assert len(measurements) < nnd.window
    python = NARXController.with_adaptation(default_params(), NARXModel.load(narx_design[MODEL_FILE]), disc, mean,
                                            std, nnd, inverse=CLOSED_LOOP_INVERSE)
    fmu = FMUBlock(c_narx)
    ref = fmu.by_name["nnd_probability"].valueReference
    try:
        c, p_python, commands = [], [], []
        for k, y in enumerate(measurements):
            commands.append(python.step(k * 0.01, 0.01, y))
            p_python.append(python.adapter.probability)
            fmu.step(k * 0.01, 0.01, y)
            c.append(fmu.fmu.getReal([ref])[0])
    finally:
        fmu.close()
    assert python.adapter.updates == 0 and np.abs(np.array(commands) - python_commands).max() == 0.0
    p_python, c = np.array(p_python), np.array(c)
    evaluated = np.flatnonzero(np.diff(p_python) != 0) + 1
    assert len(evaluated) >= 3 and p_python.max() > 0.0          # the discriminator ran, and said something
    print("nnd probability: Python", p_python[evaluated], "max |C - Python|", np.abs(c - p_python).max())
    assert np.abs(c - p_python).max() < 1e-9
    # Near p = 1 the probability hides differences: the logits too (their resolution there is about 4e-12).
    logit = lambda p: np.log(p[evaluated] / (1.0 - p[evaluated]))       # noqa: E731
    assert np.abs(logit(c) - logit(p_python)).max() < 1e-6


def test_the_fmu_state_carries_the_lag_buffers_and_the_discriminator_window(c_narx, closed_loop):
    """Get/set and serialise/deserialise the whole state after 60 steps (lags, last command, attitude memory,
    discriminator window): the next 40 steps repeat exactly; a fresh instance given the state continues the same."""
    measurements, _ = closed_loop
    fmu = FMUBlock(c_narx)
    ref = fmu.by_name["nnd_probability"].valueReference
    other = FMUBlock(c_narx)
    try:
        for k in range(60):
            fmu.step(k * 0.01, 0.01, measurements[k])
        state = fmu.fmu.getFMUstate()
        blob = fmu.fmu.serializeFMUstate(state)

        def run(block):
            return np.array([np.append(block.step(k * 0.01, 0.01, measurements[k]), block.fmu.getReal([ref]))
                             for k in range(60, 100)])

        first = run(fmu)
        fmu.fmu.setFMUstate(state)
        again = run(fmu)
        other.fmu.setFMUstate(other.fmu.deSerializeFMUstate(blob))
        moved = run(other)
        fmu.fmu.freeFMUstate(state)
    finally:
        fmu.close()
        other.close()
    assert np.array_equal(first, again) and np.array_equal(first, moved)
    assert np.abs(first[:, :6]).max() > 1.0 and first[-1, -1] > 0.0       # commands and a probability


def test_a_step_allocates_nothing(c_narx, closed_loop):
    """Every allocation goes through the FMI allocateMemory callback: counted, none after initialisation while
    stepping (the work memory is allocated in fmi2Instantiate from the file's shapes)."""
    from fmpy import extract
    from fmpy.fmi2 import (FMU2Slave, calloc, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, free)
    measurements, _ = closed_loop
    md = read_model_description(str(c_narx))
    calls = {"allocate": 0}

    def allocate(n, size):
        calls["allocate"] += 1
        return calloc(n, size)

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(lambda *args: None)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(allocate)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    unzip = extract(str(c_narx))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier="narx_controller")
    fmu.instantiate(callbacks=cb)
    at_instantiation = calls["allocate"]
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    inputs = [v.valueReference for v in md.modelVariables if v.causality == "input"]
    outputs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
    before = calls["allocate"]
    for k in range(100):
        fmu.setReal(inputs, list(map(float, measurements[k])))
        fmu.doStep(currentCommunicationPoint=k * 0.01, communicationStepSize=0.01)
        fmu.getReal(outputs)
    stepping = calls["allocate"] - before
    fmu.terminate()
    fmu.freeInstance()
    shutil.rmtree(unzip, ignore_errors=True)
    assert at_instantiation >= 3 and stepping == 0


def test_a_retrained_network_needs_no_recompilation(c_narx, narx_design, tmp_path, closed_loop):
    """Another network in resources/: the same binaries (from the build cache) and other commands."""
    model = NARXModel.load(narx_design[MODEL_FILE])
    with __import__("torch").no_grad():
        model.net.out.bias += 0.5
    other = model.save(tmp_path / "retrained.pt")
    again = build_c("narx_controller", tmp_path / "out", design={MODEL_FILE: other})
    with zipfile.ZipFile(c_narx) as a, zipfile.ZipFile(again) as b:
        for name in a.namelist():
            if name.startswith(("binaries/", "sources/")):
                assert a.read(name) == b.read(name), name
        assert a.read("resources/narx_model.bin") != b.read("resources/narx_model.bin")
    measurements, _ = closed_loop
    first, second = FMUBlock(c_narx), FMUBlock(again)
    try:
        assert not np.array_equal(first.step(0.0, 0.01, measurements[0]), second.step(0.0, 0.01, measurements[0]))
    finally:
        first.close()
        second.close()


def test_a_network_trained_by_flexsat_narx_train_runs_in_the_built_fmu(c_narx, tmp_path, closed_loop):
    """`flexsat narx train --plain FILE` writes the weight file; put into the built FMU's resources/ (no new build,
    other lags and width than the design's) the FMU gives that model's Python commands."""
    from flexsat.app.cli import main
    data, model_file, plain = tmp_path / "d.npz", tmp_path / "m.pt", tmp_path / "m.bin"
    assert main(["narx", "collect", "--out", str(data), "--duration", "4", "--seed", "2"]) == 0
    assert main(["narx", "train", "--data", str(data), "--out", str(model_file), "--plain", str(plain), "--epochs",
                 "3", "--horizon", "5", "--output-lags", "3", "--hidden", "7"]) == 0
    swapped = tmp_path / "swapped.fmu"
    with zipfile.ZipFile(c_narx) as src, zipfile.ZipFile(swapped, "w") as dst:
        for item in src.infolist():
            data_bytes = plain.read_bytes() if item.filename == "resources/narx_model.bin" else src.read(item)
            dst.writestr(item, data_bytes)
    measurements, _ = closed_loop
    python = NARXController(default_params(), model_file, CLOSED_LOOP_INVERSE)
    fmu = FMUBlock(swapped)
    try:
        steps = 30
        c = np.array([fmu.step(k * 0.01, 0.01, measurements[k]) for k in range(steps)])
    finally:
        fmu.close()
    reference = np.array([python.step(k * 0.01, 0.01, measurements[k]) for k in range(steps)])
    assert np.abs(reference[:, :6]).max() > 1.0
    assert np.abs(c - reference).max() <= 1e-9 * np.abs(reference).max()


def test_a_design_for_another_satellite_is_refused_by_name(narx_design):
    p = default_params()
    p.beams[0].patches = p.beams[0].patches[:2]
    with pytest.raises(CFMUBuildError, match="narx_model.pt predicts .*beam1.pzt3.sensor"):
        build_c("narx_controller", "/nonexistent", p, design=narx_design)
    with pytest.raises(CFMUBuildError, match="design step"):
        build_c("narx_controller", "/nonexistent")


# --- a missing or malformed weight file ----------------------------------------------------------------------
def _instantiate_messages(fmu_path: Path, folder: Path, damage, file: str = "narx_model.bin") -> list[str]:
    """Unzip the FMU into `folder`, apply damage(resources/<file>), instantiate; the logged messages."""
    from fmpy.fmi2 import FMU2Slave
    with zipfile.ZipFile(fmu_path) as z:
        z.extractall(folder)
    damage(folder / "resources" / file)
    md = read_model_description(str(fmu_path))
    block = FMUBlock.__new__(FMUBlock)
    block.messages, block._keep = [], []
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(folder), modelIdentifier="narx_controller")
    with pytest.raises(Exception, match="instantiate"):
        fmu.instantiate(callbacks=FMUBlock._callbacks(block))
    fmu.freeLibrary()
    return block.messages


def _rewrite(path: Path, **changes) -> None:
    """The weight file with some arrays replaced (None: removed)."""
    from flexsat.controllers.narx.plain_format import _pack
    kind, arrays = read_arrays(path)
    for name, value in changes.items():
        if value is None:
            arrays.pop(name.replace("__", "."))
        else:
            arrays[name.replace("__", ".")] = value
    path.write_bytes(_pack(kind, arrays))


DAMAGES = {
    "missing": (lambda p: p.unlink(), "cannot open it"),
    "truncated": (lambda p: p.write_bytes(p.read_bytes()[:-100]), "truncated"),
    "bad magic": (lambda p: p.write_bytes(b"PK" + p.read_bytes()[2:]), "bad magic"),
    "trailing bytes": (lambda p: p.write_bytes(p.read_bytes() + b"\0"), "after the last array"),
    "no output bias": (lambda p: _rewrite(p, out__bias=None), "no array out.bias"),
    "another satellite": (lambda p: _rewrite(p, y_mean=np.zeros(4)), "array y_mean: dimension 0 is 4, expected 6"),
    "wrong columns": (lambda p: _rewrite(p, hidden__weight=np.zeros((10, 7))), "hidden.weight has 7 columns"),
    "zero std": (lambda p: _rewrite(p, s_std=np.zeros(6)), "expected finite and positive"),
    "too many lags": (lambda p: _rewrite(p, output_lags=np.array([99], np.int32)), "output_lags = 99"),
    "NaN weight": (lambda p: _rewrite(p, out__weight=np.full((6, 10), np.nan)), "not finite"),
}


@pytest.mark.parametrize("case", list(DAMAGES))
def test_a_missing_or_malformed_weight_file_is_refused_at_instantiation_naming_it(c_narx, tmp_path, case):
    damage, words = DAMAGES[case]
    text = " ".join(_instantiate_messages(c_narx, tmp_path, damage))
    assert str(tmp_path / "resources" / "narx_model.bin") in text and words in text, text


def test_a_malformed_discriminator_file_is_refused_naming_it(c_narx, tmp_path):
    network = tmp_path / "resources" / "narx_model.bin"
    text = " ".join(_instantiate_messages(c_narx, tmp_path, lambda p: p.write_bytes(network.read_bytes()),
                                          "narx_nnd.bin"))
    assert str(tmp_path / "resources" / "narx_nnd.bin") in text and 'not a discriminator (kind "nnd")' in text
    text = " ".join(_instantiate_messages(c_narx, tmp_path / "b", lambda p: _rewrite(p, feature_std=np.zeros(3)),
                                          "narx_nnd.bin"))
    assert "narx_nnd.bin" in text and "feature_std: dimension 0 is 3, expected 12" in text


# --- portability -----------------------------------------------------------------------------------------------
HOST_START = {"beam1.pzt1.sensor": 0.3, "beam2.pzt2.sensor": -0.2, "hub.q1": 0.01, "hub.q0": 0.99995,
              "move_weight": 30.0}
HOST_STEPS = 30


def test_a_plain_c_host_runs_the_c_narx(c_narx, host, tmp_path):  # noqa: F811
    """dlopen in a C program (no Python in that process, resources from the unzipped FMU) gives fmpy's outputs."""
    from_host = host_rows(c_narx, tmp_path, HOST_START, HOST_STEPS, host=host)
    from_fmpy = _fmpy_run(c_narx, HOST_START, HOST_STEPS)
    assert from_host.shape == from_fmpy.shape
    assert np.abs(from_host - from_fmpy).max() <= 1e-12 * np.abs(from_fmpy).max()
    assert np.abs(from_fmpy[-1, :6]).max() > 1.0


def test_the_c_narx_linux_binary_needs_no_python(c_narx, tmp_path):
    with zipfile.ZipFile(c_narx) as z:
        lib = Path(z.extract("binaries/linux64/narx_controller.so", tmp_path))
    undefined = subprocess.run(["nm", "-D", "--undefined-only", str(lib)], capture_output=True, text=True,
                               check=True).stdout
    assert not [line for line in undefined.splitlines() if re.search(r"\b_?Py", line)]
    needed = subprocess.run(["objdump", "-p", str(lib)], capture_output=True, text=True, check=True).stdout
    assert set(re.findall(r"NEEDED\s+(\S+)", needed)) <= {"libm.so.6", "libc.so.6"}


@pytest.mark.skipif(MINGW is None, reason=NO_MINGW)
def test_the_c_narx_win64_dll_imports_only_kernel32_and_msvcrt(c_narx, tmp_path):
    with zipfile.ZipFile(c_narx) as z:
        dll = Path(z.extract("binaries/win64/narx_controller.dll", tmp_path))
    dump = subprocess.run(["x86_64-w64-mingw32-objdump", "-p", str(dll)], capture_output=True, text=True,
                          check=True).stdout
    assert set(re.findall(r"DLL Name: (\S+)", dump)) == {"KERNEL32.dll", "msvcrt.dll"}


@pytest.mark.skipif(MINGW is None, reason=NO_MINGW)
@pytest.mark.skipif(WINE is None, reason=NO_WINE)
def test_the_c_narx_win64_build_under_wine_gives_the_linux64_outputs(c_narx, host, tmp_path):  # noqa: F811
    """The DLL reads resources/narx_model.bin through a file:///Z:/... URI under Wine and computes what the .so
    computes (gcc and mingw may contract differently: within 1e-9 of the range, measured bit-identical)."""
    a, b = host_rows(c_narx, tmp_path, HOST_START, HOST_STEPS, host=host, wine=True)
    assert np.abs(a[-1, :6]).max() > 1.0
    assert np.abs(a - b).max() <= 1e-9 * np.abs(a).max()


def test_fmpy_without_flexsat_runs_the_c_narx(c_narx, fmpy_only_python, tmp_path):  # noqa: F811
    held = "np.array([(0.0, 0.3), (1.0, 0.3)], dtype=[('time', float), ('beam1.pzt1.sensor', float)])"
    rows = fmpy_only_rows(fmpy_only_python, c_narx, tmp_path, {"move_weight": 30.0}, held)
    assert np.abs(rows[:, 1:7]).max() > 1.0            # the inverse acted on the held sensor voltage


def test_random_call_sequences_on_the_c_narx_under_asan_and_ubsan(c_narx, tmp_path):
    """fuzz.c linked with the FMU's own sources, instantiated with its resources: no crash, no UB, no leak."""
    assert fuzz_under_sanitizers(c_narx, tmp_path, seeds=6, resources=True)[0] > 20   # they reached stepping


def test_build_fmus_language_c_only_narx_controller_runs_the_design_step(monkeypatch, tmp_path, narx_design, capsys):
    """The CLI path: the design step (here the cached design's files, as a stub-free stand-in for 30 s of training
    with the same result), then the C build and fmpy's validation."""
    from flexsat.app.cli import main
    from flexsat.fmus import registry
    spec = registry.fmu("narx_controller")
    calls = []

    def cached_design(params, out_dir, seed):
        calls.append((out_dir, seed))
        return {k: v for k, v in narx_design.items() if k in spec.resources}

    monkeypatch.setattr(type(spec), "design_step", lambda self: cached_design)
    assert main(["build-fmus", "--out", str(tmp_path), "--language", "c", "--only", "narx_controller",
                 "--seed", "3"]) == 0
    assert calls == [(tmp_path / "narx_controller-design", 3)]
    assert "design step" in capsys.readouterr().out
    assert validate_fmu(str(tmp_path / "narx_controller.fmu")) == []
