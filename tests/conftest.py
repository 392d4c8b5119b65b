import os

import pytest

from flexsat.core.params import default_params


REDUCED = os.environ.get("FLEXSAT_REDUCED") == "1"


def beam_rotary_inertia(beam) -> float:
    """int rhoA(y) (r + y)^2 dy [kg m^2] of a radial beam whose root sits at r = |root| from the hub centre, from
    the raw parameters and independent of plant/section.py: the strip rho b t over the whole beam plus
    rho_p b_p t_p over each structural patch, sum rhoA ((r + b)^3 - (r + a)^3) / 3."""
    import numpy as np
    r = float(np.linalg.norm(beam.root))
    J = beam.density * beam.width * beam.thickness * ((r + beam.length) ** 3 - r**3) / 3
    return J + sum(p.density * p.width * p.thickness * ((r + p.end) ** 3 - (r + p.start) ** 3) / 3
                   for p in beam.patches if p.structural)


@pytest.fixture
def params():
    """Table I satellite, two beams, three modes each."""
    return default_params()


@pytest.fixture(scope="session")
def fmu_cache():
    """The FMU cache a user's runs use (cosim/resolve.py: $FLEXSAT_FMU_CACHE or ~/.cache/flexsat/fmus, keyed by
    the sources, the parameters and the seed, written atomically): the tests that build every shipped
    scenario's FMUs share it, so that each FMU is built, and the NARX design trained, once per machine and not
    once per test module (a module that needs a cache of its own defines its own fmu_cache)."""
    from flexsat.cosim.resolve import cache_dir
    return cache_dir()


@pytest.fixture
def c_fmu(tmp_path):
    """Factory building the C test FMU (tests/cfmu/, not made by pythonfmu) into tmp_path:
    c_fmu(fixed_step=False, state=True, outputs_after_first_step=False) -> Path of the .fmu."""
    from tests.cfmu.build import build_c_fmu

    return lambda **features: build_c_fmu(tmp_path, **features)
