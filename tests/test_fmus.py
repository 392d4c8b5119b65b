"""The project's FMUs (fmus/): build, validate, simulate, whole-state rollback, plant + controller in one process."""
from __future__ import annotations

import gc
import zipfile
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

from flexsat.controllers.closed_loop import simulate
from flexsat.controllers.pd import PDController
from flexsat.fmus import parameters as flat_parameters
from flexsat.fmus.build import FMUBuildError, build_fmu, fmu_names
from flexsat.core.units import UnitError, base_exponents
from flexsat.core import ports
from flexsat.plant.disturbances import DisturbanceSet, Impulse
from flexsat.core.params import ParameterError, default_params
from flexsat.plant.rom_plant import ROMPlant


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("fmus")
    for name in fmu_names():
        build_fmu(name, out)
    return out


class Instance:
    """A bare fmpy FMI 2 co-simulation instance with name-based access (for the tests' own loops)."""

    def __init__(self, path, name, start_values=None, tmp=None):
        self.md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=extract(str(path), unzipdir=tmp),
                               modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.slave.instantiate()
        self.slave.setupExperiment(startTime=0.0)
        self.slave.enterInitializationMode()
        for key, value in (start_values or {}).items():
            setter = {bool: self.slave.setBoolean, int: self.slave.setInteger}.get(type(value), self.slave.setReal)
            setter([self.vr[key]], [value])
        self.slave.exitInitializationMode()
        self.outputs = [v.name for v in self.md.modelVariables if v.causality == "output"]
        self.inputs = [v.name for v in self.md.modelVariables if v.causality == "input"]

    def get(self, names):
        return np.array(self.slave.getReal([self.vr[n] for n in names]))

    def set(self, names, values):
        self.slave.setReal([self.vr[n] for n in names], [float(v) for v in values])

    def close(self):
        self.slave.terminate()
        self.slave.freeInstance()


# --- model description -------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["rom_plant", "pd_controller"])
def test_fmu_validates_with_no_problem(fmu_dir, name):
    assert validate_fmu(str(fmu_dir / f"{name}.fmu")) == []


def test_plant_ports_and_units_are_those_of_plant_ports(fmu_dir, params):
    md = read_model_description(str(fmu_dir / "rom_plant.fmu"))
    by_name = {v.name: v for v in md.modelVariables}
    for port in ports.plant_input_ports(params):
        assert by_name[port.name].causality == "input" and by_name[port.name].unit == port.unit
    for port in ports.plant_output_ports(params):
        assert by_name[port.name].causality == "output" and by_name[port.name].unit == port.unit
    units = {u.name: u.baseUnit for u in md.unitDefinitions}
    assert (units["N.m"].kg, units["N.m"].m, units["N.m"].s) == (1, 2, -2)
    assert (units["V"].kg, units["V"].m, units["V"].s, units["V"].A) == (1, 2, -3, -1)
    # no output depends on an input at the same instant (outputs change only in doStep)
    assert all(u.dependencies == [] for u in md.outputs)
    assert {u.variable.name for u in md.initialUnknowns} == {p.name for p in ports.plant_output_ports(params)}


def test_controller_ports_are_measurements_in_commands_out(fmu_dir, params):
    md = read_model_description(str(fmu_dir / "pd_controller.fmu"))
    assert [v.name for v in md.modelVariables if v.causality == "input"] == \
        ports.names(ports.measurement_ports(params))
    assert [v.name for v in md.modelVariables if v.causality == "output"] == \
        ports.names(ports.command_ports(params))


def test_parameters_carry_the_parameter_set_start_values(fmu_dir, params):
    md = read_model_description(str(fmu_dir / "rom_plant.fmu"))
    start = {v.name: float(v.start) for v in md.modelVariables if v.causality == "parameter" and v.type == "Real"}
    assert start["params.hub.mass"] == params.hub.mass
    assert start["params.hub.inertia[1,2]"] == params.hub.inertia[0][1]
    assert start["params.beams[2].patches[3].d31"] == params.beams[1].patches[2].d31
    assert start["params.beams[1].force_stations[1]"] == params.beams[0].force_stations[0]
    with zipfile.ZipFile(fmu_dir / "rom_plant.fmu") as z:
        assert "resources/flexsat_params.toml" in z.namelist()
        md_root = ET.fromstring(z.read("modelDescription.xml"))
    assert md_root.find("CoSimulation").get("canGetAndSetFMUstate") == "true"


