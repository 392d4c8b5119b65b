"""Attitude kinematics: quaternions (scalar first, body -> inertial), rotation matrices, skew matrices."""
from __future__ import annotations

import math

import numpy as np


def skew(v) -> np.ndarray:
    """[v]x such that skew(v) @ w = v x w."""
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def rotation_matrix(q) -> np.ndarray:
    """C(q): body components -> inertial components, for a unit quaternion q = (q0, q1, q2, q3)."""
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def quaternion_rate(q, omega) -> np.ndarray:
    """dq/dt = 1/2 q (x) (0, omega), omega the body angular rate [rad/s]."""
    w, x, y, z = q
    p, r, s = omega
    return 0.5 * np.array([-x * p - y * r - z * s,
                           w * p + y * s - z * r,
                           w * r + z * p - x * s,
                           w * s + x * r - y * p])


def quaternion_multiply(a, b) -> np.ndarray:
    """a (x) b, Hamilton product (scalar first)."""
    w1, x1, y1, z1 = np.asarray(a, dtype=float).tolist()      # Python floats: 5x faster than numpy scalars
    w2, x2, y2, z2 = np.asarray(b, dtype=float).tolist()
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def rotation_vector_to_quaternion(theta) -> np.ndarray:
    """Quaternion of a rotation by |theta| about theta/|theta| [rad]."""
    x, y, z = np.asarray(theta, dtype=float).tolist()
    angle = math.sqrt(x * x + y * y + z * z)
    if angle < 1e-12:
        norm = math.sqrt(1.0 + 0.25 * angle**2)
        return np.array([1.0 / norm, 0.5 * x / norm, 0.5 * y / norm, 0.5 * z / norm])
    k = math.sin(angle / 2) / angle
    return np.array([math.cos(angle / 2), k * x, k * y, k * z])


def rotation_vectors_to_quaternions(theta) -> np.ndarray:
    """rotation_vector_to_quaternion of each row of theta (m x 3) [rad], m x 4, with the same operations in the
    same order (sqrt of x x + y y + z z, math.sin and math.cos of |theta| / 2): bit for bit the same quaternions."""
    theta = np.asarray(theta, dtype=float)
    x, y, z = theta[:, 0], theta[:, 1], theta[:, 2]
    angle = np.sqrt(x * x + y * y + z * z)
    small = angle < 1e-12
    half = angle / 2
    q = np.empty((len(theta), 4))
    q[:, 0] = [math.cos(a) for a in half.tolist()]
    k = np.array([math.sin(a) for a in half.tolist()]) / np.where(small, 1.0, angle)
    q[:, 1:] = k[:, None] * theta
    if small.any():
        norm = np.sqrt(1.0 + 0.25 * angle[small] ** 2)
        q[small, 0] = 1.0 / norm
        q[small, 1:] = 0.5 * theta[small] / norm[:, None]
    return q


def attitude_error(q) -> np.ndarray:
    """Small-angle attitude error 2 sign(q0) q_vec [rad] of q against the identity (the target attitude)."""
    q = np.asarray(q, dtype=float)
    return 2.0 * np.sign(q[0] if q[0] != 0 else 1.0) * q[1:]
