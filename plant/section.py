"""Cross-sections along a beam: the bare strip and the composite section under each bonded PZT patch.

The beam layer (width b, thickness t_b, effective modulus E_b = EI_beam / I_b, so that the parameter set's
rigidity model, beam or plate, carries over) with a patch (b_p, t_p, E_p, rho_p) bonded on its +n face, perfect
bond, plane sections. Heights z from the beam's mid-plane; the patch mid-plane sits at z_m = (t_b + t_p) / 2.

    neutral axis   z_n = E_p b_p t_p z_m / (E_b b t_b + E_p b_p t_p)                         [m]
    bending        EI_c = E_b (b t_b^3 / 12 + b t_b z_n^2) + E_p (b_p t_p^3 / 12 + b_p t_p (z_m - z_n)^2)  [N m^2]
    axial          EA_c = E_b b t_b + E_p b_p t_p                                              [N]
    mass           rhoA_c = rho_b b t_b + rho_p b_p t_p                                        [kg/m]

Table I with rho_p = 7750 kg/m^3: z_n = 0.096 mm, EI_c = 18.85 N m^2 (+37 %), rhoA_c = 2.01 kg/m (+24 %).
A patch with `structural = False` leaves the bare section (the bare-beam model). `segments` splits a beam into
spans of constant section: the ROM's stepped-beam modes (plant/modes.py) and the truth plant's elements
(plant/truth_build*.py) both take their EI and rhoA from here.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexsat.core.params import BeamParams, PatchParams


@dataclass(frozen=True)
class Section:
    """Sectional constants of one span [SI]; `patch` is the structural patch over it (None: bare strip)."""
    bending_stiffness: float          # EI [N m^2] about the section's neutral axis
    mass_per_length: float            # rho A [kg/m]
    axial_stiffness: float            # EA [N]
    neutral_axis: float               # z_n [m] above the beam's mid-plane
    patch: PatchParams | None = None


@dataclass(frozen=True)
class Segment:
    """A span [start, end] [m] of constant section."""
    start: float
    end: float
    section: Section


def beam_modulus(beam: BeamParams) -> float:
    """E_b [Pa]: the beam layer's effective modulus, EI_beam / I (E, or E / (1 - nu^2) for the plate model)."""
    return beam.bending_stiffness / beam.second_moment


def bare_section(beam: BeamParams) -> Section:
    return Section(beam.bending_stiffness, beam.mass_per_length, beam.youngs_modulus * beam.width * beam.thickness,
                   0.0)


def composite_section(beam: BeamParams, patch: PatchParams) -> Section:
    """The beam strip with the patch bonded on its +n face (module docstring); bare if not `patch.structural`."""
    if not patch.structural:
        return bare_section(beam)
    Eb, b, tb = beam_modulus(beam), beam.width, beam.thickness
    Ep, bp, tp = patch.youngs_modulus, patch.width, patch.thickness
    zm = 0.5 * (tb + tp)
    zn = Ep * bp * tp * zm / (Eb * b * tb + Ep * bp * tp)
    ei = Eb * (b * tb**3 / 12 + b * tb * zn**2) + Ep * (bp * tp**3 / 12 + bp * tp * (zm - zn) ** 2)
    mass = beam.mass_per_length + patch.density * bp * tp
    axial = beam.youngs_modulus * b * tb + Ep * bp * tp
    return Section(ei, mass, axial, zn, patch)


def segments(beam: BeamParams) -> list[Segment]:
    """Spans of constant section from root to tip: the bare strip between patches, the composite under each."""
    out, y = [], 0.0
    bare = bare_section(beam)
    for patch in sorted(beam.patches, key=lambda p: p.start):
        if patch.start > y + 1e-12:
            out.append(Segment(y, patch.start, bare))
        out.append(Segment(patch.start, patch.end, composite_section(beam, patch)))
        y = patch.end
    if beam.length > y + 1e-12:
        out.append(Segment(y, beam.length, bare))
    return out


def section_at(beam: BeamParams, y) -> list[Section]:
    """The section at each station y [m] (at a patch edge: the span that starts there; at the tip: the last)."""
    segs = segments(beam)
    starts = np.array([s.start for s in segs])
    k = np.clip(np.searchsorted(starts, np.atleast_1d(y) + 1e-12, side="right") - 1, 0, len(segs) - 1)
    return [segs[i].section for i in k]
