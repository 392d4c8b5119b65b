"""`flexsat export-closed-loop` (cosim/closed_loop.py, fmus/c/closed_loop.c): one C FMU holding the C plant, the
C controller and the scenario's disturbance source FMUs, stepped as flexsat's master steps the system file.

Its outputs equal `flexsat run` on the same system file with the same FMUs bit for bit when it is driven with the
master's communication times (t += h); through `fmpy.simulate_fmu` (which forms its own times) to 1e-12 of each
signal's range; and it runs in a Python without flexsat."""
from __future__ import annotations

import shutil
import subprocess
import warnings
from pathlib import Path

import numpy as np
import pytest
import tomli_w
import tomllib
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

from flexsat.app.cli import main
from flexsat.cosim.runner import load_results, run_system
from flexsat.fmus.c.catalog import build_c

from tests.c_hosts import MINGW, NO_MINGW, NO_WINE, WINE, fuzz_under_sanitizers, host_rows
from tests.test_c_fmus import fmpy_only_python  # noqa: F401 - the session fixture

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None,
                                reason="gcc is not installed: the C FMUs cannot be built (apt-get install gcc)")

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"


def c_system(folder: Path, scenario: str, stop_time: float = 1.0, order: str = "gauss-seidel") -> Path:
    """`scenario` with the C builds of its FMUs named by path, cut to `stop_time`, without its twin."""
    data = tomllib.loads((SCENARIOS / scenario).read_text())
    data["system"].update(stop_time=stop_time, order=order)
    data.get("metrics", {}).pop("open_loop", None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        for name, spec in data["fmus"].items():
            spec["fmu"] = str(build_c(spec["fmu"], folder / "c" / name))
    path = folder / scenario
    path.write_text(tomli_w.dumps(data))
    return path


def drive(path: Path, stop_time: float, step: float) -> dict[str, np.ndarray]:
    """The FMU's outputs at t0 and after each step, the steps accumulated t += h like the master."""
    md = read_model_description(str(path))
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="loop")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    vrs = [v.valueReference for v in outputs]
    rows, t = [fmu.getReal(vrs)], 0.0
    for _ in range(int(round(stop_time / step))):
        fmu.doStep(t, step)
        t += step
        rows.append(fmu.getReal(vrs))
    fmu.terminate()
    fmu.freeInstance()
    data = np.array(rows)
    return {v.name: data[:, k] for k, v in enumerate(outputs)}


@pytest.mark.parametrize("scenario, order", [("pd_rom_impulse.toml", "gauss-seidel"),
                                             ("pd_rom_random.toml", "gauss-seidel"),
                                             ("pd_rom_sine.toml", "jacobi")])
def test_the_closed_loop_fmu_reproduces_flexsat_run_bit_for_bit(tmp_path, scenario, order):
    system = c_system(tmp_path, scenario, order=order)
    loop = tmp_path / "loop.fmu"
    assert main(["export-closed-loop", str(system), "--out", str(loop), "--fmu-cache", str(tmp_path / "cache")]) == 0
    assert validate_fmu(str(loop)) == []
    ours = drive(loop, 1.0, 0.01)
    assert run_system(system, tmp_path / "run", tmp_path / "cache").ok
    _, signals = load_results(tmp_path / "run")
    compared = [n for n in signals if n in ours]
    assert len(compared) >= 30 and "plant.beam1.tip_deflection" in compared and "ctrl.beam1.pzt1.voltage" in compared
    for name in compared:
        assert np.array_equal(ours[name], signals[name]), name
    assert np.abs(ours["plant.beam1.tip_deflection"]).max() > 1e-4          # the disturbance is inside


