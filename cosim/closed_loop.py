"""A system file as one closed-loop C FMU, for a tool that imports a single FMU (Simulink's FMU Import block).

    export_closed_loop("scenarios/pd_rom_impulse.toml", "loop.fmu") -> ClosedLoopResult(path, notes)

Each FMU of the system becomes a component of fmus/c/closed_loop.c: ours by their C build (fmus/c/catalog.py;
one of ours without a C build is refused by name, since the point is an FMU that needs no Python), a file as it
is. The scenario's disturbance sources go inside as the source FMUs of the SSP export (cosim/ssp/write.py), so
the FMU runs the scenario by itself; the inputs no connection or source drives stay inputs. The components step
in the system's order and sequence, the sources last, and initialise as the master initialises them
(cosim/master.py), so that the FMU reproduces `flexsat run` on the same system with the same FMUs
(tests/test_closed_loop_fmu.py).
"""
from __future__ import annotations

import dataclasses
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from flexsat.fmus.c.catalog import build_c, c_fmu_names
from flexsat.fmus.c.closed_loop_spec import ClosedLoopError, NestedFMU, build_closed_loop

from .master import initialization_order
from .resolve import builtin_names
from .ssp.write import source_components
from .system import check_system, load_system
from .system_file import SystemDescriptionError


@dataclass
class ClosedLoopResult:
    path: Path
    notes: list[str] = field(default_factory=list)


def export_closed_loop(system_path, out_path, fmu_dir=None) -> ClosedLoopResult:
    """Check `system_path`, put its C FMUs and disturbance sources into one FMU at `out_path` (module doc)."""
    desc = load_system(system_path)
    problems = []
    if desc.rollback.enabled:
        problems.append("rollback.enabled: the closed-loop FMU cannot save its components' states; disable "
                        "rollback to export it")
    c_names = c_fmu_names()
    for name, spec in desc.fmus.items():
        if spec.ref in builtin_names() and spec.ref not in c_names:
            problems.append(f"fmus.{name}: {spec.ref!r} has no C build (C FMUs: {', '.join(c_names)}); the "
                            "closed-loop FMU holds FMUs that need no Python")
    if problems:
        raise SystemDescriptionError(desc.path, problems)
    with tempfile.TemporaryDirectory(prefix="flexsat_c_fmus_") as tmp:
        fmus = {}
        for name, spec in desc.fmus.items():
            ref = str(build_c(spec.ref, Path(tmp) / name)) if spec.ref in c_names else spec.ref
            fmus[name] = dataclasses.replace(spec, ref=ref)
            fmus[name].name = name
        desc = dataclasses.replace(desc, fmus=fmus)
        checked = check_system(desc, fmu_dir)
        sources = source_components(checked, fmu_dir)
        components = [NestedFMU(name, Path(checked.paths[name]), dict(spec.parameters))
                      for name, spec in desc.fmus.items()]
        components += [NestedFMU(c.name, c.path) for c in sources]
        links = [(a.fmu, a.variable.name, b.fmu, b.variable.name) for a, b in checked.connections]
        links += [(c.name, c.variable.name, c.target.fmu, c.target.variable.name) for c in sources]
        sequence = list(desc.sequence) + [c.name for c in sources]
        init_order = initialization_order(sequence, {b for _, _, b, _ in links})
        try:
            path = build_closed_loop(components, links, sequence, init_order, desc.order == "jacobi", out_path,
                                     f"flexsat closed loop {desc.name}: {', '.join(c.name for c in components)}")
        except ClosedLoopError as exc:
            raise SystemDescriptionError(desc.path, [str(exc)]) from None
    driven = {(b, bv) for _, _, b, bv in links}
    left = [f"{name}.{v.name}" for name in desc.fmus for v in checked.inputs(name) if (name, v.name) not in driven]
    notes = [f"disturbance sources inside: {', '.join(c.name for c in sources)}"] if sources else []
    notes.append(f"{desc.order}, sequence {' -> '.join(sequence)}, step {desc.step:g} s (use it as the "
                 "importing tool's fixed step)")
    if left:
        notes.append(f"inputs of the FMU (start values until driven): {len(left)}")
    return ClosedLoopResult(path, notes)
