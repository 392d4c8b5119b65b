"""Build the FMI 3.0 probe FMU (probe.c + modelDescription.xml) with gcc: see probe.c for what it does.

    build_probe(out_dir, fixed_step=None) -> Path of probe.fmu, or probe_fixed.fmu when fixed_step [s] is given
    (compiled with PROBE_FIXED_STEP and declaring fixedInternalStepSize)
"""
from __future__ import annotations

from pathlib import Path

from tests.fmi3lag.build import build_fmi3

HERE = Path(__file__).resolve().parent


def build_probe(out_dir, fixed_step: float | None = None) -> Path:
    identifier = "probe" if fixed_step is None else "probe_fixed"
    attribute = "" if fixed_step is None else f' fixedInternalStepSize="{fixed_step!r}"'
    description = (HERE / "modelDescription.xml").read_text().format(identifier=identifier, fixed_step=attribute)
    defines = [] if fixed_step is None else [f"-DPROBE_FIXED_STEP={fixed_step!r}"]
    return build_fmi3(out_dir, identifier, HERE / "probe.c", description, defines)
