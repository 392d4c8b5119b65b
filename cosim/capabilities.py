"""What an FMU can do, read from its archive and model description: the checks the system check makes on each
FMU and on what the run asks of them (docs/cosim.md, "FMUs from other tools").

    interface_problem(md)              no co-simulation interface (says which interfaces it has instead)
    binary_problem(path, md)           no binary for this platform (lists the platforms it has)
    integer_range(type, fmi3)          [lowest, highest] of an integer type; integer_value_problem for a value
    signals_termination(md)            whether a discard with fmi2Terminated true means "end the simulation"
    is_array(variable), array_problem  an FMI 3 variable with <Dimension> elements, refused where it is used
    refinement_limit(step, mds)        how many times the master may halve `step` (rollback), and why no more
    capability_problems(desc, mds, paths, warnings)   rollback, fixed steps, halving, single instances,
                                       array ports (warned: neither connected nor recorded)

Halving: a rejected step h is redone as two steps h/2, recursively. An FMU with
canHandleVariableCommunicationStepSize="false" takes no other step than the one of the run: no halving. An FMI 3
FMU with fixedInternalStepSize f takes steps that are whole multiples of f: h = n f can be halved d times while
2^d divides n, so the limit is the number of factors 2 of n (0 for odd n).
"""
from __future__ import annotations

import zipfile
from pathlib import PurePosixPath

import fmpy


def interface_problem(md) -> str | None:
    """Why an FMU cannot be co-simulated, naming the interfaces it has; None if it has co-simulation."""
    if md.coSimulation is not None:
        return None
    has = [label for label, present in (("model exchange", md.modelExchange is not None),
                                         ("scheduled execution", md.scheduledExecution is not None)) if present]
    what = " and ".join(has) + " only" if has else "no interface at all"
    return f"has no co-simulation interface ({what}); the master runs co-simulation FMUs"


def signals_termination(md) -> bool:
    """Whether fmi2GetBooleanStatus(fmi2Terminated) after a discard means the FMU asks to end the simulation.

    False for FMI 2 FMUs made by PythonFMU (generationTool "PythonFMU x.y"): its fmi2DoStep sets fmi2Terminated
    on every discard (a slave's do_step returning False) and never clears it, so a step the FMU merely rejects
    would read as the end of the simulation; their discards stay rejections (rollback can redo them)."""
    return md.fmiVersion.startswith("3") or not (md.generationTool or "").startswith("PythonFMU")


# Bits of the integer types (FMI 2 Integer and Enumeration are 32-bit signed; FMI 3 Enumeration is Int64).
SIGNED_BITS = {"Int8": 8, "Int16": 16, "Int32": 32, "Int64": 64, "Integer": 32}
UNSIGNED_BITS = {"UInt8": 8, "UInt16": 16, "UInt32": 32, "UInt64": 64}


def integer_range(type_name: str, fmi3: bool) -> tuple[int, int]:
    """[lowest, highest] value of an integer type."""
    if type_name in UNSIGNED_BITS:
        return 0, 2 ** UNSIGNED_BITS[type_name] - 1
    bits = 64 if type_name == "Enumeration" and fmi3 else SIGNED_BITS.get(type_name, 32)
    return -2 ** (bits - 1), 2 ** (bits - 1) - 1


def integer_value_problem(variable, value, md) -> str | None:
    """Why an integer start value does not fit its variable's type (ctypes would wrap it silently), or None."""
    low, high = integer_range(variable.type, md.fmiVersion.startswith("3"))
    if low <= value <= high:
        return None
    return f"{variable.name} is {variable.type} ({low}..{high}), {value} does not fit"


def platform_folder(md) -> str:
    """The binaries/ folder fmpy loads on this machine: FMI 2 'linux64', 'win64', ...; FMI 3 'x86_64-linux', ..."""
    return fmpy.platform_tuple if md.fmiVersion.startswith("3") else fmpy.platform