def test_parameter_round_trip_and_bad_value(params):
    flat = flat_parameters.flatten(params)
    assert len({f.name for f in flat}) == len(flat)
    longer = flat_parameters.apply(params, {"params.beams[1].length": 1.5})
    assert longer.beams[0].length == 1.5 and longer.beams[1].length == params.beams[1].length
    with pytest.raises(ParameterError, match="params.beams.1..length"):
        flat_parameters.apply(params, {"params.beams[1].length": -1.0})
    with pytest.raises(ParameterError, match="params.nope"):
        flat_parameters.apply(params, {"params.nope": 1.0})


def test_unit_parser():
    assert base_exponents("N.m.s/rad") == {"kg": 1, "m": 2, "s": -1, "rad": -1}
    assert base_exponents("kg0.5.m") == {"kg": 0.5, "m": 1}
    with pytest.raises(UnitError, match="furlong"):
        base_exponents("furlong/s")


def test_unknown_fmu_name_is_named(tmp_path):
    with pytest.raises(FMUBuildError, match="rom_plnt"):
        build_fmu("rom_plnt", tmp_path)


# --- simulation -----------------------------------------------------------------------------------------------
def test_plant_fmu_alone_in_simulate_fmu_matches_the_block(fmu_dir, params):
    """fmpy.simulate_fmu on the plant FMU with a constant tip force = the in-process ROMPlant, noise-free."""
    result = simulate_fmu(str(fmu_dir / "rom_plant.fmu"), stop_time=0.3, step_size=0.01,
                          start_values={"beam1.force1": 2.0, "noise": False}, output=["beam1.tip_deflection"])
    plant = ROMPlant(params, noise=False)
    u = plant.input_vector({"beam1.force1": 2.0})
    tip = [plant.outputs()[plant.output_names.index("beam1.tip_deflection")]]
    for k in range(30):
        tip.append(plant.step(k * 0.01, 0.01, u)[plant.output_names.index("beam1.tip_deflection")])
    assert result["beam1.tip_deflection"][-1] > 1e-3                   # the force bends the beam
    np.testing.assert_allclose(result["beam1.tip_deflection"], tip, rtol=0, atol=1e-14)


def test_controller_fmu_alone_in_simulate_fmu(fmu_dir):
    """A constant attitude error (q = [cos 0.05, sin 0.05, 0, 0]) gives the PD torque -kp * 2 q_vec on x."""
    q0, q1 = np.cos(0.05), np.sin(0.05)
    result = simulate_fmu(str(fmu_dir / "pd_controller.fmu"), stop_time=0.1, step_size=0.01,
                          start_values={"hub.q0": q0, "hub.q1": q1, "attitude_kp": 1.0},
                          output=["hub.wheel_torque_x", "beam1.pzt1.voltage"])
    np.testing.assert_allclose(result["hub.wheel_torque_x"][1:], -2 * q1, rtol=1e-12)
    assert np.all(result["beam1.pzt1.voltage"] == 0.0)


def test_rollback_restores_the_whole_state(fmu_dir, tmp_path):
    """Step, save, step more, restore, step again: identical outputs (noise generator and ROM state included)."""
    plant = Instance(fmu_dir / "rom_plant.fmu", "plant", tmp=tmp_path)
    plant.set(["beam1.force1"], [10.0])
    dt = 0.01
    for k in range(3):
        plant.slave.doStep(k * dt, dt)
    saved = plant.slave.getFMUstate()
    before = plant.get(plant.outputs)

    def run():
        rows = []
        for k in range(3, 8):
            plant.slave.doStep(k * dt, dt)
            rows.append(plant.get(plant.outputs))
        return np.array(rows)

    first = run()
    assert not np.allclose(first[-1], before)                       # the state did move: the test can fail
    plant.slave.setFMUstate(saved)
    np.testing.assert_array_equal(plant.get(plant.outputs), before)
    np.testing.assert_array_equal(run(), first)
    restored = plant.slave.deSerializeFMUstate(plant.slave.serializeFMUstate(saved))
    plant.slave.setFMUstate(restored)
    np.testing.assert_array_equal(run(), first)
    plant.slave.freeFMUstate(saved)
    plant.close()


# --- plant + controller FMUs in one process ---------------------------------------------------------------
IMPULSE = dict(port="beam1.force1", amplitude=10.0, start=0.1, duration=0.01)   # 10 N for 10 ms at the tip


