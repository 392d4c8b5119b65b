"""The reduced-order model: a free-floating rigid hub coupled with the cantilever modes of its beams.

The paper's Lagrangian model (Eq. 1-17), extended to 3-axis attitude and hub translation.

Kinematics (body frame B fixed in the hub, origin at the hub's centre of mass): a point at station y of beam i
sits at p = r_i + y e_i + u_i(y) n_i with u_i(y) = psi(y)^T W_i (Eq. 1); its velocity in body components is

    v_p = v + omega x p + (psi^T dW_i/dt) n_i = L_p(W) nu,   nu = (v, omega, dW/dt),
    L_p = [ I_3,  -[p]x,  n_i psi^T ].

Kinetic energy T = 1/2 nu^T M(W) nu (Eq. 2) with M = diag(m_h I, J_h, 0) + int L_p^T L_p dm, strain energy
U = 1/2 W^T K W (Eq. 3) with K = diag(omega_s^2) for mass-normalised modes. Kane's equations (equivalent to
Lagrange's Eq. 4 in quasi-velocities) give

    M(W) dnu/dt = Q - h(W, nu),
    h = diag(m_h omega x v, omega x (J_h omega + h_w), 0) + int L_p^T (omega x v_p + omega x (n_i du/dt)) dm,
    Q = Q_ext + [0; tau_w; B_pzt V - K W - D dW/dt],

with modal damping D = diag(2 zeta omega_s), the PZT modal forces B_pzt (Eq. 16-17, corrected, see
plant/pzt.py), external point forces f n_i at stations y_f (Q_ext = L_p(y_f)^T f n_i, Eq. 5), uniform
distributed loads and hub torques. PZT moment pairs are internal: they enter only the modal rows, so they
exert no net force or torque on the satellite. Reaction wheels store momentum h_w (body components):
dh_w/dt = -tau_w, and the hub feels +tau_w, so total angular momentum including the wheels is conserved.

The rigid motion is exact (nonlinear, gyroscopic); the elastic deflection is small (linear in W along the
fixed direction n_i, no axial shortening): the truth plant (plant/truth.py) drops that assumption.

State x = [r (3), q (4), W (n_q), v (3), omega (3), dW/dt (n_q), h_w (3)], with r the hub's inertial position [m],
q the attitude quaternion (scalar first, body -> inertial), v the hub velocity [m/s] and omega the body rate
[rad/s] in body components. Inputs u = [V (n_pzt) [V], tau_w (3) [N m]]; disturbances d = [point forces [N] per
beam and station, uniform loads [N/m] per beam, hub torque (3) [N m]], in the order of plant/ports.py.

Integrals over the beams are Gauss-Legendre sums (exact to round-off for the products of mode shapes).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import eigh, expm

from . import pzt
from .kinematics import quaternion_rate, rotation_matrix, skew
from .modes import CantileverModes
from .params import SatelliteParams


def _cross(a, b) -> np.ndarray:
    """Row-wise cross product of (N, 3) arrays (or a 3-vector against rows), cheaper than np.cross here."""
    a = np.broadcast_to(a, np.broadcast_shapes(np.shape(a), np.shape(b)))
    b = np.broadcast_to(b, a.shape)
    out = np.empty(a.shape)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


@dataclass(frozen=True)
class StateLayout:
    """Slices of the ROM state vector."""
    n_q: int

    @property
    def size(self) -> int:
        return 16 + 2 * self.n_q

    @property
    def position(self):
        return slice(0, 3)

    @property
    def quaternion(self):
        return slice(3, 7)

    @property
    def modal(self):
        return slice(7, 7 + self.n_q)

    @property
    def velocity(self):
        return slice(7 + self.n_q, 10 + self.n_q)

    @property
    def rate(self):
        return slice(10 + self.n_q, 13 + self.n_q)

    @property
    def modal_rate(self):
        return slice(13 + self.n_q, 13 + 2 * self.n_q)

    @property
    def wheel_momentum(self):
        return slice(13 + 2 * self.n_q, 16 + 2 * self.n_q)

    @property
    def generalized_velocity(self):
        """nu = (v, omega, dW/dt): contiguous in the state."""
        return slice(7 + self.n_q, 13 + 2 * self.n_q)


class CoupledROM:
    """Nonlinear coupled hub-beam model built from a `SatelliteParams`.

    Main methods: `dynamics(x, u, d)` (dx/dt), `jacobians`, `output`, `energy`, `angular_momentum`,
    `natural_frequencies`, and `initial_state`.
    """

    def __init__(self, params: SatelliteParams, quadrature_points: int | None = None):
        self.params = params
        self.modes = [CantileverModes(b.n_modes, b.length, b.mass_per_length, b.bending_stiffness)
                      for b in params.beams]
        sizes = [b.n_modes for b in params.beams]
        self.n_q = sum(sizes)
        offsets = np.concatenate([[0], np.cumsum(sizes)])
        self.modal_slices = [slice(int(a), int(b)) for a, b in zip(offsets[:-1], offsets[1:])]
        self.layout = StateLayout(self.n_q)
        self.n_pzt = params.n_patches
        self.n_u = self.n_pzt + 3
        self.n_stations = [len(b.force_stations) for b in params.beams]
        self.n_d = sum(self.n_stations) + len(params.beams) + 3
        self.hub_mass = params.hub.mass
        self.hub_inertia = np.asarray(params.hub.inertia, dtype=float)

        # Quadrature points of all beams, stacked: positions p0 (N, 3), masses m (N), shapes Psi (N, n_q),
        # deflection directions n (N, 3), load weights w (N) [m] and beam index.
        p0, mass, shapes, normals, weights, owner = [], [], [], [], [], []
        for i, (b, md, sl) in enumerate(zip(params.beams, self.modes, self.modal_slices)):
            nk = quadrature_points or 20 + 4 * b.n_modes
            xi, wi = np.polynomial.legendre.leggauss(nk)
            y = 0.5 * b.length * (xi + 1.0)
            w = 0.5 * b.length * wi
            e, n = np.asarray(b.axis, float), np.asarray(b.deflection, float)
            p0.append(np.asarray(b.root, float) + np.outer(y, e))
            mass.append(b.mass_per_length * w)
            full = np.zeros((nk, self.n_q))
            full[:, sl] = md.psi(y)
            shapes.append(full)
            normals.append(np.tile(n, (nk, 1)))
            weights.append(w)
            owner.append(np.full(nk, i))
        self._p0 = np.vstack(p0)
        self._m = np.concatenate(mass)
        self._psi = np.vstack(shapes)
        self._n = np.vstack(normals)
        self._w = np.concatenate(weights)
        self._owner = np.concatenate(owner)
        self.beam_mass = float(self._m.sum())
        self.total_mass = self.hub_mass + self.beam_mass

        # Constant blocks of the mass matrix: M_vv = m_tot I, M_v,eta = int n psi^T dm, M_eta,eta = int psi psi^T dm.
        self._M_v_eta = np.einsum("k,ka,kq->aq", self._m, self._n, self._psi)
        self._M_eta_eta = np.einsum("k,kq,kr->qr", self._m, self._psi, self._psi)
        nq = self.n_q
        self._M_const = np.zeros((6 + nq, 6 + nq))
        self._M_const[:3, :3] = self.total_mass * np.eye(3)
        self._M_const[:3, 6:] = self._M_v_eta
        self._M_const[6:, :3] = self._M_v_eta.T
        M_w_eta = np.einsum("k,ka,kq->aq", self._m, np.cross(self._p0, self._n), self._psi)
        self._M_const[3:6, 6:] = M_w_eta
        self._M_const[6:, 3:6] = M_w_eta.T
        self._M_const[6:, 6:] = self._M_eta_eta

        omega = np.concatenate([md.omega for md in self.modes])
        zeta = np.concatenate([np.full(b.n_modes, b.damping_ratio) for b in params.beams])
        self.modal_omega = omega
        self.stiffness = np.diag(omega**2)
        self.damping = np.diag(2.0 * zeta * omega)

        # PZT: modal force per volt B_pzt (n_q, n_pzt), sensor rows (n_pzt, n_q) [V per unit W].
        self.pzt_modal_force = np.zeros((self.n_q, self.n_pzt))
        self.sensor_matrix = np.zeros((self.n_pzt, self.n_q))
        for k, (i, _, patch) in enumerate(params.patches()):
            b, md, sl = params.beams[i], self.modes[i], self.modal_slices[i]
            self.pzt_modal_force[sl, k] = pzt.modal_force_per_volt(b, patch, md)
            self.sensor_matrix[k, sl] = pzt.sensor_gain(b, patch) * pzt.slope_difference_shapes(md, patch)
        self.tip_matrix = np.zeros((len(params.beams), self.n_q))
        for i, (b, md, sl) in enumerate(zip(params.beams, self.modes, self.modal_slices)):
            self.tip_matrix[i, sl] = md.psi([b.length])[0]

        # Point-force stations: beam index, body-frame position of the undeformed station, shapes there.
        self._stations = []
        for i, (b, md, sl) in enumerate(zip(params.beams, self.modes, self.modal_slices)):
            for s in b.force_stations:
                full = np.zeros(self.n_q)
                full[sl] = md.psi([s])[0]
                pos = np.asarray(b.root, float) + s * np.asarray(b.axis, float)
                self._stations.append((pos, np.asarray(b.deflection, float), full))
        self._station_p0 = np.array([s[0] for s in self._stations]).reshape(-1, 3)
        self._station_n = np.array([s[1] for s in self._stations]).reshape(-1, 3)
        self._station_psi = np.array([s[2] for s in self._stations]).reshape(-1, self.n_q)
        # Disturbance vector positions (plant/ports.py order: per beam its point forces, then its uniform load).
        self._force_ports, self._load_ports = [], []
        for b in params.beams:
            start = len(self._force_ports) + len(self._load_ports)
            self._force_ports += list(range(start, start + len(b.force_stations)))
            self._load_ports.append(start + len(b.force_stations))
        self._lawson_cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}

    # --- states ----------------------------------------------------------------------------------------------
    def initial_state(self, modal=None, rate=None, quaternion=None) -> np.ndarray:
        """A state at rest at the inertial origin, identity attitude, with optional W, omega, q."""
        L = self.layout
        x = np.zeros(L.size)
        x[L.quaternion] = [1.0, 0.0, 0.0, 0.0] if quaternion is None else quaternion
        if modal is not None:
            x[L.modal] = modal
        if rate is not None:
            x[L.rate] = rate
        return x

    def split_inputs(self, u) -> tuple[np.ndarray, np.ndarray]:
        u = np.asarray(u, dtype=float)
        return u[: self.n_pzt], u[self.n_pzt:]

    # --- mechanics -------------------------------------------------------------------------------------------
    def _points(self, eta):
        """Deformed positions of the quadrature points in body components."""
        w = self._psi @ eta
        return self._p0 + self._n * w[:, None]

    def mass_matrix(self, eta) -> np.ndarray:
        """M(W) of size (6 + n_q)^2 for nu = (v, omega, dW/dt).

        Only the first moment s = int p dm and the inertia J = J_h + int (p.p I - p p^T) dm depend on W;
        M_omega,eta = int (p x n) psi^T dm is constant because p x n = p0 x n.
        """
        p = self._points(eta)
        s = self._m @ p
        pp = self._mp_T(p) @ p
        M = self._M_const.copy()
        M[:3, 3:6] = -skew(s)
        M[3:6, :3] = skew(s)
        M[3:6, 3:6] = self.hub_inertia + np.trace(pp) * np.eye(3) - pp
        return M

    def _mp_T(self, p):
        return (self._m[:, None] * p).T

    def _point_velocities(self, p, v, omega, eta_dot):
        return v + _cross(omega, p) + self._n * (self._psi @ eta_dot)[:, None]

    def generalized_forces(self, x, u, d) -> np.ndarray:
        """Q - h: applied generalized forces minus velocity-dependent inertia terms, for nu."""
        L = self.layout
        eta, v, omega = x[L.modal], x[L.velocity], x[L.rate]
        eta_dot, h_w = x[L.modal_rate], x[L.wheel_momentum]
        voltages, tau_w = self.split_inputs(u)
        d = np.asarray(d, dtype=float)
        n_f = self._station_p0.shape[0]
        f_point, loads, tau_d = d[self._force_ports], d[self._load_ports], d[-3:]

        p = self._points(eta)
        u_dot = self._n * (self._psi @ eta_dot)[:, None]
        vp = v + _cross(omega, p) + u_dot
        mc = self._m[:, None] * (_cross(omega, u_dot) + _cross(omega, vp))   # a_p = L_p dnu/dt + c

        rhs = np.empty(6 + self.n_q)
        omega_x = skew(omega)
        rhs[:3] = -mc.sum(axis=0) - self.hub_mass * (omega_x @ v)
        rhs[3:6] = -_cross(p, mc).sum(axis=0) - omega_x @ (self.hub_inertia @ omega + h_w) + tau_w + tau_d
        rhs[6:] = (-self._psi.T @ (mc * self._n).sum(axis=1) + self.pzt_modal_force @ voltages
                   - self.stiffness @ eta - self.damping @ eta_dot)

        # Point forces f n at the deformed stations.
        if n_f and np.any(f_point):
            ps = self._station_p0 + self._station_n * (self._station_psi @ eta)[:, None]
            F = self._station_n * f_point[:, None]
            rhs[:3] += F.sum(axis=0)
            rhs[3:6] += _cross(ps, F).sum(axis=0)
            rhs[6:] += self._station_psi.T @ f_point
        # Uniform loads p_i n_i over each beam.
        if np.any(loads):
            per_point = loads[self._owner] * self._w
            F = self._n * per_point[:, None]
            rhs[:3] += F.sum(axis=0)
            rhs[3:6] += _cross(p, F).sum(axis=0)
            rhs[6:] += self._psi.T @ per_point
        return rhs

    def dynamics(self, x, u, d=None) -> np.ndarray:
        """dx/dt = f(x, u, d)."""
        L = self.layout
        x = np.asarray(x, dtype=float)
        d = np.zeros(self.n_d) if d is None else d
        M = self.mass_matrix(x[L.modal])
        nu_dot = np.linalg.solve(M, self.generalized_forces(x, u, d))
        q = x[L.quaternion]
        xdot = np.zeros_like(x)
        xdot[L.position] = rotation_matrix(q) @ x[L.velocity]
        xdot[L.quaternion] = quaternion_rate(q, x[L.rate])
        xdot[L.modal] = x[L.modal_rate]
        xdot[L.generalized_velocity] = nu_dot
        xdot[L.wheel_momentum] = -self.split_inputs(u)[1]
        return xdot

    # --- invariants ------------------------------------------------------------------------------------------
    def energy(self, x) -> float:
        """Kinetic + strain energy [J] (wheel spin energy not modelled)."""
        L = self.layout
        nu = x[L.generalized_velocity]
        eta = x[L.modal]
        return 0.5 * nu @ self.mass_matrix(eta) @ nu + 0.5 * eta @ self.stiffness @ eta

    def linear_momentum(self, x) -> np.ndarray:
        """Total linear momentum [N s], inertial components."""
        L = self.layout
        p = self._points(x[L.modal])
        vp = self._point_velocities(p, x[L.velocity], x[L.rate], x[L.modal_rate])
        P_body = self.hub_mass * x[L.velocity] + self._m @ vp
        return rotation_matrix(x[L.quaternion]) @ P_body

    def angular_momentum(self, x) -> np.ndarray:
        """Total angular momentum about the inertial origin [N m s], wheels included, inertial components."""
        L = self.layout
        p = self._points(x[L.modal])
        vp = self._point_velocities(p, x[L.velocity], x[L.rate], x[L.modal_rate])
        H_body = (self.hub_inertia @ x[L.rate] + (self._m[:, None] * _cross(p, vp)).sum(axis=0)
                  + x[L.wheel_momentum])
        C = rotation_matrix(x[L.quaternion])
        return C @ H_body + np.cross(x[L.position], self.linear_momentum(x))

    # --- outputs ---------------------------------------------------------------------------------------------
    def sensor_voltages(self, x) -> np.ndarray:
        """Noise-free PZT sensor voltages [V]."""
        return self.sensor_matrix @ x[self.layout.modal]

    def tip_deflections(self, x) -> np.ndarray:
        """Tip deflection of each beam in the hub frame [m]."""
        return self.tip_matrix @ x[self.layout.modal]

    # --- linear analysis -------------------------------------------------------------------------------------
    def jacobians(self, x, u, d=None, eps: float = 1e-6):
        """A = df/dx, B = df/du, E = df/dd by central differences (step eps scaled by |value| + 1)."""
        x = np.asarray(x, float)
        u = np.asarray(u, float)
        d = np.zeros(self.n_d) if d is None else np.asarray(d, float)

        def jac(fun, z):
            cols = []
            for k in range(z.size):
                h = eps * (1.0 + abs(z[k]))
                zp, zm = z.copy(), z.copy()
                zp[k] += h
                zm[k] -= h
                cols.append((fun(zp) - fun(zm)) / (2 * h))
            return np.array(cols).T

        A = jac(lambda z: self.dynamics(z, u, d), x)
        B = jac(lambda z: self.dynamics(x, z, d), u)
        E = jac(lambda z: self.dynamics(x, u, z), d)
        return A, B, E

    def input_matrices(self, x) -> tuple[np.ndarray, np.ndarray]:
        """B = df/du and E = df/dd at state x: exact, since f is affine in u and d for fixed x."""
        L = self.layout
        Minv = np.linalg.inv(self.mass_matrix(x[L.modal]))
        zero_u, zero_d = np.zeros(self.n_u), np.zeros(self.n_d)
        base = self.generalized_forces(x, zero_u, zero_d)
        B = np.zeros((L.size, self.n_u))
        E = np.zeros((L.size, self.n_d))
        for k in range(self.n_u):
            e = np.zeros(self.n_u)
            e[k] = 1.0
            B[L.generalized_velocity, k] = Minv @ (self.generalized_forces(x, e, zero_d) - base)
            B[L.wheel_momentum, k] = -e[self.n_pzt:]
        for k in range(self.n_d):
            e = np.zeros(self.n_d)
            e[k] = 1.0
            E[L.generalized_velocity, k] = Minv @ (self.generalized_forces(x, zero_u, e) - base)
        return B, E

    def natural_frequencies(self, clamped: bool = False) -> np.ndarray:
        """Undamped natural frequencies [Hz], ascending, of the linearisation at rest (rigid modes dropped).

        clamped=True: the beams' cantilever frequencies (hub held fixed).
        """
        if clamped:
            return np.sort(self.modal_omega) / (2 * np.pi)
        M = self.mass_matrix(np.zeros(self.n_q))
        K = np.zeros_like(M)
        K[6:, 6:] = self.stiffness
        lam = eigh(K, M, eigvals_only=True)
        lam = lam[lam > 1e-9 * self.stiffness.max()]
        return np.sqrt(lam) / (2 * np.pi)

    # --- integration -----------------------------------------------------------------------------------------
    def _lawson_operators(self, h: float):
        """exp(A0 h/2) and exp(A0 h) for the linear part A0 of f at rest (stiff modes integrated exactly)."""
        if h not in self._lawson_cache:
            A0, _, _ = self.jacobians(self.initial_state(), np.zeros(self.n_u))
            self._lawson_cache[h] = (expm(A0 * h / 2), expm(A0 * h), A0)
        return self._lawson_cache[h]

    def integrate(self, x, u, d, duration: float, max_step: float = 2e-3) -> np.ndarray:
        """Advance x over `duration` [s] with u, d held (zero-order hold); returns the new state.

        Lawson-RK4 exponential integrator: the linear part A0 of f at rest (which holds every stiff modal
        frequency) is integrated exactly through exp(A0 h), the remainder f - A0 x by classical RK4. Fixed
        step h <= max_step; stable for any modal frequency, 4th order in h for the nonlinear remainder.
        The quaternion is renormalised after each step.
        """
        n = max(1, int(np.ceil(duration / max_step - 1e-9)))
        h = duration / n
        E1, E2, A0 = self._lawson_operators(h)
        x = np.asarray(x, dtype=float).copy()

        def g(z):
            return self.dynamics(z, u, d) - A0 @ z

        qs = self.layout.quaternion
        for _ in range(n):
            k1 = g(x)
            k2 = g(E1 @ (x + 0.5 * h * k1))
            k3 = g(E1 @ x + 0.5 * h * k2)
            k4 = g(E2 @ x + h * (E1 @ k3))
            x = E2 @ x + (h / 6.0) * (E2 @ k1 + 2.0 * (E1 @ (k2 + k3)) + k4)
            x[qs] /= np.linalg.norm(x[qs])
        return x


def discretize(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation: Ad = exp(A dt), Bd = int_0^dt exp(A s) ds B."""
    n, m = B.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n] = A
    aug[:n, n:] = B
    e = expm(aug * dt)
    return e[:n, :n], e[:n, n:]
