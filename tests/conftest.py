import os

import pytest

from flexsat.core.params import default_params


REDUCED = os.environ.get("FLEXSAT_REDUCED") == "1"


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
