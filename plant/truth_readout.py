"""Readout shared by the planar and the 3D truth models: beam signals in the hub frame, loads per node.

A model supplies, from its ODE2 coordinates q, the hub pose (centre c and rotation R, hub frame -> inertial,
2x2 or 3x3) and per beam the node positions r_k and unit-free tangents t_k (inertial, plane or 3D components).
Everything below is the same in both configurations:

    hub frame      p_h = R^T (p - c)            (row form (p - c) @ R), tangents t_h = R^T t
    slope angle    phi_k = atan2(t_h.n, t_h.e)  (= w' for small slopes; a patch's strain integral is phi(y2) - phi(y1))
    deflection     w(p) = (p_h - root).n
    modal          W_s = int rhoA psi_s(y) w(y) dy at Gauss points of the cubic Hermite interpolation of (r_k, t_k),
                   psi_s the ROM's stepped-beam modes (plant/modes.beam_modes), rhoA(y) the section's

Load maps (`load_maps`): the nodal loads are linear in the inputs. PZT patch on [y1, y2]: +M at y2 and -M at y1
about e x n, M = plant.truth_pzt.moment_per_volt * V (the composite-section law, not the ROM's). Point force at a force station: 1 N per N along the hub-frame
deflection direction. Uniform load p [N/m]: p h/2 at both nodes of an element of length h and +-p h^2/12 moments
(work-equivalent for the Hermite cubic; on a uniform mesh the moments cancel at interior nodes).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from . import truth_pzt
from .modes import SteppedBeamModes, beam_modes
from flexsat.core.params import BeamParams
from .section import section_at
from .truth_kinematics import BeamInterpolation
from .truth_mesh import node_index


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


def load_maps(b: BeamParams, stations: np.ndarray, sign: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """(torque_map (n_nodes, n_patches + 1), force_map (n_nodes, n_stations + 1)): moment about e x n times
    `sign` per volt of each patch and per N/m of distributed-load amplitude; force along n per N at each
    station, per N/m of distributed-load amplitude (consistent nodal loads of p s(y))."""
    n_nodes = len(stations)
    torque_map = np.zeros((n_nodes, len(b.patches) + 1))
    force_map = np.zeros((n_nodes, len(b.force_stations) + 1))
    for j, patch in enumerate(b.patches):
        m = truth_pzt.moment_per_volt(b, patch)
        torque_map[node_index(stations, patch.end), j] += sign * m
        torque_map[node_index(stations, patch.start), j] -= sign * m
    for k, y in enumerate(b.force_stations):
        force_map[node_index(stations, y), k] = 1.0
    forces, moments = consistent_load_vectors(b, stations)
    force_map[:, -1] += forces
    torque_map[:, -1] += sign * moments
    return torque_map, force_map


@dataclass
class TruthBeam:
    """One beam of a truth model: mesh, Exudyn items, load maps, readout operators (model components)."""
    params: BeamParams
    stations: np.ndarray
    root: np.ndarray            # [m], model components (plane or 3D)
    axis: np.ndarray            # unit vector e
    normal: np.ndarray          # unit vector n
    sign: float                 # planar: s = (e x n).a = +-1; 3D: 1
    nodes: list[int]
    modes: SteppedBeamModes
    interpolation: BeamInterpolation
    torque_map: np.ndarray
    force_map: np.ndarray
    torque_loads: list[int] = field(default_factory=list)
    force_loads: list[int] = field(default_factory=list)
    ode2: np.ndarray | None = None          # (n_nodes, coordinates per node) ODE2 indices, set after Assemble
    reference: np.ndarray | None = None     # (n_nodes, coordinates per node) reference coordinates

    @cached_property
    def point_masses(self) -> np.ndarray:
        """rhoA(y_g) w_g [kg] at the interpolation's Gauss points (the section of each element)."""
        it = self.interpolation
        return np.array([s.mass_per_length for s in section_at(self.params, it.y)]) * it.weights

    @cached_property
    def modal_projection(self) -> np.ndarray:
        """(n_modes, n_points): W_s = sum_g rhoA(y_g) w_g psi_s(y_g) w(y_g) [kg^0.5 m per m]."""
        return (self.point_masses[:, None] * self.modes.psi(self.interpolation.y)).T

    @cached_property
    def modal_readout(self) -> tuple[np.ndarray, np.ndarray]:
        """(G_w, G_s), each (n_modes, n_nodes): W = G_w w + G_s w' from the nodal deflections w and slopes w'
        (modal_projection @ interpolation.matrix, whose columns alternate w_0, w'_0, w_1, ...)."""
        G = self.modal_projection @ self.interpolation.matrix
        return G[:, 0::2], G[:, 1::2]


def make_beam(b: BeamParams, stations: np.ndarray, root, axis, normal, sign: float, nodes: list[int]) -> TruthBeam:
    """A TruthBeam with the ROM's modes (for the modal projection), the Hermite interpolation and the load maps."""
    torque_map, force_map = load_maps(b, stations, sign)
    return TruthBeam(b, stations, np.asarray(root, float), np.asarray(axis, float), np.asarray(normal, float),
                     sign, nodes, beam_modes(b),
                     BeamInterpolation(stations), torque_map, force_map)


class HubFrameReadout:
    """Mixin: beam signals in the hub frame from `hub_pose`, `node_positions` and `node_tangents`."""

    def hub_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def node_positions(self, beam: TruthBeam, q: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def node_tangents(self, beam: TruthBeam, q: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def beam_signals(self, beam: TruthBeam, q: np.ndarray, pose: tuple[np.ndarray, np.ndarray]):
        """(phi, w_tip, W) of a beam at coordinates q, in the hub frame of pose = hub_pose(q) = (c, R), from the
        nodal positions r and tangents t (inertial):

            w_k = (R^T (r_k - c) - root).n = (r_k - c).(R n) - root.n    nodal deflections [m]
            w'_k = (R^T t_k).n = t_k.(R n)                               nodal slopes (tangent components)
            phi_k = atan2(t_k.(R n), t_k.(R e)) [rad]                    slope angles
            w_tip = w at the last node [m]
            W_s = int rhoA psi_s(y) w(y) dy [kg^0.5 m]                   projection on the ROM's modes of the
                                                                         Hermite interpolation w(y) of (w_k, w'_k)
        """
        centre, R = pose
        normal, axis = R @ beam.normal, R @ beam.axis
        tangents = self.node_tangents(beam, q)
        w = (self.node_positions(beam, q) - centre) @ normal - beam.root @ beam.normal
        slope = tangents @ normal
        G_w, G_s = beam.modal_readout
        return np.arctan2(slope, tangents @ axis), float(w[-1]), G_w @ w + G_s @ slope
