"""The C NMPC FMU (fmus/c/nmpc_controller.c): the Python NMPC's commands, counters and closed loop, in C.

Recorded measurement sequences come from closed loops of the Python NMPC on the ROM (noise on) and on the
Exudyn truth plant; both controllers are fed the same sequences and must apply the same first input. The Python
NMPC compared runs its sample in Python (`native_step=False`: the C kernels, the daqp package's QP), so that the
FMU's sample (controllers/nmpc_step.c) is held against the Python algorithm, not against itself.
The portability tests (plain C host, Wine, fmpy without flexsat, ASan + UBSan) are in tests/test_c_fmus.py."""
from __future__ import annotations

import shutil
import warnings

import numpy as np
import pytest

from flexsat.controllers.closed_loop import simulate
from flexsat.controllers.nmpc import _COUNTERS, NMPCController, NMPCSettings
from flexsat.controllers.tuning import impulse_disturbance, tip_rms
from flexsat.core.params import default_params
from flexsat.fmus import parameters as flat_parameters
from flexsat.fmus.c.catalog import build_c
from flexsat.plant.disturbances import DisturbanceSet, RandomVibration
from flexsat.plant.rom_plant import ROMPlant

from tests.fmu_block import FMUBlock

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None,
                                reason="gcc is not installed: the C FMUs cannot be built (apt-get install gcc)")

DT = 0.01
FIRST_INPUT_TOL = 1e-6          # scaled input (u / u_max)
COUNTERS = [f"stats.{name}" for name in _COUNTERS]


@pytest.fixture(scope="module")
def params():
    return default_params()


@pytest.fixture(scope="session")
def nmpc_fmu(tmp_path_factory):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)       # no mingw: linux64 only
        return build_c("nmpc_controller", tmp_path_factory.mktemp("c_nmpc"))


def _record(params, plant, disturbances, steps: int) -> np.ndarray:
    """The measurements a Python NMPC saw in a closed loop on `plant`, one row per sample."""
    seen = []

    class Recorder(NMPCController):
        def step(self, t, dt, y):
            seen.append(np.array(y, float))
            return super().step(t, dt, y)

    simulate(plant, Recorder(params), steps * DT, DT, disturbances)
    return np.array(seen)


@pytest.fixture(scope="module")
def recorded(params, tmp_path_factory) -> dict[str, np.ndarray]:
    """200 measurement sequences (samples of closed loops), written to a file and read back as a recording."""
    from flexsat.plant.truth import TruthPlant
    random = DisturbanceSet([RandomVibration("beam1.force1", std=0.5, bandwidth=5.0, duration=1.0, seed=3)])
    runs = {"rom_impulse": _record(params, ROMPlant(params, seed=1), impulse_disturbance(params), 80),
            "rom_random": _record(params, ROMPlant(params, seed=2), random, 60),
            "truth_impulse": _record(params, TruthPlant(params, seed=1), impulse_disturbance(params), 60)}
    path = tmp_path_factory.mktemp("recorded") / "measurements.npz"
    np.savez(path, **runs)
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


def _counters(block: FMUBlock) -> dict[str, int]:
    values = block.fmu.getInteger([block.by_name[n].valueReference for n in COUNTERS])
    return dict(zip(_COUNTERS, values))


def _max_kkt(block: FMUBlock) -> float:
    return block.fmu.getReal([block.by_name["max_kkt_residual"].valueReference])[0]


def test_c_nmpc_has_the_python_nmpcs_ports_options_and_parameter_names(nmpc_fmu, params):
    py = NMPCController(params)
    block = FMUBlock(nmpc_fmu)
    try:
        assert block.input_names == py.input_names and block.output_names == py.output_names
        assert block.input_units == py.input_units and block.output_units == py.output_units
        names = set(block.by_name)
        assert {"fast_solver", "terminal_cost", "relinearize_tol"} <= names     # fmus/nmpc_fmu.py's options
        assert {f.name for f in flat_parameters.flatten(params)} <= names
        assert all(block.by_name[n].causality == "local" for n in COUNTERS + ["max_kkt_residual"])
    finally:
        block.close()


@pytest.mark.parametrize("run", ["rom_impulse", "rom_random", "truth_impulse"])
def test_c_nmpc_first_input_equals_the_python_nmpcs_on_recorded_sequences(nmpc_fmu, params, recorded, run):
    """Every sample's applied first input within 1e-6 (scaled), the same counters, KKT residuals below 1e-9."""
    ys = recorded[run]
    py = NMPCController(params, native_step=False)
    block = FMUBlock(nmpc_fmu)
    try:
        scale = py.model.input_scale
        worst = 0.0
        for k, y in enumerate(ys):
            a, b = py.step(k * DT, DT, y), block.step(k * DT, DT, y)
            worst = max(worst, float(np.abs((a - b) / scale).max()))
        counters, kkt = _counters(block), _max_kkt(block)
    finally:
        block.close()
    assert worst <= FIRST_INPUT_TOL, worst
    assert counters == {k: py.stats[k] for k in _COUNTERS}
    assert counters["solver_failures"] == 0 and counters["linearizations"] > 1
    assert kkt <= 1e-9 and py.stats["max_kkt_residual"] <= 1e-9
    assert np.abs(py.outputs()[:6]).max() > 0.1                          # the controller acted


