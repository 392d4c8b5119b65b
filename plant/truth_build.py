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
  `NodePoint2DSlope1` nodes at `truth_mesh.node_stations`, EI = beam.bending_stiffness, EA = E w t_b,
  rhoA = beam.mass_per_length. Bending damping c_b = 2 zeta EI / omega_1 (bending moment EI kappa + c_b
  dkappa/dt): stiffness-proportional, zeta at the first cantilever mode, zeta omega_n / omega_1 above.
- Clamp: a `GenericJoint` between a `MarkerBodyRigid` on the hub at the root (x axis along the beam) and a
  `MarkerNodeRigid` on the root node, constraining plane translation and rotation ([1,1,0,0,0,1]).
  `clamped=True` also locks the hub to ground (cantilever check).

Loads (all at nodes, so nodal slopes and curvatures stay exact).
- PZT patch on [y1, y2]: moment M = plant.pzt.moment_per_volt * V about e x n at y2 and -M at y1
  (positive M gives positive curvature w''); in plane components the torque is s M with s = (e x n).a.
- Point force f at a force station: f along the beam's deflection direction in the hub frame, R(theta) n.
- Distributed load p s(y) [N/m]: the consistent nodal loads of each element (`consistent_load_vectors`,
  exact work equivalence for the Hermite cubic; uniform s: p h/2 at both nodes, s p h^2/12 and -s p h^2/12).
- Hub torque: (tau_w + tau_d).a about the plane normal.
The nodal loads are linear in the inputs: `PlanarBeam.torque_map` / `force_map` give them per node.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import exudyn as exu
import numpy as np
from exudyn.itemInterface import (GenericJoint, LoadForceVector, LoadTorqueVector, MarkerBodyRigid,
                                  MarkerNodePosition, MarkerNodeRigid, NodePoint2DSlope1, NodeRigidBody2D,
                                  ObjectANCFCable2D, ObjectGround, ObjectRigidBody2D)

from . import pzt
from .modes import CantileverModes
from .params import BeamParams, ParameterError, SatelliteParams
from .truth_kinematics import BeamInterpolation, cross_2d, rotation_2d
from .truth_mesh import DEFAULT_ELEMENTS, node_index, node_stations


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