def fmu_loop(plant: Instance, controller: Instance | None, duration: float, dt: float):
    """A bare fmpy loop, Gauss-Seidel: controller steps on the plant's outputs at t, then the plant steps
    with the controller's new command and the impulse at t. Returns (time, tip deflection of beam1)."""
    impulse = DisturbanceSet([Impulse(**IMPULSE)])
    n = int(round(duration / dt))
    tip = [plant.get(["beam1.tip_deflection"])[0]]
    for k in range(n):
        t = k * dt
        if controller is not None:
            controller.set(controller.inputs, plant.get(controller.inputs))
            controller.slave.doStep(t, dt)          # fmpy raises on a non-OK status
            plant.set(controller.outputs, controller.get(controller.outputs))
        plant.set([IMPULSE["port"]], impulse.vector(t, [IMPULSE["port"]]))
        plant.slave.doStep(t, dt)
        tip.append(plant.get(["beam1.tip_deflection"])[0])
    return np.arange(n + 1) * dt, np.array(tip)


def test_plant_and_controller_fmus_in_one_process_damp_the_impulse(fmu_dir, params, tmp_path):
    """ROM plant FMU + PD FMU stepped together by fmpy = the in-process closed loop, and PD damps the beam."""
    duration, dt, seed = 4.0, 0.01, 3
    plant = Instance(fmu_dir / "rom_plant.fmu", "plant", {"seed": seed}, tmp=tmp_path / "p")
    ctrl = Instance(fmu_dir / "pd_controller.fmu", "ctrl", tmp=tmp_path / "c")
    time, closed = fmu_loop(plant, ctrl, duration, dt)
    plant.close()
    ctrl.close()
    reference = simulate(ROMPlant(params, seed=seed), PDController(params), duration, dt,
                         DisturbanceSet([Impulse(**IMPULSE)]))
    np.testing.assert_allclose(closed, reference.output("beam1.tip_deflection"), rtol=0, atol=1e-12)

    plant = Instance(fmu_dir / "rom_plant.fmu", "plant_open", {"seed": seed}, tmp=tmp_path / "o")
    _, open_loop = fmu_loop(plant, None, duration, dt)
    plant.close()
    late = time > 2.0
    rms = lambda x: float(np.sqrt(np.mean(x[late] ** 2)))
    assert np.max(np.abs(open_loop)) > 1e-3                       # the impulse went in through beam1.force1
    assert rms(closed) < 0.6 * rms(open_loop)                     # PD: about 0.48 on this scenario


def _baseline_blocks():
    from flexsat.controllers.lqg import LQGController
    from flexsat.controllers.ppf import PPFController
    from flexsat.controllers.tuning import PARETO_PD

    return {"ppf_controller": PPFController, "lqg_controller": LQGController,
            "pd_pareto_controller": lambda p: PDController(p, PARETO_PD), "pd_controller": PDController}


@pytest.mark.parametrize("name", ["ppf_controller", "lqg_controller", "pd_pareto_controller", "pd_controller"])
def test_baseline_controller_fmus_with_the_plant_fmu_equal_their_blocks(fmu_dir, params, tmp_path, name):
    """The baselines of the controller comparison (docs/baselines.md) as FMUs with the ROM plant FMU: the
    in-process closed loop of their blocks, to round-off; twice in one process (a new instance after the first
    was freed, as `flexsat compare` does: fmus/pd_options.py says what crashed there)."""
    duration, dt, seed = 1.0, 0.01, 3
    reference = simulate(ROMPlant(params, seed=seed), _baseline_blocks()[name](params), duration, dt,
                         DisturbanceSet([Impulse(**IMPULSE)]))
    for run in range(2):
        plant = Instance(fmu_dir / "rom_plant.fmu", "plant", {"seed": seed}, tmp=tmp_path / f"p{run}")
        ctrl = Instance(fmu_dir / f"{name}.fmu", "ctrl", tmp=tmp_path / f"c{run}")
        _, closed = fmu_loop(plant, ctrl, duration, dt)
        plant.close()
        ctrl.close()
        gc.collect()
        np.testing.assert_allclose(closed, reference.output("beam1.tip_deflection"), rtol=0, atol=1e-12)


