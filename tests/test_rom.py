"""The coupled ROM against independent physics: frequencies, conservation laws, static deflection, ZOH."""
import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp
from scipy.linalg import eigh

from flexsat.plant import pzt
from flexsat.core.params import default_params
from flexsat.core.design_model import zero_order_hold as discretize
from flexsat.plant.rom import CoupledROM


def undamped(p):
    for b in p.beams:
        b.damping_ratio = 0.0
    return p


def single_axis_frequencies(J, r, n_modes, EI=13.8, rhoA=1.62, L=1.0):
    """Independent assumed-modes model: hub rotating about one axis, two symmetric beams, no translation.

    T = 1/2 J th'^2 + sum_i 1/2 int rhoA ((r + y) th' + u_i')^2 dy,  U = 1/2 sum_i int EI u_i''^2 dy,
    with textbook cantilever shapes normalised by quadrature here (not the project's code).
    """
    beta = [1.8751040687, 4.6940911330, 7.8547574382, 10.9955407349, 14.1371683910][:n_modes]

    def phi(y, b):
        s = (np.cosh(b) + np.cos(b)) / (np.sinh(b) + np.sin(b))
        x = b * y / L
        return np.cosh(x) - np.cos(x) - s * (np.sinh(x) - np.sin(x))

    norm = [np.sqrt(quad(lambda y: rhoA * phi(y, b) ** 2, 0, L)[0]) for b in beta]
    c = [quad(lambda y: rhoA * (r + y) * phi(y, b), 0, L)[0] / nb for b, nb in zip(beta, norm)]
    k = [b**4 * EI / (rhoA * L**4) for b in beta]
    n = 1 + 2 * n_modes
    M, K = np.eye(n), np.zeros((n, n))
    M[0, 0] = J + 2 * quad(lambda y: rhoA * (r + y) ** 2, 0, L)[0]
    for i, sign in enumerate((1.0, -1.0)):
        for s in range(n_modes):
            a = 1 + i * n_modes + s
            M[0, a] = M[a, 0] = sign * c[s]
            K[a, a] = k[s]
    lam = eigh(K, M, eigvals_only=True)
    return np.sqrt(lam[lam > 1e-6]) / (2 * np.pi)


@pytest.mark.parametrize("J, r", [(1.2, 0.25), (8.02, 0.0), (3.02, 0.5)])
def test_free_hub_frequencies_match_independent_single_axis_model(J, r):
    p = default_params(radius=r).bare()          # uniform beams: the independent model's textbook shapes
    p.hub.inertia = [[J, 0, 0], [0, 3.02, 0], [0, 0, 8.02]]
    p.hub.mass = 1e9  # no translation: the independent model has none
    rom = np.sort(CoupledROM(p).natural_frequencies())
    # Rotation-coupled set and the mirror set (which stays at the clamped values without translation). The ROM's
    # shapes are finite-element ones (plant/modes.py): 4.7e-6 measured on mode 3, the element error.
    assert np.allclose(rom, single_axis_frequencies(J, r, 3), rtol=1e-5)


def test_free_hub_frequencies_match_reference_table():
    """Reference values from shared/notes/physics.md (independent assumed-modes computations, bare beams)."""
    p = default_params().bare()
    p.hub.inertia = [[1.2, 0, 0], [0, 3.02, 0], [0, 0, 8.02]]
    p.hub.mass = 1e9
    assert np.allclose(CoupledROM(p).natural_frequencies()[1::2], [2.502, 10.757, 29.009], atol=2e-3)
    p.hub.mass = 20.0  # hub translation lifts the mirror set
    f = np.sort(CoupledROM(p).natural_frequencies())
    for ref in (1.708, 10.386, 28.806):
        assert np.min(np.abs(f - ref)) < 2e-3


def test_frequencies_converge_from_above_with_mode_count():
    """Rayleigh-Ritz: adding modes can only lower each frequency, and the change vanishes."""
    f = [np.sort(CoupledROM(default_params(n_modes=n)).natural_frequencies())[:4] for n in (3, 5, 8, 12)]
    for coarse, fine in zip(f, f[1:]):
        assert np.all(fine <= coarse + 1e-9)
    changes = [np.max(np.abs(a - b) / b) for a, b in zip(f, f[1:])]
    assert changes[-1] < changes[0] and changes[-1] < 1e-4


