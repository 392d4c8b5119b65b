"""Builds the planar Exudyn model of the satellite from a `SatelliteParams` (the same set as the ROM).

Plane and frames. All beams must bend in one plane of the body frame: with beam 1's axis e_1 and deflection
n_1 the plane basis is X = e_1, Y = n_1 and the rotation axis is a = e_1 x n_1 (body x for Table I, plane
body y-z). Every beam's axis and deflection must lie in that plane and its root on it. A body vector p maps
to plane components (p.X, p.Y); the hub rotates by theta about a.

Bodies.
- Hub: `ObjectRigidBody2D` on a `NodeRigidBody2D` (X, Y, theta), mass m_h, inertia a^T J_h a about its centre of
  mass at the body origin. Products of inertia coupling a with the other axes are outside the plane and are
  dropped (docs/truth.md).
- Beams: `ObjectANCFCable2D` elements (Euler-Bernoulli, geometrically exact axial and bending strain) on
  `NodePoint2DSlope1` nodes at `truth_mesh.node_stations` (every patch edge is a node), each element with the
  section of its span (plant/section.py: the bare strip, or the composite section EI_c, EA_c, rhoA_c under a
  structural patch). Bending damping c_b = beta EI, beta = 2 zeta / omega_1 (bending moment EI kappa + c_b
  dkappa/dt): stiffness-proportional, zeta at the first clamped mode of the stepped beam, zeta omega_n / omega_1
  above.
- Clamp: a `GenericJoint` between a `MarkerBodyRigid` on the hub at the root (x axis along the beam) and a
  `MarkerNodeRigid` on the root node, constraining plane translation and rotation ([1,1,0,0,0,1]).
  `clamped=True` also locks the hub to ground (cantilever check).

Loads (all at nodes, so nodal slopes and curvatures stay exact).
- PZT patch on [y1, y2]: moment M = plant.truth_pzt.moment_per_volt * V about e x n at y2 and -M at y1
  (positive M gives positive curvature w''); in plane components the torque is s M with s = (e x n).a.
- Point force f at a force station: f along the beam's deflection direction in the hub frame, R(theta) n.
- Distributed load p s(y) [N/m]: the consistent nodal loads of each element (`consistent_load_vectors`,
  exact work equivalence for the Hermite cubic; uniform s: p h/2 at both nodes, s p h^2/12 and -s p h^2/12).
- Hub torque: (tau_w + tau_d).a about the plane normal.
The nodal loads are linear in the inputs: `TruthBeam.torque_map` / `force_map` (plant/truth_readout.load_maps)
give them per node; the hub-frame readout of the beams is plant/truth_readout.HubFrameReadout.
"""
from __future__ import annotations

from dataclasses import dataclass

import exudyn as exu
import numpy as np
from exudyn.itemInterface import (GenericJoint, LoadForceVector, LoadTorqueVector, MarkerBodyRigid,
                                  MarkerNodePosition, MarkerNodeRigid, NodePoint2DSlope1, NodeRigidBody2D,
                                  ObjectANCFCable2D, ObjectGround, ObjectRigidBody2D)

from .modes import beam_modes
from flexsat.core.params import BeamParams, ParameterError, SatelliteParams
from .section import section_at
from .truth_kinematics import cross_2d, rotation_2d
from .truth_mesh import DEFAULT_ELEMENTS, node_stations
from .truth_readout import HubFrameReadout, TruthBeam, make_beam


class PlanarConfigurationError(ValueError):
    """The parameter set cannot be represented by the planar model; the message names the beam."""


@dataclass
class PlanarBasis:
    """Plane basis X, Y and rotation axis a (body components)."""
    X: np.ndarray
    Y: np.ndarray
    axis: np.ndarray

    def to_plane(self, v) -> np.ndarray:
        v = np.asarray(v, dtype=float)
        return np.array([v @ self.X, v @ self.Y])


def planar_basis(params: SatelliteParams, tol: float = 1e-9) -> PlanarBasis:
    """The common bending plane of all beams; PlanarConfigurationError if the beams do not share one."""
    b0 = params.beams[0]
    X, Y = np.asarray(b0.axis, float), np.asarray(b0.deflection, float)
    a = np.cross(X, Y)
    for i, b in enumerate(params.beams):
        for name in ("axis", "deflection", "root"):
            off = abs(np.asarray(getattr(b, name), float) @ a)
            if off > tol:
                raise PlanarConfigurationError(
                    f"beams[{i}].{name}: {getattr(b, name)} leaves the bending plane of beams[0] (normal {a}) "
                    f"by {off:.3g}; the planar truth model needs all beams in one plane")
    return PlanarBasis(X, Y, a)


