"""The Exudyn truth plant against beam theory, conservation laws, closed forms and the ROM."""
import dataclasses
import json

import numpy as np
import pytest

from flexsat.app.cli import main
from flexsat.core.metrics import nrmse
from flexsat.plant import pzt, truth_pzt
from flexsat.plant.modes import cantilever_frequencies
from flexsat.core.params import default_params
from flexsat.plant.rom import CoupledROM
from flexsat.plant.rom_plant import ROMPlant
from flexsat.plant.truth import TruthPlant, truth_frequencies
from flexsat.plant.truth_build import PlanarConfigurationError
from flexsat.plant.truth_mesh import DEFAULT_ELEMENTS, node_stations
from tests.conftest import REDUCED, beam_rotary_inertia


def undamped(params):
    for b in params.beams:
        b.damping_ratio = 0.0
    return params


def diagonal_inertia(params):
    """Table I without products of inertia: the planar model represents this hub exactly."""
    params.hub.inertia = np.diag(np.diag(np.asarray(params.hub.inertia))).tolist()
    return params


def run(plant, inputs_at, steps, dt=0.01):
    """Outputs after each step; inputs_at(k) -> dict of port values for step k."""
    return np.array([plant.step(k * dt, dt, plant.input_vector(inputs_at(k))) for k in range(steps)])


def impulse_nrmse(params, amplitude, steps, names):
    """NRMSE of truth against ROM outputs for a 10 ms tip pulse `amplitude` [N] on beam 1 at t = 0.1 s."""
    truth, rom = TruthPlant(params, noise=False), ROMPlant(params, noise=False)
    pulse = lambda k: {"beam1.force1": amplitude if k == 10 else 0.0}  # noqa: E731
    yt, yr = run(truth, pulse, steps), run(rom, pulse, steps)
    cols = [truth.output_names.index(n) for n in names]
    return {n: nrmse(yr[:, c], yt[:, c]) for n, c in zip(names, cols)}


# --- mesh ----------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("elements", [4, 7, DEFAULT_ELEMENTS, 32])
def test_nodes_fall_on_patch_edges_and_force_stations(params, elements):
    stations = node_stations(params.beams[0], elements)
    for y in (0.0, 0.1, 0.2, 0.5, 0.6, 0.9, 1.0):
        assert np.min(np.abs(stations - y)) < 1e-12
    assert np.all(np.diff(stations) > 0)


# --- frequencies ---------------------------------------------------------------------------------------------
def test_clamped_frequencies_converge_to_euler_bernoulli(params):
    params = params.bare()                    # uniform beams: Euler-Bernoulli's closed form applies
    b = params.beams[0]
    exact = cantilever_frequencies(3, b.length, b.bending_stiffness, b.mass_per_length) / (2 * np.pi)
    errors = []
    for n in (2, 5, DEFAULT_ELEMENTS):
        f = truth_frequencies(params, clamped=True, elements_per_beam=n)[::2]   # two identical beams
        errors.append(np.abs(f / exact - 1))
    errors = np.array(errors)
    assert np.all(np.diff(errors[:, 1:], axis=0) < 0), errors      # modes 2, 3 converge monotonically
    assert errors[-1].max() < 1e-3, errors[-1]                        # < 0.1 % at the default mesh


def test_free_hub_frequencies_agree_with_rom():
    params = diagonal_inertia(default_params())
    truth = truth_frequencies(params)
    rom = CoupledROM(params).natural_frequencies()
    # Both have hub translation and rotation; the ROM's 3-mode truncation is the difference (< 0.05 %).
    np.testing.assert_allclose(truth, rom, rtol=5e-4)
    clamped = truth_frequencies(params, clamped=True)
    assert truth[1] > 1.5 * clamped[1]        # the rotation-coupled first mode stiffens strongly (2.50 Hz)


