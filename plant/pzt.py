"""The ROM's PZT patch laws: actuator moment, modal force, sensor output (the truth plant has its own,
plant/truth_pzt.py: the exact composite section; docs/truth.md gives both and their difference).

Actuator (pin-force model of one bonded patch, Crawley & de Luis 1987, with the patch's axial stiffness):
the free strain of the patch is Lambda = d31 V / t_p (the paper's Eq. 9, d31 V h / b, is dimensionally wrong).
The patch pulls on the beam with a force F at its mid-plane, a distance z_m = (t_b + t_p)/2 from the beam's
neutral axis. Strain compatibility between the patch and the beam fibre at z_m,

    F / (E_p b_p t_p) + Lambda_mech = Lambda,   strain of the beam at z_m = F alpha / (E_b b t_b),
    alpha = 1 + 12 z_m^2 / t_b^2,   psi = E_b b t_b / (E_p b_p t_p),

gives the bending moment the patch exerts on the beam, acting as a pair of opposite point moments at its
two edges,

    M = -E_p b_p d31 z_m psi / (psi + alpha) * V = P_y V   [N m],

which tends to the thin-patch value -E_p b_p d31 z_m V as psi -> inf. Sign: positive M gives positive
curvature w'' of the deflection w along the beam's `deflection` vector. For Table I (psi = 12, alpha = 5.69)
the stiffness factor psi/(psi+alpha) is 0.678 and P_y = 1.024e-3 N m/V.

On the bare beam layer P_y gives the curvature kappa = P_y V / EI_b under the patch. The ROM's beam carries the
composite section EI_s over a structural patch (plant/section.py: the patch's own bending stiffness), so the
edge moment pair that produces this curvature on it is M = EI_s kappa = P_y (EI_s / EI_b) V (`moment_per_volt`;
EI_s = EI_b for a non-structural patch, the bare-beam model).

Modal force of a patch spanning y1..y2 on mode s (the paper's Eq. 16-17, corrected):
    F_s = M (psi_s'(y2) - psi_s'(y1)) = M int_{y1}^{y2} psi_s'' dy.

Sensor (the same patch, charge amplifier reading voltage on the patch capacitance):
    q = -e31 b_p z_m (w'(y2) - w'(y1)),  e31 = d31 E_p,   v = q / C_p,  C_p = eps33 b_p (y2 - y1) / t_p.
The sign (poling convention) makes v positive for positive curvature, so a positive voltage on the actuator
gives a positive sensor reading, and collocated rate feedback V = -k dv/dt damps.
"""
from __future__ import annotations

import numpy as np

from flexsat.core.params import BeamParams, PatchParams
from .section import composite_section


def lever_arm(beam: BeamParams, patch: PatchParams) -> float:
    """z_m = (t_b + t_p) / 2 [m]."""
    return 0.5 * (beam.thickness + patch.thickness)


def stiffness_factor(beam: BeamParams, patch: PatchParams) -> float:
    """psi / (psi + alpha): reduction of the thin-patch moment by the patch's own stiffness (<= 1)."""
    psi = beam.youngs_modulus * beam.width * beam.thickness / (
        patch.youngs_modulus * patch.width * patch.thickness)
    alpha = 1.0 + 12.0 * lever_arm(beam, patch) ** 2 / beam.thickness**2
    return psi / (psi + alpha)


def pin_force_moment_per_volt(beam: BeamParams, patch: PatchParams) -> float:
    """P_y [N m / V]: the bending moment the patch exerts on the bare beam layer per volt."""
    return -patch.youngs_modulus * patch.width * patch.d31 * lever_arm(beam, patch) * stiffness_factor(beam, patch)


def curvature_per_volt(beam: BeamParams, patch: PatchParams) -> float:
    """kappa / V = P_y / EI_b [1 / (m V)]: the curvature the patch's voltage gives the span under it."""
    return pin_force_moment_per_volt(beam, patch) / beam.bending_stiffness


def moment_per_volt(beam: BeamParams, patch: PatchParams) -> float:
    """M / V = EI_s kappa / V [N m / V]: the edge moment pair on the beam's section under the patch."""
    return composite_section(beam, patch).bending_stiffness * curvature_per_volt(beam, patch)


def free_strain(patch: PatchParams, voltage: float) -> float:
    """Lambda = d31 V / t_p (dimensionless)."""
    return patch.d31 * voltage / patch.thickness


def slope_difference_shapes(modes, patch: PatchParams) -> np.ndarray:
    """psi_s'(y2) - psi_s'(y1) for every mode s [kg^-1/2 m^-1]: modal influence of the patch (Eq. 17)."""
    slopes = modes.slope([patch.start, patch.end])
    return slopes[1] - slopes[0]


def modal_force_per_volt(beam: BeamParams, patch: PatchParams, modes) -> np.ndarray:
    """dF_s/dV = P_y (psi_s'(y2) - psi_s'(y1))  [N m / V per unit modal coordinate]."""
    return moment_per_volt(beam, patch) * slope_difference_shapes(modes, patch)


def static_sensor_response(beam: BeamParams, sensor: PatchParams, actuator: PatchParams) -> float:
    """Exact quasi-static sensor voltage per actuator volt [V/V] of two patches on one clamped beam.

    The actuator's edge moment pair bends only the span under it: w'' = kappa on [y1, y2], 0 elsewhere
    (statically determinate cantilever, self-equilibrated load). The sensor reads G (w'(y2s) - w'(y1s)) =
    G kappa |overlap of the two spans|: G kappa l for a collocated patch of length l, 0 for disjoint ones.
    """
    overlap = max(0.0, min(sensor.end, actuator.end) - max(sensor.start, actuator.start))
    return sensor_gain(beam, sensor) * curvature_per_volt(beam, actuator) * overlap


def sensor_gain(beam: BeamParams, patch: PatchParams) -> float:
    """G [V/rad]: sensor voltage per unit slope difference w'(y2) - w'(y1)."""
    e31 = patch.d31 * patch.youngs_modulus
    return -e31 * patch.width * lever_arm(beam, patch) / patch.capacitance


def mean_surface_strain(beam: BeamParams, patch: PatchParams, slope_difference: float) -> float:
    """Mean bending strain of the beam surface under the patch: (t_b/2) (w'(y2) - w'(y1)) / (y2 - y1)."""
    return 0.5 * beam.thickness * slope_difference / patch.length


def static_tip_deflection(beam: BeamParams, patch: PatchParams, voltage: float) -> float:
    """Closed-form tip deflection [m] of the clamped-free (stepped) beam under the patch's moment pair.

    Curvature kappa = M / EI_s on [y1, y2] and zero elsewhere: w(L) = kappa ((L - y1)^2 - (L - y2)^2) / 2.
    """
    kappa = curvature_per_volt(beam, patch) * voltage
    L = beam.length
    return kappa * ((L - patch.start) ** 2 - (L - patch.end) ** 2) / 2.0
