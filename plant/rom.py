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
hub torque (3) [N m]], in the order of core/ports.py.

The mode shapes are those of the stepped beam (plant/modes.beam_modes: the composite section over every patch,
finite-element eigen-analysis); integrals over the beams are Gauss-Legendre sums per element of that mesh with
the section's rhoA (exact to round-off for the products of mode shapes), reduced to mass moments of the undeformed beams (`equation_data`). The equations themselves are written once, in
plant/rom_equations.py (CasADi); this class evaluates them through plant/rom_core.py (their generated C, or
CasADi's evaluator without a compiler), and the C FMU (fmus/c/) compiles the same generated C.
Time integration (`integrate`) is the ETDRK4 exponential integrator of plant/integrators.py, stable for any
modal frequency.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import eigh

from . import pzt
from .integrators import ETDRK4Operators, substeps
from .kinematics import rotation_matrix, skew
from .modes import beam_modes, modal_damping_ratios
from .rom_core import RomCore, equations
from .rom_equations import Dimensions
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

    compiled: True requires the compiled core, False uses CasADi's evaluator, None (default) compiles when gcc
    is available (plant/rom_core.py).
    """

    def __init__(self, params: SatelliteParams, compiled: bool | None = None):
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
        # f is affine in u and d with W-independent generalized-force columns: PZT modal forces, wheel torques,
        # point forces f n at stations p0 + n w (moment (p0 + n w) x n f = p0 x n f), distributed loads p s(y) n.
        nn = 6 + self.n_q
        self._Fu = np.zeros((nn, self.n_u))
        self._Fu[6:, :self.n_pzt] = self.pzt_modal_force
        self._Fu[3:6, self.n_pzt:] = np.eye(3)
        # Disturbance vector positions (core/ports.py order: per beam its point forces, then its distributed load):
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
        self.dims = Dimensions(self.n_q, self.n_pzt, self.n_d, len(params.beams))
        self.core = RomCore(self.dims, self.equation_data(), compiled=compiled)
        self._operators: dict[float, ETDRK4Operators] = {}
        self._A0: np.ndarray | None = None
        self._bound_step: float | None = None

    def equation_data(self) -> np.ndarray:
        """The data vector p of plant/rom_equations.py: mass moments of the undeformed beams (quadrature sums),
        stiffness, damping, input and output matrices."""
        m, p0, n, psi = self._m, self._p0, self._n, self._psi
        nq = self.n_q
        G = np.einsum("j,jk,ja,jb->kab", m, psi, n, p0)                    # G_k = int psi_k n p0^T dm
        N = np.einsum("j,jk,jl,ja,jb->klab", m, psi, psi, n, n)            # N_kl = int psi_k psi_l n n^T dm
        Bw = self._M_const[3:6, 6:]
        C = np.vstack([self._M_v_eta, Bw])
        Mee_inv = np.linalg.inv(self._M_eta_eta)
        values = dict(
            hub_mass=self.hub_mass, total_mass=self.total_mass, hub_inertia=self.hub_inertia,
            s0=m @ p0, P0=(m[:, None] * p0).T @ p0, A=self._M_v_eta, Bw=Bw, Mee=self._M_eta_eta, Mee_inv=Mee_inv,
            CMC=C @ Mee_inv @ C.T,
            G=np.hstack(list(G)), N=np.hstack([N[k, l] for k in range(nq) for l in range(nq)]),
            K=self.stiffness, D=self.damping, Fu=self._Fu, Fd=self._Fd, S=self.sensor_matrix,
            Dr=self.sensor_feedthrough, tip=self.tip_matrix, Dt=self.tip_feedthrough)
        return equations(self.dims).layout.pack(values)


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

    # --- mechanics -------------------------------------------------------------------------------------------
    def _points(self, eta):
        """Deformed positions of the quadrature points in body components (invariants, an independent check)."""
        w = self._psi @ eta
        return self._p0 + self._n * w[:, None]

    def mass_matrix(self, eta) -> np.ndarray:
        """M(W) of size (6 + n_q)^2 for nu = (v, omega, dW/dt) (plant/rom_equations.py)."""
        return self.core.mass_matrix(np.asarray(eta, dtype=float))

    def _point_velocities(self, p, v, omega, eta_dot):
        return v + _cross(omega, p) + self._n * (self._psi @ eta_dot)[:, None]

    def _inputs(self, x, u, d):
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        d = np.zeros(self.n_d) if d is None else np.asarray(d, dtype=float)
        return x, u, d

    def applied_forces(self, u, d) -> np.ndarray:
        """Q = F_u u + F_d d: generalized forces of the inputs and disturbances on nu = (v, omega, dW/dt)."""
        return self._Fu @ np.asarray(u, dtype=float) + self._Fd @ np.asarray(d, dtype=float)

    def dynamics(self, x, u, d=None) -> np.ndarray:
        """dx/dt = f(x, u, d)."""
        return self.core.dynamics(*self._inputs(x, u, d))

    # --- invariants ------------------------------------------------------------------------------------------
    def energy(self, x) -> float:
        """Kinetic + strain energy [J] (wheel spin energy not modelled)."""
        L = self.layout
        nu = x[L.generalized_velocity]
        eta = x[L.modal]
        return 0.5 * nu @ self.mass_matrix(eta) @ nu + 0.5 * eta @ self.stiffness @ eta

    def linear_momentum(self, x) -> np.ndarray:
        """Total linear momentum [N s], inertial components, summed over the quadrature points."""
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

    def outputs(self, x, voltages) -> np.ndarray:
        """Noise-free plant outputs in core/ports.py order: sensors (S W + D_r V), q, omega, tips (T W + D_t V), W."""
        return self.core.outputs(np.asarray(x, dtype=float), np.asarray(voltages, dtype=float))

    # --- linear analysis -------------------------------------------------------------------------------------
    def jacobians(self, x, u, d=None, eps: float = 1e-6):
        """A = df/dx, B = df/du, E = df/dd by central differences (step eps scaled by |value| + 1)."""
        x, u, d = self._inputs(x, u, d)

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
        """(f, A, B, E): dx/dt = f(x, u, d) and its exact Jacobians (algorithmic differentiation of the one
        definition in plant/rom_equations.py)."""
        return self.core.linearize(*self._inputs(x, u, d))

    def input_matrices(self, x) -> tuple[np.ndarray, np.ndarray]:
        """B = df/du and E = df/dd at state x: exact, since f is affine in u and d for fixed x."""
        _, _, B, E = self.linearize(x, np.zeros(self.n_u))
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
    def linear_part(self) -> np.ndarray:
        """A0 = df/dx at rest: the linear part of the ETDRK4 integrator (it holds every modal frequency)."""
        if self._A0 is None:
            x0, u0, d0 = self._inputs(self.initial_state(), np.zeros(self.n_u), None)
            self._A0 = self.core.linearize(x0, u0, d0, evaluated=True)[1]
        return self._A0

    def step_operators(self, h: float) -> ETDRK4Operators:
        """ETDRK4 operators for step h with the linear part A0 (plant/integrators.py)."""
        if h not in self._operators:
            self._operators[h] = ETDRK4Operators.build(self.linear_part(), h)
        return self._operators[h]

    def integrate(self, x, u, d, duration: float, max_step: float = 1e-2) -> np.ndarray:
        """Advance x over `duration` [s] with u, d held (zero-order hold); returns the new state.

        ETDRK4 (plant/integrators.py) with equal steps h <= max_step: A0, which holds every stiff modal
        frequency, is integrated exactly; stable for any modal frequency, exact for constant remainders
        (static deflections and momentum balances are kept). The quaternion is renormalised after each step.
        Measured: a 20 N impulse under PD control with h = 10 ms differs from h = 1 ms by 5e-7 of the peak tip
        deflection.
        """
        n, h = substeps(duration, max_step)
        if self._bound_step != h:
            self.core.set_step_operators(self.step_operators(h).stacked())
            self._bound_step = h
        x, u, d = self._inputs(x, u, d)
        for _ in range(n):
            x = self.core.step(x, u, d)
        return x


def natural_frequencies(params: SatelliteParams, clamped: bool = False) -> np.ndarray:
    """Natural frequencies [Hz] of the coupled ROM of `params` (CoupledROM.natural_frequencies)."""
    return CoupledROM(params).natural_frequencies(clamped=clamped)
