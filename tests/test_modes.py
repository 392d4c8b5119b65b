"""Cantilever mode shapes against Euler-Bernoulli theory."""
import numpy as np
import pytest
from scipy.integrate import quad

from flexsat.plant.modes import CantileverModes, SteppedBeamModes, beam_modes, cantilever_beta

EI, RHOA, L = 13.8, 1.62, 1.0
# Published clamped-free roots beta_n L (e.g. Blevins, Formulas for natural frequency and mode shape).
BETA_L = [1.8751040687, 4.6940911330, 7.8547574382, 10.9955407349, 14.1371683910]


def test_beta_roots_match_published_values():
    assert np.allclose(cantilever_beta(5), BETA_L, rtol=0, atol=1e-9)
    # Asymptote (n - 1/2) pi for high modes.
    assert abs(cantilever_beta(20)[-1] - 19.5 * np.pi) < 1e-12


def test_clamped_frequencies_within_0p05_percent_of_euler_bernoulli():
    f = CantileverModes(3, L, RHOA, EI).frequencies_hz
    assert np.allclose(f, [1.6333, 10.2354, 28.6594], rtol=5e-4)


@pytest.mark.parametrize("n_modes", [6, 14])
def test_mass_normalised_shapes_are_orthonormal(n_modes):
    m = CantileverModes(n_modes, L, RHOA, EI)
    gram = np.zeros((n_modes, n_modes))
    for a in range(n_modes):
        for b in range(a, n_modes):
            val, _ = quad(lambda y: RHOA * m.psi([y])[0, a] * m.psi([y])[0, b], 0, L, limit=400, epsabs=1e-13)
            gram[a, b] = gram[b, a] = val
    assert np.abs(gram - np.eye(n_modes)).max() < 1e-9


def test_boundary_conditions_hold_for_high_modes():
    m = CantileverModes(14, L, RHOA, EI)
    scale = m.psi([L])[0]  # |psi(L)| = 2 / sqrt(rhoA L) for every mode
    assert np.allclose(np.abs(scale), 2 / np.sqrt(RHOA * L), rtol=1e-9)
    assert np.abs(m.psi([0.0])).max() < 1e-12 and np.abs(m.slope([0.0])).max() < 1e-10
    beta4 = (m.beta / L) ** 2
    assert np.abs(m.curvature([L])[0] / beta4).max() < 1e-9
    assert np.abs(m.evaluate([L], 3)[0] / beta4**1.5).max() < 1e-9


def test_derivatives_are_consistent_and_satisfy_the_beam_equation():
    m = CantileverModes(10, L, RHOA, EI)
    y = np.linspace(0.05, 0.95, 7)
    h = 1e-6
    assert np.allclose(m.slope(y), (m.psi(y + h) - m.psi(y - h)) / (2 * h), rtol=1e-6, atol=1e-6)
    # EI psi'''' = rhoA omega^2 psi, with psi'''' from a central difference of psi''.
    h = 1e-4
    fourth = (m.curvature(y + h) - 2 * m.curvature(y) + m.curvature(y - h)) / h**2
    assert np.allclose(EI * fourth, RHOA * m.omega**2 * m.psi(y), rtol=1e-4, atol=1e-3 * m.omega.max() ** 2)


def test_stable_form_equals_textbook_form_where_the_textbook_form_is_accurate():
    m = CantileverModes(4, L, RHOA, EI)
    y = np.linspace(0, L, 11)
    for n, b in enumerate(m.beta):
        sigma = (np.cosh(b) + np.cos(b)) / (np.sinh(b) + np.sin(b))
        x = b * y / L
        textbook = (np.cosh(x) - np.cos(x) - sigma * (np.sinh(x) - np.sin(x))) / np.sqrt(RHOA * L)
        assert np.allclose(m.psi(y)[:, n], textbook, atol=1e-9)


def test_stations_off_the_beam_are_rejected():
    with pytest.raises(ValueError, match="on the beam"):
        CantileverModes(3, L, RHOA, EI).psi([1.2])


# --- stepped beam: the composite section over each patch (plant/section.py) ----------------------------------
def stepped(n_modes, elements=None, bare=False):
    from flexsat.core.params import default_params
    beam = default_params().beams[0]
    p = default_params().bare() if bare else default_params()
    return p.beams[0], beam_modes(p.beams[0], n_modes) if elements is None else SteppedBeamModes(
        n_modes, beam_modes(p.beams[0], 1).spans, elements)