# --- command line ----------------------------------------------------------------------------------------------
def test_cli_build_fmus_with_config_and_only(tmp_path, capsys):
    from flexsat.app.cli import main
    from flexsat.core.params import save

    custom = default_params()
    custom.hub.mass = 42.0
    save(custom, tmp_path / "sat.toml")
    assert main(["build-fmus", "--out", str(tmp_path / "out"), "--config", str(tmp_path / "sat.toml"),
                 "--only", "pd_controller"]) == 0
    assert [p.name for p in (tmp_path / "out").iterdir()] == ["pd_controller.fmu"]
    md = read_model_description(str(tmp_path / "out" / "pd_controller.fmu"))
    assert next(float(v.start) for v in md.modelVariables if v.name == "params.hub.mass") == 42.0
    assert main(["build-fmus", "--out", str(tmp_path / "out"), "--only", "nope"]) == 2
    assert "nope" in capsys.readouterr().err
    assert main(["build-fmus", "--out", str(tmp_path / "out"), "--config", str(tmp_path / "missing.toml")]) == 2


def test_fmi_parameter_set_before_initialization_rebuilds_the_block(fmu_dir, params, tmp_path):
    """Doubling E of beam 1 through its FMI parameter = the ROM built with that parameter set."""
    stiff = flat_parameters.apply(params, {"params.beams[1].youngs_modulus": 2 * params.beams[0].youngs_modulus})
    plant = Instance(fmu_dir / "rom_plant.fmu", "stiff", {"params.beams[1].youngs_modulus": 2 * 6.9e10,
                                                          "noise": False}, tmp=tmp_path)
    reference, default = ROMPlant(stiff, noise=False), ROMPlant(params, noise=False)
    u = reference.input_vector({"beam1.force1": 1.0})
    plant.set(["beam1.force1"], [1.0])
    for k in range(20):
        plant.slave.doStep(k * 0.01, 0.01)
        y_ref, y_default = reference.step(k * 0.01, 0.01, u), default.step(k * 0.01, 0.01, u)
    np.testing.assert_allclose(plant.get(reference.output_names), y_ref, rtol=0, atol=1e-14)
    assert not np.allclose(y_ref, y_default)
    with pytest.raises(FMICallException, match="fmi2SetReal"):        # fixed parameters cannot change after initialization
        plant.set(["params.hub.mass"], [10.0])
    plant.close()


def test_invalid_fmi_parameter_fails_initialization(fmu_dir, tmp_path):
    with pytest.raises(FMICallException, match="fmi2ExitInitializationMode"):
        Instance(fmu_dir / "rom_plant.fmu", "bad", {"params.beams[1].length": -1.0}, tmp=tmp_path)


# --- an FMU that pythonfmu did not make (tests/cfmu) ----------------------------------------------------------
def second_order_step(t, gain, u, wn, zeta):
    """Step response of k wn^2 / (s^2 + 2 zeta wn s + wn^2), zeta < 1."""
    wd = wn * np.sqrt(1 - zeta**2)
    return gain * u * (1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / np.sqrt(1 - zeta**2) * np.sin(wd * t)))


def test_c_fmu_validates_and_follows_the_analytic_step_response(c_fmu):
    path = c_fmu()
    assert validate_fmu(str(path)) == []
    wn, zeta, gain = 2 * np.pi * 20, 0.3, 1.5
    result = simulate_fmu(str(path), stop_time=0.2, step_size=1e-3, output=["y"],
                          start_values={"u": 2.0, "gain": gain, "natural_frequency": wn, "damping_ratio": zeta})
    expected = second_order_step(result["time"], gain, 2.0, wn, zeta)
    assert np.max(expected) > 1.3 * gain * 2.0                     # an underdamped overshoot to follow
    np.testing.assert_allclose(result["y"], expected, rtol=0, atol=1e-6)


def test_c_fmu_output_limit(c_fmu):
    result = simulate_fmu(str(c_fmu()), stop_time=0.1, step_size=1e-3, output=["y"],
                          start_values={"u": 2.0, "gain": 100.0, "limit": 150.0})
    assert np.max(result["y"]) == 150.0 and result["y"][-1] == 150.0


