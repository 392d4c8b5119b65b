import os

import pytest

from plant.params import default_params


REDUCED = os.environ.get("FLEXSAT_REDUCED") == "1"


@pytest.fixture
def params():
    """Table I satellite, two beams, three modes each."""
    return default_params()
