"""The Python packages a Python FMU needs on the importing side, measured, for its resources/requirements.txt.

    requirements(slave_module, resources_dir=None) -> ["numpy==2.4.6", "pythonfmu==0.7.0", ...]

A fresh interpreter imports the slave script (modules the interpreter loads by itself, e.g. from .pth hooks, are
not counted) and builds its block with the paper's parameter set and the default options (what fmi2Instantiate
does; a slave whose make_block reads its design files from `self.resources` gets `resources_dir`, the folder the
build stages them in), then every third-party top-level module it loaded is mapped to its installed distribution
and version (importlib.metadata). flexsat itself is bundled in the FMU and left out.
"""
from __future__ import annotations

import functools
import json
import subprocess
import sys

_PROBE = r"""
import sys
before = set(sys.modules)                 # what the interpreter loads by itself (site, .pth hooks)
import importlib, inspect, json
from importlib import metadata
module = importlib.import_module(sys.argv[1])
from flexsat.core.params import default_params
from flexsat.fmus.adapter import BlockSlave
for cls in vars(module).values():
    if inspect.isclass(cls) and issubclass(cls, BlockSlave) and cls is not BlockSlave:
        options = {n: o.start for n, o in cls.options.items()}
        if isinstance(inspect.getattr_static(cls, "make_block"), staticmethod):
            cls.make_block(default_params(), options)
        else:                                 # reads its design files: an instance that knows where they are
            slave = cls.__new__(cls)
            slave.resources = sys.argv[2]
            slave.make_block(default_params(), options)
owners = metadata.packages_distributions()
names = set()
for top in {m.split(".")[0] for m in set(sys.modules) - before}:
    if top in sys.stdlib_module_names or top == "flexsat":
        continue
    for dist in owners.get(top, ()):
        names.add(dist)
print(json.dumps(sorted(f"{d}=={metadata.version(d)}" for d in names if d.lower() != "flexsat")))
"""


@functools.lru_cache(maxsize=None)
def requirements(slave_module: str, resources_dir: str | None = None) -> list[str]:
    done = subprocess.run([sys.executable, "-c", _PROBE, slave_module, resources_dir or ""], capture_output=True,
                          text=True)
    if done.returncode != 0:
        raise RuntimeError(f"measuring the requirements of {slave_module} failed:\n{done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])
