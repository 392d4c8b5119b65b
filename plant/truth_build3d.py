"""Builds the 3D Exudyn model of the satellite from a `SatelliteParams` (the same set as the ROM and the planar model).

Section of a strip (`strip_section_constants`, `beam_section`). Section frame c: x along the beam axis e, z along
the deflection n (through the thickness t), y = n x e (across the width w).
    EA = E w t, GA_y = GA_z = k G w t (k = 5/6), GJ = G w t^3 / 3 (thin strip, free warping),
    EI_y = beam.bending_stiffness (E w t^3 / 12, or the plate rigidity: the ROM's), EI_z = E t w^3 / 12,
    rho A = beam.mass_per_length, section inertia diag(rho (I_y + I_z), rho I_y, rho I_z).
Damping: sectional damping matrix beta C on the bending and torsion rows, beta = 2 zeta / omega_1 (the planar
model's c_b = beta EI, plant.truth_build.bending_damping): stiffness-proportional, zeta at the first mode.

Element (measured in bench/truth_elements3d.py, docs/truth.md): `ObjectBeamGeometricallyExact` (shear-deformable,
SE(3)-interpolated, two nodes) on `NodeRigidBodyEP` nodes at `truth_mesh.node_stations` (patch edges are nodes):
the only 3D beam of Exudyn 1.13.6 with two bending stiffnesses and torsion that works for this strip; O(h^2).

Bodies and frames. Hub: `ObjectRigidBody` on a `NodeRigidBodyEP` at the body origin (= centre of mass), mass
`hub.mass`, the full inertia tensor `hub.inertia` (products included; Table I's tensor breaks the triangle
inequality and Exudyn warns, docs/truth.md). The inertial frame is the body frame at t = 0. Each beam node
carries the section frame C = [e, n x e, n] (columns, body components at rest). Clamp: a `GenericJoint` with all
six axes constrained between a `MarkerBodyRigid` on the hub at the root (rotated by C) and a `MarkerNodeRigid`
on the root node. `clamped=True` also locks the hub to ground.

Loads. PZT moment T about e x n (load_maps, sign 1) as a body-fixed torque at the node, in section components
T (e x n)_c = (0, -T, 0): it follows the section. Point forces and uniform loads along the hub-frame deflection
direction A n (A the hub rotation at the start of the step), at nodes. Hub: a body-fixed torque, body
components tau_w + tau_d - omega x h_w (the reaction wheels as in the ROM: dh_w/dt = -tau_w in body
components, the gyroscopic term held over the step).
"""
from __future__ import annotations

import exudyn as exu
import numpy as np
from exudyn.itemInterface import (GenericJoint, LoadForceVector, LoadTorqueVector, MarkerBodyRigid,
                                  MarkerNodePosition, MarkerNodeRigid, NodeRigidBodyEP, ObjectBeamGeometricallyExact,
                                  ObjectGround, ObjectRigidBody)

from .kinematics import rotation_matrix
from flexsat.core.params import BeamParams, SatelliteParams
from .section import Section, section_at
from .truth_build import bending_damping
from .truth_kinematics import euler_parameter_rates, first_columns, global_angular_velocities
from .truth_mesh import node_stations
from .truth_readout import HubFrameReadout, TruthBeam, make_beam

DEFAULT_ELEMENTS_3D = 40      # uniform 0.025 m elements on the Table I patch edges; soft-plane f3 0.43 % high

SHEAR_CORRECTION = 5.0 / 6.0


