"""The 3D Exudyn truth plant (geometrically exact strip beams, 3D hub) against beam theory, conservation laws,
closed forms, the ROM and the planar truth plant. Element accuracy (bench/truth_elements3d.py, docs/truth.md):
O(h^2), soft-plane f3 +0.44 % at the default 40 elements."""
import numpy as np
import pytest

from flexsat.app.cli import main
from flexsat.core.metrics import nrmse
from flexsat.plant import truth_pzt
from flexsat.plant.modes import cantilever_frequencies
from flexsat.core.params import default_params
from flexsat.plant.rom import CoupledROM
from flexsat.plant.rom_plant import ROMPlant
from flexsat.plant.truth import TruthPlant, truth_frequencies
from flexsat.plant.truth_build3d import strip_section_constants
from tests.conftest import REDUCED, beam_rotary_inertia
from tests.test_truth import diagonal_inertia, run, undamped

COARSE = 10     # elements per beam for the dynamic tests (f3 +2.7 %, modes 1-2 within 0.6 %): fast


def nearest_errors(found, expected):
    found = np.asarray(found)
    return np.array([np.min(np.abs(found / f - 1)) for f in expected])


def test_clamped_frequencies_converge_to_euler_bernoulli_and_torsion(params):
    params = params.bare()                    # uniform beams: the closed forms apply
    b = params.beams[0]
    soft = cantilever_frequencies(3, b.length, b.bending_stiffness, b.mass_per_length) / (2 * np.pi)
    c = strip_section_constants(b)
    torsion = np.sqrt(c["GJ"] / c["rhoIp"]) / (4 * b.length)
    errors = []
    for n in (10, 20, 40):
        f = truth_frequencies(params, clamped=True, elements_per_beam=n, configuration="3d", count=8)
        errors.append(nearest_errors(f, soft))
        assert nearest_errors(f, [torsion])[0] < 2e-3          # torsion present (10.33 Hz), O(h^2) too
    errors = np.array(errors)
    assert np.all(np.diff(errors[:, 1:], axis=0) < 0), errors
    ratio = errors[-2, 2] / errors[-1, 2]
    assert 3.0 < ratio < 5.0, ratio                               # O(h^2)
    assert errors[-1].max() < 5e-3, errors[-1]                    # default mesh: within 0.5 %


def test_free_hub_frequencies_agree_with_rom_full_inertia():
    """Table I's full tensor (products included, which the planar model drops): every ROM frequency has a 3D
    truth frequency within the element's accuracy (0.5 %); the rotation-coupled pair within 0.05 %."""
    params = default_params()
    rom = CoupledROM(params).natural_frequencies()
    truth = truth_frequencies(params, configuration="3d", count=12)
    err = nearest_errors(truth, rom)
    assert err.max() < 5e-3, err
    assert err[:2].max() < 5e-4, err


def test_ports_and_rollback():
    params = default_params()
    truth, rom = TruthPlant(params, configuration="3d", elements_per_beam=COARSE, seed=3), ROMPlant(params)
    assert truth.input_names == rom.input_names and truth.output_names == rom.output_names
    run(truth, lambda k: {"beam1.force1": 5.0, "hub.wheel_torque_y": 0.1}, 3)
    saved = truth.get_state()
    u = lambda k: {"hub.wheel_torque_z": 0.1, "beam2.pzt1.voltage": 50.0}  # noqa: E731
    first = run(truth, u, 3)
    truth.set_state(saved)
    np.testing.assert_array_equal(run(truth, u, 3), first)