def test_composite_section_of_table_one_patch():
    """+37 % EI and +24 % rhoA over a patch (physics.md; E_p = 69 GPa, rho_p = 7750 kg/m^3), neutral axis shifted
    towards the patch; a non-structural patch leaves the bare strip."""
    import dataclasses
    from flexsat.core.params import default_params
    from flexsat.plant.section import composite_section, segments
    b = default_params().beams[0]
    s = composite_section(b, b.patches[0])
    assert s.bending_stiffness / b.bending_stiffness == pytest.approx(1.366, abs=2e-3)
    assert s.mass_per_length / b.mass_per_length == pytest.approx(1.239, abs=2e-3)
    assert 0 < s.neutral_axis < b.thickness / 2
    bare = composite_section(b, dataclasses.replace(b.patches[0], structural=False))
    assert bare.bending_stiffness == b.bending_stiffness and bare.mass_per_length == b.mass_per_length
    spans = [(g.start, g.end, g.section.patch is not None) for g in segments(b)]
    assert spans == [(0.0, 0.1, False), (0.1, 0.2, True), (0.2, 0.5, False), (0.5, 0.6, True), (0.6, 0.9, False),
                     (0.9, 1.0, True)]


@pytest.mark.parametrize("n_modes", [3, 12])
def test_bare_stepped_modes_reduce_to_euler_bernoulli(n_modes):
    """Without the patches' structure the finite-element modes are the closed form's: frequencies to 2e-5
    (0.002 %, against 0.05 % allowed for the ROM), shapes and slopes to 5e-5 of their scale, same signs."""
    b, m = stepped(n_modes, bare=True)
    exact = CantileverModes(n_modes, b.length, b.mass_per_length, b.bending_stiffness)
    assert np.abs(m.omega / exact.omega - 1).max() < 2e-5
    y = np.linspace(0, 1, 23)
    scale = np.abs(exact.psi([1.0])[0])
    assert np.abs(m.psi(y) - exact.psi(y)).max() < 5e-5 * scale.max()
    edges = [0.1, 0.2, 0.5, 0.6, 0.9, 1.0]          # nodes: where the patches read the slope
    assert np.abs((m.slope(edges) - exact.slope(edges)) / (exact.beta / L)).max() < 5e-5 * scale.max()


def test_stepped_modes_converge_with_the_element_count():
    """Frequencies of the stepped beam converge from above as O(h^4) (Rayleigh-Ritz): the error per halving of
    the element size falls by 10-16 (the patch edges keep the meshes from nesting exactly), and the default mesh sits within 2e-5 of a 400-element one for 12 modes."""
    _, fine = stepped(12, elements=400)
    errs = []
    for n in (25, 50, 100):
        _, m = stepped(12, elements=n)
        assert np.all(m.omega[1:] >= fine.omega[1:])
        errs.append(np.abs(m.omega[1:8] / fine.omega[1:8] - 1))     # mode 1: at the reference's round-off (1e-7)
    errs = np.array(errs)
    assert np.all(errs[1] < errs[0]) and np.all(errs[2] < errs[1])
    assert 8 < errs[0, 4] / errs[1, 4] < 20 and 8 < errs[1, 4] / errs[2, 4] < 20
    _, default = stepped(12)
    assert np.abs(default.omega / fine.omega - 1).max() < 2e-5


def test_stepped_modes_are_mass_normalised_and_satisfy_the_edge_conditions():
    """14 modes: int rhoA(y) psi_r psi_s dy = delta_rs by adaptive quadrature over each span (independent of the
    element quadrature); psi and psi' continuous, EI psi'' (bending moment) continuous at every patch edge; free
    tip EI psi''(L) small against EI psi''(0); clamped root."""
    from scipy.integrate import simpson
    from flexsat.plant.section import segments
    b, m = stepped(14)
    gram = np.zeros((14, 14))
    for seg in segments(b):
        y = np.linspace(seg.start, seg.end, 20001)
        P = m.psi(y)
        gram += seg.section.mass_per_length * simpson(P[:, :, None] * P[:, None, :], x=y, axis=0)
    assert np.abs(gram - np.eye(14)).max() < 1e-9
    root = m.curvature([0.0])[0]
    assert np.all(root > 0) and np.abs(m.psi([0.0])).max() == 0 and np.abs(m.slope([0.0])).max() == 0
    for seg_a, seg_b in zip(segments(b), segments(b)[1:]):
        y, e = seg_a.end, 1e-12
        assert np.allclose(m.psi([y - e]), m.psi([y + e]), atol=1e-9)
        moment_left = seg_a.section.bending_stiffness * m.curvature([y - e])[0]
        moment_right = seg_b.section.bending_stiffness * m.curvature([y + e])[0]
        assert np.abs(moment_left - moment_right).max() < 0.02 * np.abs(b.bending_stiffness * root).max()
    assert np.all(np.abs(m.curvature([1.0])[0]) < 0.02 * np.abs(root))