def strip_section_constants(beam: BeamParams, section: Section | None = None) -> dict[str, float]:
    """Sectional constants [SI] of the rectangular strip w x t, or of the composite `section` over a structural
    patch (plant/section.py), section frame as in the module docstring.

    Composite (patch b_p x t_p centred across the width, at z_m - z_n above the composite neutral axis):
    EA, EI_y and rhoA from `section`; GA = k (G w t + G_p b_p t_p) and GJ = (G w t^3 + G_p b_p t_p^3) / 3 with
    G_p = E_p / (2 (1 + nu)) (the beam's nu: the parameter set has no PZT Poisson ratio; GJ leaves out the
    layers' offset, a lower bound); EI_z = E t w^3 / 12 + E_p t_p b_p^3 / 12; rotary inertias layer by layer.
    """
    w, t, E = beam.width, beam.thickness, beam.youngs_modulus
    G = E / (2.0 * (1.0 + beam.poisson))
    Iy, Iz = w * t**3 / 12.0, t * w**3 / 12.0
    c = {"EA": E * w * t, "GA": SHEAR_CORRECTION * G * w * t, "GJ": G * w * t**3 / 3.0,
         "EIy": beam.bending_stiffness, "EIz": E * Iz, "rhoA": beam.mass_per_length,
         "rhoIy": beam.density * Iy, "rhoIz": beam.density * Iz}
    patch = None if section is None else section.patch
    if patch is not None:
        zn, zp = section.neutral_axis, 0.5 * (t + patch.thickness) - section.neutral_axis
        bp, tp, Ep, rp = patch.width, patch.thickness, patch.youngs_modulus, patch.density
        Gp = Ep / (2.0 * (1.0 + beam.poisson))
        c.update(EA=section.axial_stiffness, GA=c["GA"] + SHEAR_CORRECTION * Gp * bp * tp,
                 GJ=c["GJ"] + Gp * bp * tp**3 / 3.0, EIy=section.bending_stiffness,
                 EIz=c["EIz"] + Ep * tp * bp**3 / 12.0, rhoA=section.mass_per_length,
                 rhoIy=beam.density * (Iy + w * t * zn**2) + rp * (bp * tp**3 / 12.0 + bp * tp * zp**2),
                 rhoIz=c["rhoIz"] + rp * tp * bp**3 / 12.0)
    c["rhoIp"] = c["rhoIy"] + c["rhoIz"]
    return c


def beam_section(beam: BeamParams, section: Section | None = None) -> exu.BeamSection:
    """exudyn.BeamSection of the strip (or the composite `section`): stiffness diag(EA, GA, GA, GJ, EI_y, EI_z),
    damping beta on the torsion and bending entries (beta = c_b / EI, c_b the planar model's bending damping)."""
    c = strip_section_constants(beam, section)
    stiffness = np.diag([c["EA"], c["GA"], c["GA"], c["GJ"], c["EIy"], c["EIz"]])
    beta = bending_damping(beam, 1.0)
    out = exu.BeamSection()
    out.massPerLength = c["rhoA"]
    out.inertia = np.diag([c["rhoIp"], c["rhoIy"], c["rhoIz"]])
    out.stiffnessMatrix = stiffness
    out.dampingMatrix = np.diag([0.0, 0.0, 0.0, beta * c["GJ"], beta * c["EIy"], beta * c["EIz"]])
    return out


def section_frame(beam: BeamParams) -> np.ndarray:
    """C = [e, n x e, n] (columns, body components): section x along the beam, z along the deflection."""
    e, n = np.asarray(beam.axis, float), np.asarray(beam.deflection, float)
    return np.column_stack([e, np.cross(n, e), n])


def euler_parameters(C: np.ndarray) -> np.ndarray:
    """Unit quaternion (scalar first) of a rotation matrix (Shepperd's method, stable for every rotation)."""
    from exudyn.rigidBodyUtilities import RotationMatrix2EulerParameters
    return np.asarray(RotationMatrix2EulerParameters(C), float)


