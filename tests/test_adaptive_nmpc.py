"""The NMPC with an online-identified design model (controllers/adaptive_nmpc.py): frozen it is the nominal NMPC;
adaptive it identifies a softer plant and damps it better than its frozen self, recovers the damping the nominal
design loses far outside its set, holds on the nominal plant, and does not act on a candidate whose own NMPC the
design-time check rejected."""
import numpy as np
import pytest

from flexsat.app.validation_config import ValidationConfig
from flexsat.controllers.adaptive_nmpc import DESIGN_FILE, AdaptationSettings, AdaptiveNMPC, load_design
from flexsat.controllers.closed_loop import closed_loop_tips, paper_disturbances, simulate
from flexsat.controllers.estimator import KalmanEstimator
from flexsat.controllers.nmpc import NMPCController
from flexsat.core import metrics
from flexsat.core.params import default_params
from flexsat.cosim.resolve import cached_fmu
from flexsat.plant.rom_plant import ROMPlant
from test_fmus import Instance

PARAMS = default_params()


@pytest.fixture(scope="module")
def adaptive_fmu():
    """The adaptive_nmpc_controller FMU from the FMU cache, built after its design step (the design-time check of
    the default bank, accepted_candidates, about 10-40 s), shared with the FMU isolation and requirement tests."""
    return cached_fmu("adaptive_nmpc_controller", PARAMS)


@pytest.fixture(scope="module")
def accepted(adaptive_fmu):
    """The design-time check's verdicts (accepted_candidates), from the FMU's design file."""
    return load_design(adaptive_fmu.design_dir / DESIGN_FILE).accepted


@pytest.fixture(scope="module")
def narx_identifier():
    """The NARX-NND's family as the identifier, on the design `flexsat demo` uses (the FMU cache's, trained once
    per machine and shared with tests/test_c_narx.py)."""
    from flexsat.controllers.narx.identifier import NARXFamilyIdentifier

    design = cached_fmu("narx_controller", PARAMS, ValidationConfig().seed).design_dir
    return NARXFamilyIdentifier.factory(design / "narx_model.pt", design / "narx_nnd.pt")


def adaptive(accepted, enabled=True, identifier=None):
    return AdaptiveNMPC(PARAMS, adaptation=AdaptationSettings(accepted=accepted, enabled=enabled),
                        identifier=identifier)


