"""SSP 1.0 (System Structure and Parameterization, Modelica Association) archives for the co-simulation master.

    load_ssp("system.ssp", unpack_dir) -> SystemDescription   (cosim/ssp/read.py)
    export_ssp("system.toml", "system.ssp", embed_fmus=True)  (cosim/ssp/write.py)

An .ssp is a zip archive holding SystemStructure.ssd (the system: components, their connectors, connections,
parameter bindings, the default experiment), parameter sets (.ssv) and, usually, the FMUs under resources/.
The reader translates an archive into the same system description a TOML system file gives
(cosim/system_file.py), so the coupling checks of cosim/system.py and the master run it unchanged; what the
master cannot honour is refused by name (docs/ssp.md). The scenario's disturbance sources are written as C source
FMUs connected to the inputs they drive (cosim/ssp/write.py); what SSP 1.0 has no element for (the
communication step, the stepping order, the recorded variables, rollback, metrics) travels in one annotation of
type `org.flexsat.system` holding the TOML of those sections.
"""
from __future__ import annotations

from pathlib import Path

import fmpy

from flexsat.cosim.system_file import SystemDescriptionError

SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
FLEXSAT = "urn:flexsat:ssp:system:1"          # namespace of the annotation's single element
NAMESPACES = {"ssd": SSD, "ssc": SSC, "ssv": SSV, "fs": FLEXSAT}

ANNOTATION_TYPE = "org.flexsat.system"
SSD_NAME = "SystemStructure.ssd"
FMU_TYPE = "application/x-fmu-sharedlibrary"
PARAMETER_SET_TYPE = "application/x-ssp-parameter-set"
SCHEMA_DIR = Path(fmpy.__file__).parent / "ssp" / "schema"   # the SSP 1.0 XSDs that fmpy ships

# The sections of a system file that SSP 1.0 cannot express, carried in the annotation (and which keys of
# [system] and [fmus.NAME] it may hold: the others come from the SSD itself).
ANNOTATED_SECTIONS = ("scenario", "record", "rollback", "metrics")
ANNOTATED_SYSTEM_KEYS = ("step", "order", "sequence")
ANNOTATED_FMU_KEYS = ("feedthrough",)


class SspError(SystemDescriptionError):
    """An SSP archive the master cannot run; `problems` names each culprit (element, connector, binding)."""

    what = "SSP archive"


def tag(prefix: str, name: str) -> str:
    """The qualified (Clark) name of element `name` in namespace `prefix` ("ssd", "ssc", "ssv", "fs")."""
    return f"{{{NAMESPACES[prefix]}}}{name}"