def consistent_load_vectors(beam: BeamParams, stations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nodal forces [N] and moments [N m] equivalent in work to the load s(y) [per N/m of amplitude].

    Per element of length h, with the Hermite cubics N1 = 1 - 3x^2 + 2x^3, N2 = h (x - 2x^2 + x^3),
    N3 = 3x^2 - 2x^3, N4 = h (x^3 - x^2), x = (y - y_k)/h: forces int N1 s, int N3 s; moments int N2 s, int N4 s
    (exact for the element's deflection field; uniform s = 1 gives h/2, h^2/12, h/2, -h^2/12).
    """
    xi, wi = np.polynomial.legendre.leggauss(6)
    x, w = 0.5 * (xi + 1.0), 0.5 * wi
    forces, moments = np.zeros(len(stations)), np.zeros(len(stations))
    for k, (y0, h) in enumerate(zip(stations[:-1], np.diff(stations))):
        s = beam.load_shape(y0 + h * x) * w * h
        forces[k] += s @ (1 - 3 * x**2 + 2 * x**3)
        forces[k + 1] += s @ (3 * x**2 - 2 * x**3)
        moments[k] += s @ (h * (x - 2 * x**2 + x**3))
        moments[k + 1] += s @ (h * (x**3 - x**2))
    return forces, moments


def bending_damping(beam: BeamParams) -> float:
    """c_b = 2 zeta EI / omega_1 [N m^2 s]: damping ratio zeta at the first cantilever mode, proportional to
    stiffness above it (plant.modes.modal_damping_ratios, model "stiffness": the only one the element has)."""
    if beam.damping_model != "stiffness":
        raise ParameterError(f"beam {beam.name}: damping_model {beam.damping_model!r} is not available in the "
                             "truth plant (ANCF bending damping is stiffness-proportional); use 'stiffness'")
    omega1 = CantileverModes(1, beam.length, beam.mass_per_length, beam.bending_stiffness).omega[0]
    return 2.0 * beam.damping_ratio * beam.bending_stiffness / omega1


@dataclass
class PlanarBeam:
    """One beam of the planar model: mesh, Exudyn items, load maps, readout operators."""
    params: BeamParams
    stations: np.ndarray
    root: np.ndarray            # plane components [m]
    axis: np.ndarray            # plane unit vector e
    normal: np.ndarray          # plane unit vector n
    sign: float                 # s = (e x n).a = +-1: plane torque per moment about e x n
    nodes: list[int]
    modes: CantileverModes
    interpolation: BeamInterpolation
    torque_map: np.ndarray      # (n_nodes, n_patches + 1): Z torque per volt of each patch, per N/m of load
    force_map: np.ndarray       # (n_nodes, n_stations + 1): force along n per N at each station, per N/m
    torque_loads: list[int] = field(default_factory=list)
    force_loads: list[int] = field(default_factory=list)
    ode2: np.ndarray | None = None          # (n_nodes, 4) ODE2 indices, set after Assemble
    reference: np.ndarray | None = None     # (n_nodes, 4) reference coordinates [x, y, x', y']

    @property
    def modal_projection(self) -> np.ndarray:
        """(n_modes, n_points): W_s = sum_g rhoA w_g psi_s(y_g) w(y_g) [kg^0.5 m per m]."""
        it = self.interpolation
        return (self.params.mass_per_length * it.weights[:, None] * self.modes.psi(it.y)).T


class PlanarModel:
    """The Exudyn multibody system of the planar configuration, plus the readout of its coordinates.

    Args:
        params: the satellite; elements_per_beam: target element count (truth_mesh.node_stations);
        clamped: lock the hub to ground (cantilever beams).
    """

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
    def _add_beam(self, b: BeamParams) -> PlanarBeam:
        mbs, basis = self.mbs, self.basis
        stations = node_stations(b, self.elements_per_beam)
        root, e, n = basis.to_plane(b.root), basis.to_plane(b.axis), basis.to_plane(b.deflection)
        sign = float(np.sign(np.cross(np.asarray(b.axis, float), np.asarray(b.deflection, float)) @ basis.axis))
        nodes = [mbs.AddNode(NodePoint2DSlope1(referenceCoordinates=[*(root + y * e), *e])) for y in stations]
        axial = b.youngs_modulus * b.width * b.thickness
        damping = bending_damping(b)
        for k in range(len(stations) - 1):
            mbs.AddObject(ObjectANCFCable2D(length=stations[k + 1] - stations[k], massPerLength=b.mass_per_length,
                                            bendingStiffness=b.bending_stiffness, axialStiffness=axial,
                                            bendingDamping=damping, nodeNumbers=[nodes[k], nodes[k + 1]]))
        angle = np.arctan2(e[1], e[0])
        c, s = np.cos(angle), np.sin(angle)
        clamp_rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        hub_clamp = mbs.AddMarker(MarkerBodyRigid(bodyNumber=self.hub_body,
                                                  localHT=exu.HT(rotation=clamp_rotation,
                                                                 translation=[*root, 0.0])))
        root_marker = mbs.AddMarker(MarkerNodeRigid(nodeNumber=nodes[0]))
        mbs.AddObject(GenericJoint(markerNumbers=[hub_clamp, root_marker], constrainedAxes=[1, 1, 0, 0, 0, 1]))

        n_nodes = len(stations)
        torque_map = np.zeros((n_nodes, len(b.patches) + 1))
        force_map = np.zeros((n_nodes, len(b.force_stations) + 1))
        for j, patch in enumerate(b.patches):
            m = pzt.moment_per_volt(b, patch)
            torque_map[node_index(stations, patch.end), j] += sign * m
            torque_map[node_index(stations, patch.start), j] -= sign * m
        for k, y in enumerate(b.force_stations):
            force_map[node_index(stations, y), k] = 1.0
        forces, moments = consistent_load_vectors(b, stations)   # per N/m of the load amplitude
        force_map[:, -1] += forces
        torque_map[:, -1] += sign * moments
        beam = PlanarBeam(b, stations, root, e, n, sign, nodes,
                          CantileverModes(b.n_modes, b.length, b.mass_per_length, b.bending_stiffness),
                          BeamInterpolation(stations), torque_map, force_map)
        for node in nodes:
            beam.torque_loads.append(mbs.AddLoad(LoadTorqueVector(
                markerNumber=mbs.AddMarker(MarkerNodeRigid(nodeNumber=node)), loadVector=[0.0, 0.0, 0.0])))
            beam.force_loads.append(mbs.AddLoad(LoadForceVector(
                markerNumber=mbs.AddMarker(MarkerNodePosition(nodeNumber=node)), loadVector=[0.0, 0.0, 0.0])))
        return beam

    # --- readout ---------------------------------------------------------------------------------------------
    def hub(self, q: np.ndarray) -> tuple[np.ndarray, float]:
        """Hub centre position (plane) [m] and angle theta [rad] from the ODE2 coordinates q."""
        X, Y, theta = q[self.hub_ode2]
        return np.array([X, Y]), float(theta)

    def nodal(self, beam: PlanarBeam, q: np.ndarray) -> np.ndarray:
        """(n_nodes, 4) current nodal coordinates [x, y, x', y'] of a beam (plane, inertial)."""
        return beam.reference + q[beam.ode2]

    @staticmethod
    def _stacked(nodal: np.ndarray) -> np.ndarray:
        """Nodal coordinates as rows r_0, r'_0, r_1, r'_1, ... for BeamInterpolation.matrix."""
        return nodal.reshape(-1, 2)

    def hub_frame_deflection(self, beam: PlanarBeam, points: np.ndarray, q: np.ndarray) -> np.ndarray:
        """w = (R(theta)^T (r - r_hub) - root) . n [m] of plane points r (N, 2): deflection in the hub frame."""
        centre, theta = self.hub(q)
        local = (points - centre) @ rotation_2d(theta)
        return (local - beam.root) @ beam.normal

    def slope_angles(self, beam: PlanarBeam, q: np.ndarray) -> np.ndarray:
        """phi_k = atan2(t.n, t.e) [rad] of the node tangents t in the hub frame (phi = w' for small slopes)."""
        _, theta = self.hub(q)
        tangent = self.nodal(beam, q)[:, 2:] @ rotation_2d(theta)
        return np.arctan2(tangent @ beam.normal, tangent @ beam.axis)

    def tip_deflection(self, beam: PlanarBeam, q: np.ndarray) -> float:
        return float(self.hub_frame_deflection(beam, self.nodal(beam, q)[-1:, :2], q)[0])

    def modal_coordinates(self, beam: PlanarBeam, q: np.ndarray) -> np.ndarray:
        """W_s = int rhoA psi_s(y) w(y) dy [kg^0.5 m]: projection of the hub-frame deflection on the ROM's modes."""
        points = beam.interpolation.matrix @ self._stacked(self.nodal(beam, q))
        return beam.modal_projection @ self.hub_frame_deflection(beam, points, q)

    def angular_momentum(self, q: np.ndarray, v: np.ndarray) -> float:
        """Angular momentum of hub and beams about the inertial origin, along a [N m s] (wheels excluded)."""
        centre, _ = self.hub(q)
        vh = v[self.hub_ode2]
        H = self.hub_inertia * vh[2] + self.hub_mass * float(cross_2d(centre, vh[:2]))
        for beam in self.beams:
            M = beam.interpolation.matrix
            r = M @ self._stacked(self.nodal(beam, q))
            rdot = M @ self._stacked(v[beam.ode2])
            H += beam.params.mass_per_length * float(beam.interpolation.weights @ cross_2d(r, rdot))
        return H