def late_rms(controller, stiffness, duration):
    """RMS tip [m], worst beam, over the second half of the paper's disturbances on the ROM with stiffness x
    `stiffness` (realisation 0 of docs/narx.md: vibration seeds 11, 12, noise seed 1)."""
    tips = closed_loop_tips(PARAMS.with_beam_stiffness(stiffness), controller, duration)
    return metrics.tip_rms(tips[len(tips) // 2:])


def commands(controller, stiffness, duration):
    plant = ROMPlant(PARAMS.with_beam_stiffness(stiffness), max_step=0.01, seed=1)
    return simulate(plant, controller, duration, 0.01, paper_disturbances(duration)).commands


def test_the_design_check_accepts_the_softer_candidates_and_rejects_the_stiffer(accepted):
    # Measured (bench/nmpc_design_mismatch.py): a design model softer than the plant damps it better, the matched
    # stiffer one worse than the nominal design; the check sees this on each candidate's own ROM.
    assert 1.0 in accepted
    assert {0.5, 0.75} <= set(accepted)
    assert 1.25 not in accepted


def test_frozen_it_is_the_nominal_nmpc():
    frozen = commands(AdaptiveNMPC(PARAMS, adaptation=AdaptationSettings(enabled=False)), 0.8, 3.0)
    nominal = commands(NMPCController(PARAMS), 0.8, 3.0)
    np.testing.assert_array_equal(frozen, nominal)


def test_it_identifies_the_softer_plant_and_damps_it_better_than_its_frozen_self(accepted):
    # Issue 16's test: the ROM with beam stiffness x0.8, 30 s, late window after the adaptation period. Measured:
    # late RMS 5.79 mm against 6.12 mm frozen (0.946; 0.941-0.979 over four realisations, docs/narx.md).
    ctrl = adaptive(accepted)
    adapted = late_rms(ctrl, 0.8, 30.0)
    frozen = late_rms(adaptive(accepted, enabled=False), 0.8, 30.0)
    assert ctrl.switches and ctrl.switches[0][0] <= 3.0
    assert all(factor < 1.0 for _, factor in ctrl.switches)
    assert adapted < 0.97 * frozen


def test_with_the_narx_nnd_as_identifier_it_damps_the_softer_plant_better_and_holds_on_the_nominal(
        accepted, narx_identifier):
    # The combined NMPC and deep learning: the NARX-NND's family adaptation names the plant, the NMPC acts.
    # Measured (docs/narx.md): x0.8, realisation 0, late RMS 6.00 mm against 6.12 mm frozen (0.980; 0.949-0.986
    # over four realisations); on the nominal plant alpha never moves.
    ctrl = adaptive(accepted, identifier=narx_identifier)
    adapted = late_rms(ctrl, 0.8, 30.0)
    assert ctrl.switches and all(factor < 1.0 for _, factor in ctrl.switches)
    assert adapted < 0.99 * late_rms(adaptive(accepted, enabled=False), 0.8, 30.0)
    nominal = adaptive(accepted, identifier=narx_identifier)
    np.testing.assert_array_equal(commands(nominal, 1.0, 10.0), commands(adaptive(accepted, enabled=False), 1.0, 10.0))
    assert nominal.switches == []


def test_far_outside_the_nominal_set_it_recovers_the_damping(accepted):
    # Beam stiffness x0.5: the nominal NMPC damps poorly (17.8 mm late against 8.8 mm with the right model).
    ctrl = adaptive(accepted)
    adapted = late_rms(ctrl, 0.5, 20.0)
    frozen = late_rms(adaptive(accepted, enabled=False), 0.5, 20.0)
    assert ctrl.active_factor == 0.5 and ctrl.acting_factor == 0.5
    assert adapted < 0.7 * frozen


def test_on_the_nominal_plant_it_holds(accepted):
    ctrl = adaptive(accepted)
    np.testing.assert_array_equal(commands(ctrl, 1.0, 10.0), commands(adaptive(accepted, enabled=False), 1.0, 10.0))
    assert ctrl.switches == []


def test_a_rejected_candidate_is_identified_but_the_nominal_nmpc_acts(accepted):
    ctrl = adaptive(accepted)
    u = commands(ctrl, 1.25, 5.0)
    assert ctrl.active_factor == 1.25 and ctrl.acting_factor == 1.0
    np.testing.assert_array_equal(u, commands(adaptive(accepted, enabled=False), 1.25, 5.0))


def test_state_round_trip_replays_the_commands(accepted):
    ctrl = adaptive(accepted)
    plant = ROMPlant(PARAMS.with_beam_stiffness(0.5), max_step=0.01, seed=1)
    dist = paper_disturbances(4.0)
    simulate(plant, ctrl, 2.5, 0.01, dist)                 # past the first switch (at 2 s)
    assert ctrl.switches
    saved, y = ctrl.get_state(), plant.outputs()[[plant.output_names.index(n) for n in ctrl.input_names]]
    first = [ctrl.step(2.5 + 0.01 * k, 0.01, y).copy() for k in range(20)]
    ctrl.set_state(saved)
    again = [ctrl.step(2.5 + 0.01 * k, 0.01, y).copy() for k in range(20)]
    np.testing.assert_array_equal(first, again)


@pytest.mark.parametrize("native_step", [True, False])
def test_continue_from_takes_the_filters_view_on_either_path(native_step):
    # The hand-over: an NMPC that goes on from a filter's prior commands as one whose own filter had that prior.
    nmpc = NMPCController(PARAMS, native_step=native_step)
    reference = NMPCController(PARAMS, native_step=False)
    filt = KalmanEstimator(reference.model, reference.settings.estimator)
    filt.z = np.linspace(-0.5, 0.5, reference.model.n_z)
    state = filt.get_state()
    command = np.r_[np.full(PARAMS.n_patches, 20.0), np.zeros(3)]
    nmpc.continue_from(state, command)
    reference.estimator.set_state(state)
    reference._command = command.copy()
    y = np.r_[np.zeros(PARAMS.n_patches), 1.0, 0.0, 0.0, 0.0, np.zeros(3)]
    for k in range(5):
        np.testing.assert_allclose(nmpc.step(0.01 * k, 0.01, y), reference.step(0.01 * k, 0.01, y),
                                   atol=1e-9 * 100.0)


@pytest.mark.parametrize("field, value", [("candidates", (0.5, -1.0)), ("nominal", 0.9), ("memory", 0.0),
                                          ("switch_margin", -1.0), ("check_realizations", 0),
                                          ("accepted", (2.0,))])
def test_bad_settings_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        AdaptationSettings(**{field: value}).check()


def test_the_fmu_gives_the_in_process_commands_through_a_switch(adaptive_fmu, tmp_path):
    """adaptive_nmpc_controller (fmus/adaptive_nmpc_fmu.py, its design file from the FMU cache's design step)
    against the in-process controller on the same design, on the x0.5 ROM: the same commands through the change of
    design model at 2 s; its design file read back."""
    entry = adaptive_fmu
    adaptation = load_design(entry.design_dir / DESIGN_FILE)
    assert 1.0 in adaptation.accepted and 0.5 in adaptation.accepted
    fmu = Instance(entry.path, "adaptive", tmp=tmp_path / "fmu")
    reference = AdaptiveNMPC(PARAMS, adaptation=adaptation)
    first, second = [], []

    class Both:
        """The FMU and the in-process controller on the same measurements; the in-process commands act."""
        input_names, output_names = reference.input_names, reference.output_names

        def step(self, t, dt, y):
            fmu.set(fmu.inputs, y[[reference.input_names.index(n) for n in fmu.inputs]])
            fmu.slave.doStep(t, dt)
            first.append(fmu.get(reference.output_names))
            second.append(reference.step(t, dt, y).copy())
            return second[-1]

    simulate(ROMPlant(PARAMS.with_beam_stiffness(0.5), max_step=0.01, seed=1), Both(), 2.5, 0.01,
             paper_disturbances(3.0))
    fmu.close()
    assert reference.switches and reference.switches[0][0] == pytest.approx(2.0)
    np.testing.assert_allclose(first, second, rtol=0, atol=1e-12)


def test_a_malformed_design_file_is_refused_by_name(tmp_path):
    path = tmp_path / DESIGN_FILE
    path.write_text('{"candidates": [0.5, 1.0]}')
    with pytest.raises(ValueError, match=str(path)):
        load_design(path)
    path.write_text('{"candidates": [0.5, 1.0], "accepted": [0.7]}')
    with pytest.raises(ValueError, match="accepted"):
        load_design(path)
