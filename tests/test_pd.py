"""PD baseline in closed loop with the ROM."""
import numpy as np

from flexsat.controllers.closed_loop import simulate
from flexsat.controllers.pd import PDController
from flexsat.core.params import default_params
from flexsat.plant.rom_plant import ROMPlant


def tip_response(controller, params, duration=12.0):
    rom = ROMPlant(params, seed=2).model
    x0 = rom.initial_state(modal=np.r_[0.02, 0.0, 0.0, 0.0, 0.0, 0.0])   # 1st mode of beam1 deflected
    plant = ROMPlant(params, initial_state=x0, seed=2)
    return simulate(plant, controller, duration, 0.01)


def decay_time(tr, fraction=0.2):
    """Time after which the tip envelope stays below `fraction` of its initial value."""
    tip = np.abs(tr.output("beam1.tip_deflection"))
    above = np.nonzero(tip > fraction * tip[0])[0]
    return tr.time[above[-1]]


def test_pd_damps_an_initial_tip_deflection_faster_than_open_loop():
    p = default_params()
    open_loop = tip_response(None, p)
    closed = tip_response(PDController(p), p)
    assert decay_time(closed) < 0.5 * decay_time(open_loop)
    assert np.sqrt(np.mean(closed.output("beam1.tip_deflection") ** 2)) < 0.6 * np.sqrt(
        np.mean(open_loop.output("beam1.tip_deflection") ** 2))


def test_pd_commands_respect_the_limits_and_hold_attitude():
    p = default_params()
    ctrl = PDController(p)
    tr = tip_response(ctrl, p)
    assert np.all(tr.commands <= ctrl.command_max + 1e-12) and np.all(tr.commands >= ctrl.command_min - 1e-12)
    # The wheels bring the hub rate excited by the beam's recoil back towards zero.
    assert abs(tr.output("hub.rate_x")[-1]) < 0.2 * np.abs(tr.output("hub.rate_x")).max()


def test_pd_state_round_trip_reproduces_commands(params):
    ctrl = PDController(params)
    rng = np.random.default_rng(0)
    ys = rng.normal(size=(5, len(ctrl.input_names)))
    for y in ys[:2]:
        ctrl.step(0.0, 0.01, y)
    saved = ctrl.get_state()
    first = [ctrl.step(0.0, 0.01, y).copy() for y in ys[2:]]
    ctrl.set_state(saved)
    again = [ctrl.step(0.0, 0.01, y).copy() for y in ys[2:]]
    assert np.array_equal(np.array(first), np.array(again))
