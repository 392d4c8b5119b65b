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
plant/pzt.py), external point forces f n_i at stations y_f (Q_ext = L_p(y_f)^T f n_i, Eq. 5),
distributed loads and hub torques. PZT moment pairs are internal: they enter only the modal rows, so they
exert no net force or torque on the satellite. Reaction wheels store momentum h_w (body components):
dh_w/dt = -tau_w, and the hub feels +tau_w, so total angular momentum including the wheels is conserved.

The rigid motion is exact (nonlinear, gyroscopic); the elastic deflection is small (linear in W along the
fixed direction n_i, no axial shortening): the truth plant (plant/truth.py) drops that assumption.

State x = [r (3), q (4), W (n_q), v (3), omega (3), dW/dt (n_q), h_w (3)], with r the hub's inertial position [m],
q the attitude quaternion (scalar first, body -> inertial), v the hub velocity [m/s] and omega the body rate
[rad/s] in body components. Inputs u = [V (n_pzt) [V], tau_w (3) [N m]]; disturbances d = [point forces [N] per
beam and station, distributed-load amplitudes p_i [N/m] per beam (load p_i s_i(y), s_i from BeamParams.load_shape),
hub torque (3) [N m]], in the order of plant/ports.py.

The mode shapes are those of the stepped beam (plant/modes.beam_modes: the composite section over every patch,
finite-element eigen-analysis); integrals over the beams are Gauss-Legendre sums per element of that mesh with
the section's rhoA (exact to round-off for the products of mode shapes).
Time integration (`integrate`) is an exponential integrator (ETDRK4) that is stable for any modal frequency.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import eigh, expm

from . import pzt
from .kinematics import quaternion_rate, rotation_matrix, skew
from .modes import beam_modes, modal_damping_ratios
from flexsat.core.design_model import DesignModel
from flexsat.core.params import SatelliteParams


