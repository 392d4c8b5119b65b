"""CoupledROM.linearize: f and its Jacobians (algorithmic differentiation) agree with `dynamics` and central
differences."""
import numpy as np
import pytest

from flexsat.plant.rom import CoupledROM


def _generic_state(rom, rng, scale=1.0):
    """A state with every component non-zero: deflected, rotating, translating, spinning wheels."""
    L = rom.layout
    q = rng.standard_normal(4)
    x = rom.initial_state(modal=0.02 * scale * rng.standard_normal(rom.n_q), rate=0.3 * scale * rng.standard_normal(3),
                          quaternion=q / np.linalg.norm(q))
    x[L.position] = rng.standard_normal(3)
    x[L.velocity] = 0.2 * scale * rng.standard_normal(3)
    x[L.modal_rate] = 0.3 * scale * rng.standard_normal(rom.n_q)
    x[L.wheel_momentum] = 0.5 * rng.standard_normal(3)
    u = np.r_[50 * rng.standard_normal(rom.n_pzt), 0.1 * rng.standard_normal(3)]
    return x, u, rng.standard_normal(rom.n_d)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_linearize_matches_dynamics_and_central_differences(params, seed):
    rom = CoupledROM(params)
    x, u, d = _generic_state(rom, np.random.default_rng(seed))
    f, A, B, E = rom.linearize(x, u, d)
    A_fd, B_fd, E_fd = rom.jacobians(x, u, d)
    np.testing.assert_allclose(f, rom.dynamics(x, u, d), rtol=1e-12, atol=1e-12 * np.abs(f).max())
    # Compare the state-dependent part N = A(x) - A(x at rest, same W) block by block (stiffness entries
    # ~3e4 would hide errors in the gyroscopic ~1e-2 entries otherwise). Central differences carry up to ~1e-7
    # round-off (steps ~1e-6 on rates ~1e2); an error in any term shows up at O(1) relative in its block.
    L = rom.layout
    rest = rom.initial_state(modal=x[L.modal])
    N = A - rom.linearize(rest, np.zeros(rom.n_u))[1]
    N_fd = A_fd - rom.jacobians(rest, np.zeros(rom.n_u))[0]
    groups = [L.position, L.quaternion, L.modal, L.velocity, L.rate, L.modal_rate, L.wheel_momentum]
    for rows in groups:
        for cols in groups:
            block = N_fd[rows, cols]
            assert np.abs(N[rows, cols] - block).max() <= 1e-4 * np.abs(block).max() + 1e-7
    assert np.abs(N).max() > 1e-1                      # the rates and deflections really matter
    for exact, fd in ((B, B_fd), (E, E_fd)):
        assert np.all(np.abs(exact - fd).max(axis=0) <= 1e-5 * np.abs(fd).max(axis=0) + 1e-12)


def test_input_matrices_agree_with_linearize(params):
    rom = CoupledROM(params)
    x, u, d = _generic_state(rom, np.random.default_rng(5))
    B, E = rom.input_matrices(x)
    _, _, B_lin, E_lin = rom.linearize(x, u, d)
    np.testing.assert_allclose(B, B_lin, atol=1e-14)
    np.testing.assert_allclose(E, E_lin, atol=1e-14)