def test_cli_modes_truth_prints_frequencies(capsys):
    assert main(["modes", "--plant", "truth", "--clamped", "--bare", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["plant"] == "truth" and out["bare"] and abs(out["frequencies_hz"][0] - 1.6333) < 1e-3
    assert main(["modes", "--plant", "truth", "--clamped", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)          # patches in: -0.74 % on the first clamped mode
    assert not out["bare"] and out["frequencies_hz"][0] / 1.6333 - 1 == pytest.approx(-0.0074, abs=2e-4)


def test_free_and_clamped_frequencies_with_patches_agree_with_rom_and_drop_as_measured():
    """Patches in both models (composite sections): the ROM's stepped-beam modes and the truth agree to 0.2 % on
    the first six free and three clamped modes (measured 0.023 %), and the clamped modes sit -0.74 / -1.42 /
    -2.10 % below the bare beam's (physics.md, an independent FE model)."""
    params = diagonal_inertia(default_params())
    for clamped in (True, False):
        truth = truth_frequencies(params, clamped=clamped)
        rom = CoupledROM(params).natural_frequencies(clamped=clamped)
        np.testing.assert_allclose(truth, rom, rtol=2e-3)
        assert np.max(np.abs(truth / rom - 1)) < 5e-4
    shift = truth_frequencies(params, clamped=True)[::2] / truth_frequencies(params.bare(), clamped=True)[::2] - 1
    np.testing.assert_allclose(shift, [-0.0074, -0.0142, -0.0210], atol=1e-4)



def test_stepped_beam_frequencies_converge_with_the_element_count():
    """Clamped, patches in: the truth's first five modes of beam 1 converge as O(h^4) (cubic Hermite) to the
    stepped beam's frequencies of an independent discretisation (the ROM's finite elements at 400 elements,
    plant/modes.py): measured errors at 10 / 20 / 40 elements 2.4e-4 / 1.5e-5 / 9.6e-7 on f3, 2.4e-3 / 1.6e-4 /
    1.0e-5 on f5, from above, ratio 15-16 per halving (bound 12-20); the default mesh within 0.03 % on f1..f3."""
    from flexsat.plant.modes import SteppedBeamModes, beam_modes
    params = default_params()
    b = params.beams[0]
    reference = SteppedBeamModes(5, beam_modes(b, 1).spans, 400).omega / (2 * np.pi)
    errors = np.array([truth_frequencies(params, clamped=True, elements_per_beam=n, count=10)[::2] / reference - 1
                       for n in (10, 20, 40)])
    assert np.all(errors[:, 1:] > 0), errors
    ratios = errors[:-1, 1:] / errors[1:, 1:]
    assert np.all((12 < ratios) & (ratios < 20)), ratios
    assert np.max(errors[0, :3]) < 3e-4, errors[0]

# --- ports and state -----------------------------------------------------------------------------------------
def test_ports_match_rom_plant(params):
    truth, rom = TruthPlant(params), ROMPlant(params)
    assert truth.input_names == rom.input_names and truth.output_names == rom.output_names
    assert truth.input_units == rom.input_units and truth.output_units == rom.output_units


def test_get_set_state_rolls_back_exactly(params):
    plant = TruthPlant(params, seed=3)
    run(plant, lambda k: {"beam1.force1": 5.0, "beam2.pzt1.voltage": 50.0}, 5)
    saved = plant.get_state()
    first = [plant.step((5 + k) * 0.01, 0.01, plant.input_vector({"hub.wheel_torque_x": 0.1})) for k in range(5)]
    plant.set_state(saved)
    again = [plant.step((5 + k) * 0.01, 0.01, plant.input_vector({"hub.wheel_torque_x": 0.1})) for k in range(5)]
    np.testing.assert_array_equal(np.array(first), np.array(again))     # noise, solver, wheels all restored
    plant.reset(3)
    y0 = run(plant, lambda k: {"beam1.force1": 5.0}, 3)
    plant.reset(3)
    np.testing.assert_array_equal(y0, run(plant, lambda k: {"beam1.force1": 5.0}, 3))


def test_out_of_plane_beam_is_rejected(params):
    params.beams[1] = dataclasses.replace(params.beams[1], deflection=[1.0, 0.0, 0.0])
    with pytest.raises(PlanarConfigurationError, match=r"beams\[1\]\.deflection"):
        TruthPlant(params)


def test_hermite_interpolation_reproduces_a_cubic_and_its_derivatives():
    """The cubic Hermite interpolation of nodal (r, r') (plant/truth_kinematics.py, the ANCF cable's) is exact for
    a cubic centre line, with its slope and curvature matrices (the strain energy's r', r'')."""
    from flexsat.plant.truth_kinematics import BeamInterpolation
    it = BeamInterpolation(np.array([0.0, 0.1, 0.35, 0.6, 1.0]))
    f = [lambda y: 0.3 * y**3 - 0.2 * y**2 + y, lambda y: 0.9 * y**2 - 0.4 * y + 1.0, lambda y: 1.8 * y - 0.4]
    w = [lambda y: 2 * y - y**3, lambda y: 2 - 3 * y**2, lambda y: -6 * y]
    nodal = np.column_stack([np.ravel(np.column_stack([g[0](it.stations), g[1](it.stations)])) for g in (f, w)])
    for M, k in ((it.matrix, 0), (it.slope_matrix, 1), (it.curvature_matrix, 2)):
        np.testing.assert_allclose(M @ nodal, np.column_stack([f[k](it.y), w[k](it.y)]), atol=1e-12)


# --- conservation --------------------------------------------------------------------------------------------
def test_angular_momentum_held_without_external_torque(params):
    """Spinning hub, PZT voltages and wheel torque (internal exchanges): H incl. wheels held.

    Band: 2e-5 |H0| over 1 s (generalized-alpha's numerical dissipation at spectral radius 0.9) plus
    max|tau_w| h / 2 (a held torque enters the integrator half a 1 ms step late after each change).
    """
    plant = TruthPlant(params, noise=False, initial_rate=0.05)
    H0 = plant.angular_momentum()
    H = []
    for k in range(100):
        plant.step(k * 0.01, 0.01, plant.input_vector({"beam1.pzt1.voltage": 100.0, "beam2.pzt2.voltage": -80.0,
                                                       "hub.wheel_torque_x": 0.05 * np.sin(k / 10)}))
        H.append(plant.angular_momentum())
    J_beams = sum(beam_rotary_inertia(b) for b in params.beams)    # patches' mass in
    assert H0 == pytest.approx(0.05 * (plant.model.hub_inertia + J_beams), rel=1e-9)
    band = 2e-5 * abs(H0) + 0.5 * 0.05 * plant.time_step
    assert np.max(np.abs(np.array(H) - H0)) < band, np.max(np.abs(np.array(H) - H0))


def free_spin_and_pulse(energy, momentum, advance, force=2.0, spin=0.05):
    """E [J] and H [N m s] of a satellite spinning at `spin` [rad/s] about the plane normal, at t = 0 and every
    0.1 s after a `force` [N] x 10 ms pulse at beam 1's tip at t = 0.1 s, up to 1 s; advance(duration, force)."""
    E, H = [energy()], [momentum()]
    advance(0.1, 0.0)
    advance(0.01, force)
    advance(0.09, 0.0)
    for _ in range(8):
        E.append(energy())
        H.append(momentum())
        advance(0.1, 0.0)
    E.append(energy())
    H.append(momentum())
    return np.array(E), np.array(H)


def test_energy_and_angular_momentum_held_with_the_patches_in_truth_and_rom():
    """Patches in the structure, damping off, no input: the satellite spins at 0.05 rad/s about the plane normal,
    a 2 N x 10 ms pulse hits beam 1's tip at t = 0.1 s, then it is free to 1 s. Truth (planar, 10 elements) and
    ROM (12 modes per beam, so that the pulse's energy is carried: 3 modes hold 5 % less):
    - at t = 0 E = J w^2 / 2 and H = J w with J from the raw parameters, patches' mass in (to 1e-12; without it J
      is 5.0 % smaller);
    - after the pulse E and H are held (max - min over 0.2..1 s, every 0.1 s, over the mean): measured truth
      8.6e-7 / 8.8e-8 (generalized-alpha at spectral radius 1; at the default 0.9 the upper modes lose 0.2 % of E
      in 0.9 s), ROM 1.2e-7 / 7.8e-8 (ETDRK4): bounds 1e-5 / 1e-6 (truth), 2e-6 / 2e-6 (ROM);
    - the pulse's angular impulse F tau (r + L) = 0.025 N m s reaches both (measured 1.2e-7, bound 1e-5);
    - what would break it: the truth's energy read with the bare sections on the same states (the patches' mass
      and stiffness dropped from the elements and not from the readout, or the reverse) spreads by 4.2 %
      (measured; must exceed 1e-3); the energy the pulse brings in agrees between ROM and truth to 0.54 % (bound
      1.5 %), while a ROM without the patches' mass and stiffness is 9.3 % off (must exceed 5 %)."""
    params = diagonal_inertia(undamped(default_params(n_modes=12)))
    spin, force, tau = 0.05, 2.0, 0.01
    J = params.hub.inertia[0][0] + sum(beam_rotary_inertia(b) for b in params.beams)   # raw parameters
    truth = TruthPlant(params, noise=False, spectral_radius=1.0, initial_rate=spin)
    sd, k_force = truth.model.mbs.systemData, truth.input_names.index("beam1.force1")
    bare_model = TruthPlant(params.bare(), noise=False).model          # same mesh, bare sections
    bare_energy = []

    def truth_energy():
        bare_energy.append(bare_model.energy(sd.GetODE2Coordinates(), sd.GetODE2Coordinates_t()))
        return truth.energy()

    def truth_advance(duration, f):
        u = np.zeros(len(truth.input_names))
        u[k_force] = f
        truth.step(truth.t, duration, u)

    Et, Ht = free_spin_and_pulse(truth_energy, truth.angular_momentum, truth_advance, force, spin)

    def rom_run(p):
        rom = CoupledROM(p)
        state = {"x": rom.initial_state(rate=[spin, 0.0, 0.0])}
        d = np.zeros(rom.n_d)

        def advance(duration, f):
            d[0] = f                                          # beam1.force1 (core/ports.py order)
            state["x"] = rom.integrate(state["x"], np.zeros(rom.n_u), d, duration)
        return free_spin_and_pulse(lambda: rom.energy(state["x"]), lambda: rom.angular_momentum(state["x"])[0],
                                   advance, force, spin)

    Er, Hr = rom_run(params)
    Eb, _ = rom_run(params.bare())
    for E, H in ((Et, Ht), (Er, Hr)):
        assert E[0] == pytest.approx(0.5 * J * spin**2, rel=1e-12) and H[0] == pytest.approx(J * spin, rel=1e-12)
        assert H[1:].mean() - H[0] == pytest.approx(force * tau * (0.25 + 1.0), rel=1e-5)
    spread = lambda x: np.ptp(x[1:]) / np.mean(x[1:])  # noqa: E731
    print("spreads E, H: truth", spread(Et), spread(Ht), "ROM", spread(Er), spread(Hr),
          "bare sections", spread(np.array(bare_energy)))
    assert spread(Et) < 1e-5 and spread(Ht) < 1e-6
    assert spread(Er) < 2e-6 and spread(Hr) < 2e-6
    assert spread(np.array(bare_energy)) > 1e-3                        # a dropped patch mass would be seen
    delivered = lambda E: E[1:].mean() - E[0]                          # noqa: E731
    print("energy delivered, ROM / truth - 1:", delivered(Er) / delivered(Et) - 1,
          "bare ROM:", delivered(Eb) / delivered(Et) - 1)
    assert abs(delivered(Er) / delivered(Et) - 1) < 0.015
    assert abs(delivered(Eb) / delivered(Et) - 1) > 0.05


def test_pzt_pairs_exert_no_net_torque(params):
    plant = TruthPlant(params, noise=False)
    y = run(plant, lambda k: {"beam1.pzt1.voltage": 100.0, "beam2.pzt1.voltage": 100.0}, 100)
    rate = y[:, plant.output_names.index("hub.rate_x")]
    assert abs(plant.angular_momentum()) < 1e-9
    # The same moment as an external hub torque would spin the hub up to M t / J_total after 1 s.
    M = truth_pzt.moment_per_volt(params.beams[0], params.beams[0].patches[0]) * 100.0
    J_total = plant.model.hub_inertia + sum(beam_rotary_inertia(b) for b in params.beams)
    assert np.max(np.abs(rate)) < 0.02 * M * 1.0 / J_total
    assert abs(rate.mean()) < 0.2 * np.max(np.abs(rate))


# --- statics -------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("j", [0, 1, 2])
@pytest.mark.parametrize("bare", [False, True])
def test_static_pzt_deflection_matches_closed_form_and_rom(params, j, bare):
    """Composite beam (and bare): the truth's static tip and own sensor under 100 V against the closed form of the
    stepped cantilever with its own law (curvature kappa_t = M_c / EI_c under the patch only), and the ROM's
    closed form (pin-force law) within the two laws' measured difference, 0.33 % (tip 0.631 / 0.334 / 0.037 mm)."""
    params = params.bare() if bare else params
    plant = TruthPlant(params, noise=False, clamped=True)
    beam, patch = params.beams[0], params.beams[0].patches[j]
    u = plant.input_vector({f"beam1.pzt{j + 1}.voltage": 100.0})
    y = plant.output_dict(plant.static_outputs(u))
    kappa = truth_pzt.curvature_per_volt(beam, patch) * 100.0
    L = beam.length
    assert y["beam1.tip_deflection"] == pytest.approx(kappa * ((L - patch.start)**2 - (L - patch.end)**2) / 2,
                                                      rel=1e-5)
    # physics.md's tips at 100 V with the pin-force law: 0.631 / 0.334 / 0.037 mm
    assert pzt.static_tip_deflection(beam, patch, 100.0) == pytest.approx([0.631e-3, 0.334e-3, 0.037e-3][j],
                                                                          rel=[1e-3, 1e-3, 1.5e-2][j])
    # Own sensor: tangent-angle jump kappa l across the patch, exactly.
    assert y[f"beam1.pzt{j + 1}.sensor"] == pytest.approx(truth_pzt.sensor_gain(beam, patch) * kappa * patch.length,
                                                          rel=1e-5)
    law_ratio = truth_pzt.curvature_per_volt(beam, patch) / pzt.curvature_per_volt(beam, patch)
    assert law_ratio == pytest.approx(1.020 / 1.024, abs=5e-4)              # physics.md: 1.020e-3 vs 1.024e-3
    assert y["beam1.tip_deflection"] / pzt.static_tip_deflection(beam, patch, 100.0) == pytest.approx(law_ratio,
                                                                                                      rel=1e-5)
    # ROM statics K W = B V: the projection of the exact static shape gives these W, scaled by the laws' ratio.
    rom = CoupledROM(params)
    V = u[:rom.n_pzt]
    W = np.linalg.solve(rom.stiffness, rom.pzt_modal_force @ V)
    np.testing.assert_allclose([y[f"beam1.mode{s}"] for s in (1, 2, 3)], law_ratio * W[:3], rtol=3e-4, atol=1e-12)
    # The ROM's outputs with its static correction: the tip and the sensor of the closed form, 3 modes.
    x = rom.initial_state(modal=W)
    assert rom.tip_deflections(x, V)[0] * law_ratio == pytest.approx(y["beam1.tip_deflection"], rel=1e-4)



@pytest.mark.parametrize("bare", [False, True])
def test_static_tip_under_external_loads_matches_the_stepped_cantilever(params, bare):
    """Clamped, 0.1 N at the tip and 0.1 N/m along beam 1: the truth's static tip against the unit-load closed form
    of the stepped cantilever, int M(y) m(y) / EI(y) dy with the composite EI over each patch
    (tests/test_rom.py's stepped_tip_force and stepped_uniform_load; the bare strip's P L^3 / 3 EI, q L^4 / 8 EI
    with `bare`). Measured 4.4e-6 / 5.7e-7 (the geometric nonlinearity of a 2 mm tip); bound 3e-5. The patches'
    stiffness lowers these tips by 7.5 % and 7.6 %."""
    from tests.test_rom import stepped_tip_force, stepped_uniform_load
    params = params.bare() if bare else params
    plant = TruthPlant(params, noise=False, clamped=True)
    for port, closed_form in (("beam1.force1", stepped_tip_force), ("beam1.distributed_load", stepped_uniform_load)):
        y = plant.output_dict(plant.static_outputs(plant.input_vector({port: 0.1})))
        assert y["beam1.tip_deflection"] == pytest.approx(0.1 * closed_form(params.beams[0]), rel=3e-5), port
        assert abs(y["beam2.tip_deflection"]) < 1e-12

# --- dynamics against the ROM --------------------------------------------------------------------------------
IMPULSE_OUTPUTS = ["beam1.tip_deflection", "beam2.tip_deflection", "beam1.mode1", "beam2.mode1", "hub.rate_x"]


def test_small_impulse_response_agrees_with_rom():
    """1 N x 10 ms at beam 1's tip, 2 s, no structural damping (so that only the models differ).

    Bound: NRMSE < 5 % on tips and first modal coordinates, < 20 % on the hub rate (which carries the
    high modes the 3-mode ROM drops and the 1 ms generalized-alpha step disperses).
    """
    params = diagonal_inertia(undamped(default_params()))
    err = impulse_nrmse(params, 1.0, 200, IMPULSE_OUTPUTS)
    for name in IMPULSE_OUTPUTS[:4]:
        assert err[name] < 0.05, err
    assert err["hub.rate_x"] < 0.2, err


def test_large_impulse_departs_from_rom():
    """At 100 N x 10 ms (tip ~0.25 m, 25 % of the length) the geometric nonlinearity shows."""
    params = diagonal_inertia(undamped(default_params()))
    small = impulse_nrmse(params, 1.0, 150, IMPULSE_OUTPUTS[:1])["beam1.tip_deflection"]
    large = impulse_nrmse(params, 100.0, 150, IMPULSE_OUTPUTS[:1])["beam1.tip_deflection"]
    assert large > 2 * small, (small, large)


@pytest.mark.validation
def test_rom_validity_limit_sweep():
    """NRMSE of the tip response against pulse amplitude: grows monotonically; the ROM stays within 10 %
    up to about 100 N x 10 ms (peak tip deflection ~0.25 m, docs/truth.md)."""
    params = diagonal_inertia(undamped(default_params()))
    amplitudes = [1.0, 50.0, 150.0] if REDUCED else [1.0, 20.0, 50.0, 100.0, 150.0, 200.0]
    steps = 150 if REDUCED else 300
    errors = [impulse_nrmse(params, a, steps, IMPULSE_OUTPUTS[:1])["beam1.tip_deflection"] for a in amplitudes]
    print("amplitude [N] -> tip NRMSE:", dict(zip(amplitudes, np.round(errors, 4))))
    assert np.all(np.diff(errors) > 0), errors
    assert errors[0] < 0.05 and errors[-1] > 0.1, errors


# --- FMU -----------------------------------------------------------------------------------------------------
def test_truth_fmu_matches_the_block_and_rolls_back(tmp_path, params):
    from fmpy import extract, read_model_description, simulate_fmu
    from fmpy.fmi2 import FMU2Slave

    from flexsat.fmus.build import build_fmu

    path = build_fmu("truth_plant", tmp_path / "fmus")
    result = simulate_fmu(str(path), stop_time=0.1, step_size=0.01,
                          start_values={"beam1.force1": 2.0, "noise": False}, output=["beam1.tip_deflection"])
    plant = TruthPlant(params, noise=False)
    y = run(plant, lambda k: {"beam1.force1": 2.0}, 10)
    tip = y[:, plant.output_names.index("beam1.tip_deflection")]
    assert tip[-1] > 1e-4
    np.testing.assert_allclose(result["beam1.tip_deflection"][1:], tip, rtol=1e-9, atol=1e-14)

    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path), unzipdir=tmp_path / "x"),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="truth")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    slave.setReal([vr["beam1.force1"]], [5.0])
    for k in range(3):
        slave.doStep(k * 0.01, 0.01)
    saved = slave.deSerializeFMUstate(slave.serializeFMUstate(slave.getFMUstate()))
    outs = [vr[n] for n in plant.output_names]

    def more():
        rows = []
        for k in range(3, 6):
            slave.doStep(k * 0.01, 0.01)
            rows.append(slave.getReal(outs))
        return np.array(rows)

    first = more()
    slave.setFMUstate(saved)
    np.testing.assert_array_equal(more(), first)
    slave.terminate()
    slave.freeInstance()


def test_consistent_load_vectors_of_a_triangular_load_carry_its_force_and_moment():
    """The nodal loads of p(y) = 1 - y/L sum to the load's resultant L/2 and its root moment L^2/6."""
    from flexsat.core.params import default_params
    from flexsat.plant.truth_readout import consistent_load_vectors
    b = default_params().beams[0]
    b.load_profile = [1.0, -1.0]
    stations = np.array([0.0, 0.1, 0.2, 0.5, 0.6, 0.9, 1.0])
    forces, moments = consistent_load_vectors(b, stations)
    assert forces.sum() == pytest.approx(b.length / 2, rel=1e-12)
    assert forces @ stations + moments.sum() == pytest.approx(b.length**2 / 6, rel=1e-12)
