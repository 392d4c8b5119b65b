"""PZT actuator and sensor laws against their closed forms and the literature's magnitudes."""
import dataclasses

import numpy as np
import pytest

from flexsat.plant import pzt
from flexsat.plant.modes import CantileverModes
from flexsat.plant.section import composite_section


def test_moment_is_the_thin_patch_value_reduced_by_the_patch_stiffness(params):
    b = params.beams[0]
    p = b.patches[0]
    thin = -p.youngs_modulus * p.width * p.d31 * 0.5 * (b.thickness + p.thickness)
    assert pzt.pin_force_moment_per_volt(b, p) == pytest.approx(thin * 12 / (12 + 1 + 12 * 0.625**2))
    assert pzt.pin_force_moment_per_volt(b, p) == pytest.approx(1.024e-3, rel=1e-3)    # physics.md
    # Authority of the order of 0.1-0.2 N m per patch at 100 V (Crawley & de Luis class of models).
    assert 0.08 < pzt.pin_force_moment_per_volt(b, p) * 100 < 0.2
    # On the composite section the same curvature needs EI_c / EI_b times the moment; bare: the pin force itself.
    ei_c = composite_section(b, p).bending_stiffness
    assert pzt.moment_per_volt(b, p) == pytest.approx(pzt.pin_force_moment_per_volt(b, p) * ei_c / b.bending_stiffness)
    bare = dataclasses.replace(p, structural=False)
    assert pzt.moment_per_volt(b, bare) == pytest.approx(pzt.pin_force_moment_per_volt(b, p), rel=1e-12)
    # Thin-patch limit: a stiff beam under a vanishingly thin patch recovers E_p b_p d31 z_m V.
    stiff = dataclasses.replace(b, youngs_modulus=1e6 * b.youngs_modulus)
    assert pzt.stiffness_factor(stiff, p) == pytest.approx(1.0, abs=1e-5)


def test_positive_voltage_gives_positive_curvature_and_positive_sensor_reading(params):
    b = params.beams[0]
    p = b.patches[0]
    assert p.d31 < 0 and pzt.moment_per_volt(b, p) > 0 and pzt.sensor_gain(b, p) > 0
    assert pzt.free_strain(p, 100.0) == pytest.approx(-1.75e-10 * 100 / 0.5e-3)


def test_root_patch_has_authority_on_mode_one_and_tip_patch_almost_none(params):
    b = params.beams[0]
    m = CantileverModes(3, b.length, b.mass_per_length, b.bending_stiffness)
    root = pzt.slope_difference_shapes(m, b.patches[0])[0]
    tip = pzt.slope_difference_shapes(m, b.patches[2])[0]
    # 0.558 and 0.004 1/m for shapes normalised to unit beam mass; ours are normalised to rhoA L = 1.62 kg.
    assert abs(root) * np.sqrt(b.mass) == pytest.approx(0.558, abs=0.001)
    assert abs(tip) * np.sqrt(b.mass) == pytest.approx(0.004, abs=0.0005)


def test_modal_force_equals_moment_times_integrated_curvature(params):
    b = params.beams[0]
    p = b.patches[1]
    m = CantileverModes(5, b.length, b.mass_per_length, b.bending_stiffness)
    y = np.linspace(p.start, p.end, 2001)
    integral = np.trapezoid(m.curvature(y), y, axis=0)
    assert np.allclose(pzt.modal_force_per_volt(b, p, m), pzt.moment_per_volt(b, p) * integral, rtol=1e-6)


def test_static_tip_deflection_closed_form(params):
    b = params.beams[0]
    p = b.patches[0]
    kappa = pzt.moment_per_volt(b, p) * 50.0 / composite_section(b, p).bending_stiffness
    # Curvature M / EI_c over the patch, then a straight line to the tip.
    slope = kappa * p.length
    w_end = 0.5 * kappa * (p.end**2 - p.start**2) - kappa * p.start * p.length
    expected = w_end + slope * (b.length - p.end)
    assert pzt.static_tip_deflection(b, p, 50.0) == pytest.approx(expected, rel=1e-12)
