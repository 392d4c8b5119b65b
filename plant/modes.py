"""Clamped-free (cantilever) Euler-Bernoulli mode shapes, evaluated stably for high modes.

For a uniform beam of length L, bending rigidity EI and mass per length rhoA the eigenfunctions are

    phi_n(x) = cosh x - cos x - sigma_n (sinh x - sin x),   x = beta_n * y / L,
    sigma_n  = (cosh beta_n + cos beta_n) / (sinh beta_n + sin beta_n),
    cos beta_n cosh beta_n = -1,
    omega_n  = beta_n^2 sqrt(EI / (rhoA L^4))  [rad/s].

The textbook form above cancels two terms of size e^x and loses every digit above about the 6th mode.
It is evaluated here as

    phi(x) = A e^(x - beta) + (1 + sigma)/2 e^(-x) - cos x + sigma sin x,
    A      = (sin beta - cos beta - e^(-beta)) / (1 - e^(-2 beta) + 2 e^(-beta) sin beta),

in which every term is bounded by a small constant on 0 <= x <= beta. Since int_0^1 phi_n^2 dxi = 1, the
mass-normalised shapes (int_0^L rhoA psi_m psi_n dy = delta_mn) are psi_n = phi_n / sqrt(rhoA L)  [kg^-1/2].
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.optimize import brentq


@lru_cache(maxsize=None)
def cantilever_beta(n_modes: int) -> tuple[float, ...]:
    """Roots beta_n L of cos(b) cosh(b) = -1, n = 1..n_modes (dimensionless)."""
    if n_modes < 1:
        raise ValueError(f"n_modes must be >= 1, got {n_modes}")

    def characteristic(b: float) -> float:
        # cos b + 1/cosh b: the same roots as cos b cosh b + 1, without overflow.
        return np.cos(b) + 1.0 / np.cosh(b)

    roots = []
    for n in range(1, n_modes + 1):
        centre = (n - 0.5) * np.pi
        roots.append(brentq(characteristic, centre - 0.5, centre + 0.5, xtol=1e-15, rtol=1e-15))
    return tuple(roots)


def cantilever_frequencies(n_modes: int, length: float, bending_stiffness: float,
                           mass_per_length: float) -> np.ndarray:
    """Natural circular frequencies omega_n [rad/s] of the clamped-free beam."""
    beta = np.asarray(cantilever_beta(n_modes))
    return beta**2 * np.sqrt(bending_stiffness / (mass_per_length * length**4))


def _coefficients(beta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    e = np.exp(-beta)
    den = 1.0 - e**2 + 2.0 * e * np.sin(beta)
    sigma = (1.0 + e**2 + 2.0 * e * np.cos(beta)) / den
    a = (np.sin(beta) - np.cos(beta) - e) / den
    return sigma, a


class CantileverModes:
    """Mass-normalised cantilever shapes psi_n(y) and their y-derivatives for one beam.

    Args:
        n_modes: number of modes.
        length: L [m]; mass_per_length: rhoA [kg/m]; bending_stiffness: EI [N m^2].
    """

    def __init__(self, n_modes: int, length: float, mass_per_length: float, bending_stiffness: float):
        self.n_modes = n_modes
        self.length = float(length)
        self.mass_per_length = float(mass_per_length)
        self.bending_stiffness = float(bending_stiffness)
        self.beta = np.asarray(cantilever_beta(n_modes))
        self._sigma, self._a = _coefficients(self.beta)
        self._scale = 1.0 / np.sqrt(mass_per_length * length)
        self.omega = cantilever_frequencies(n_modes, length, bending_stiffness, mass_per_length)

    @property
    def frequencies_hz(self) -> np.ndarray:
        return self.omega / (2.0 * np.pi)

    def evaluate(self, y, derivative: int = 0) -> np.ndarray:
        """d^k psi_n / dy^k at stations y [m], k = derivative in 0..3; shape (len(y), n_modes).

        Units: psi [kg^-1/2], psi' [kg^-1/2 m^-1], psi'' [kg^-1/2 m^-2], psi''' [kg^-1/2 m^-3].
        """
        if derivative not in (0, 1, 2, 3):
            raise ValueError(f"derivative must be 0..3, got {derivative}")
        y = np.atleast_1d(np.asarray(y, dtype=float))
        if np.any(y < -1e-12) or np.any(y > self.length * (1 + 1e-12)):
            raise ValueError(f"stations must lie on the beam [0, {self.length}] m")
        x = np.outer(y / self.length, self.beta)
        grow = self._a * np.exp(x - self.beta)
        decay = 0.5 * (1.0 + self._sigma) * np.exp(-x)
        c, s = np.cos(x), np.sin(x)
        # Derivatives of the four terms cycle with period 4 (trig) and 2 (exponentials).
        if derivative == 0:
            phi = grow + decay - c + self._sigma * s
        elif derivative == 1:
            phi = grow - decay + s + self._sigma * c
        elif derivative == 2:
            phi = grow + decay + c - self._sigma * s
        else:
            phi = grow - decay - s - self._sigma * c
        return phi * self._scale * (self.beta / self.length) ** derivative

    def psi(self, y) -> np.ndarray:
        return self.evaluate(y, 0)

    def slope(self, y) -> np.ndarray:
        return self.evaluate(y, 1)

    def curvature(self, y) -> np.ndarray:
        return self.evaluate(y, 2)


def modal_damping_ratios(omega: np.ndarray, damping_ratio: float, model: str) -> np.ndarray:
    """Damping ratio of each cantilever mode [-] from the first mode's ratio zeta.

    "stiffness": bending damping proportional to the bending stiffness (Kelvin-Voigt, moment EI kappa + c_b
    dkappa/dt with c_b = 2 zeta EI / omega_1), so zeta_s = zeta omega_s / omega_1; "modal": zeta_s = zeta.
    Either way the damping matrix is diagonal in modal coordinates (the paper's Eq. 6).
    """
    omega = np.asarray(omega, dtype=float)
    if model == "stiffness":
        return damping_ratio * omega / omega[0]
    if model == "modal":
        return np.full(omega.shape, damping_ratio)
    raise ValueError(f"damping model must be 'stiffness' or 'modal', got {model!r}")
