"""The NARX controller as a C FMU (fmus/c/narx_controller.c): the Python controller's commands, the Python FMU's
ports, the network read from resources/narx_model.bin, portable binaries, no Python at run time.

The trained network comes from the design cache that `flexsat demo` and the other tests use
(cosim/resolve.cached_fmu: the narx_controller design, keyed by the sources, the parameters and the seed)."""
from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from flexsat.controllers.closed_loop import simulate
from flexsat.controllers.narx.controller import NARXController
from flexsat.controllers.narx.design import CLOSED_LOOP_INVERSE, MODEL_FILE
from flexsat.controllers.narx.model import NARXModel
from flexsat.controllers.narx.plain_format import read_arrays, write_model
from flexsat.core.params import default_params
from flexsat.cosim.resolve import cached_fmu
from flexsat.fmus.c.build import CFMUBuildError
from flexsat.fmus.c.catalog import build_c
from flexsat.plant.disturbances import DisturbanceSet, Impulse, RandomVibration
from flexsat.plant.rom_plant import ROMPlant

from tests.conftest import REDUCED
from tests.fmu_block import FMUBlock
from tests.test_c_fmus import _host_arguments, _fmpy_run, host  # noqa: F401  (host: the plain C host fixture)

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None,
                                reason="gcc is not installed: the C FMUs cannot be built (apt-get install gcc)")


@pytest.fixture(scope="session")
def narx_design() -> dict[str, Path]:
    entry = cached_fmu("narx_controller", default_params())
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
    import re
    with zipfile.ZipFile(path) as z:
        return re.findall(r'<File name="([^"]+)"', z.read("modelDescription.xml").decode())


def test_the_weight_file_holds_the_trained_network_exactly(narx_design, tmp_path):
    model = NARXModel.load(narx_design[MODEL_FILE])
    kind, arrays = read_arrays(write_model(model, tmp_path / "m.bin"))
    assert kind == "narx" and arrays["output_lags"][0] == model.config.output_lags
    for name, value in model.net.state_dict().items():
        assert np.array_equal(arrays[name], value.numpy()), name
    assert np.array_equal(arrays["y_std"], model.norm.y_std) and arrays["input_lags"][0] == model.config.input_lags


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
    """The recorded measurements replayed into the C FMU; each C command against the Python controller's command
    from the same state (the same lags and previous command).

    A step-by-step comparison because the inverse, replayed without its plant, amplifies any difference in its
    own past commands (measured: about x3 per step). The bound is 1e-7 of the command range (measured: 5e-8,
    4.8e-6 V) because the forward-difference Jacobian of inverse.py (delta = 1e-3 V) turns rounding in the last
    bit of the network's outputs into 1e-9 to 1e-6 V differences of S: a 1e-15 relative change of the lags moves
    S by up to 8e-10 V in Python itself, and torch's BLAS sums in another order than C."""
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
    assert (error / scale).max() < 1e-7
    # The first step starts from the same (empty) state in both: the replayed Python closed loop agrees too.
    assert np.abs(c[0] - python_commands[0]).max() <= 1e-7 * scale.max()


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


def test_a_design_for_another_satellite_is_refused_by_name(narx_design):
    p = default_params()
    p.beams[0].patches = p.beams[0].patches[:2]
    with pytest.raises(CFMUBuildError, match="narx_model.pt predicts .*beam1.pzt3.sensor"):
        build_c("narx_controller", "/nonexistent", p, design=narx_design)
    with pytest.raises(CFMUBuildError, match="design step"):
        build_c("narx_controller", "/nonexistent")


# --- a missing or malformed weight file ----------------------------------------------------------------------
def _instantiate_messages(fmu_path: Path, folder: Path, damage) -> list[str]:
    """Unzip the FMU into `folder`, apply damage(resources/narx_model.bin), instantiate; the logged messages."""
    from fmpy.fmi2 import FMU2Slave
    with zipfile.ZipFile(fmu_path) as z:
        z.extractall(folder)
    damage(folder / "resources" / "narx_model.bin")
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


# --- portability -----------------------------------------------------------------------------------------------
HOST_START = {"beam1.pzt1.sensor": 0.3, "beam2.pzt2.sensor": -0.2, "hub.q1": 0.01, "hub.q0": 0.99995,
              "move_weight": 30.0}
HOST_STEPS = 30


def _host_run(host_exe: Path, fmu_path: Path, folder: Path, platform: str = "linux64", runner: tuple = ()):
    md = read_model_description(str(fmu_path))
    with zipfile.ZipFile(fmu_path) as z:
        z.extractall(folder)
    suffix = ".so" if platform == "linux64" else ".dll"
    args = [md.guid, str(HOST_STEPS), "0.01", *_host_arguments(md, HOST_START)]
    return subprocess.run([*runner, str(host_exe), str(folder / "binaries" / platform / f"narx_controller{suffix}"),
                           *args], capture_output=True, text=True, timeout=600)


def test_a_plain_c_host_runs_the_c_narx(c_narx, host, tmp_path):  # noqa: F811
    """dlopen in a C program (no Python in that process, resources from the unzipped FMU) gives fmpy's outputs."""
    done = _host_run(host, c_narx, tmp_path)
    assert done.returncode == 0, done.stderr
    from_host = np.loadtxt(done.stdout.splitlines())
    from_fmpy = _fmpy_run(c_narx, HOST_START, HOST_STEPS)
    assert from_host.shape == from_fmpy.shape
    assert np.abs(from_host - from_fmpy).max() <= 1e-12 * np.abs(from_fmpy).max()
    assert np.abs(from_fmpy[-1, :6]).max() > 1.0


def test_the_c_narx_linux_binary_needs_no_python(c_narx, tmp_path):
    import re
    with zipfile.ZipFile(c_narx) as z:
        lib = Path(z.extract("binaries/linux64/narx_controller.so", tmp_path))
    undefined = subprocess.run(["nm", "-D", "--undefined-only", str(lib)], capture_output=True, text=True,
                               check=True).stdout
    assert not [line for line in undefined.splitlines() if re.search(r"\b_?Py", line)]
    needed = subprocess.run(["objdump", "-p", str(lib)], capture_output=True, text=True, check=True).stdout
    assert set(re.findall(r"NEEDED\s+(\S+)", needed)) <= {"libm.so.6", "libc.so.6"}