def linear_interpolation(stations: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(len(y), n_nodes): nodal values -> values at stations y, linear between nodes."""
    k = np.clip(np.searchsorted(stations, y) - 1, 0, len(stations) - 2)
    xi = (y - stations[k]) / (stations[k + 1] - stations[k])
    M = np.zeros((len(y), len(stations)))
    M[np.arange(len(y)), k] = 1.0 - xi
    M[np.arange(len(y)), k + 1] = xi
    return M


def nodal_rotary_inertia(beam: TruthBeam) -> np.ndarray:
    """(n_nodes, 3, 3) section rotary inertia lumped at the nodes [kg m^2]: half of each adjacent element's
    l_e diag(rho I_p, rho I_y, rho I_z) (section frame)."""
    out = np.zeros((len(beam.stations), 3, 3))
    mid = 0.5 * (beam.stations[:-1] + beam.stations[1:])
    for k, (h, sec) in enumerate(zip(np.diff(beam.stations), section_at(beam.params, mid))):
        c = strip_section_constants(beam.params, sec)
        J = 0.5 * h * np.diag([c["rhoIp"], c["rhoIy"], c["rhoIz"]])
        out[k] += J
        out[k + 1] += J
    return out


class SpatialModel(HubFrameReadout):
    """The Exudyn multibody system of the 3D configuration, plus the readout of its coordinates.

    Args: as plant.truth_build.PlanarModel. Coordinates per node: position (3), Euler parameters (4).
    """
    rigid_modes = 6

    def __init__(self, params: SatelliteParams, elements_per_beam: int = DEFAULT_ELEMENTS_3D, clamped: bool = False):
        self.params = params
        self.elements_per_beam = elements_per_beam
        self.clamped = clamped
        self.hub_inertia = np.asarray(params.hub.inertia, float)
        self.hub_mass = params.hub.mass
        J = self.hub_inertia
        self.system = exu.SystemContainer()
        mbs = self.mbs = self.system.AddSystem()
        self.hub_node = mbs.AddNode(NodeRigidBodyEP(referenceCoordinates=[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]))
        self.hub_body = mbs.AddObject(ObjectRigidBody(
            mass=self.hub_mass, inertia=[J[0, 0], J[1, 1], J[2, 2], J[1, 2], J[0, 2], J[0, 1]],
            nodeNumber=self.hub_node))
        hub_marker = mbs.AddMarker(MarkerBodyRigid(bodyNumber=self.hub_body, localPosition=[0.0, 0.0, 0.0]))
        self.hub_torque_load = mbs.AddLoad(LoadTorqueVector(markerNumber=hub_marker, loadVector=[0.0, 0.0, 0.0],
                                                            bodyFixed=True))
        if clamped:
            ground = mbs.AddObject(ObjectGround())
            ground_marker = mbs.AddMarker(MarkerBodyRigid(bodyNumber=ground, localPosition=[0.0, 0.0, 0.0]))
            mbs.AddObject(GenericJoint(markerNumbers=[ground_marker, hub_marker], constrainedAxes=[1] * 6))
        self.beams = [self._add_beam(b) for b in params.beams]
        mbs.Assemble()
        self.hub_ode2 = np.array(mbs.GetNodeODE2Index(self.hub_node)) + np.arange(7)
        for beam in self.beams:
            beam.ode2 = np.array([mbs.GetNodeODE2Index(n) + np.arange(7) for n in beam.nodes])
            beam.reference = np.array([mbs.GetNodeParameter(n, "referenceCoordinates") for n in beam.nodes])
        self._hub_reference = np.array(mbs.GetNodeParameter(self.hub_node, "referenceCoordinates"))
        self._linear = {id(beam): linear_interpolation(beam.stations, beam.interpolation.y) for beam in self.beams}
        self._nodal_rotary_inertia = {id(beam): nodal_rotary_inertia(beam) for beam in self.beams}

    def _add_beam(self, b: BeamParams) -> TruthBeam:
        mbs = self.mbs
        stations = node_stations(b, self.elements_per_beam)
        root, e, n = (np.asarray(v, float) for v in (b.root, b.axis, b.deflection))
        C = section_frame(b)
        ep = euler_parameters(C)
        nodes = [mbs.AddNode(NodeRigidBodyEP(referenceCoordinates=[*(root + y * e), *ep])) for y in stations]
        for k, sec in enumerate(section_at(b, 0.5 * (stations[:-1] + stations[1:]))):
            mbs.AddObject(ObjectBeamGeometricallyExact(length=stations[k + 1] - stations[k],
                                                       sectionData=beam_section(b, sec),
                                                       nodeNumbers=[nodes[k], nodes[k + 1]]))
        hub_clamp = mbs.AddMarker(MarkerBodyRigid(bodyNumber=self.hub_body,
                                                  localHT=exu.HT(rotation=C, translation=list(root))))
        root_marker = mbs.AddMarker(MarkerNodeRigid(nodeNumber=nodes[0]))
        mbs.AddObject(GenericJoint(markerNumbers=[hub_clamp, root_marker], constrainedAxes=[1] * 6))
        beam = make_beam(b, stations, root, e, n, 1.0, nodes)
        for node in nodes:
            beam.torque_loads.append(mbs.AddLoad(LoadTorqueVector(
                markerNumber=mbs.AddMarker(MarkerNodeRigid(nodeNumber=node)), loadVector=[0.0, 0.0, 0.0],
                bodyFixed=True)))
            beam.force_loads.append(mbs.AddLoad(LoadForceVector(
                markerNumber=mbs.AddMarker(MarkerNodePosition(nodeNumber=node)), loadVector=[0.0, 0.0, 0.0])))
        return beam

    # --- loads (body-fixed PZT torques, hub-frame forces, body hub torque) ------------------------------------
    torque_axis = np.array((0.0, -1.0, 0.0))   # nodal PZT moments about e x n (= -y of the section frame)

    @staticmethod
    def force_direction(beam: TruthBeam, R: np.ndarray) -> np.ndarray:
        """Inertial direction (3,) of the beam's transverse nodal forces: its deflection axis turned by R."""
        return R @ beam.normal

    def hub_torque(self, tau_body: np.ndarray, v: np.ndarray, wheel_momentum: np.ndarray) -> tuple:
        omega = self.body_rate(self.mbs.systemData.GetODE2Coordinates(), v)
        return tuple(float(c) for c in tau_body - np.cross(omega, wheel_momentum))

    # --- rigid motion ---------------------------------------------------------------------------------------
    def hub_euler_parameters(self, q: np.ndarray) -> np.ndarray:
        p = self._hub_reference[3:] + q[self.hub_ode2[3:]]
        return p / np.linalg.norm(p)

    def hub_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self._hub_reference[:3] + q[self.hub_ode2[:3]], rotation_matrix(self.hub_euler_parameters(q))

    def body_rate(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Hub angular velocity in body components [rad/s]: omega_b = A^T omega, omega = 2 G(p) dp/dt."""
        _, A = self.hub_pose(q)
        p = self._hub_reference[3:] + q[self.hub_ode2[3:]]
        return A.T @ global_angular_velocities(p[None], v[self.hub_ode2[3:]][None])[0]

    def attitude(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Quaternion (scalar first, body -> inertial; sign continuous from [1, 0, 0, 0]) and body rate."""
        return self.hub_euler_parameters(q), self.body_rate(q, v)

    def initial_velocities(self, rate) -> np.ndarray:
        """ODE2 velocities of a rigid rotation at body rate `rate` (3,) [rad/s] about the hub centre at rest
        attitude: v = omega x r at every node, dp/dt = G^T omega / 4 for every Euler-parameter set."""
        omega = np.asarray(rate, float).reshape(3)
        v = np.zeros(self.mbs.systemData.ODE2Size())
        v[self.hub_ode2[3:]] = euler_parameter_rates(omega, self._hub_reference[3:])
        for beam in self.beams:
            ref = beam.reference
            v[beam.ode2[:, :3]] = np.cross(omega, ref[:, :3])
            for k in range(len(beam.nodes)):
                v[beam.ode2[k, 3:]] = euler_parameter_rates(omega, ref[k, 3:])
        return v

    def total_angular_momentum(self, q: np.ndarray, v: np.ndarray, wheel_momentum: np.ndarray) -> np.ndarray:
        """Inertial components, wheels (body components h_w) included [N m s]."""
        return self.angular_momentum(q, v) + self.hub_pose(q)[1] @ wheel_momentum

    # --- beam nodes -----------------------------------------------------------------------------------------
    def node_positions(self, beam: TruthBeam, q: np.ndarray) -> np.ndarray:
        return beam.reference[:, :3] + q[beam.ode2[:, :3]]

    def node_euler_parameters(self, beam: TruthBeam, q: np.ndarray) -> np.ndarray:
        return beam.reference[:, 3:] + q[beam.ode2[:, 3:]]

    def node_tangents(self, beam: TruthBeam, q: np.ndarray) -> np.ndarray:
        """Section x axes A_k e_x (unit; the centre-line tangent up to the shear strain, ~1e-7 here)."""
        return first_columns(self.node_euler_parameters(beam, q))

    def angular_momentum(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Angular momentum of hub and beams about the inertial origin, inertial components [N m s] (wheels
        excluded): hub A J A^T omega + m c x dc/dt; beams int rhoA r x dr/dt dy (positions and velocities linear
        between nodes, as the element interpolates them; Gauss points exact) + sum_k l_k A_k J_c A_k^T omega_k (section inertia J_c,
        trapezoidal node lengths l_k)."""
        centre, A = self.hub_pose(q)
        p = self._hub_reference[3:] + q[self.hub_ode2[3:]]
        omega = global_angular_velocities(p[None], v[self.hub_ode2[3:]][None])[0]
        H = A @ self.hub_inertia @ A.T @ omega + self.hub_mass * np.cross(centre, v[self.hub_ode2[:3]])
        for beam in self.beams:
            eps = self.node_euler_parameters(beam, q)
            w = global_angular_velocities(eps, v[beam.ode2[:, 3:]])
            M = self._linear[id(beam)]
            r, rdot = M @ self.node_positions(beam, q), M @ v[beam.ode2[:, :3]]
            H += beam.point_masses @ np.cross(r, rdot)
            for k in range(len(beam.nodes)):
                Ak = rotation_matrix(eps[k] / np.linalg.norm(eps[k]))
                H += Ak @ self._nodal_rotary_inertia[id(beam)][k] @ Ak.T @ w[k]
        return H