def _cross(a, b) -> np.ndarray:
    """Row-wise cross product of (N, 3) arrays, or of a 3-vector against rows (as one matmul with its skew
    matrix: a x b_j = [a]x b_j), cheaper than np.cross on these small arrays."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.ndim == 1:
        return b @ skew(a).T
    if b.ndim == 1:
        return a @ skew(b)
    out = np.empty(a.shape)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def _skew_rows(a) -> np.ndarray:
    """(N, 3, 3) stack of skew matrices [a_j]x of the rows of a (N, 3)."""
    S = np.zeros((len(a), 3, 3))
    S[:, 0, 1], S[:, 0, 2], S[:, 1, 2] = -a[:, 2], a[:, 1], -a[:, 0]
    S[:, 1, 0], S[:, 2, 0], S[:, 2, 1] = a[:, 2], -a[:, 1], a[:, 0]
    return S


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


class CoupledROM(DesignModel):
    """Nonlinear coupled hub-beam model built from a `SatelliteParams`; the controllers' design model
    (flexsat.core.design_model.DesignModel).

    Main methods: `dynamics(x, u, d)` (dx/dt), `linearize` (f and its exact Jacobians), `jacobians` (the same
    by central differences, an independent check), `integrate`, `sensor_voltages`, `tip_deflections`, `energy`,
    `linear_momentum`, `angular_momentum`, `natural_frequencies` and `initial_state`.
    """

    def __init__(self, params: SatelliteParams):
        self.params = params
        self.modes = [beam_modes(b) for b in params.beams]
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
            y, w, rho_a = md.quadrature()
            nk = len(y)
            e, n = np.asarray(b.axis, float), np.asarray(b.deflection, float)
            p0.append(np.asarray(b.root, float) + np.outer(y, e))
            mass.append(rho_a * w)
            full = np.zeros((nk, self.n_q))
            full[:, sl] = md.psi(y)
            shapes.append(full)
            normals.append(np.tile(n, (nk, 1)))
            weights.append(w * b.load_shape(y))            # distributed-load weights: int s(y) (.) dy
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
        zeta = np.concatenate([modal_damping_ratios(md.omega, b.damping_ratio, b.damping_model)
                               for b, md in zip(params.beams, self.modes)])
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
        # Residual flexibility of the truncated modes (static correction, "mode-acceleration" readout): the exact
        # static sensor response to the PZT voltages minus the part the kept modes carry, S K^-1 B per beam.
        # The truncated modes (> 56 Hz, stiffness-proportional damping zeta_s >= 0.17) follow a held voltage
        # quasi-statically within a sample; without this term a collocated patch reads 0.0086 instead of 0.037 V/V
        # (tip patch: 1e-4 instead of 0.037) and an estimator on the ROM misreads the truth plant (docs/nmpc.md).
        exact = np.zeros((self.n_pzt, self.n_pzt))
        for k, (i, _, sensor) in enumerate(params.patches()):
            for j, (i2, _, actuator) in enumerate(params.patches()):
                if i == i2:
                    exact[k, j] = pzt.static_sensor_response(params.beams[i], sensor, actuator)
        self.sensor_feedthrough = exact - self.sensor_matrix @ (self.pzt_modal_force / omega[:, None] ** 2)
        self.tip_matrix = np.zeros((len(params.beams), self.n_q))
        for i, (b, md, sl) in enumerate(zip(params.beams, self.modes, self.modal_slices)):
            self.tip_matrix[i, sl] = md.psi([b.length])[0]
        # The same static correction on the tip output: each patch's closed-form static tip deflection minus the
        # kept modes' share, T K^-1 B. Without it the tip patch's static tip is 65 % low with 3 modes.
        exact_tip = np.zeros((len(params.beams), self.n_pzt))
        for k, (i, _, patch) in enumerate(params.patches()):
            exact_tip[i, k] = pzt.static_tip_deflection(params.beams[i], patch, 1.0)
        self.tip_feedthrough = exact_tip - self.tip_matrix @ (self.pzt_modal_force / omega[:, None] ** 2)

        # Point-force stations, in port order: undeformed body-frame position p0, direction n, shapes psi there.
        p0_st, n_st, psi_st = [], [], []
        for b, md, sl in zip(params.beams, self.modes, self.modal_slices):
            for s in b.force_stations:
                full = np.zeros(self.n_q)
                full[sl] = md.psi([s])[0]
                p0_st.append(np.asarray(b.root, float) + s * np.asarray(b.axis, float))
                n_st.append(np.asarray(b.deflection, float))
                psi_st.append(full)
        self._station_p0 = np.array(p0_st).reshape(-1, 3)
        self._station_n = np.array(n_st).reshape(-1, 3)
        self._station_psi = np.array(psi_st).reshape(-1, self.n_q)
        self._etd_cache: dict[float, dict[str, np.ndarray]] = {}
        # f is affine in u and d with W-independent generalized-force columns: PZT modal forces, wheel torques,
        # point forces f n at stations p0 + n w (moment (p0 + n w) x n f = p0 x n f), distributed loads p s(y) n.
        nn = 6 + self.n_q
        self._Fu = np.zeros((nn, self.n_u))
        self._Fu[6:, :self.n_pzt] = self.pzt_modal_force
        self._Fu[3:6, self.n_pzt:] = np.eye(3)
        # Disturbance vector positions (plant/ports.py order: per beam its point forces, then its distributed load):
        # force_ports[k] is the index in d of the k-th point force, load_ports[i] that of beam i's distributed load.
        self.force_ports, self.load_ports = [], []
        for b in params.beams:
            start = len(self.force_ports) + len(self.load_ports)
            self.force_ports += list(range(start, start + len(b.force_stations)))
            self.load_ports.append(start + len(b.force_stations))
        self._Fd = np.zeros((nn, self.n_d))
        fp = self.force_ports
        self._Fd[:3, fp] = self._station_n.T
        self._Fd[3:6, fp] = np.cross(self._station_p0, self._station_n).T
        self._Fd[6:, fp] = self._station_psi.T
        for i, col in enumerate(self.load_ports):
            on = self._owner == i
            F = self._n[on] * self._w[on][:, None]
            self._Fd[:3, col] = F.sum(axis=0)
            self._Fd[3:6, col] = np.cross(self._p0[on], F).sum(axis=0)
            self._Fd[6:, col] = self._psi[on].T @ self._w[on]
        self._Fd[3:6, -3:] = np.eye(3)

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

    def _inertia_terms(self, x):
        """Deformed points p, a_p = v + 2 du_p/dt + omega x p, m c_p = m omega x a_p, [omega]x and h(W, nu).

        The point accelerations are a_p = L_p dnu/dt + c_p; h = (sum m c_p + m_h omega x v,
        sum m p x c_p + omega x (J_h omega + h_w), sum m psi (n . c_p)).
        """
        L = self.layout
        omega, v = x[L.rate], x[L.velocity]
        p = self._points(x[L.modal])
        Sw = skew(omega)
        a = v + self._n * (2.0 * (self._psi @ x[L.modal_rate]))[:, None] + p @ Sw.T
        mc = self._m[:, None] * (a @ Sw.T)
        h = np.empty(6 + self.n_q)
        h[:3] = mc.sum(axis=0) + self.hub_mass * (Sw @ v)
        h[3:6] = _cross(p, mc).sum(axis=0) + Sw @ (self.hub_inertia @ omega + x[L.wheel_momentum])
        h[6:] = self._psi.T @ (mc * self._n).sum(axis=1)
        return p, a, mc, Sw, h

    def generalized_forces(self, x, u, d) -> np.ndarray:
        """Q - h: applied generalized forces minus velocity-dependent inertia terms, for nu."""
        L = self.layout
        x = np.asarray(x, dtype=float)
        rhs = self._Fu @ np.asarray(u, dtype=float) + self._Fd @ np.asarray(d, dtype=float)
        rhs -= self._inertia_terms(x)[-1]
        rhs[6:] -= self.stiffness @ x[L.modal] + self.damping @ x[L.modal_rate]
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
    def sensor_voltages(self, x, voltages=None) -> np.ndarray:
        """Noise-free PZT sensor voltages [V]: S W + D_r V, D_r = `sensor_feedthrough` the quasi-static response of
        the truncated modes to the PZT voltages V held at the moment (omitted when V is None)."""
        v = self.sensor_matrix @ x[self.layout.modal]
        return v if voltages is None else v + self.sensor_feedthrough @ voltages

    def tip_deflections(self, x, voltages=None) -> np.ndarray:
        """Tip deflection of each beam in the hub frame [m]: T W + D_t V, D_t = `tip_feedthrough` the truncated
        modes' quasi-static tip deflection under the PZT voltages V held at the moment (omitted when V is None)."""
        w = self.tip_matrix @ x[self.layout.modal]
        return w if voltages is None else w + self.tip_feedthrough @ voltages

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

    def linearize(self, x, u, d=None):
        """(f, A, B, E): dx/dt = f(x, u, d) and its exact Jacobians in closed form.

        The same values as `dynamics` and `jacobians` (to round-off), without the ~60 f-evals of central
        differences (plant/rom.py is the one model; controllers linearise it at every sample through this).

        With c_p = omega x (v + 2 du_p/dt + omega x p) the remainder of the point accelerations (a_p = L_p dnu/dt
        + c_p), the generalized forces are F = Q - h with h = (sum m c_p + m_h omega x v,
        sum m p x c_p + omega x (J_h omega + h_w), sum m psi (n . c_p)). Differentiating dnu/dt = M(W)^-1 F:

            d(dnu/dt)/dz = M^-1 (dF/dz - dM/dz dnu/dt),

        where only the W-columns carry dM/dW_k dnu/dt: ds/dW_k = int n psi_k dm = a_k and
        d(int p p^T dm)/dW_k = G_k + G_k^T, G_k = int psi_k n p^T dm, so that
        dM/dW_k dnu/dt = (alpha_omega x a_k, a_k x alpha_v + (2 tr G_k I - G_k - G_k^T) alpha_omega, 0).
        The PZT and point-force terms are affine in u, d; forces along n at positions p0 + n w add no
        W-dependence to their moments (n x n = 0). Kinematics: dr/dt = C(q) v with
        C v = v + 2 q0 q_v x v + 2 q_v x (q_v x v), dq/dt = 1/2 q (x) (0, omega), dW/dt = dW/dt, dh_w/dt = -tau_w.
        """
        L = self.layout
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        d = np.zeros(self.n_d) if d is None else np.asarray(d, dtype=float)
        nq, nn = self.n_q, 6 + self.n_q
        eta, v, omega = x[L.modal], x[L.velocity], x[L.rate]
        eta_dot, h_w, q = x[L.modal_rate], x[L.wheel_momentum], x[L.quaternion]
        m, n, psi = self._m, self._n, self._psi

        Minv = np.linalg.inv(self.mass_matrix(eta))
        p, a, mc, Sw, h = self._inertia_terms(x)
        F = self._Fu @ u + self._Fd @ d - h
        F[6:] -= self.stiffness @ eta + self.damping @ eta_dot
        nu_dot = Minv @ F
        alpha_v, alpha_w = nu_dot[:3], nu_dot[3:6]

        Sw_n = n @ Sw.T                                                # omega x n_j
        # dc_j/dz for z = v, omega, dW/dt, W: (N, 3, k)
        dc = np.empty((len(m), 3, nn + nq))
        dc[:, :, :3] = Sw
        dc[:, :, 3:6] = -_skew_rows(a) - Sw @ _skew_rows(p)
        dc[:, :, 6:nn] = 2.0 * Sw_n[:, :, None] * psi[:, None, :]
        dc[:, :, nn:] = (Sw_n @ Sw.T)[:, :, None] * psi[:, None, :]
        mdc = m[:, None, None] * dc
        dF = np.empty((nn, nn + nq))                                   # columns: v, omega, dW/dt, W
        dF[:3] = -mdc.sum(axis=0)
        dF[3:6] = -np.einsum("jab,jbk->ak", _skew_rows(p), mdc)
        dF[6:] = -psi.T @ np.einsum("ja,jak->jk", n, mdc)
        dF[:3, :3] -= self.hub_mass * Sw
        dF[:3, 3:6] += self.hub_mass * skew(v)
        dF[3:6, 3:6] += skew(self.hub_inertia @ omega + h_w) - Sw @ self.hub_inertia
        dF[3:6, nn:] += _cross(mc, n).T @ psi                          # d(p x m c)/dW through p = p0 + n w
        dF[6:, 6:nn] -= self.damping
        dF[6:, nn:] -= self.stiffness
        # Mass-matrix derivative along W times the accelerations.
        G = ((m[:, None] * psi).T @ (n[:, :, None] * p[:, None, :]).reshape(len(m), 9)).reshape(nq, 3, 3)
        dpp = G + G.transpose(0, 2, 1)                                 # G_k = int psi_k n p^T dm
        trace = 2.0 * (m[:, None] * psi).T @ (n * p).sum(axis=1)       # tr(G_k + G_k^T)
        dM_nu = np.empty((nn, nq))
        dM_nu[:3] = _cross(alpha_w, self._M_v_eta.T).T
        dM_nu[3:6] = (_cross(self._M_v_eta.T, alpha_v) + trace[:, None] * alpha_w - dpp @ alpha_w).T
        dM_nu[6:] = 0.0
        dF[:, nn:] -= dM_nu

        A = np.zeros((L.size, L.size))
        nu = L.generalized_velocity
        A[nu, nu] = Minv @ dF[:, :nn]
        A[nu, L.modal] = Minv @ dF[:, nn:]
        A[nu, L.wheel_momentum] = -Minv[:, 3:6] @ Sw
        A[L.modal, L.modal_rate] = np.eye(nq)
        q0, qv = q[0], q[1:]
        R = rotation_matrix(q)
        A[L.position, L.velocity] = R
        Sq = skew(qv)
        qv_x_v = Sq @ v
        A[L.position, 3] = 2.0 * qv_x_v
        A[L.position, 4:7] = -2.0 * (q0 * skew(v) + skew(qv_x_v) + Sq @ skew(v))
        iq = L.quaternion.start
        A[iq, iq + 1:iq + 4] = -0.5 * omega
        A[iq + 1:iq + 4, iq] = 0.5 * omega
        A[iq + 1:iq + 4, iq + 1:iq + 4] = -0.5 * Sw
        A[iq, L.rate] = -0.5 * qv
        A[iq + 1:iq + 4, L.rate] = 0.5 * (q0 * np.eye(3) + Sq)
        B, E = self._input_columns(Minv)
        f = np.zeros(L.size)
        f[L.position] = R @ v
        f[L.quaternion] = quaternion_rate(q, omega)
        f[L.modal] = eta_dot
        f[nu] = nu_dot
        f[L.wheel_momentum] = -u[self.n_pzt:]
        return f, A, B, E

    def _input_columns(self, Minv):
        """B = df/du and E = df/dd given M(W)^-1 (f is affine in u and d, with constant force columns)."""
        L = self.layout
        B = np.zeros((L.size, self.n_u))
        E = np.zeros((L.size, self.n_d))
        B[L.generalized_velocity] = Minv @ self._Fu
        B[L.wheel_momentum, self.n_pzt:] = -np.eye(3)
        E[L.generalized_velocity] = Minv @ self._Fd
        return B, E

    def input_matrices(self, x) -> tuple[np.ndarray, np.ndarray]:
        """B = df/du and E = df/dd at state x: exact, since f is affine in u and d for fixed x."""
        eta = np.asarray(x, dtype=float)[self.layout.modal]
        return self._input_columns(np.linalg.inv(self.mass_matrix(eta)))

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
    def _etd_operators(self, h: float):
        """exp(A0 h), exp(A0 h/2), h/2 phi1(A0 h/2) and the ETDRK4 weights h f1, h f2, h f3 for step h."""
        if h not in self._etd_cache:
            A0 = self.linearize(self.initial_state(), np.zeros(self.n_u))[1]
            E, phi1, phi2, phi3 = _phi_functions(A0 * h)
            E_half, phi1_half, _, _ = _phi_functions(A0 * h / 2)
            self._etd_cache[h] = dict(
                A0=A0, E=E, E_half=E_half, half_phi1=0.5 * h * phi1_half,
                f1=h * (phi1 - 3 * phi2 + 4 * phi3), f2=h * (phi2 - 2 * phi3), f3=h * (4 * phi3 - phi2))
        return self._etd_cache[h]

    def integrate(self, x, u, d, duration: float, max_step: float = 1e-2) -> np.ndarray:
        """Advance x over `duration` [s] with u, d held (zero-order hold); returns the new state.

        ETDRK4 exponential integrator (Cox & Matthews 2002): the linear part A0 of f at rest, which holds
        every stiff modal frequency, is integrated exactly through exp(A0 h) and the phi-functions; the
        remainder N(x) = f(x) - A0 x (rigid-body nonlinearity, inputs) by a 4th-order scheme. Fixed step
        h <= max_step; stable for any modal frequency, exact for constant N (static deflections and momentum
        balances are kept). The quaternion is renormalised after each step. Measured: a 20 N impulse under PD
        control with h = 10 ms differs from h = 1 ms by 5e-7 of the peak tip deflection.
        """
        n = max(1, int(np.ceil(duration / max_step - 1e-9)))
        h = duration / n
        op = self._etd_operators(h)
        A0, E, Eh, P = op["A0"], op["E"], op["E_half"], op["half_phi1"]
        x = np.asarray(x, dtype=float).copy()

        def remainder(z):
            return self.dynamics(z, u, d) - A0 @ z

        qs = self.layout.quaternion
        for _ in range(n):
            nx = remainder(x)
            ex = Eh @ x
            a = ex + P @ nx
            na = remainder(a)
            b = ex + P @ na
            nb = remainder(b)
            c = Eh @ a + P @ (2 * nb - nx)
            nc = remainder(c)
            x = E @ x + op["f1"] @ nx + 2 * op["f2"] @ (na + nb) + op["f3"] @ nc
            x[qs] /= np.linalg.norm(x[qs])
        return x


def _phi_functions(Z: np.ndarray):
    """exp(Z), phi1(Z), phi2(Z), phi3(Z), phi_k(Z) = sum_j Z^j / (j + k)!, from one block exponential."""
    n = Z.shape[0]
    aug = np.zeros((4 * n, 4 * n))
    aug[:n, :n] = Z
    for k in range(3):
        aug[k * n:(k + 1) * n, (k + 1) * n:(k + 2) * n] = np.eye(n)
    e = expm(aug)
    return tuple(e[:n, k * n:(k + 1) * n] for k in range(4))