def test_angular_momentum_held_with_gyroscopic_coupling():
    """Body rate about a non-principal axis, PZT voltages and wheel torques about x and z: the 3-axis H
    (wheels included) is held to 1e-6 |H0| plus max|tau_w| h / 2 (a held torque enters half a step late).
    Patches in: H0 about x (across the beams, perpendicular to their axes) is (J w)_x + w_x sum int rhoA (r + y)^2 dy
    from the raw parameters to 4.1e-7 (the sections' rotary inertia about their width, bound 2e-6); without the
    patches' mass it would be 5.1 % off."""
    params = default_params()
    plant = TruthPlant(params, configuration="3d", noise=False, elements_per_beam=COARSE,
                       initial_rate=[0.05, 0.03, 0.02])
    H0 = plant.angular_momentum()
    H = []
    for k in range(40):
        plant.step(k * 0.01, 0.01, plant.input_vector({"beam1.pzt1.voltage": 100.0, "beam2.pzt2.voltage": -80.0,
                                                       "hub.wheel_torque_x": 0.05 * np.sin(k / 10),
                                                       "hub.wheel_torque_z": 0.03}))
        H.append(plant.angular_momentum())
    rate = plant.output_dict(plant.outputs())
    J = np.asarray(params.hub.inertia)
    assert np.linalg.norm(J @ [0.05, 0.03, 0.02]) < np.linalg.norm(H0)     # beams add to the hub's momentum
    J_beams = sum(beam_rotary_inertia(b) for b in params.beams)              # raw parameters, patches' mass in
    assert H0[0] == pytest.approx((J @ [0.05, 0.03, 0.02])[0] + 0.05 * J_beams, rel=2e-6)
    # the rate about the non-principal axis changes (gyroscopic coupling of the products of inertia)
    assert abs(rate["hub.rate_y"] - 0.03) > 1e-4
    band = 1e-6 * np.linalg.norm(H0) + 0.5 * np.hypot(0.05, 0.03) * plant.time_step
    assert np.max(np.linalg.norm(np.array(H) - H0, axis=1)) < band


def test_pzt_pairs_exert_no_net_torque():
    params = default_params()
    plant = TruthPlant(params, configuration="3d", noise=False, elements_per_beam=COARSE)
    y = run(plant, lambda k: {"beam1.pzt1.voltage": 100.0, "beam2.pzt1.voltage": 100.0}, 50)
    rates = y[:, [plant.output_names.index(f"hub.rate_{a}") for a in "xyz"]]
    assert np.linalg.norm(plant.angular_momentum()) < 1e-8
    M = truth_pzt.moment_per_volt(params.beams[0], params.beams[0].patches[0]) * 100.0
    assert np.max(np.abs(rates)) < 0.02 * M * 0.5 / params.hub.inertia[0][0]


@pytest.mark.parametrize("j", [0, 2])
def test_static_pzt_deflection_matches_closed_form(params, j):
    plant = TruthPlant(params, configuration="3d", noise=False, clamped=True)
    beam, patch = params.beams[1], params.beams[1].patches[j]
    y = plant.output_dict(plant.static_outputs(plant.input_vector({f"beam2.pzt{j + 1}.voltage": 100.0})))
    kappa = truth_pzt.curvature_per_volt(beam, patch) * 100.0       # composite section, patches in
    L = beam.length
    assert y["beam2.tip_deflection"] == pytest.approx(kappa * ((L - patch.start)**2 - (L - patch.end)**2) / 2,
                                                      rel=1e-5)
    assert y[f"beam2.pzt{j + 1}.sensor"] == pytest.approx(truth_pzt.sensor_gain(beam, patch) * kappa * patch.length,
                                                          rel=1e-5)
    assert abs(y["beam1.tip_deflection"]) < 1e-12


IMPULSE_OUTPUTS = ["beam1.tip_deflection", "beam2.tip_deflection", "beam1.mode1", "beam2.mode1"]


def impulse_outputs(plant, steps, amplitude=1.0):
    """Outputs after a 10 ms pulse of `amplitude` [N] at beam 1's tip at t = 0.1 s."""
    return run(plant, lambda k: {"beam1.force1": amplitude if k == 10 else 0.0}, steps)


