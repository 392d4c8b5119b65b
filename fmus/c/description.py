"""What the FMI 2 and FMI 3 model descriptions of a C FMU share (fmus/c/build.py, fmus/c/fmi3.py).

    causality(variable) -> {causality, variability[, initial]}     by the variable's kind
    add_common(root, variables)                                   UnitDefinitions, LogCategories, DefaultExperiment
"""
from __future__ import annotations

from xml.etree.ElementTree import Element, SubElement

from flexsat.core.units import unit_definitions

LOG_CATEGORIES = (("logStatusError", "errors: bad input, calls out of order, failed steps"),
                  ("logStatusWarning", "warnings"), ("logAll", "everything else (debug logging on)"))


def causality(v) -> dict[str, str]:
    """Inputs continuous (Real) or discrete; outputs calculated, discrete if they change only at communication
    points; parameters fixed (tunable: settable while stepping too) and exact; locals (diagnostics the model
    updates) discrete and calculated; everything else a constant."""
    if v.kind == "input":
        return {"causality": "input", "variability": "continuous" if v.type == "Real" else "discrete"}
    if v.kind == "output":
        return {"causality": "output", "variability": "discrete" if v.discrete or v.type != "Real" else "continuous",
                "initial": "calculated"}
    if v.kind in ("parameter", "tunable"):
        return {"causality": "parameter", "variability": "fixed" if v.kind == "parameter" else "tunable",
                "initial": "exact"}
    if v.kind == "local":
        return {"causality": "local", "variability": "discrete", "initial": "calculated"}
    return {"causality": "local", "variability": "constant", "initial": "exact"}


def add_common(root: Element, variables, extra_units=()) -> None:
    root.append(unit_definitions(sorted({v.unit for v in variables if v.unit} | set(extra_units))))
    cats = SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES:
        SubElement(cats, "Category", name=name, description=text)
    SubElement(root, "DefaultExperiment", startTime="0.0", stopTime="1.0", stepSize="0.01")
