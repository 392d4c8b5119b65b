"""Time integration of the ROM: the ETDRK4 exponential integrator (the zero-order-hold discretisation of a linear
model is core/design_model.py `zero_order_hold`).

ETDRK4 (Cox & Matthews, J. Comput. Phys. 176, 2002) for dx/dt = A0 x + N(x), with A0 the linear part (it holds
every stiff modal frequency) and N(x) = f(x) - A0 x the remainder. One step of size h:

    a = e^{A0 h/2} x + h/2 phi1(A0 h/2) N(x)
    b = e^{A0 h/2} x + h/2 phi1(A0 h/2) N(a)
    c = e^{A0 h/2} a + h/2 phi1(A0 h/2) (2 N(b) - N(x))
    x(t + h) = e^{A0 h} x + h f1 N(x) + 2 h f2 (N(a) + N(b)) + h f3 N(c),
    f1 = phi1 - 3 phi2 + 4 phi3,  f2 = phi2 - 2 phi3,  f3 = 4 phi3 - phi2   (phi_k at A0 h),

with phi_k(Z) = sum_j Z^j / (j + k)!. Exact for constant N, stable for any eigenvalue of A0 in the left half
plane. `etdrk4_step` is written on `@`, `+` and scalar products only, so the same formula runs on numpy arrays
and on CasADi expressions (plant/rom_equations.py generates C from it).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm


def phi_functions(Z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """exp(Z), phi1(Z), phi2(Z), phi3(Z) from one block exponential of [[Z, I, 0, 0], [0, 0, I, 0], [0, 0, 0, I], 0]."""
    n = Z.shape[0]
    aug = np.zeros((4 * n, 4 * n))
    aug[:n, :n] = Z
    for k in range(3):
        aug[k * n:(k + 1) * n, (k + 1) * n:(k + 2) * n] = np.eye(n)
    e = expm(aug)
    return tuple(e[:n, k * n:(k + 1) * n] for k in range(4))


@dataclass(frozen=True)
class ETDRK4Operators:
    """The matrices of one ETDRK4 step of size h for the linear part A0 (names as in the module docstring)."""
    A0: np.ndarray          # linear part [1/s]
    E: np.ndarray           # e^{A0 h}
    E_half: np.ndarray      # e^{A0 h/2}
    half_phi1: np.ndarray   # h/2 phi1(A0 h/2) [s]
    f1: np.ndarray          # h f1 [s]
    f2: np.ndarray          # h f2 [s]
    f3: np.ndarray          # h f3 [s]

    @classmethod
    def build(cls, A0: np.ndarray, h: float) -> "ETDRK4Operators":
        E, phi1, phi2, phi3 = phi_functions(A0 * h)
        E_half, phi1_half, _, _ = phi_functions(A0 * h / 2)
        return cls(A0=A0, E=E, E_half=E_half, half_phi1=0.5 * h * phi1_half,
                   f1=h * (phi1 - 3 * phi2 + 4 * phi3), f2=h * (phi2 - 2 * phi3), f3=h * (4 * phi3 - phi2))

    def stacked(self) -> np.ndarray:
        """[A0, E, E_half, half_phi1, f1, f2, f3] side by side, (n, 7 n): the layout `etdrk4_step` unpacks."""
        return np.hstack([self.A0, self.E, self.E_half, self.half_phi1, self.f1, self.f2, self.f3])


def unstack(ops, n: int) -> list:
    """The seven (n, n) blocks of a stacked operator matrix (numpy array or CasADi matrix)."""
    return [ops[:, k * n:(k + 1) * n] for k in range(7)]


def etdrk4_step(x, f, ops, n: int):
    """One ETDRK4 step of dx/dt = f(x) with the stacked operators `ops` (ETDRK4Operators.stacked)."""
    A0, E, Eh, P, f1, f2, f3 = unstack(ops, n)

    def remainder(z):
        return f(z) - A0 @ z

    nx = remainder(x)
    ex = Eh @ x
    a = ex + P @ nx
    na = remainder(a)
    b = ex + P @ na
    nb = remainder(b)
    c = Eh @ a + P @ (2 * nb - nx)
    nc = remainder(c)
    return E @ x + f1 @ nx + 2 * (f2 @ (na + nb)) + f3 @ nc


def substeps(duration: float, max_step: float) -> tuple[int, float]:
    """Number n and size h of the equal steps that cover `duration` with h <= max_step."""
    n = max(1, int(np.ceil(duration / max_step - 1e-9)))
    return n, duration / n