def test_c_nmpc_options_and_step_lengths_match_python(nmpc_fmu, params, recorded):
    """relinearize_tol = 0 (every sample), no terminal cost, and half-length steps (the prediction over h)."""
    ys = recorded["rom_impulse"][:40]
    for options, dt in (({"relinearize_tol": 0.0, "terminal_cost": False}, DT), ({}, DT / 2)):
        settings = NMPCSettings(relinearize_tol=options.get("relinearize_tol", 2.0),
                                terminal_cost=options.get("terminal_cost", True))
        py = NMPCController(params, settings, native_step=False)
        block = FMUBlock(nmpc_fmu, options)
        try:
            for k, y in enumerate(ys):
                a, b = py.step(k * dt, dt, y), block.step(k * dt, dt, y)
                assert np.abs((a - b) / py.model.input_scale).max() <= FIRST_INPUT_TOL, (options, dt, k)
            assert _counters(block) == {k: py.stats[k] for k in _COUNTERS}
        finally:
            block.close()


def test_a_failed_qp_falls_back_counts_like_python_and_is_logged(nmpc_fmu, params, recorded):
    """DAQP's iteration limit at 1 makes every solve fail: the shifted plan NCTRL - 1 times, then the linear
    feedback; the same counters and commands as the Python NMPC with the same DAQP setting; then it recovers."""
    ys = recorded["rom_impulse"]
    py = NMPCController(params, native_step=False)
    block = FMUBlock(nmpc_fmu)
    limit = block.by_name["qp_iteration_limit"].valueReference
    try:
        for k, y in enumerate(ys[:30]):
            if k == 10:
                block.fmu.setInteger([limit], [1])
                py.set_qp_iteration_limit(1)
            if k == 22:
                block.fmu.setInteger([limit], [1000])
                py.set_qp_iteration_limit(1000)
            a, b = py.step(k * DT, DT, y), block.step(k * DT, DT, y)
            assert np.abs((a - b) / py.model.input_scale).max() <= FIRST_INPUT_TOL, k
        counters = _counters(block)
    finally:
        block.close()
    assert counters == {k: py.stats[k] for k in _COUNTERS}
    horizon = py.settings.control_horizon
    assert counters["solver_failures"] == 12
    assert counters["fallback_shifted_plan"] == horizon - 1
    assert counters["fallback_linear_feedback"] == 12 - (horizon - 1)
    warnings_logged = [m for m in block.messages if "QP not solved" in m]
    assert len(warnings_logged) == 12
    assert "shifted previous plan" in warnings_logged[0] and "linear feedback" in warnings_logged[-1]


def test_c_rom_with_c_nmpc_matches_the_python_closed_loop_without_noise(nmpc_fmu, params, tmp_path):
    """C ROM + C NMPC against Python ROM + Python NMPC, noise off, 20 N tip impulse: RMS tip within 0.1 %."""
    duration = 3.0
    dist = impulse_disturbance(params)
    python = simulate(ROMPlant(params, noise=False), NMPCController(params), duration, DT, dist)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        rom = build_c("rom_plant", tmp_path)
    plant, ctrl = FMUBlock(rom, {"noise": False}), FMUBlock(nmpc_fmu)
    try:
        c = simulate(plant, ctrl, duration, DT, dist)
    finally:
        plant.close()
        ctrl.close()
    rms_py, rms_c = tip_rms(python, params), tip_rms(c, params)
    assert rms_py > 1e-3
    assert abs(rms_c / rms_py - 1.0) <= 1e-3, (rms_c, rms_py)


def test_c_nmpc_state_get_set_and_serialize_reproduce_the_next_commands(nmpc_fmu, recorded):
    ys = recorded["rom_impulse"]
    block = FMUBlock(nmpc_fmu)
    try:
        for k in range(20):
            block.step(k * DT, DT, ys[k])
        blob = block.fmu.serializeFMUstate(block.fmu.getFMUstate())
        counters = _counters(block)
        after = [block.step(k * DT, DT, ys[k]) for k in range(20, 40)]
        block.fmu.setFMUstate(block.fmu.deSerializeFMUstate(blob))
        assert _counters(block) == counters
        again = [block.step(k * DT, DT, ys[k]) for k in range(20, 40)]
    finally:
        block.close()
    assert np.array_equal(np.array(after), np.array(again))


def test_the_clarabel_path_is_refused_with_a_pointer_to_the_python_fmu(nmpc_fmu):
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave
    md = read_model_description(str(nmpc_fmu))
    unzip = extract(str(nmpc_fmu))
    holder = FMUBlock.__new__(FMUBlock)
    holder.messages, holder._keep = [], []
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier="nmpc_controller")
    try:
        fmu.instantiate(callbacks=FMUBlock._callbacks(holder))
        fmu.setupExperiment(startTime=0.0)
        fmu.setBoolean([next(v.valueReference for v in md.modelVariables if v.name == "fast_solver")], [False])
        fmu.enterInitializationMode()
        with pytest.raises(FMICallException):
            fmu.exitInitializationMode()
        text = " ".join(holder.messages)
        assert "fast_solver" in text and "Python" in text
        steps = next(v.valueReference for v in md.modelVariables if v.name == "stats.steps")
        holder.messages.clear()
        with pytest.raises(FMICallException):
            fmu.setInteger([steps], [3])
        assert "stats.steps" in " ".join(holder.messages) and "local" in " ".join(holder.messages)
        fmu.freeInstance()
    finally:
        shutil.rmtree(unzip, ignore_errors=True)
