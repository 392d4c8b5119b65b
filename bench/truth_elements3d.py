"""Measurement: Exudyn's 3D beam elements on the Table I strip, clamped at the root (docs/truth.md, 3D choice).

Candidates: ObjectANCFCable (NodePointSlope1, one isotropic EI), ObjectANCFBeam (NodePointSlope23, experimental),
ObjectBeamGeometricallyExact (NodeRigidBodyEP). For each and for N = 4, 8, 16, 32 elements: the first 3 bending
frequencies in the soft plane (deflection through the thickness, EI_y = E w t^3 / 12) against Euler-Bernoulli,
the first 2 in the stiff plane (through the width, EI_z = E t w^3 / 12) against Euler-Bernoulli (a Timoshenko
beam with w / L = 0.3 lies a few % below it), the first torsion frequency against the free-warping strip
f = (2n - 1) / (4 L) sqrt(G J / (rho I_p)), J = w t^3 / 3, and the cost of one eigen solve (CPU seconds).
Modes are sorted by where their tip motion goes (z: soft, y: stiff, rotation about x: torsion).

    /tmp/venv/bin/python bench/truth_elements3d.py [--elements 4 8 16 32]
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np


import exudyn as exu
from exudyn.itemInterface import (GenericJoint, MarkerBodyRigid, MarkerNodeCoordinate, MarkerNodeRigid,
                                  NodePointGround, NodePointSlope1, NodePointSlope23, NodeRigidBodyEP,
                                  ObjectANCFBeam, ObjectANCFCable, ObjectBeamGeometricallyExact,
                                  ObjectConnectorCoordinate, ObjectGround)

from flexsat.plant.modes import cantilever_frequencies
from flexsat.core.params import default_params
from flexsat.plant.truth_build3d import beam_section, strip_section_constants


def clamp_coordinates(mbs, node, count):
    ground = mbs.AddNode(NodePointGround())
    mg = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=ground, coordinate=0))
    for c in range(count):
        mc = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=node, coordinate=c))
        mbs.AddObject(ObjectConnectorCoordinate(markerNumbers=[mg, mc]))


def build(kind, beam, n):
    """Strip along global x, width along y, thickness (soft deflection) along z, root clamped at the origin."""
    sc = exu.SystemContainer()
    mbs = sc.AddSystem()
    x = np.linspace(0.0, beam.length, n + 1)
    h = beam.length / n
    c = strip_section_constants(beam)
    if kind == "ANCFCable":
        nodes = [mbs.AddNode(NodePointSlope1(referenceCoordinates=[xi, 0, 0, 1, 0, 0])) for xi in x]
        for k in range(n):
            mbs.AddObject(ObjectANCFCable(length=h, massPerLength=beam.mass_per_length, bendingStiffness=c["EIy"],
                                          axialStiffness=c["EA"], nodeNumbers=[nodes[k], nodes[k + 1]]))
        clamp_coordinates(mbs, nodes[0], 6)
        per_node = 6
    elif kind == "ANCFBeam":
        nodes = [mbs.AddNode(NodePointSlope23(referenceCoordinates=[xi, 0, 0, 0, 1, 0, 0, 0, 1])) for xi in x]
        for k in range(n):
            mbs.AddObject(ObjectANCFBeam(length=h, sectionData=beam_section(beam), nodeNumbers=[nodes[k], nodes[k + 1]]))
        clamp_coordinates(mbs, nodes[0], 9)
        per_node = 9
    else:
        nodes = [mbs.AddNode(NodeRigidBodyEP(referenceCoordinates=[xi, 0, 0, 1, 0, 0, 0])) for xi in x]
        for k in range(n):
            mbs.AddObject(ObjectBeamGeometricallyExact(length=h, sectionData=beam_section(beam),
                                                       nodeNumbers=[nodes[k], nodes[k + 1]]))
        ground = mbs.AddObject(ObjectGround())
        mg = mbs.AddMarker(MarkerBodyRigid(bodyNumber=ground))
        mbs.AddObject(GenericJoint(markerNumbers=[mg, mbs.AddMarker(MarkerNodeRigid(nodeNumber=nodes[0]))],
                                   constrainedAxes=[1] * 6))
        per_node = 7
    mbs.Assemble()
    return mbs, nodes, per_node


def classify(mbs, nodes, per_node, count=40):
    """Frequencies [Hz] grouped by the tip motion: soft (z), stiff (y), torsion (rotation about x)."""
    freqs, vecs = mbs.ComputeODE2Eigenvalues(numberOfEigenvalues=count, convert2Frequencies=True)
    tip = mbs.GetNodeODE2Index(nodes[-1])
    mid = mbs.GetNodeODE2Index(nodes[len(nodes) // 2])
    groups = {"soft": [], "stiff": [], "torsion": []}
    for f, v in zip(freqs, np.asarray(vecs).T):
        if f < 1e-3:
            continue
        d = np.array([np.linalg.norm(v[[i + 2 for i in (tip, mid)]]), np.linalg.norm(v[[i + 1 for i in (tip, mid)]]),
                      0.0])
        if per_node == 7:          # Euler parameter e1 ~ rotation about x / 2; scale by the half width
            d[2] = 2 * 0.15 * np.linalg.norm(v[[tip + 4, mid + 4]])
        elif per_node == 9:        # slope_y's z component ~ rotation about x
            d[2] = 0.15 * np.linalg.norm(v[[tip + 5, mid + 5]])
        if np.linalg.norm(v[[tip, mid]]) > d.max():
            continue               # axial
        groups[("soft", "stiff", "torsion")[int(np.argmax(d))]].append(f)
    return {k: np.sort(v) for k, v in groups.items()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--elements", type=int, nargs="+", default=[4, 8, 16, 32])
    args = ap.parse_args(argv)
    beam = default_params().beams[0]
    c = strip_section_constants(beam)
    soft = cantilever_frequencies(3, beam.length, c["EIy"], beam.mass_per_length) / (2 * np.pi)
    stiff = cantilever_frequencies(2, beam.length, c["EIz"], beam.mass_per_length) / (2 * np.pi)
    torsion = np.sqrt(c["GJ"] / c["rhoIp"]) / (4 * beam.length)
    print(f"reference: soft {np.round(soft, 4)} Hz, stiff {np.round(stiff, 2)} Hz, torsion {torsion:.3f} Hz")
    print(f"{'element':>28} {'N':>3} {'soft f1..f3 error [%]':>27} {'stiff f1,f2 [%]':>16} {'torsion [%]':>11} "
          f"{'CPU [s]':>8}")
    for kind in ("ANCFCable", "ANCFBeam", "BeamGeometricallyExact"):
        for n in args.elements:
            start = time.process_time()
            try:
                mbs, nodes, per_node = build(kind, beam, n)
                g = classify(mbs, nodes, per_node)
            except Exception as exc:      # an element that fails to assemble or solve is a result of the survey
                print(f"{kind:>28} {n:>3} failed: {exc}")
                continue
            cpu = time.process_time() - start
            fmt = lambda f, ref: " ".join(f"{100 * (a / b - 1):+7.3f}" for a, b in zip(f, ref)) or "-"  # noqa: E731
            tors = fmt(g["torsion"][:1], [torsion])
            print(f"{kind:>28} {n:>3} {fmt(g['soft'][:3], soft):>27} {fmt(g['stiff'][:2], stiff):>16} "
                  f"{tors:>11} {cpu:>8.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