def binary_problem(path, md) -> str | None:
    """None if the FMU has the shared library fmpy will load here, else a message naming the platforms it has."""
    folder = platform_folder(md)
    library = f"binaries/{folder}/{md.coSimulation.modelIdentifier}{fmpy.sharedLibraryExtension}"
    with zipfile.ZipFile(path) as z:
        names = z.namelist()
    if library in names:
        return None
    platforms = sorted({PurePosixPath(n).parts[1] for n in names
                        if n.startswith("binaries/") and len(PurePosixPath(n).parts) > 2 and not n.endswith("/")})
    has = f"it has binaries for {', '.join(platforms)}" if platforms else "it has no binaries"
    sources = any(n.startswith("sources/") and not n.endswith("/") for n in names)
    return (f"has no binary for this platform ({folder}: {library} is missing); {has}"
            + ("; it has sources/: compile it for this platform first (e.g. `fmpy compile`)" if sources else ""))


def is_array(variable) -> bool:
    return bool(getattr(variable, "dimensions", None))


def shape_text(variable) -> str:
    shape = getattr(variable, "shape", None) or [d.start for d in variable.dimensions]
    return "x".join(str(n) for n in shape)


def array_problem(full_name: str, variable) -> str:
    return (f"{full_name} is an array variable ({shape_text(variable)}, FMI 3 dimensions); the master connects, "
            "records and sets scalar variables only")


def halvings_allowed(step: float, md) -> tuple[int | None, str]:
    """(largest number of halvings of `step` this FMU accepts or None for any, the reason for the limit)."""
    cs = md.coSimulation
    if not cs.canHandleVariableCommunicationStepSize:
        return 0, "needs a fixed step (canHandleVariableCommunicationStepSize is false)"
    fixed = cs.fixedInternalStepSize
    if fixed:
        n = round(step / float(fixed))
        count = 0
        while n > 0 and n % 2 == 0:
            n //= 2
            count += 1
        return count, (f"takes only multiples of its fixedInternalStepSize {float(fixed):g} s "
                       f"(the step {step:g} s is {round(step / float(fixed))} of them)")
    return None, ""


def refinement_limit(step: float, mds: dict) -> tuple[int | None, str | None, str]:
    """(halvings allowed for all FMUs or None for any, the FMU that limits them, why)."""
    limit, culprit, reason = None, None, ""
    for name, md in mds.items():
        allowed, why = halvings_allowed(step, md)
        if allowed is not None and (limit is None or allowed < limit):
            limit, culprit, reason = allowed, name, why
    return limit, culprit, reason


def capability_problems(desc, mds: dict, paths: dict, warnings: list) -> list[str]:
    """Problems (and `warnings`) from what the run asks of the FMUs: state for rollback, the step, halving."""
    problems = []
    rollback = desc.rollback
    for name, md in mds.items():
        cs = md.coSimulation
        if rollback.enabled and not cs.canGetAndSetFMUstate:
            problems.append(f"rollback.enabled: FMU {name!r} cannot get and set its state "
                            "(canGetAndSetFMUstate is false); disable rollback")
        fixed = cs.fixedInternalStepSize
        if fixed:
            ratio = desc.step / float(fixed)
            if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
                problems.append(f"system.step: {desc.step} s is not a multiple of FMU {name!r}'s fixed internal "
                                f"step {fixed} s")
        default = md.defaultExperiment.stepSize if md.defaultExperiment else None
        if not cs.canHandleVariableCommunicationStepSize and default and \
                abs(float(default) - desc.step) > 1e-12 * desc.step:
            warnings.append(f"FMU {name!r} needs a fixed step and proposes {default} s; the run uses "
                            f"{desc.step} s")
        arrays = [f"{v.name} ({shape_text(v)})" for v in md.modelVariables
                  if v.causality in ("input", "output") and is_array(v)]
        if arrays:
            warnings.append(f"FMU {name!r}: array ports {', '.join(arrays)} (FMI 3 dimensions) are neither "
                            "connected nor recorded: the master exchanges scalar variables only")
        if cs.canBeInstantiatedOnlyOncePerProcess:
            twins = [n for n in mds if paths[n].resolve() == paths[name].resolve()]
            if len(twins) > 1 and twins[0] == name:
                problems.append(f"fmus: {', '.join(twins)} are instances of {paths[name].name}, which can be "
                                "instantiated only once per process")
    if rollback.enabled and rollback.max_refinements > 0:
        limit, culprit, reason = refinement_limit(desc.step, mds)
        if limit is not None and rollback.max_refinements > limit:
            problems.append(f"rollback.max_refinements: halving a rejected step cannot help beyond {limit} "
                            f"halving(s): FMU {culprit!r} {reason}; set max_refinements = {limit}"
                            + (" (rollback then redoes no step)" if limit == 0 else ""))
    return problems