def test_energy_and_angular_momentum_conserved_without_damping_or_inputs():
    """The default set has the patches in the structure (stepped-beam modes, plant/modes.py): E, H and P of a
    general state held to 1e-6 over 10 s. The patched ROM against the truth, with closed forms and what breaks
    them: tests/test_truth.py::test_energy_and_angular_momentum_held_with_the_patches_in_truth_and_rom."""
    p = undamped(default_params())
    rom = CoupledROM(p)
    x = rom.initial_state(modal=[0.01, 0.002, 0.0005, -0.008, 0.001, 0.0], rate=[0.05, -0.02, 0.03])
    x[rom.layout.velocity] = [0.01, 0.0, -0.02]
    x[rom.layout.wheel_momentum] = [0.01, 0.02, -0.01]
    E0, H0, P0 = rom.energy(x), rom.angular_momentum(x), rom.linear_momentum(x)
    x1 = rom.integrate(x, np.zeros(rom.n_u), np.zeros(rom.n_d), 10.0, max_step=2e-3)
    assert abs(rom.energy(x1) - E0) / E0 < 1e-6
    assert np.linalg.norm(rom.angular_momentum(x1) - H0) / np.linalg.norm(H0) < 1e-6
    assert np.linalg.norm(rom.linear_momentum(x1) - P0) / np.linalg.norm(P0) < 1e-6
    # The motion was not trivial: the attitude moved and the modes exchanged energy with the hub.
    assert np.linalg.norm(x1[rom.layout.quaternion] - x[rom.layout.quaternion]) > 0.1


def test_pzt_and_wheel_inputs_leave_total_momenta_unchanged():
    rom = CoupledROM(undamped(default_params()))
    x = rom.initial_state()
    u = np.zeros(rom.n_u)
    u[:rom.n_pzt] = np.linspace(-100, 100, rom.n_pzt)
    u[rom.n_pzt:] = [0.05, -0.02, 0.01]          # wheel torques: internal too, momentum goes to the wheels
    x1 = rom.integrate(x, u, np.zeros(rom.n_d), 2.0)
    # Against a momentum scale of the motion (beam mass x peak modal velocity ~ 1e-2 N s).
    assert np.linalg.norm(rom.angular_momentum(x1)) < 1e-9
    assert np.linalg.norm(rom.linear_momentum(x1)) < 1e-9
    assert np.linalg.norm(x1[rom.layout.modal]) > 1e-4 and np.linalg.norm(x1[rom.layout.rate]) > 1e-3


def test_pzt_alone_exerts_no_net_torque_on_the_hub_rows():
    rom = CoupledROM(default_params())
    B, _ = rom.input_matrices(rom.initial_state())
    nu = rom.layout.generalized_velocity
    # Hub-row generalised forces of a PZT input are zero: Q = M dnu/dt has only modal entries.
    Q = rom.mass_matrix(np.zeros(rom.n_q)) @ B[nu, :rom.n_pzt]
    assert np.abs(Q[:6]).max() < 1e-12 and np.abs(Q[6:]).max() > 1e-4


def test_external_hub_torque_changes_angular_momentum_at_its_rate():
    rom = CoupledROM(default_params())
    d = np.zeros(rom.n_d)
    d[-3:] = [0.01, 0.0, 0.0]
    x1 = rom.integrate(rom.initial_state(), np.zeros(rom.n_u), d, 1.0)
    # dH/dt = C(q) tau: the attitude stays near identity over 1 s, so H ~ tau * t.
    assert np.allclose(rom.angular_momentum(x1), [0.01, 0, 0], atol=1e-5)


def test_constant_voltage_gives_the_closed_form_static_deflection():
    p = default_params(n_modes=12)
    for b in p.beams:
        b.damping_ratio = 0.3
    rom = CoupledROM(p)
    u = np.zeros(rom.n_u)
    u[0] = 80.0                                   # beam1, root patch
    x = rom.integrate(rom.initial_state(), u, np.zeros(rom.n_d), 15.0, max_step=5e-3)
    b = p.beams[0]
    expected = pzt.static_tip_deflection(b, b.patches[0], 80.0)
    tips = rom.tip_deflections(x)
    assert tips[0] == pytest.approx(expected, rel=2e-3)
    assert abs(tips[1]) < 1e-6 * abs(expected)
    assert np.linalg.norm(x[rom.layout.modal_rate]) < 1e-8


def test_static_deflection_converges_with_mode_count():
    b = default_params().beams[0]
    expected = pzt.static_tip_deflection(b, b.patches[1], 50.0)
    errors = []
    for n in (3, 6, 12):
        rom = CoupledROM(default_params(n_modes=n))
        u = np.zeros(rom.n_u)
        u[1] = 50.0
        static = np.linalg.solve(rom.stiffness, rom.pzt_modal_force @ u[:rom.n_pzt])
        errors.append(abs(rom.tip_matrix[0] @ static - expected) / abs(expected))
    assert errors[0] > errors[1] > errors[2] and errors[2] < 2e-3


