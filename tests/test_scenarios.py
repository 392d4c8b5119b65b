"""The shipped scenarios (scenarios/): one per controller and paper disturbance (section V.A: impulse, sine,
random), each run end to end by `flexsat run`, and each closed loop damping the tip vibration of its open-loop
twin (PPF under the sine aside, below). The PD scenarios run their twins themselves (`metrics.open_loop`); the
other controllers' runs take the reductions against the same twins, run once per session (`--reference`).

PD, NMPC and the baselines run their full 10 s here (about 1 s each); NARX-NND (about 12 s a run, plus its training on the ROM
at first use) runs 2 s in the default suite, where only completion is checked (its reduction over a 2 s
window is not a property of the design), and its full 10 s under `-m validation`.
"""
import json
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
import tomli_w

SCENARIO_DIR = Path(__file__).resolve().parent.parent / "scenarios"
CONTROLLERS = {"pd": "pd_controller", "pd_pareto": "pd_pareto_controller", "nmpc": "nmpc_controller",
               "narx": "narx_controller", "ppf": "ppf_controller", "lqg": "lqg_controller"}
DISTURBANCES = ("impulse", "sine", "random")
# The smallest RMS tip reduction against open loop (worst beam, %) each disturbance must show over 10 s: the
# impulse and the random load are damped by 40-67 % by every controller (measured); the 1 Hz sine forces the
# beam well below its first mode, where damping buys little (measured 4.9-10.3 %), and PPF, a positive feedback
# of static loop gain 0.5 (docs/baselines.md), makes the beam more compliant there: its sine "reduction" is
# negative (measured -4.1 %), bounded here below by -10 %.
MIN_REDUCTION = {"impulse": 30.0, "random": 30.0, "sine": 2.0}
PPF_SINE_BOUND = -10.0


def scenario(controller: str, disturbance: str) -> Path:
    return SCENARIO_DIR / f"{controller}_rom_{disturbance}.toml"


def test_every_controller_has_a_scenario_under_each_disturbance():
    for controller, fmu in CONTROLLERS.items():
        for disturbance in DISTURBANCES:
            path = scenario(controller, disturbance)
            data = tomllib.loads(path.read_text())
            assert data["fmus"]["ctrl"]["fmu"] == fmu and data["fmus"]["plant"]["fmu"] == "rom_plant", path
            assert {s["kind"] for s in data["scenario"]["sources"]} == {disturbance}, path
            twin = tomllib.loads((SCENARIO_DIR / data["metrics"]["open_loop"]).read_text())
            assert twin["scenario"] == data["scenario"] and list(twin["fmus"]) == ["plant"], path


def run(path: Path, out: Path, stop_time: float | None = None, reference: Path | None = None) -> dict:
    """`flexsat run` on `path` (shortened to `stop_time` with its twin, in a copy; against the open-loop run
    folder `reference` if given) -> summary.json, in its own process, as a user runs it."""
    if stop_time is not None:
        folder = out.parent / "shortened"
        folder.mkdir(exist_ok=True)
        for name in (path.name, tomllib.loads(path.read_text())["metrics"]["open_loop"]):
            data = tomllib.loads((SCENARIO_DIR / name).read_text())
            data["system"]["stop_time"] = stop_time
            (folder / name).write_text(tomli_w.dumps(data))
        path = folder / path.name
    extra = ["--reference", str(reference)] if reference is not None else []
    done = subprocess.run([sys.executable, "-m", "flexsat", "run", str(path), "--out", str(out), *extra],
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads((out / "summary.json").read_text())


@pytest.fixture(scope="session")
def open_loop(tmp_path_factory):
    """open_loop(name) -> the run folder of the open-loop scenario `name`, run once per session."""
    out, runs = tmp_path_factory.mktemp("open_loop"), {}

    def folder(name: str) -> Path:
        if name not in runs:
            assert run(SCENARIO_DIR / name, out / Path(name).stem)["result"]["steps"] == 1000
            runs[name] = out / Path(name).stem
        return runs[name]
    return folder


@pytest.mark.parametrize("controller", [c for c in CONTROLLERS if c != "narx"])
@pytest.mark.parametrize("disturbance", DISTURBANCES)
def test_scenario_runs_and_damps_the_open_loop_vibration(tmp_path, open_loop, controller, disturbance):
    path = scenario(controller, disturbance)
    reference = None if controller == "pd" else open_loop(tomllib.loads(path.read_text())["metrics"]["open_loop"])
    summary = run(path, tmp_path / "run", reference=reference)
    assert summary["result"]["status"] == "completed" and summary["result"]["steps"] == 1000
    if reference is None:
        assert summary["reference"]["status"] == "completed" and summary["reference"]["steps"] == 1000
    else:
        assert summary["reference"] == {"folder": str(reference)}
    reduction = summary["metrics"]["tip_headline"]["reduction_rms_percent"]
    if (controller, disturbance) == ("ppf", "sine"):
        assert PPF_SINE_BOUND < reduction < 0.0
    else:
        assert reduction > MIN_REDUCTION[disturbance]


@pytest.mark.parametrize("disturbance", DISTURBANCES)
def test_narx_scenario_runs(tmp_path, disturbance):
    summary = run(scenario("narx", disturbance), tmp_path / "run", stop_time=2.0)
    assert summary["result"]["status"] == "completed" and summary["result"]["steps"] == 200
    assert summary["reference"]["status"] == "completed"


@pytest.mark.validation
@pytest.mark.parametrize("disturbance", DISTURBANCES)
def test_narx_scenario_damps_the_open_loop_vibration(tmp_path, disturbance):
    summary = run(scenario("narx", disturbance), tmp_path / "run")
    assert summary["result"]["steps"] == 1000
    assert summary["metrics"]["tip_headline"]["reduction_rms_percent"] > MIN_REDUCTION[disturbance]