@pytest.mark.parametrize("validation", [False, pytest.param(True, marks=pytest.mark.validation)])
def test_small_impulse_agrees_with_rom_and_planar_truth(validation):
    """1 N x 10 ms at beam 1's tip, no structural damping, diagonal inertia (the planar model's hub).

    Default mesh (40 elements); default run 1 s, validation 2 s (reduced: 1 s). Measured over 1 s: tips 2.7 /
    1.0 %, W_1 0.7 / 0.6 % against the ROM; tips 4.4 / 1.9 %, W_1 0.5 / 0.4 % against the planar truth (the
    tip carries modes 4+ that the 10 ms pulse excites, where the O(h^2) element is 1-3 % stiff; at 20
    elements the tip NRMSE is 10-12 %). Over 2 s, undamped, those modes drift further in phase: tips 2.3 / 2.3 %
    against the ROM, 4.4 / 6.0 % against the planar truth. Bound: tips < 5 % (ROM), < 6 % (planar, 1 s) and
    < 8 % (planar, 2 s); W_1 < 1.5 %."""
    params = diagonal_inertia(undamped(default_params()))
    steps = 100 if (REDUCED or not validation) else 200
    y3 = impulse_outputs(TruthPlant(params, configuration="3d", noise=False), steps)
    yr = impulse_outputs(ROMPlant(params, noise=False), steps)
    planar = TruthPlant(params, noise=False)
    yp = impulse_outputs(planar, steps)
    cols = [planar.output_names.index(n) for n in IMPULSE_OUTPUTS]
    vs_rom = [nrmse(yr[:, c], y3[:, c]) for c in cols]
    vs_planar = [nrmse(yp[:, c], y3[:, c]) for c in cols]
    print("NRMSE 3D vs ROM", np.round(vs_rom, 4), "vs planar", np.round(vs_planar, 4))
    assert max(vs_rom[:2]) < 0.05 and max(vs_rom[2:]) < 0.015, vs_rom
    assert max(vs_planar[:2]) < (0.06 if steps == 100 else 0.08) and max(vs_planar[2:]) < 0.015, vs_planar
    # out of the bending plane nothing moves with a diagonal hub
    off = [planar.output_names.index(n) for n in ("hub.rate_y", "hub.rate_z")]
    assert np.max(np.abs(y3[:, off])) < 1e-9


@pytest.mark.validation
def test_rom_validity_limit_sweep_3d():
    """As the planar sweep (tests/test_truth.py): 10 ms tip pulses of growing amplitude on the 3D truth (default
    mesh, undamped, diagonal hub), tip NRMSE of the ROM against it over 1 s (reduced) or 2 s. Up to 50 N it stays
    at the floor of the 3D element's own error on modes 4+ (measured 2.9 / 2.4 % at 1 / 50 N, 1 s); from there it
    grows with the amplitude, past 10 % at 150 N (14.3 %, tip 0.32 m), where the geometric nonlinearity (large
    rotations of the sections, axial shortening) shows (docs/truth.md). Full form (2 s, six amplitudes), measured
    once: 2.8 / 2.6 / 2.1 / 7.0 / 15.1 / 21.4 % at 1 / 20 / 50 / 100 / 150 / 200 N, 11.5 min wall on the shared
    machine.
    Time step 0.5 ms: at the default 1 ms the 3D truth's Newton iteration fails from 100 N on (measured)."""
    params = diagonal_inertia(undamped(default_params()))
    amplitudes = [1.0, 50.0, 150.0] if REDUCED else [1.0, 20.0, 50.0, 100.0, 150.0, 200.0]
    steps = 100 if REDUCED else 200
    errors = []
    for a in amplitudes:
        truth = TruthPlant(params, configuration="3d", noise=False, time_step=5e-4)
        tip = truth.output_names.index("beam1.tip_deflection")
        y3 = impulse_outputs(truth, steps, a)
        yr = impulse_outputs(ROMPlant(params, noise=False), steps, a)
        errors.append(nrmse(yr[:, tip], y3[:, tip]))
    print("3D: amplitude [N] -> tip NRMSE:", dict(zip(amplitudes, np.round(errors, 4))))
    floor = [e for a, e in zip(amplitudes, errors) if a <= 50.0]
    large = [e for a, e in zip(amplitudes, errors) if a >= 50.0]
    assert max(floor) < 0.05 and np.all(np.diff(large) > 0) and errors[-1] > 0.1, errors