def test_zoh_discretisation_matches_integration_of_the_continuous_linear_model():
    rom = CoupledROM(default_params())
    x0 = rom.initial_state()
    A, B, _ = rom.jacobians(x0, np.zeros(rom.n_u))
    dt = 0.01
    Ad, Bd = discretize(A, B, dt)
    rng = np.random.default_rng(3)
    dx = 1e-3 * rng.standard_normal(A.shape[0])
    u = rng.uniform(-50, 50, rom.n_u)
    sol = solve_ivp(lambda t, z: A @ z + B @ u, (0, dt), dx, rtol=1e-12, atol=1e-15, method="DOP853")
    assert np.allclose(Ad @ dx + Bd @ u, sol.y[:, -1], rtol=1e-8, atol=1e-12)


def test_linearisation_predicts_the_nonlinear_response_at_small_amplitude():
    rom = CoupledROM(default_params())
    x0 = rom.initial_state()
    A, B, _ = rom.jacobians(x0, np.zeros(rom.n_u))
    u = np.zeros(rom.n_u)
    u[:rom.n_pzt] = 10.0
    Ad, Bd = discretize(A, B, 0.05)
    x_nl = rom.integrate(x0, u, np.zeros(rom.n_d), 0.05)
    x_lin = x0 + Bd @ u
    assert np.allclose(x_nl, x_lin, atol=1e-6 * np.abs(x_lin).max() + 1e-12)
    # Exact input matrices agree with the finite-difference Jacobian.
    B_exact, _ = rom.input_matrices(x0)
    assert np.allclose(B_exact, B, rtol=1e-6, atol=1e-9)


def test_integrator_is_stable_and_accurate_with_stiff_upper_modes():
    """12 modes per beam reach 600 Hz; a 10 ms step is 37x beyond classical RK4's stability limit there."""
    p = undamped(default_params(n_modes=12))
    rom = CoupledROM(p)
    x = rom.initial_state(modal=1e-4 * np.ones(rom.n_q), rate=[0.02, 0, 0])
    fine = rom.integrate(x, np.zeros(rom.n_u), np.zeros(rom.n_d), 0.5, max_step=2.5e-4)
    coarse = rom.integrate(x, np.zeros(rom.n_u), np.zeros(rom.n_d), 0.5, max_step=1e-2)
    assert np.all(np.isfinite(coarse))
    assert np.abs(coarse - fine).max() < 1e-6
    assert abs(rom.energy(coarse) - rom.energy(x)) / rom.energy(x) < 1e-6


def stepped_tip_force(beam):
    """Unit tip force on the stepped cantilever: w(L) = int (L - y)^2 / EI(y) dy = sum ((L-a)^3 - (L-b)^3) / 3 EI_s
    over the spans [a, b] of constant section (unit-load method; P L^3 / 3 EI for a uniform beam)."""
    from flexsat.plant.section import segments
    L = beam.length
    return sum(((L - s.start) ** 3 - (L - s.end) ** 3) / (3 * s.section.bending_stiffness) for s in segments(beam))


def stepped_uniform_load(beam):
    """Unit uniform load: M(y) = (L - y)^2 / 2, w(L) = sum ((L-a)^4 - (L-b)^4) / 8 EI_s (q L^4 / 8 EI uniform)."""
    from flexsat.plant.section import segments
    L = beam.length
    return sum(((L - s.start) ** 4 - (L - s.end) ** 4) / (8 * s.section.bending_stiffness) for s in segments(beam))


@pytest.mark.parametrize("bare", [True, False])
@pytest.mark.parametrize("port, closed_form", [
    ("beam1.force1", stepped_tip_force), ("beam1.distributed_load", stepped_uniform_load),
    ("beam2.force1", stepped_tip_force), ("beam2.distributed_load", stepped_uniform_load),
])
def test_external_loads_reach_their_beam_with_the_cantilever_static_deflection(port, closed_form, bare):
    """Each disturbance port loads its own beam (port order of core/ports.py) and, on the clamped modes,
    gives the closed-form static tip deflection of the stepped cantilever (patches in) and of the bare one
    (P L^3 / 3 EI, q L^4 / 8 EI)."""
    from flexsat.core import ports
    p = default_params(n_modes=12)
    p = p.bare() if bare else p
    if bare:
        assert closed_form(p.beams[0]) == pytest.approx(
            {stepped_tip_force: 1 / 3, stepped_uniform_load: 1 / 8}[closed_form] / p.beams[0].bending_stiffness)
    rom = CoupledROM(p)
    d = np.zeros(rom.n_d)
    d[ports.names(ports.disturbance_ports(p)).index(port)] = 1.0
    Q = rom.applied_forces(np.zeros(rom.n_u), d)
    static_modal = np.linalg.solve(rom.stiffness, Q[6:])
    tips = rom.tip_matrix @ static_modal
    loaded = int(port[4]) - 1
    b = p.beams[loaded]
    assert tips[loaded] == pytest.approx(closed_form(b), rel=1e-3)
    assert tips[1 - loaded] == 0.0
    _, E = rom.input_matrices(rom.initial_state())
    _, _, E_fd = rom.jacobians(rom.initial_state(), np.zeros(rom.n_u))
    assert np.allclose(E, E_fd, rtol=1e-6, atol=1e-9)


