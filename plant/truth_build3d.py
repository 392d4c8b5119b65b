"""Builds the 3D Exudyn model of the satellite from a `SatelliteParams` (the same set as the ROM and the planar model).

Section of a strip (`strip_section_constants`, `beam_section`). Section frame c: x along the beam axis e, z along
the deflection n (through the thickness t), y = n x e (across the width w).
    EA = E w t, GA_y = GA_z = k G w t (k = 5/6), GJ = G w t^3 / 3 (thin strip, free warping),
    EI_y = beam.bending_stiffness (E w t^3 / 12, or the plate rigidity: the ROM's), EI_z = E t w^3 / 12,
    rho A = beam.mass_per_length, section inertia diag(rho (I_y + I_z), rho I_y, rho I_z).
Damping: sectional damping matrix beta C on the bending and torsion rows, beta = 2 zeta / omega_1 (the planar
model's c_b = beta EI, plant.truth_build.bending_damping): stiffness-proportional, zeta at the first mode.
"""
from __future__ import annotations

import exudyn as exu
import numpy as np

from .params import BeamParams
from .truth_build import bending_damping

SHEAR_CORRECTION = 5.0 / 6.0


def strip_section_constants(beam: BeamParams) -> dict[str, float]:
    """Sectional constants of the rectangular strip w x t [SI], section frame as in the module docstring."""
    w, t, E = beam.width, beam.thickness, beam.youngs_modulus
    G = E / (2.0 * (1.0 + beam.poisson))
    Iy, Iz = w * t**3 / 12.0, t * w**3 / 12.0
    return {"EA": E * w * t, "GA": SHEAR_CORRECTION * G * w * t, "GJ": G * w * t**3 / 3.0,
            "EIy": beam.bending_stiffness, "EIz": E * Iz,
            "rhoIy": beam.density * Iy, "rhoIz": beam.density * Iz, "rhoIp": beam.density * (Iy + Iz)}


def beam_section(beam: BeamParams) -> exu.BeamSection:
    """exudyn.BeamSection of the strip: stiffness diag(EA, GA, GA, GJ, EI_y, EI_z), damping beta on the
    torsion and bending entries (beta = c_b / EI, c_b the planar model's bending damping)."""
    c = strip_section_constants(beam)
    stiffness = np.diag([c["EA"], c["GA"], c["GA"], c["GJ"], c["EIy"], c["EIz"]])
    beta = bending_damping(beam) / beam.bending_stiffness
    section = exu.BeamSection()
    section.massPerLength = beam.mass_per_length
    section.inertia = np.diag([c["rhoIp"], c["rhoIy"], c["rhoIz"]])
    section.stiffnessMatrix = stiffness
    section.dampingMatrix = np.diag([0.0, 0.0, 0.0, beta * c["GJ"], beta * c["EIy"], beta * c["EIz"]])
    return section
