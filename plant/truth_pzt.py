"""The truth plant's PZT laws, from the exact composite section (independent of the ROM's plant/pzt.py).

A patch (b_p, t_p, E_p, d31) perfectly bonded on the +n face of the beam strip; plane sections stay plane over the
composite section (plant/section.py: neutral axis z_n above the beam's mid-plane, EI_c), the patch mid-plane at
z_m = (t_b + t_p) / 2. The patch's free strain Lambda = d31 V / t_p is the only eigenstrain. Equilibrium of the
section without external load, int E (eps - Lambda_layer) dA = 0 and int E (eps - Lambda_layer)(z - z_n) dA = 0,
with eps(z) = eps_0 - kappa (z - z_n) (w'' = kappa > 0 bends towards +n), gives

    kappa = -E_p b_p t_p Lambda (z_m - z_n) / EI_c = M_c / EI_c,    M_c = -E_p b_p d31 (z_m - z_n) V,

a moment pair at the patch edges on the composite section (Table I: M_c / V = 1.394e-3 N m/V on EI_c = 18.85 N m^2,
kappa / V = 7.40e-5 1/(m V), which on the bare strip's EI would take 1.020e-3 N m/V; the ROM's pin-force law
gives 1.024e-3). The axial resultant E_p b_p t_p Lambda acts at the neutral axis: it stretches the span (axial
modes at kHz) and does not bend it; the truth applies only the moment pair.

Sensor (the same patch, charge amplifier, voltage on C_p = eps33 b_p l_p / t_p): the charge is e31 b_p times the
integral of the patch's mid-plane strain over its span, whose bending part is -(z_m - z_n) int kappa dy =
-(z_m - z_n) (phi(y2) - phi(y1)), phi the hub-frame tangent angle read at the edge nodes (exact: nodes sit on
the patch edges, plant/truth_mesh.py). With the poling sign that reads positive for positive curvature,

    v = -e31 b_p (z_m - z_n) (phi(y2) - phi(y1)) / C_p,   e31 = d31 E_p,

reciprocal to the actuator (charge per unit slope difference = M_c / V). The ROM's sensor takes the lever z_m about
the bare strip's mid-plane: 8.3 % more per unit slope (docs/truth.md).

Both laws use the bonded section whether or not the patch's passive mass and stiffness are in the model
(`PatchParams.structural`): the moment applied is EI_s kappa, EI_s the model's section under the patch.
"""
from __future__ import annotations

import dataclasses

from flexsat.core.params import BeamParams, PatchParams
from .section import Section, composite_section


def bonded_section(beam: BeamParams, patch: PatchParams) -> Section:
    """The composite section of the strip with the patch bonded on it (whatever `patch.structural` says)."""
    return composite_section(beam, dataclasses.replace(patch, structural=True))


def lever(beam: BeamParams, patch: PatchParams) -> float:
    """z_m - z_n [m]: the patch mid-plane above the composite neutral axis."""
    return 0.5 * (beam.thickness + patch.thickness) - bonded_section(beam, patch).neutral_axis


def curvature_per_volt(beam: BeamParams, patch: PatchParams) -> float:
    """kappa / V = M_c / (EI_c V) [1 / (m V)]."""
    m_c = -patch.youngs_modulus * patch.width * patch.d31 * lever(beam, patch)
    return m_c / bonded_section(beam, patch).bending_stiffness


def moment_per_volt(beam: BeamParams, patch: PatchParams) -> float:
    """EI_s kappa / V [N m / V]: the edge moment pair on the model's section EI_s under the patch."""
    return composite_section(beam, patch).bending_stiffness * curvature_per_volt(beam, patch)


def sensor_gain(beam: BeamParams, patch: PatchParams) -> float:
    """[V / rad]: sensor voltage per unit tangent-angle difference phi(y2) - phi(y1)."""
    e31 = patch.d31 * patch.youngs_modulus
    return -e31 * patch.width * lever(beam, patch) / patch.capacitance

