"""Finite-element mesh of a beam for the truth plant: node stations that fall on every patch edge.

Every patch edge, every force station, the root (0) and the tip (L) are breakpoints. Each interval between
consecutive breakpoints gets max(1, round(length / h)) equal elements, h = L / elements_per_beam, so the mesh
is uniform whenever the breakpoints are multiples of h (Table I with 10 elements: ten 0.1 m elements).

PZT moments and point forces then act at nodes (a point moment inside an ANCF element makes the curvature
read inside that element wrong, physics.md), and the patch sensors read slopes at nodes (exact).

DEFAULT_ELEMENTS = 10 per beam is the result of the convergence study in tests/test_truth.py
(docs/truth.md): clamped f1..f3 within 0.02 % of Euler-Bernoulli.
"""
from __future__ import annotations

import numpy as np

from flexsat.core.params import BeamParams

DEFAULT_ELEMENTS = 10


def breakpoints(beam: BeamParams) -> np.ndarray:
    """Stations [m] that must be nodes: root, tip, patch edges, force stations (sorted, unique to 1e-9 m)."""
    points = [0.0, beam.length, *beam.force_stations]
    for patch in beam.patches:
        points += [patch.start, patch.end]
    points = np.sort(np.asarray(points, dtype=float))
    keep = np.concatenate([[True], np.diff(points) > 1e-9])
    stations = points[keep]
    stations[-1] = beam.length
    return stations


def node_stations(beam: BeamParams, elements_per_beam: int = DEFAULT_ELEMENTS) -> np.ndarray:
    """Node stations y_k [m] along the beam, 0 = root, last = tip, containing every breakpoint."""
    if elements_per_beam < 1:
        raise ValueError(f"elements_per_beam must be >= 1, got {elements_per_beam}")
    h = beam.length / elements_per_beam
    bp = breakpoints(beam)
    nodes = [bp[:1]]
    for a, b in zip(bp[:-1], bp[1:]):
        n = max(1, int(round((b - a) / h)))
        nodes.append(np.linspace(a, b, n + 1)[1:])
    return np.concatenate(nodes)


def node_index(stations: np.ndarray, y: float) -> int:
    """Index of the node at station y [m]; ValueError if y is not a node."""
    k = int(np.argmin(np.abs(stations - y)))
    if abs(stations[k] - y) > 1e-9:
        raise ValueError(f"station {y} m is not a node of the mesh {stations}")
    return k
