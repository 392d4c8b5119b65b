"""Cantilever mode shapes against Euler-Bernoulli theory."""
import numpy as np
import pytest
from scipy.integrate import quad

from flexsat.plant.modes import CantileverModes, cantilever_beta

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
