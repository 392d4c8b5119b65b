"""Kinematics of ANCF cable elements for reading the truth plant: positions, slopes, hub-frame deflection.

An ANCF cable element of length h between nodes a and b carries position r and slope vector r' = dr/dy at each
node; inside the element (xi = x / h in [0, 1]) the centre line is the cubic Hermite interpolation

    r(xi) = S1 r_a + S2 r'_a + S3 r_b + S4 r'_b,
    S1 = 1 - 3 xi^2 + 2 xi^3,  S2 = h (xi - 2 xi^2 + xi^3),  S3 = 3 xi^2 - 2 xi^3,  S4 = h (xi^3 - xi^2),

the same interpolation Exudyn's ObjectANCFCable2D uses, so positions and velocities at Gauss points follow
exactly from the nodal coordinates (no Python call per point). Gauss-Legendre points, `points_per_element`
per element, integrate the mass-weighted products of these cubics exactly (degree 6 needs 4 points).
The derivatives r' = dr/dy and r'' (for the strain energy) use dS/dy = (dS/dxi) / h, d2S/dy2 = (d2S/dxi2) / h^2.
"""
from __future__ import annotations

import numpy as np


def hermite_shapes(xi: np.ndarray, h: float, derivative: int = 0) -> np.ndarray:
    """(len(xi), 4) values of S1..S4 at xi for an element of length h [m], or of their first or second
    derivative with respect to y = h xi (`derivative` 1: [1/m] on S1, S3, [-] on S2, S4; 2: one more 1/m)."""
    xi = np.asarray(xi, dtype=float)
    if derivative == 0:
        return np.stack([1 - 3 * xi**2 + 2 * xi**3, h * (xi - 2 * xi**2 + xi**3),
                         3 * xi**2 - 2 * xi**3, h * (xi**3 - xi**2)], axis=1)
    if derivative == 1:
        return np.stack([(6 * xi**2 - 6 * xi) / h, 1 - 4 * xi + 3 * xi**2,
                         (6 * xi - 6 * xi**2) / h, 3 * xi**2 - 2 * xi], axis=1)
    if derivative == 2:
        return np.stack([(12 * xi - 6) / h**2, (6 * xi - 4) / h, (6 - 12 * xi) / h**2, (6 * xi - 2) / h], axis=1)
    raise ValueError(f"hermite_shapes: derivative {derivative!r} not available (0, 1 or 2)")


class BeamInterpolation:
    """Interpolation of one beam's nodal data [r_0, r'_0, r_1, r'_1, ...] to quadrature points.

    Attributes:
        stations: node stations y_k [m]; y: quadrature stations [m]; weights: quadrature weights [m];
        matrix: (n_points, 2 n_nodes) with rows such that r(y_g) = matrix[g] @ nodal (nodal stacked by rows);
        slope_matrix, curvature_matrix: the same for r'(y_g) [-] and r''(y_g) [1/m].
    """

    def __init__(self, stations: np.ndarray, points_per_element: int = 4):
        self.stations = np.asarray(stations, dtype=float)
        xi, wi = np.polynomial.legendre.leggauss(points_per_element)
        xi, wi = 0.5 * (xi + 1.0), 0.5 * wi
        n_nodes = len(self.stations)
        rows, ys, ws = ([], [], []), [], []
        for k, (a, b) in enumerate(zip(self.stations[:-1], self.stations[1:])):
            h = b - a
            for derivative, out in enumerate(rows):
                block = np.zeros((len(xi), 2 * n_nodes))
                block[:, 2 * k: 2 * k + 4] = hermite_shapes(xi, h, derivative)
                out.append(block)
            ys.append(a + h * xi)
            ws.append(h * wi)
        self.matrix, self.slope_matrix, self.curvature_matrix = (np.vstack(r) for r in rows)
        self.y = np.concatenate(ys)
        self.weights = np.concatenate(ws)


def rotation_2d(theta: float) -> np.ndarray:
    """Planar rotation matrix R(theta) (hub frame -> inertial plane components)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def cross_2d(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Scalar (z) cross product of rows of (N, 2) arrays."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def first_columns(p: np.ndarray) -> np.ndarray:
    """(N, 3) first columns A e_x of the rotation matrices of Euler parameters p (N, 4), scalar first
    (normalised first)."""
    p = p / np.linalg.norm(p, axis=1, keepdims=True)
    p0, p1, p2, p3 = p.T
    return np.stack([p0**2 + p1**2 - p2**2 - p3**2, 2 * (p1 * p2 + p0 * p3), 2 * (p1 * p3 - p0 * p2)], axis=1)


def global_angular_velocities(p: np.ndarray, p_t: np.ndarray) -> np.ndarray:
    """(N, 3) angular velocities omega = 2 G(p) dp/dt [rad/s], inertial components, G = [-p_v, p0 I + [p_v]x]."""
    p0, pv = p[:, 0], p[:, 1:]
    return 2 * (-p_t[:, :1] * pv + p0[:, None] * p_t[:, 1:] + np.cross(pv, p_t[:, 1:]))


def euler_parameter_rates(omega: np.ndarray, p: np.ndarray) -> np.ndarray:
    """dp/dt = (1/2) [-p_v.omega; p0 omega - p_v x omega] [1/s] of Euler parameters p at inertial omega [rad/s]."""
    p = np.asarray(p, float)
    return 0.5 * np.concatenate([[-p[1:] @ omega], p[0] * omega - np.cross(p[1:], omega)])
