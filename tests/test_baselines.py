"""The engineers' baselines of the controller comparison (docs/baselines.md): PPF per patch, LQG on the ROM and the
PD tuned on its effort (the Pareto front of RMS tip against RMS voltage within a saturation limit).

Measured (10 N x 0.01 s impulse at beam 1's tip, 4 s, nominal planar truth, sensor noise, seed 1): open loop
8.70 mm RMS tip; PPF 4.72 mm (-46 %, 18.5 % of samples at a bound); LQG 4.58 mm (-47 %, 4 %); Pareto PD 5.76 mm
(7.5 %); the swept-best PD 5.80 mm (97.5 %).
"""
import numpy as np
import pytest

from flexsat.controllers.closed_loop import simulate
from flexsat.controllers.lqg import LQGController
from flexsat.controllers.pd import PDController
from flexsat.controllers.ppf import PPFController, ppf_design
from flexsat.controllers.tuning import (PARETO_PD, PARETO_SATURATION_LIMIT, impulse_disturbance, pareto_choice,
                                        pareto_front, pd_effort_sweep, tip_rms)
from flexsat.core import metrics
from flexsat.core.params import default_params
from flexsat.plant.rom import CoupledROM

DT = 0.01


@pytest.fixture(scope="module")
def params():
    return default_params()


def _filter_phase_and_gain(ctrl: PPFController, mode: int, f_hz: float) -> tuple[float, float]:
    """Phase [deg] and gain of the running controller's mode-`mode` filter, xi / s, for a sine of f_hz on every
    sensor, by least squares on the steady state (the first 10 s dropped)."""
    ctrl.reset()
    t = np.arange(int(round(20.0 / DT))) * DT
    xi = np.array([ctrl.filter_outputs(np.full(ctrl.n_pzt, np.sin(2 * np.pi * f_hz * tk)))[mode, 0] for tk in t])
    keep = t >= 10.0
    basis = np.column_stack([np.sin(2 * np.pi * f_hz * t[keep]), np.cos(2 * np.pi * f_hz * t[keep])])
    a, b = np.linalg.lstsq(basis, xi[keep], rcond=None)[0]
    return float(np.degrees(np.arctan2(b, a))), float(np.hypot(a, b))


def test_ppf_filters_are_tuned_to_the_rom_modes(params):
    """Each running filter lags its input by 90 deg with gain 1 / (2 zeta_f) at the ROM's own free-floating mode
    frequency (its eigen-analysis, not a number in the controller); a PPF tuned on a ROM 20 % softer misses them."""
    rom_hz = CoupledROM(params).natural_frequencies()[:2]
    ctrl = PPFController(params)
    np.testing.assert_allclose(ctrl.design.frequencies_hz, rom_hz, rtol=1e-12)
    for mode, f in enumerate(rom_hz):
        phase, gain = _filter_phase_and_gain(ctrl, mode, f)
        assert abs(phase + 90.0) < 0.5, (mode, f, phase)
        assert gain == pytest.approx(1 / (2 * ctrl.design.damping), rel=5e-3)
    soft = PPFController(params, design_model=CoupledROM(params.with_beam_stiffness(0.8)))
    phase, _ = _filter_phase_and_gain(soft, 0, rom_hz[0])
    assert abs(phase + 90.0) > 5.0, phase


def test_ppf_gains_follow_the_static_stability_condition(params):
    """The static loop gain of every collocated pair, G_jj(0) sum_i g_ij, is the margin kappa < 1; G_jj(0) is the
    closed-form static sensor response of plant/pzt.py."""
    from flexsat.plant import pzt

    design = ppf_design(CoupledROM(params))
    for k, (i, _, patch) in enumerate(params.patches()):
        assert design.static_gain[k] == pytest.approx(pzt.static_sensor_response(params.beams[i], patch, patch),
                                                      rel=1e-6)
    np.testing.assert_allclose(design.static_gain * design.gains.sum(axis=0), 0.5, rtol=1e-12)


def _truth_run(params, controller, duration=4.0):
    from flexsat.plant.truth import TruthPlant

    return simulate(TruthPlant(params, seed=1), controller, duration, DT, impulse_disturbance(params, 10.0))


@pytest.fixture(scope="module")
def open_loop_truth(params):
    return tip_rms(_truth_run(params, None), params)


@pytest.mark.parametrize("make, min_reduction", [(PPFController, 40.0), (LQGController, 40.0)], ids=["ppf", "lqg"])
def test_baseline_damps_the_nominal_truth_within_the_bounds(params, open_loop_truth, make, min_reduction):
    """Measured: PPF -46 %, LQG -47 % RMS tip against open loop (8.70 mm) on the nominal truth; every voltage
    within +-100 V."""
    controller = make(params)
    tr = _truth_run(params, controller)
    reduction = metrics.reduction_percent(tip_rms(tr, params), open_loop_truth)
    lower, upper = params.voltage_bounds()
    voltages = tr.commands[:-1, :params.n_patches]
    assert reduction >= min_reduction, reduction
    assert np.all(voltages >= lower) and np.all(voltages <= upper)
    assert metrics.saturation_fraction(voltages, lower, upper) < 0.5      # a linear law, not bang-bang


def test_lqg_is_the_unconstrained_limit_of_the_nmpc(params):
    """Without bounds the NMPC with its DARE terminal cost and no input-rate weight is the LQR on the same stage
    cost: with the rate weight zero the LQG's gain equals the NMPC's fallback gain (the same DARE)."""
    from dataclasses import replace

    from flexsat.controllers.nmpc import NMPCController, NMPCSettings, NMPCWeights

    weights = replace(NMPCWeights(), pzt_rate=0.0, wheel_rate=0.0)
    lqg = LQGController(params, weights)
    nmpc = NMPCController(params, NMPCSettings(weights=weights))
    n_z = lqg.model.n_z
    np.testing.assert_allclose(lqg.gain[:, :n_z], nmpc.lqr_gain, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(lqg.gain[:, n_z:], 0.0, atol=1e-9)


def test_pareto_pd_is_the_documented_choice_within_its_saturation_limit(params):
    """The sweep re-run: PARETO_PD is still the lowest RMS tip on the front with at most 10 % of the samples at a
    bound, it is on the front, and it stays within the limit on the nominal truth too."""
    points = pd_effort_sweep(params)
    choice = pareto_choice(points)
    assert choice.gains == PARETO_PD
    assert choice in pareto_front(points)
    assert choice.saturation_fraction <= PARETO_SATURATION_LIMIT
    # the limit binds: a point of the front with a lower RMS tip breaks it
    assert any(p.rms_tip_m < choice.rms_tip_m and p.saturation_fraction > PARETO_SATURATION_LIMIT
               for p in pareto_front(points))
    tr = _truth_run(params, PDController(params, PARETO_PD))
    lower, upper = params.voltage_bounds()
    assert metrics.saturation_fraction(tr.commands[:-1, :params.n_patches], lower, upper) <= PARETO_SATURATION_LIMIT
