"""Clamped-free (cantilever) Euler-Bernoulli mode shapes: the stepped beam the ROM uses and the uniform closed form.

`beam_modes(beam)` (the ROM's modes, also the truth plant's modal projection): the beam with the composite section
over every structural patch (plant/section.py) is a stepped beam, EI(y) and rhoA(y) piecewise constant. Its modes
come from a Hermite-cubic finite-element eigen-analysis (`SteppedBeamModes`): nodes on every section edge, elements
no longer than L / n_e (n_e = max(20, 8 n_modes)), consistent mass, clamped root,

    K_e = EI / h^3 [12, 6h, -12, 6h; 6h, 4h^2, -6h, 2h^2; -12, -6h, 12, -6h; 6h, 2h^2, -6h, 4h^2],
    M_e = rhoA h / 420 [156, 22h, 54, -13h; 22h, 4h^2, 13h, -3h^2; 54, 13h, 156, -22h; -13h, -3h^2, -22h, 4h^2],
    K v = omega^2 M v,   v^T M v = 1,

so that the shapes psi (the Hermite interpolation of v) are mass-normalised exactly, int rhoA psi_r psi_s dy =
delta_rs. Signs: psi''(0) > 0, as the closed form below. The finite-element shapes have no cancellation: they are
accurate for every mode the mesh resolves (frequency error < 1e-6 for 12 modes on the uniform beam, tested).
The slope psi' is continuous; the curvature psi'' jumps at a section edge (EI psi'' is continuous).

`CantileverModes`: the closed form of the uniform beam (the check the stepped modes reduce to without patches).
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
from scipy.linalg import cholesky, eigh, solve_triangular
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


class _ModeShapes:
    """psi, psi', psi'' and the frequencies [Hz] of a set of mode shapes from its `evaluate(y, derivative)` and
    `omega` [rad/s]."""

    @property
    def frequencies_hz(self) -> np.ndarray:
        return self.omega / (2.0 * np.pi)

    def psi(self, y) -> np.ndarray:
        return self.evaluate(y, 0)

    def slope(self, y) -> np.ndarray:
        return self.evaluate(y, 1)

    def curvature(self, y) -> np.ndarray:
        return self.evaluate(y, 2)


class CantileverModes(_ModeShapes):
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


# --- stepped beam (composite sections over the patches) ------------------------------------------------------
MIN_ELEMENTS = 20


def _hermite(xi: np.ndarray, h: float, derivative: int) -> np.ndarray:
    """(len(xi), 4) d^k/dy^k of the cubic Hermite shapes N1..N4 at xi = (y - y_a) / h of an element of length h."""
    one = np.ones_like(xi)
    zero = np.zeros_like(xi)
    if derivative == 0:
        rows = [1 - 3 * xi**2 + 2 * xi**3, h * (xi - 2 * xi**2 + xi**3), 3 * xi**2 - 2 * xi**3, h * (xi**3 - xi**2)]
    elif derivative == 1:
        rows = [(-6 * xi + 6 * xi**2) / h, 1 - 4 * xi + 3 * xi**2, (6 * xi - 6 * xi**2) / h, 3 * xi**2 - 2 * xi]
    elif derivative == 2:
        rows = [(-6 + 12 * xi) / h**2, (-4 + 6 * xi) / h, (6 - 12 * xi) / h**2, (6 * xi - 2) / h]
    else:
        rows = [12 * one / h**3, 6 * one / h**2, -12 * one / h**3, 6 * one / h**2]
    return np.stack([r + zero for r in rows], axis=1)


@lru_cache(maxsize=64)
def _stepped_eigen(spans: tuple, n_modes: int, n_elements: int):
    """Nodes, clamped-root nodal shapes (n_nodes, 2, n_modes) and omega [rad/s] of the stepped beam `spans`
    ((start, end, EI, rhoA), ...)."""
    length = spans[-1][1]
    h_max = length / n_elements
    nodes, ei, rho_a = [np.array([spans[0][0]])], [], []
    for a, b, EI, rhoA in spans:
        n = max(1, int(np.ceil((b - a) / h_max - 1e-9)))
        nodes.append(np.linspace(a, b, n + 1)[1:])
        ei += [EI] * n
        rho_a += [rhoA] * n
    nodes = np.concatenate(nodes)
    n_dof = 2 * len(nodes)
    K, M = np.zeros((n_dof, n_dof)), np.zeros((n_dof, n_dof))
    for k, (h, EI, rhoA) in enumerate(zip(np.diff(nodes), ei, rho_a)):
        Ke = EI / h**3 * np.array([[12, 6 * h, -12, 6 * h], [6 * h, 4 * h**2, -6 * h, 2 * h**2],
                                   [-12, -6 * h, 12, -6 * h], [6 * h, 2 * h**2, -6 * h, 4 * h**2]])
        Me = rhoA * h / 420 * np.array([[156, 22 * h, 54, -13 * h], [22 * h, 4 * h**2, 13 * h, -3 * h**2],
                                        [54, 13 * h, 156, -22 * h], [-13 * h, -3 * h**2, -22 * h, 4 * h**2]])
        dofs = slice(2 * k, 2 * k + 4)
        K[dofs, dofs] += Ke
        M[dofs, dofs] += Me
    free = slice(2, n_dof)                        # clamped root: w(0) = w'(0) = 0
    # Flexibility form L^-1 M L^-T u = mu u with K = L L^T, mu = 1 / omega^2: the low modes are its largest
    # eigenvalues, accurate to round-off relative to mu_1 (K v = omega^2 M v directly loses the first mode's
    # digits on fine meshes: cond(K) ~ (L / h)^4).
    chol = cholesky(K[free, free], lower=True)
    A = solve_triangular(chol, solve_triangular(chol, M[free, free], lower=True).T, lower=True)
    n_free = n_dof - 2
    mu, u = eigh(A, subset_by_index=[n_free - n_modes, n_free - 1])
    mu, u = mu[::-1], u[:, ::-1]
    vec = solve_triangular(chol.T, u, lower=False) / np.sqrt(mu)      # v^T K v = 1 / mu, v^T M v = 1
    lam = 1.0 / mu
    shapes = np.vstack([np.zeros((2, n_modes)), vec]).reshape(len(nodes), 2, n_modes)
    h0 = nodes[1] - nodes[0]
    root_curvature = (6 * shapes[1, 0] / h0**2 - 2 * shapes[1, 1] / h0)   # psi''(0) of the first element
    shapes = shapes * np.sign(root_curvature)
    return nodes, np.asarray(ei), np.asarray(rho_a), shapes, np.sqrt(lam)


class SteppedBeamModes(_ModeShapes):
    """Mass-normalised clamped-free modes of a beam with piecewise-constant EI and rhoA (module docstring).

    Args:
        n_modes: number of modes; length: L [m];
        spans: ((start, end, EI [N m^2], rhoA [kg/m]), ...) from 0 to L, contiguous;
        elements: n_e, the elements are no longer than L / n_e (default max(20, 8 n_modes)).
    Attributes as CantileverModes: n_modes, length, omega [rad/s], frequencies_hz; nodes [m].
    """

    def __init__(self, n_modes: int, spans, elements: int | None = None):
        if n_modes < 1:
            raise ValueError(f"n_modes must be >= 1, got {n_modes}")
        self.spans = tuple(tuple(float(v) for v in s) for s in spans)
        if abs(self.spans[0][0]) > 1e-12 or any(abs(a[1] - b[0]) > 1e-12 for a, b in zip(self.spans, self.spans[1:])):
            raise ValueError(f"spans must be contiguous from 0, got {self.spans}")
        self.n_modes = n_modes
        self.length = self.spans[-1][1]
        self.elements = max(MIN_ELEMENTS, 8 * n_modes) if elements is None else elements
        self.nodes, self.element_stiffness, self.element_mass, self._shapes, self.omega = _stepped_eigen(
            self.spans, n_modes, self.elements)


    def evaluate(self, y, derivative: int = 0) -> np.ndarray:
        """d^k psi_n / dy^k at stations y [m], k = derivative in 0..3; shape (len(y), n_modes).

        Units as CantileverModes.evaluate. At a node the element to its right is used (at the tip, the last).
        """
        if derivative not in (0, 1, 2, 3):
            raise ValueError(f"derivative must be 0..3, got {derivative}")
        y = np.atleast_1d(np.asarray(y, dtype=float))
        if np.any(y < -1e-12) or np.any(y > self.length * (1 + 1e-12)):
            raise ValueError(f"stations must lie on the beam [0, {self.length}] m")
        k = np.clip(np.searchsorted(self.nodes, y, side="right") - 1, 0, len(self.nodes) - 2)
        h = self.nodes[k + 1] - self.nodes[k]
        xi = (y - self.nodes[k]) / h
        out = np.empty((len(y), self.n_modes))
        for e in np.unique(k):
            on = k == e
            N = _hermite(xi[on], h[on][0], derivative)
            out[on] = N @ self._shapes[e:e + 2].reshape(4, self.n_modes)
        return out


    def quadrature(self, points_per_element: int = 4) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(y [m], weights [m], rhoA(y) [kg/m]): Gauss-Legendre per element, exact for products of two shapes
        times a polynomial of degree <= 2 p - 7 (p = points_per_element; mass integrals int rhoA psi_r psi_s dy)."""
        xi, wi = np.polynomial.legendre.leggauss(points_per_element)
        xi, wi = 0.5 * (xi + 1.0), 0.5 * wi
        h = np.diff(self.nodes)
        y = (self.nodes[:-1, None] + h[:, None] * xi).ravel()
        w = (h[:, None] * wi).ravel()
        return y, w, np.repeat(self.element_mass, points_per_element)


def beam_modes(beam, n_modes: int | None = None) -> SteppedBeamModes:
    """The ROM's modes of one beam (`BeamParams`): the stepped beam of plant/section.segments."""
    from .section import segments
    spans = [(s.start, s.end, s.section.bending_stiffness, s.section.mass_per_length) for s in segments(beam)]
    return SteppedBeamModes(beam.n_modes if n_modes is None else n_modes, spans)