def bending_damping(beam: BeamParams, bending_stiffness: float) -> float:
    """c_b = 2 zeta EI / omega_1 [N m^2 s] of a span with bending stiffness EI: damping ratio zeta at the first
    clamped mode of the stepped beam (omega_1 of plant.modes.beam_modes, the ROM's), proportional to stiffness
    above it (plant.modes.modal_damping_ratios, model "stiffness": the only one the element has)."""
    if beam.damping_model != "stiffness":
        raise ParameterError(f"beam {beam.name}: damping_model {beam.damping_model!r} is not available in the "
                             "truth plant (ANCF bending damping is stiffness-proportional); use 'stiffness'")
    omega1 = beam_modes(beam).omega[0]
    return 2.0 * beam.damping_ratio * bending_stiffness / omega1


class PlanarModel(HubFrameReadout):
    """The Exudyn multibody system of the planar configuration, plus the readout of its coordinates.

    Shares with plant.truth_build3d.SpatialModel the interface plant/truth.py drives: rigid_modes, hub_pose,
    attitude, initial_velocities, torque_axis, force_direction, hub_torque, total_angular_momentum.

    Args:
        params: the satellite; elements_per_beam: target element count (truth_mesh.node_stations);
        clamped: lock the hub to ground (cantilever beams).
    """

    rigid_modes = 3

    def __init__(self, params: SatelliteParams, elements_per_beam: int = DEFAULT_ELEMENTS, clamped: bool = False):
        self.params = params
        self.elements_per_beam = elements_per_beam
        self.clamped = clamped
        self.basis = planar_basis(params)
        J = np.asarray(params.hub.inertia, float)
        self.hub_inertia = float(self.basis.axis @ J @ self.basis.axis)
        self.hub_mass = params.hub.mass
        self.system = exu.SystemContainer()
        mbs = self.mbs = self.system.AddSystem()
        self.hub_node = mbs.AddNode(NodeRigidBody2D(referenceCoordinates=[0.0, 0.0, 0.0]))
        self.hub_body = mbs.AddObject(ObjectRigidBody2D(mass=self.hub_mass, inertia=self.hub_inertia,
                                                        nodeNumber=self.hub_node))
        hub_marker = mbs.AddMarker(MarkerBodyRigid(bodyNumber=self.hub_body, localPosition=[0.0, 0.0, 0.0]))
        self.hub_torque_load = mbs.AddLoad(LoadTorqueVector(markerNumber=hub_marker, loadVector=[0.0, 0.0, 0.0]))
        if clamped:
            ground = mbs.AddObject(ObjectGround())
            ground_marker = mbs.AddMarker(MarkerBodyRigid(bodyNumber=ground, localPosition=[0.0, 0.0, 0.0]))
            mbs.AddObject(GenericJoint(markerNumbers=[ground_marker, hub_marker], constrainedAxes=[1, 1, 0, 0, 0, 1]))
        self.beams = [self._add_beam(b) for b in params.beams]
        mbs.Assemble()
        self.hub_ode2 = np.array(mbs.GetNodeODE2Index(self.hub_node)) + np.arange(3)
        for beam in self.beams:
            beam.ode2 = np.array([mbs.GetNodeODE2Index(n) + np.arange(4) for n in beam.nodes])
            beam.reference = np.array([mbs.GetNodeParameter(n, "referenceCoordinates") for n in beam.nodes])

    # --- construction ----------------------------------------------------------------------------------------
    def _add_beam(self, b: BeamParams) -> TruthBeam:
        mbs, basis = self.mbs, self.basis
        stations = node_stations(b, self.elements_per_beam)
        root, e, n = basis.to_plane(b.root), basis.to_plane(b.axis), basis.to_plane(b.deflection)
        sign = float(np.sign(np.cross(np.asarray(b.axis, float), np.asarray(b.deflection, float)) @ basis.axis))
        nodes = [mbs.AddNode(NodePoint2DSlope1(referenceCoordinates=[*(root + y * e), *e])) for y in stations]
        for k, sec in enumerate(section_at(b, 0.5 * (stations[:-1] + stations[1:]))):
            mbs.AddObject(ObjectANCFCable2D(length=stations[k + 1] - stations[k], massPerLength=sec.mass_per_length,
                                            bendingStiffness=sec.bending_stiffness, axialStiffness=sec.axial_stiffness,
                                            bendingDamping=bending_damping(b, sec.bending_stiffness),
                                            nodeNumbers=[nodes[k], nodes[k + 1]]))
        angle = np.arctan2(e[1], e[0])
        c, s = np.cos(angle), np.sin(angle)
        clamp_rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        hub_clamp = mbs.AddMarker(MarkerBodyRigid(bodyNumber=self.hub_body,
                                                  localHT=exu.HT(rotation=clamp_rotation,
                                                                 translation=[*root, 0.0])))
        root_marker = mbs.AddMarker(MarkerNodeRigid(nodeNumber=nodes[0]))
        mbs.AddObject(GenericJoint(markerNumbers=[hub_clamp, root_marker], constrainedAxes=[1, 1, 0, 0, 0, 1]))

        beam = make_beam(b, stations, root, e, n, sign, nodes)
        for node in nodes:
            beam.torque_loads.append(mbs.AddLoad(LoadTorqueVector(
                markerNumber=mbs.AddMarker(MarkerNodeRigid(nodeNumber=node)), loadVector=[0.0, 0.0, 0.0])))
            beam.force_loads.append(mbs.AddLoad(LoadForceVector(
                markerNumber=mbs.AddMarker(MarkerNodePosition(nodeNumber=node)), loadVector=[0.0, 0.0, 0.0])))
        return beam

    # --- loads (plane components) -----------------------------------------------------------------------------
    torque_axis = np.array((0.0, 0.0, 1.0))   # nodal PZT moments act about the plane normal (sign s in load_maps)

    @staticmethod
    def force_direction(beam: TruthBeam, R: np.ndarray) -> np.ndarray:
        """Inertial direction (3,) of the beam's transverse nodal forces: its deflection axis turned by R."""
        d = R @ beam.normal
        return np.array((d[0], d[1], 0.0))

    def hub_torque(self, tau_body: np.ndarray, v: np.ndarray, wheel_momentum: np.ndarray) -> tuple:
        """(tau_w + tau_d).a; components off a act on nothing (the hub is held in the plane)."""
        return (0.0, 0.0, float(tau_body @ self.basis.axis))

    # --- rigid motion ---------------------------------------------------------------------------------------
    def attitude(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Quaternion of the rotation by theta about a, and body rate a dtheta/dt."""
        _, theta = self.hub(q)
        a = self.basis.axis
        return np.array([np.cos(theta / 2), *(np.sin(theta / 2) * a)]), a * v[self.hub_ode2[2]]

    def initial_velocities(self, rate: float) -> np.ndarray:
        """Rigid rotation at `rate` [rad/s] about the hub centre: v = omega x r for every node, slopes rotate too."""
        v = np.zeros(self.mbs.systemData.ODE2Size())
        v[self.hub_ode2[2]] = rate
        for beam in self.beams:
            ref = beam.reference
            v[beam.ode2[:, 0]] = -rate * ref[:, 1]
            v[beam.ode2[:, 1]] = rate * ref[:, 0]
            v[beam.ode2[:, 2]] = -rate * ref[:, 3]
            v[beam.ode2[:, 3]] = rate * ref[:, 2]
        return v

    def total_angular_momentum(self, q: np.ndarray, v: np.ndarray, wheel_momentum: np.ndarray) -> float:
        """Along a, wheels included [N m s]."""
        return self.angular_momentum(q, v) + float(wheel_momentum @ self.basis.axis)

    # --- readout ---------------------------------------------------------------------------------------------
    def hub(self, q: np.ndarray) -> tuple[np.ndarray, float]:
        """Hub centre position (plane) [m] and angle theta [rad] from the ODE2 coordinates q."""
        X, Y, theta = q[self.hub_ode2]
        return np.array([X, Y]), float(theta)

    def hub_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        centre, theta = self.hub(q)
        return centre, rotation_2d(theta)

    def nodal(self, beam: TruthBeam, q: np.ndarray) -> np.ndarray:
        """(n_nodes, 4) current nodal coordinates [x, y, x', y'] of a beam (plane, inertial)."""
        return beam.reference + q[beam.ode2]

    def node_positions(self, beam: TruthBeam, q: np.ndarray) -> np.ndarray:
        return self.nodal(beam, q)[:, :2]

    def node_tangents(self, beam: TruthBeam, q: np.ndarray) -> np.ndarray:
        """ANCF slope vectors r' (the cable's own Hermite data, stretch included)."""
        return self.nodal(beam, q)[:, 2:]

    def angular_momentum(self, q: np.ndarray, v: np.ndarray) -> float:
        """Angular momentum of hub and beams about the inertial origin, along a [N m s] (wheels excluded)."""
        centre, _ = self.hub(q)
        vh = v[self.hub_ode2]
        H = self.hub_inertia * vh[2] + self.hub_mass * float(cross_2d(centre, vh[:2]))
        for beam in self.beams:
            M = beam.interpolation.matrix
            r = M @ self.nodal(beam, q).reshape(-1, 2)
            rdot = M @ v[beam.ode2].reshape(-1, 2)
            H += float(beam.point_masses @ cross_2d(r, rdot))
        return H