def test_cli_modes_truth_3d(capsys):
    import json
    assert main(["modes", "--plant", "truth", "--truth-config", "3d", "--clamped", "--bare", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["configuration"] == "3d" and abs(out["frequencies_hz"][0] - 1.6333) < 2e-3


def test_truth_fmu_3d_option_matches_the_block(tmp_path, params):
    from fmpy import simulate_fmu
    from fmpy.validation import validate_fmu

    from flexsat.fmus.build import build_fmu

    path = build_fmu("truth_plant", tmp_path / "fmus")
    problems = validate_fmu(str(path))
    assert not problems, problems
    result = simulate_fmu(str(path), stop_time=0.05, step_size=0.01, output=["beam1.tip_deflection", "hub.rate_y"],
                          start_values={"beam1.force1": 2.0, "hub.wheel_torque_y": 0.1, "noise": False,
                                        "three_d": True, "elements_per_beam": COARSE})
    plant = TruthPlant(params, configuration="3d", noise=False, elements_per_beam=COARSE)
    y = run(plant, lambda k: {"beam1.force1": 2.0, "hub.wheel_torque_y": 0.1}, 5)
    for name in ("beam1.tip_deflection", "hub.rate_y"):
        np.testing.assert_allclose(result[name][1:], y[:, plant.output_names.index(name)], rtol=1e-9, atol=1e-14)
    assert abs(result["hub.rate_y"][-1]) > 1e-4          # a 3-axis hub: the planar plant ignores torque about y


@pytest.mark.parametrize("bare", [True, False])
def test_stiff_plane_bending_matches_the_timoshenko_cantilever(bare):
    """A 100 N tip force across the width (the stiff plane, EI_z = E t w^3 / 12 = 3.1e5 N m^2) on the clamped 3D
    truth, bare strip and composite sections: the static tip deflection of the shear-deformable cantilever,
    unit-load method over the spans of constant section, sum ((L-a)^3 - (L-b)^3) / (3 EI_z) + (b - a) / (k G A)
    (bare: P L^3 / 3 EI_z + P L / k G A, shear 7 % of it): 1.5e-4 measured at the default 40 elements (bound 1e-3);
    nothing moves in the soft plane."""
    from exudyn.itemInterface import LoadForceVector, MarkerNodePosition
    from flexsat.plant.section import segments
    from flexsat.plant.truth import solver_settings
    from flexsat.plant.truth_build3d import SpatialModel
    params = default_params().bare() if bare else default_params()
    b = params.beams[0]
    model = SpatialModel(params, clamped=True)
    beam = model.beams[0]
    across = np.cross(b.deflection, b.axis)
    P = 100.0
    marker = model.mbs.AddMarker(MarkerNodePosition(nodeNumber=beam.nodes[-1]))
    model.mbs.AddLoad(LoadForceVector(markerNumber=marker, loadVector=list(P * across)))
    model.mbs.Assemble()
    assert model.mbs.SolveStatic(solver_settings(1e-3))
    q = model.mbs.systemData.GetODE2Coordinates()
    tip = model.node_positions(beam, q)[-1] - beam.reference[-1, :3]
    L = b.length
    expected = 0.0
    for seg in segments(b):
        c = strip_section_constants(b, seg.section)
        expected += P * (((L - seg.start) ** 3 - (L - seg.end) ** 3) / (3 * c["EIz"]) + (seg.end - seg.start) / c["GA"])
    assert tip @ across == pytest.approx(expected, rel=1e-3)
    assert abs(tip @ np.asarray(b.deflection)) < 1e-6 * expected
