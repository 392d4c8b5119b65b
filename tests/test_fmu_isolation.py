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
from flexsat.fmus import registry

from tests.fmu_files import fmu_for_test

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
sys.stdout.flush()
import os
os._exit(0)      # not through pythonfmu 0.7.0's exit-time destructor, which reads freed memory (tests/test_fmu_requirements.py)
"""


@pytest.mark.parametrize("name", registry.fmu_names(with_design=True))
def test_every_fmu_runs_on_what_it_bundles(name, tmp_path):
    fmu = fmu_for_test(name, tmp_path)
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
