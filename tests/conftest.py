import os

import pytest

from flexsat.core.params import default_params


REDUCED = os.environ.get("FLEXSAT_REDUCED") == "1"


def beam_rotary_inertia(beam) -> float:
    """int rhoA(y) (r + y)^2 dy [kg m^2] of a radial beam whose root sits at r = |root| from the hub centre, over
    its spans of constant section (plant/section.py): sum rhoA_s ((r + b)^3 - (r + a)^3) / 3."""
    import numpy as np
    from flexsat.plant.section import segments
    radius = float(np.linalg.norm(beam.root))
    return sum(s.section.mass_per_length * ((radius + s.end) ** 3 - (radius + s.start) ** 3) / 3
               for s in segments(beam))


@pytest.fixture
def params():
    """Table I satellite, two beams, three modes each."""
    return default_params()


@pytest.fixture
def c_fmu(tmp_path):
    """Factory building the C test FMU (tests/cfmu/, not made by pythonfmu) into tmp_path:
    c_fmu(fixed_step=False, state=True, outputs_after_first_step=False) -> Path of the .fmu."""
    from tests.cfmu.build import build_c_fmu

    return lambda **features: build_c_fmu(tmp_path, **features)
