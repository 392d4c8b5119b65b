"""The FMU of each registered block for tests that run it outside this process (tests/test_fmu_isolation.py,
tests/test_fmu_requirements.py).

    fmu_for_test(name, tmp_path) -> Path      the cached build (cosim/resolve.py, with its design step if it has
                                             one), or for the NARX controller a build with untrained design files
                                             (its design trains for about 30 s)
"""
from __future__ import annotations

import numpy as np

from flexsat.core import ports
from flexsat.core.params import default_params
from flexsat.cosim.resolve import cached_fmu
from flexsat.fmus.build import build_fmu


def untrained_narx_files(folder) -> dict:
    """The files of the narx_controller's design step, from an untrained network and discriminator (the design
    itself trains for about 30 s; the files, and what the FMU imports to read them, are the same)."""
    from flexsat.controllers.narx.family import ModelFamily
    from flexsat.controllers.narx.lm import FlatParameters
    from flexsat.controllers.narx.model import NARXConfig, NARXModel, Normalizer
    from flexsat.controllers.narx.nnd import Discriminator, NNDSettings, save_discriminator

    params = default_params()
    sensors = [ports.sensor(i + 1, j + 1) for i, j, _ in params.patches()]
    voltages = [ports.voltage(i + 1, j + 1) for i, j, _ in params.patches()]
    n = len(sensors)
    model = NARXModel(NARXConfig(output_names=sensors, input_names=voltages),
                      Normalizer(np.zeros(n), np.ones(n), np.zeros(n), np.ones(n)))
    features = 2 * n                                     # nnd.residual_features: residual and signal energy
    nnd = NNDSettings()
    theta = FlatParameters(model.net).get()
    return {"narx_model.pt": model.save(folder / "narx_model.pt"),
            "narx_nnd.pt": save_discriminator(folder / "narx_nnd.pt", Discriminator(features, nnd.hidden),
                                              np.zeros(features), np.ones(features), nnd,
                                              ModelFamily(theta, theta, theta).as_tensors())}


def fmu_for_test(name: str, tmp_path):
    if name != "narx_controller":                # a design step of seconds (adaptive NMPC's check) is cached
        return cached_fmu(name).path
    return build_fmu(name, tmp_path / "fmu", resources=untrained_narx_files(tmp_path))
