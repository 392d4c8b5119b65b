"""The ROM's equations of motion, defined once, symbolically (CasADi), for Python evaluation and C generation.

`CoupledROM` (plant/rom.py) computes the model data (mode shapes, mass moments, PZT and load columns) from a
parameter set and evaluates these functions; fmus/c/ generates the C of the same functions for the C FMU, and
plant/rom_core.py compiles that C for the Python plant. There is no other copy of the equations.

The data enter as one parameter vector p (`DataLayout`), so one generated C source serves every satellite of
the same dimensions. With the deflected point p = p0 + n w, w = psi^T W, the beam integrals reduce exactly to
mass moments of the undeformed beams (plant/rom.py computes them by Gauss-Legendre quadrature):

    s0 = int p0 dm,  P0 = int p0 p0^T dm,  A = int n psi^T dm,  Bw = int (p0 x n) psi^T dm,  Mee = int psi psi^T dm,
    G_k = int psi_k n p0^T dm,  N_kl = int psi_k psi_l n n^T dm.

Then T_k = int psi_k n p^T dm = G_k + sum_l W_l N_kl, R = int (psi^T dW/dt) n p^T dm = sum_k dW_k/dt T_k and

    s   = int p dm = s0 + A W
    pp  = int p p^T dm = P0 + sum_k W_k (T_k + G_k^T)
    M(W) = [[m_tot I, -[s]x, A], [[s]x, J_h + tr(pp) I - pp, Bw], [A^T, Bw^T, Mee]]      (nu = (v, omega, dW/dt))
    h_v  = omega x (m_tot v + 2 A dW/dt + omega x s)
    h_w  = omega (v.s) - v (s.omega) + 2 omega tr R - 2 R omega - omega x (pp omega) + omega x (J_h omega + h_w)
    h_Wk = A_k . (omega x v) + omega^T T_k omega - |omega|^2 tr T_k

(h = int L_p^T (omega x a_p) dm + hub terms, a_p = v + 2 n psi^T dW/dt + omega x p: the velocity-dependent
inertia terms of Kane's equations, plant/rom.py). The equations of motion:

    M(W) dnu/dt = F_u u + F_d d - h - [0; K W + D dW/dt],   dr/dt = C(q) v,  dq/dt = 1/2 q (x) (0, omega),
    dh_w/dt = -tau_w,

solved for dnu/dt by block elimination (`accelerations`: only the hub block of M depends on W),

and the noise-free outputs y = [S W + D_r V_held, q, omega, T_tip W + D_t V_held, W] (core/ports.py order).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from . import kinematics
from .integrators import etdrk4_step


@dataclass(frozen=True)
class Dimensions:
    """Sizes that fix the structure of the equations (and of the generated C)."""
    n_q: int          # modal coordinates, all beams
    n_pzt: int        # PZT patches
    n_d: int          # disturbance inputs
    n_beams: int

    @property
    def n_u(self) -> int:
        return self.n_pzt + 3

    @property
    def n_x(self) -> int:
        return 16 + 2 * self.n_q

    @property
    def n_nu(self) -> int:
        return 6 + self.n_q

    @property
    def n_y(self) -> int:
        return self.n_pzt + 7 + self.n_beams + self.n_q


@dataclass(frozen=True)
class DataField:
    name: str
    rows: int
    cols: int
    unit: str
    description: str


class DataLayout:
    """The model data as one vector p: each field column-major, in FIELDS order."""

    def __init__(self, dims: Dimensions):
        nq, nn = dims.n_q, dims.n_nu
        self.dims = dims
        self.fields = [
            DataField("hub_mass", 1, 1, "kg", "hub mass m_h"),
            DataField("total_mass", 1, 1, "kg", "hub + beams m_tot"),
            DataField("hub_inertia", 3, 3, "kg.m2", "hub inertia J_h about the centre of mass, body frame"),
            DataField("s0", 3, 1, "kg.m", "first moment of the undeformed beams int p0 dm"),
            DataField("P0", 3, 3, "kg.m2", "second moment of the undeformed beams int p0 p0^T dm"),
            DataField("A", 3, nq, "kg0.5", "int n psi^T dm"),
            DataField("Bw", 3, nq, "kg0.5.m", "int (p0 x n) psi^T dm"),
            DataField("Mee", nq, nq, "1", "modal mass int psi psi^T dm"),
            DataField("Mee_inv", nq, nq, "1", "Mee^-1"),
            DataField("CMC", 6, 6, "mixed", "C Mee^-1 C^T, C = [A; Bw]"),
            DataField("G", 3, 3 * nq, "kg0.5.m", "G_k = int psi_k n p0^T dm, k = 1..n_q side by side"),
            DataField("N", 3, 3 * nq * nq, "1", "N_kl = int psi_k psi_l n n^T dm, (k, l) row-major side by side"),
            DataField("K", nq, nq, "1/s2", "modal stiffness"),
            DataField("D", nq, nq, "1/s", "modal damping"),
            DataField("Fu", nn, dims.n_u, "mixed", "generalized force per input (PZT volts, wheel torques)"),
            DataField("Fd", nn, dims.n_d, "mixed", "generalized force per disturbance input"),
            DataField("S", dims.n_pzt, nq, "V/(kg0.5.m)", "PZT sensor voltage per modal coordinate"),
            DataField("Dr", dims.n_pzt, dims.n_pzt, "1", "PZT sensor feedthrough of the held voltages"),
            DataField("tip", dims.n_beams, nq, "m/(kg0.5.m)", "tip deflection per modal coordinate"),
            DataField("Dt", dims.n_beams, dims.n_pzt, "m/V", "tip feedthrough of the held voltages"),
        ]
        self.offsets = np.cumsum([0] + [f.rows * f.cols for f in self.fields])

    @property
    def size(self) -> int:
        return int(self.offsets[-1])

    def pack(self, values: dict[str, np.ndarray]) -> np.ndarray:
        missing = [f.name for f in self.fields if f.name not in values]
        if missing:
            raise KeyError(f"ROM data lacks field(s) {missing}")
        out = []
        for f in self.fields:
            arr = np.asarray(values[f.name], dtype=float)
            if arr.size != f.rows * f.cols:
                raise ValueError(f"ROM data field {f.name}: {arr.shape} does not hold {f.rows} x {f.cols}")
            out.append(arr.reshape(f.rows, f.cols).ravel(order="F"))
        return np.concatenate(out)

    def unpack(self, p) -> dict:
        """name -> (rows, cols) slice of the vector p (CasADi or numpy), column-major."""
        out = {}
        for f, a, b in zip(self.fields, self.offsets[:-1], self.offsets[1:]):
            out[f.name] = ca.reshape(p[int(a):int(b)], f.rows, f.cols)
        return out


def _sx(arr) -> ca.SX:
    """A numpy object array of CasADi scalars (kinematics.* on scalar lists) as one SX matrix."""
    arr = np.asarray(arr, dtype=object)
    if arr.ndim == 1:
        return ca.vertcat(*arr)
    return ca.vertcat(*[ca.horzcat(*row) for row in arr])


def _hub_block_and_forces(dims: Dimensions, data: dict, x, Q):
    """The W-dependent hub block H(W) = M[:6, :6] and the right-hand side F = Q - h - [0; K W + D dW/dt] of
    M dnu/dt = F (module docstring), as SX expressions; Q the applied generalized forces (F_u u + F_d d)."""
    nq = dims.n_q
    eta, v, omega = x[7:7 + nq], x[7 + nq:10 + nq], x[10 + nq:13 + nq]
    eta_dot, h_wheel = x[13 + nq:13 + 2 * nq], x[13 + 2 * nq:16 + 2 * nq]
    G = [data["G"][:, 3 * k:3 * k + 3] for k in range(nq)]
    T = []
    for k in range(nq):
        Tk = G[k]
        for l in range(nq):
            Tk = Tk + eta[l] * data["N"][:, 3 * (k * nq + l):3 * (k * nq + l) + 3]
        T.append(Tk)
    s = data["s0"] + data["A"] @ eta
    pp = data["P0"]
    R = ca.SX.zeros(3, 3)
    for k in range(nq):
        pp = pp + eta[k] * (T[k] + G[k].T)
        R = R + eta_dot[k] * T[k]
    m_tot, J_h = data["total_mass"], data["hub_inertia"]
    I3 = ca.SX.eye(3)
    S = _sx(kinematics.skew(ca.vertsplit(s)))
    H = ca.blockcat([[m_tot * I3, -S], [S, J_h + ca.trace(pp) * I3 - pp]])
    h_v = ca.cross(omega, m_tot * v + 2 * (data["A"] @ eta_dot) + ca.cross(omega, s))
    h_w = (omega * ca.dot(v, s) - v * ca.dot(s, omega) + 2 * omega * ca.trace(R) - 2 * (R @ omega)
           - ca.cross(omega, pp @ omega) + ca.cross(omega, J_h @ omega + h_wheel))
    w_x_v = ca.cross(omega, v)
    w2 = ca.dot(omega, omega)
    h_q = ca.vertcat(*[ca.dot(data["A"][:, k], w_x_v) + ca.bilin(T[k], omega, omega) - w2 * ca.trace(T[k])
                       for k in range(nq)])
    F = Q - ca.vertcat(h_v, h_w, h_q + data["K"] @ eta + data["D"] @ eta_dot)
    return H, F


def _coupling(data: dict):
    """C = M[:6, 6:] = [A; Bw], constant."""
    return ca.vertcat(data["A"], data["Bw"])


def mass_matrix(dims: Dimensions, data: dict, eta):
    """M(W) = [[H(W), C], [C^T, Mee]] (module docstring)."""
    x = ca.vertcat(ca.SX.zeros(7), eta, ca.SX.zeros(dims.n_x - 7 - dims.n_q))
    H, _ = _hub_block_and_forces(dims, data, x, ca.SX.zeros(dims.n_nu))
    C = _coupling(data)
    return ca.blockcat([[H, C], [C.T, data["Mee"]]])


def accelerations(dims: Dimensions, data: dict, x, Q):
    """dnu/dt = M(W)^-1 F by block elimination: only the 6 x 6 hub block H depends on W, so with the constant
    Mee^-1 and C Mee^-1 C^T (data) the Schur complement H - C Mee^-1 C^T is the only matrix solved per call:

        y = Mee^-1 F_q,   (H - C Mee^-1 C^T) a_h = F_h - C y,   a_q = y - Mee^-1 C^T a_h.
    """
    H, F = _hub_block_and_forces(dims, data, x, Q)
    C = _coupling(data)
    y = data["Mee_inv"] @ F[6:]
    a_h = ca.solve(H - data["CMC"], F[:6] - C @ y)
    return ca.vertcat(a_h, y - data["Mee_inv"] @ (C.T @ a_h))


def rates(dims: Dimensions, data: dict, x, Q, tau_w):
    """dx/dt for applied generalized forces Q and wheel torques tau_w (SX)."""
    nq = dims.n_q
    q = ca.vertsplit(x[3:7])
    v, omega = x[7 + nq:10 + nq], x[10 + nq:13 + nq]
    r_dot = _sx(kinematics.rotation_matrix(q)) @ v
    q_dot = _sx(kinematics.quaternion_rate(q, ca.vertsplit(omega)))
    return ca.vertcat(r_dot, q_dot, x[13 + nq:13 + 2 * nq], accelerations(dims, data, x, Q), -tau_w)


class ROMEquations:
    """The CasADi functions of the ROM for dimensions `dims`; every function takes the data vector p last.

        dynamics(x, u, d, p) -> dx/dt
        linearize(x, u, d, p) -> (dx/dt, A, B, E)     exact Jacobians by algorithmic differentiation
        mass_matrix(W, p) -> M(W)
        outputs(x, V_held, p) -> noise-free outputs (module docstring)
        step(x, u, d, p, ops) -> state after one ETDRK4 step (plant/integrators.py), quaternion renormalised
    """

    def __init__(self, dims: Dimensions):
        self.dims = dims
        self.layout = DataLayout(dims)

    def _symbols(self, kind):
        d = self.dims
        return (kind.sym("x", d.n_x), kind.sym("u", d.n_u), kind.sym("d", d.n_d), kind.sym("p", self.layout.size))

    @cached_property
    def _rates(self) -> ca.Function:
        """SX function (x, Q, tau_w, p) -> dx/dt."""
        d = self.dims
        x, Q, tau, p = (ca.SX.sym("x", d.n_x), ca.SX.sym("Q", d.n_nu), ca.SX.sym("tau_w", 3),
                        ca.SX.sym("p", self.layout.size))
        return ca.Function("rom_rates", [x, Q, tau, p], [rates(d, self.layout.unpack(p), x, Q, tau)])

    def _applied(self, data, u, d):
        return data["Fu"] @ u + data["Fd"] @ d, u[self.dims.n_pzt:]

    @cached_property
    def _dynamics_expr(self):
        x, u, d, p = self._symbols(ca.SX)
        Q, tau = self._applied(self.layout.unpack(p), u, d)
        return (x, u, d, p), self._rates(x, Q, tau, p)

    @cached_property
    def dynamics(self) -> ca.Function:
        (x, u, d, p), f = self._dynamics_expr
        return ca.Function("rom_dynamics", [x, u, d, p], [f], ["x", "u", "d", "p"], ["xdot"])

    @cached_property
    def linearize(self) -> ca.Function:
        (x, u, d, p), f = self._dynamics_expr
        return ca.Function("rom_linearize", [x, u, d, p],
                           [f, ca.jacobian(f, x), ca.jacobian(f, u), ca.jacobian(f, d)],
                           ["x", "u", "d", "p"], ["xdot", "A", "B", "E"])

    @cached_property
    def mass_matrix(self) -> ca.Function:
        eta, p = ca.SX.sym("W", self.dims.n_q), ca.SX.sym("p", self.layout.size)
        return ca.Function("rom_mass_matrix", [eta, p], [mass_matrix(self.dims, self.layout.unpack(p), eta)],
                           ["W", "p"], ["M"])

    @cached_property
    def outputs(self) -> ca.Function:
        dims = self.dims
        x = ca.SX.sym("x", dims.n_x)
        v_held = ca.SX.sym("v_held", dims.n_pzt)
        p = ca.SX.sym("p", self.layout.size)
        data = self.layout.unpack(p)
        nq = dims.n_q
        eta = x[7:7 + nq]
        y = ca.vertcat(data["S"] @ eta + data["Dr"] @ v_held, x[3:7], x[10 + nq:13 + nq], data["tip"] @ eta + data["Dt"] @ v_held, eta)
        return ca.Function("rom_outputs", [x, v_held, p], [y], ["x", "v_held", "p"], ["y"])

    @cached_property
    def step(self) -> ca.Function:
        """MX: the applied forces once per step, then ETDRK4 calling the SX rates four times."""
        x, u, d, p = self._symbols(ca.MX)
        n = self.dims.n_x
        ops = ca.MX.sym("ops", n, 7 * n)
        Q, tau = self._applied(self.layout.unpack(p), u, d)
        z = etdrk4_step(x, lambda s: self._rates(s, Q, tau, p), ops, n)
        q = z[3:7]
        z = ca.vertcat(z[:3], q / ca.norm_2(q), z[7:])
        return ca.Function("rom_step", [x, u, d, p, ops], [z], ["x", "u", "d", "p", "ops"], ["x_next"])

    def functions(self) -> list[ca.Function]:
        """The functions a compiled core holds (plant/rom_core.py, fmus/c/)."""
        return [self.step, self.dynamics, self.linearize, self.outputs, self.mass_matrix]