def test_fmpy_simulate_fmu_and_a_python_without_flexsat_run_it(tmp_path, fmpy_only_python):  # noqa: F811
    """fmpy forms the communication times itself, so the sine's argument (and the response) may differ in the
    last bits from the master's accumulated times: measured 5e-17 m on a 15 mm tip deflection."""
    system = c_system(tmp_path, "pd_rom_sine.toml")
    loop = tmp_path / "loop.fmu"
    assert main(["export-closed-loop", str(system), "--out", str(loop), "--fmu-cache", str(tmp_path / "cache")]) == 0
    ours = drive(loop, 1.0, 0.01)["plant.beam1.tip_deflection"]
    result = simulate_fmu(str(loop), stop_time=1.0, step_size=0.01, output_interval=0.01,
                          output=["plant.beam1.tip_deflection"])
    theirs = result["plant.beam1.tip_deflection"]
    assert len(theirs) == 101
    assert np.abs(theirs - ours).max() <= 1e-12 * np.abs(ours).max()
    script = (f"import numpy as np\nfrom fmpy import simulate_fmu\n"
              f"r = simulate_fmu({str(loop)!r}, stop_time=1.0, step_size=0.01, output_interval=0.01, "
              f"output=['plant.beam1.tip_deflection'])\n"
              f"np.save({str(tmp_path / 'out.npy')!r}, r['plant.beam1.tip_deflection'])\n")
    done = subprocess.run([str(fmpy_only_python), "-c", script], capture_output=True, text=True, cwd=tmp_path,
                          env={"PATH": "/usr/bin:/bin", "HOME": str(tmp_path)})
    assert done.returncode == 0, done.stderr[-2000:]
    assert np.array_equal(np.load(tmp_path / "out.npy"), theirs)


def test_what_cannot_be_one_c_fmu_is_refused_by_name(tmp_path, capsys):
    data = tomllib.loads((SCENARIOS / "pd_rom_impulse.toml").read_text())
    data["fmus"]["plant"]["fmu"] = "truth_plant"
    data["rollback"] = {"enabled": True}
    data["metrics"].pop("open_loop")
    (tmp_path / "s.toml").write_text(tomli_w.dumps(data))
    assert main(["export-closed-loop", str(tmp_path / "s.toml"), "--out", str(tmp_path / "x.fmu")]) == 2
    err = capsys.readouterr().err
    assert "fmus.plant: 'truth_plant' has no C build" in err and "rollback.enabled" in err
    assert not (tmp_path / "x.fmu").exists()


@pytest.fixture(scope="module")
def impulse_loop(tmp_path_factory) -> tuple[Path, Path]:
    """scenarios/pd_rom_impulse.toml with its C FMUs, 1 s, and its closed-loop FMU: (system file, FMU)."""
    folder = tmp_path_factory.mktemp("impulse_loop")
    system = c_system(folder, "pd_rom_impulse.toml")
    loop = folder / "loop.fmu"
    assert main(["export-closed-loop", str(system), "--out", str(loop), "--fmu-cache", str(folder / "cache")]) == 0
    return system, loop


def test_random_call_sequences_under_asan_and_ubsan(impulse_loop, tmp_path):
    """tests/chost/fuzz.c linked with the closed loop's own sources, its nested FMUs loaded from resources/:
    legal and illegal calls (the FMU-state calls refused), no crash, no UB, no leak."""
    assert fuzz_under_sanitizers(impulse_loop[1], tmp_path, seeds=2, calls=3000, resources=True)[0] > 20


@pytest.mark.skipif(MINGW is None, reason=NO_MINGW)
@pytest.mark.skipif(WINE is None, reason=NO_WINE)
def test_the_win64_closed_loop_under_wine_gives_the_linux64_outputs(impulse_loop, tmp_path):
    """The plain C host (tests/chost/host.c) loads the closed loop's library, which loads the nested FMUs' libraries
    from resources/ (dlopen; under Wine LoadLibrary of the win64 DLLs through a file:///Z:/... URI) and runs the
    scenario inside it for 1 s: on Linux every output as `flexsat run` steps it (bit for bit: `drive` is tested
    against the master above), under Wine every Real variable within 1e-12 of that variable's range."""
    loop = impulse_loop[1]
    reals = [v for v in read_model_description(str(loop)).modelVariables if v.type == "Real"]
    assert [v.valueReference for v in reals] == list(range(len(reals)))
    linux, win = host_rows(loop, tmp_path, {}, 100, printed=(0, len(reals)), wine=True)
    expected = drive(loop, 1.0, 0.01)
    outputs = [k for k, v in enumerate(reals) if v.causality == "output"]
    assert len(outputs) >= 30
    for k in outputs:
        assert np.array_equal(linux[:, k], expected[reals[k].name]), reals[k].name
    tip = linux[:, next(k for k, v in enumerate(reals) if v.name == "plant.beam1.tip_deflection")]
    assert np.abs(tip).max() > 1e-4                                      # the impulse inside acted
    scale = np.abs(linux).max(axis=0)
    assert np.all(np.abs(win - linux) <= 1e-12 * scale), np.abs(win - linux).max(axis=0)
