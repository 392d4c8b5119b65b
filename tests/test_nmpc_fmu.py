"""The nmpc_controller FMU: closed loop with the ROM plant FMU in one process, and whole-state rollback."""
import numpy as np
import pytest

from flexsat.controllers.closed_loop import simulate
from flexsat.controllers.nmpc import NMPCController
from flexsat.fmus.build import build_fmu
from flexsat.plant.disturbances import DisturbanceSet, Impulse
from flexsat.plant.rom_plant import ROMPlant
from test_fmus import IMPULSE, Instance, fmu_loop


@pytest.fixture(scope="module")
def nmpc_fmus(tmp_path_factory):
    out = tmp_path_factory.mktemp("nmpc_fmus")
    return build_fmu("rom_plant", out), build_fmu("nmpc_controller", out)


def test_nmpc_fmu_with_plant_fmu_equals_the_in_process_loop(nmpc_fmus, params, tmp_path):
    """Also: the controller honours any step (controllers/nmpc.py), so its FMU declares variable steps."""
    from fmpy import read_model_description

    plant_fmu, ctrl_fmu = nmpc_fmus
    assert read_model_description(str(ctrl_fmu)).coSimulation.canHandleVariableCommunicationStepSize is True
    duration, dt, seed = 0.6, 0.01, 3
    plant = Instance(plant_fmu, "plant", {"seed": seed}, tmp=tmp_path / "p")
    ctrl = Instance(ctrl_fmu, "nmpc", tmp=tmp_path / "c")
    _, tip = fmu_loop(plant, ctrl, duration, dt)
    plant.close()
    ctrl.close()
    reference = simulate(ROMPlant(params, seed=seed), NMPCController(params), duration, dt,
                         DisturbanceSet([Impulse(**IMPULSE)]))
    assert np.max(np.abs(tip)) > 1e-3
    np.testing.assert_allclose(tip, reference.output("beam1.tip_deflection"), rtol=0, atol=1e-12)


def test_nmpc_fmu_rollback_restores_estimator_and_plan(nmpc_fmus, tmp_path):
    _, ctrl_fmu = nmpc_fmus
    ctrl = Instance(ctrl_fmu, "nmpc", tmp=tmp_path)
    dt = 0.01
    sensors = [n for n in ctrl.inputs if n.endswith(".sensor")]

    def step(k):
        ctrl.set(sensors, 20.0 * np.sin(0.3 * k + np.arange(len(sensors))))
        ctrl.set(["hub.q0"], [1.0])
        ctrl.slave.doStep(k * dt, dt)
        return ctrl.get(ctrl.outputs)

    for k in range(4):
        step(k)
    saved = ctrl.slave.getFMUstate()
    first = np.array([step(k) for k in range(4, 9)])
    assert np.abs(first).max() > 1.0                              # the controller acts: the test can fail
    ctrl.slave.setFMUstate(saved)
    np.testing.assert_array_equal(np.array([step(k) for k in range(4, 9)]), first)
    ctrl.slave.freeFMUstate(saved)
    ctrl.close()