def test_stiffness_proportional_damping_matches_the_truth_plants_bending_damping():
    """zeta_s = zeta omega_s / omega_1 (default), i.e. D = c_b / rhoA diag(psi''-weighted) = beta K with one
    beta = 2 zeta / omega_1: the damping of a Kelvin-Voigt beam, which is what the ANCF truth element has."""
    from flexsat.plant.truth_build import bending_damping
    p = default_params()
    rom = CoupledROM(p)
    b = p.beams[0]
    beta = bending_damping(b, b.bending_stiffness) / b.bending_stiffness          # c_b / EI [s]
    assert np.allclose(rom.damping, beta * rom.stiffness, rtol=1e-12)
    p.beams[0].damping_model = "modal"
    p.beams[1].damping_model = "modal"
    rom = CoupledROM(p)
    assert np.allclose(np.diag(rom.damping) / (2 * rom.modal_omega), b.damping_ratio)


def test_a_triangular_distributed_load_gives_its_closed_form_static_deflection():
    """p(y) = p0 (1 - y/L) (load_profile [1, -1], largest at the root): w(L) = p0 L^4 / (30 EI) on the clamped
    modes (and 11 p0 L^4 / (120 EI) for the mirrored load p0 y/L: the two add up to the uniform p0 L^4 / (8 EI))."""
    from flexsat.core import ports
    p = default_params(n_modes=12).bare()
    p.beams[0].load_profile = [1.0, -1.0]
    rom = CoupledROM(p)
    d = np.zeros(rom.n_d)
    d[ports.names(ports.disturbance_ports(p)).index("beam1.distributed_load")] = 2.0
    Q = rom.applied_forces(np.zeros(rom.n_u), d)
    tip = rom.tip_matrix[0] @ np.linalg.solve(rom.stiffness, Q[6:])
    b = p.beams[0]
    assert tip == pytest.approx(2.0 * b.length**4 / (30 * b.bending_stiffness), rel=1e-3)
    p.beams[0].load_profile = [0.0, 1.0]
    Q = CoupledROM(p).applied_forces(np.zeros(rom.n_u), d)
    tip = rom.tip_matrix[0] @ np.linalg.solve(rom.stiffness, Q[6:])
    assert tip == pytest.approx(11 * 2.0 * b.length**4 / (120 * b.bending_stiffness), rel=1e-3)
    # Total force of the load (linear momentum rows): p0 L / 2.
    assert Q[2] == pytest.approx(2.0 * b.length / 2, rel=1e-12)


@pytest.mark.parametrize("j", [0, 1, 2])
def test_static_tip_per_patch_within_one_percent_with_three_modes(j):
    """A held voltage on each patch of beam 1, heavy damping, 15 s: the ROM plant's tip output (3 modes, with the
    residual flexibility of the truncated modes) within 1 % of the stepped cantilever's closed form; the kept
    modes alone give the tip patch's deflection 65 % low (physics.md, measured on the bare beam)."""
    from flexsat.plant.rom_plant import ROMPlant
    p = default_params()
    for b in p.beams:
        b.damping_ratio = 0.3
    plant = ROMPlant(p, noise=False)
    u = plant.input_vector({f"beam1.pzt{j + 1}.voltage": 100.0})
    for k in range(150):
        y = plant.step(0.1 * k, 0.1, u)
    b = p.beams[0]
    expected = pzt.static_tip_deflection(b, b.patches[j], 100.0)
    assert plant.output_dict(y)["beam1.tip_deflection"] == pytest.approx(expected, rel=0.01)
    modes_only = plant.model.tip_deflections(plant.x)[0]
    if j == 2:
        assert modes_only / expected < 0.5
    bare = CoupledROM(default_params().bare())
    W = np.linalg.solve(bare.stiffness, bare.pzt_modal_force[:, 2] * 100.0)
    assert bare.tip_matrix[0] @ W / pzt.static_tip_deflection(bare.params.beams[0], b.patches[2], 100.0) == \
        pytest.approx(0.35, abs=0.01)
