"""Every FMU of the registry instantiated and stepped in a fresh interpreter that sees only the installed
packages and the FMU's own files: `python -I -S` (no PYTHONPATH, no user site, no current folder, no .pth
files) from an empty folder, with the site-packages folders of this environment on its path but neither the
checkout nor the editable-install finder of flexsat, and a host that imports fmpy and no flexsat. The FMU's
slave then runs on the flexsat it bundles (resources/flexsat, the layers up to fmus), so a slave that imports a
layer the FMU does not bundle fails here ("No module named 'flexsat.cosim'"), as it would on a machine without
flexsat; in-process tests cannot see that.
"""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import flexsat
from flexsat.core import ports
from flexsat.core.params import default_params
from flexsat.cosim.resolve import cached_fmu
from flexsat.fmus import registry
from flexsat.fmus.build import build_fmu

HOST = r"""
import json, math, sys
sys.path += json.loads(sys.argv[3])
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

path, unzip = sys.argv[1], sys.argv[2]
md = read_model_description(path)
slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(path, unzipdir=unzip),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="isolated")
slave.instantiate()
slave.setupExperiment(startTime=0.0)
slave.enterInitializationMode()
slave.exitInitializationMode()
refs = {v.name: v.valueReference for v in md.modelVariables}
inputs = [v.name for v in md.modelVariables if v.causality == "input"]
outputs = [v.name for v in md.modelVariables if v.causality == "output"]
if "hub.q0" in inputs:                           # a controller: the identity attitude, small sensor signals
    slave.setReal([refs["hub.q0"]], [1.0])
if "beam1.force1" in inputs:                     # a plant: a push at beam 1's tip
    slave.setReal([refs["beam1.force1"]], [5.0])
for k in range(3):
    slave.doStep(k * 0.01, 0.01)
values = slave.getReal([refs[n] for n in outputs])
slave.terminate()
slave.freeInstance()
bundled = sorted(m for m in sys.modules if m.startswith("flexsat."))
print(json.dumps({"flexsat": sys.modules["flexsat"].__file__, "layers": sorted({m.split(".")[1] for m in bundled}),
                  "outputs": dict(zip(outputs, values))}))
"""


def _untrained_narx_files(folder) -> dict:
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


def _fmu(name: str, tmp_path):
    spec = registry.fmu(name)
    if not spec.design:
        return cached_fmu(name).path
    assert name == "narx_controller", f"{name}: give this test the files of its design step"
    return build_fmu(name, tmp_path / "fmu", resources=_untrained_narx_files(tmp_path))


@pytest.mark.parametrize("name", registry.fmu_names(with_design=True))
def test_every_fmu_runs_on_what_it_bundles(name, tmp_path):
    fmu = _fmu(name, tmp_path)
    empty = tmp_path / "cwd"
    empty.mkdir()
    # Every site-packages folder, a virtual environment's inside the checkout too: with -S no .pth file runs, so
    # the editable install's finder stays out and flexsat can only come from the FMU's resources (asserted below).
    installed = [p for p in sys.path if p.endswith("-packages")]
    out = subprocess.run([sys.executable, "-I", "-S", "-c", HOST, str(fmu), str(tmp_path / "unzipped"),
                          json.dumps(installed)], cwd=empty, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, f"{name} in an isolated interpreter:\n{out.stderr[-3000:]}"
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["flexsat"].startswith(str(tmp_path / "unzipped" / "resources")), result["flexsat"]
    assert set(result["layers"]) <= set(flexsat.layers_up_to("fmus"))
    values = np.array(list(result["outputs"].values()))
    assert values.size and np.all(np.isfinite(values))