def test_c_fmu_features(c_fmu, tmp_path):
    """The behaviours the master must survive, each switched on by a build flag."""
    strict = Instance(c_fmu(), "strict", tmp=tmp_path / "a")
    strict.set(["u"], [1.0])
    strict.slave.doStep(0.0, 1e-3)
    strict.slave.doStep(1e-3, 2e-3)                               # variable step: accepted
    with pytest.raises(FMICallException, match="fmi2DoStep"):
        strict.slave.doStep(0.5, 1e-3)                            # time discontinuity: rejected
    saved = strict.slave.getFMUstate()
    y_then = strict.get(["y"])
    strict.slave.doStep(3e-3, 1e-3)
    strict.slave.setFMUstate(saved)                               # rollback restores time and filter state
    np.testing.assert_array_equal(strict.get(["y"]), y_then)
    strict.slave.doStep(3e-3, 1e-3)
    strict.close()

    md = read_model_description(str(c_fmu(fixed_step=True, state=False, outputs_after_first_step=True)))
    assert md.coSimulation.canHandleVariableCommunicationStepSize is False
    assert md.coSimulation.canGetAndSetFMUstate is False
    picky = Instance(c_fmu(fixed_step=True, state=False, outputs_after_first_step=True), "picky",
                     tmp=tmp_path / "b")
    assert np.isnan(picky.get(["y"])[0])                          # no output before the first step
    picky.set(["u"], [1.0])
    picky.slave.doStep(0.0, 1e-3)
    assert np.isfinite(picky.get(["y"])[0])
    with pytest.raises(FMICallException, match="fmi2DoStep"):
        picky.slave.doStep(1e-3, 2e-3)                            # fixed step: a new size is rejected
    with pytest.raises(FMICallException, match="fmi2GetFMUstate"):
        picky.slave.getFMUstate()
    picky.close()


def test_c_fmu_coupled_with_our_fmus(fmu_dir, c_fmu, params, tmp_path):
    """PD FMU -> C amplifier on beam1.pzt1 -> ROM plant FMU, one process: the loop still damps the impulse."""
    duration, dt, seed = 3.0, 0.01, 3
    plant = Instance(fmu_dir / "rom_plant.fmu", "plant", {"seed": seed}, tmp=tmp_path / "p")
    ctrl = Instance(fmu_dir / "pd_controller.fmu", "ctrl", tmp=tmp_path / "c")
    amp = Instance(c_fmu(), "amp", tmp=tmp_path / "a")
    impulse = DisturbanceSet([Impulse(**IMPULSE)])
    direct = [n for n in ctrl.outputs if n != "beam1.pzt1.voltage"]
    tip, amplified = [], []
    for k in range(int(round(duration / dt))):
        t = k * dt
        ctrl.set(ctrl.inputs, plant.get(ctrl.inputs))
        ctrl.slave.doStep(t, dt)
        amp.set(["u"], ctrl.get(["beam1.pzt1.voltage"]))
        amp.slave.doStep(t, dt)
        plant.set(direct, ctrl.get(direct))
        plant.set(["beam1.pzt1.voltage"], amp.get(["y"]))
        plant.set([IMPULSE["port"]], impulse.vector(t, [IMPULSE["port"]]))
        plant.slave.doStep(t, dt)
        tip.append(plant.get(["beam1.tip_deflection"])[0])
        amplified.append(amp.get(["y"])[0])
    for inst in (plant, ctrl, amp):
        inst.close()
    open_loop = simulate(ROMPlant(params, seed=seed), None, duration, dt, impulse).output("beam1.tip_deflection")
    late = np.arange(1, len(tip) + 1) * dt > 1.5
    assert np.max(np.abs(amplified)) > 1.0                        # the amplifier carried the command
    assert np.sqrt(np.mean(np.array(tip)[late] ** 2)) < 0.7 * np.sqrt(np.mean(open_loop[1:][late] ** 2))


def test_failed_fmi_call_keeps_python_references_balanced(fmu_dir, tmp_path):
    """pythonfmu 0.7.0 releases the slave's references twice after a raised exception (fmus/adapter.py,
    _hold_references). After a failed call and fmi2FreeInstance the slave instance must be released like after
    a clean cycle (collected by the next gc); an unbalanced count leaves it in a corrupt state that crashes the
    host at a later garbage collection."""
    import gc

    def live_slaves() -> int:
        gc.collect()
        return sum(type(o).__name__ == "FlexsatRomPlant" for o in gc.get_objects())

    baseline = live_slaves()
    for k, fail in enumerate([False, True]):
        plant = Instance(fmu_dir / "rom_plant.fmu", f"refs{k}", tmp=tmp_path / f"r{k}")
        assert live_slaves() == baseline + 1
        if fail:
            with pytest.raises(FMICallException, match="fmi2SetReal"):
                plant.set(["params.hub.mass"], [1.0])
        plant.close()
        assert live_slaves() == baseline
