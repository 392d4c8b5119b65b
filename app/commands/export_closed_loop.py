"""`flexsat export-closed-loop SYSTEM.toml --out LOOP.fmu`: a system file as one C FMU (controller, plant and
the scenario's disturbance sources inside), for a tool that imports a single FMU (Simulink's FMU Import block).

The system is checked first (exit 2 with every problem listed: an FMU of ours without a C build, rollback); the
FMU steps its components as `flexsat run` steps the system (docs/fmus.md, "Closed-loop FMU";
cosim/closed_loop.py).
"""
from __future__ import annotations

from .common import add_fmu_cache_argument, write_export

HELP = "write a system file as one closed-loop C FMU (controller, plant, disturbance sources)"


def register(p) -> None:
    p.add_argument("system", metavar="SYSTEM.toml", help="system description file")
    p.add_argument("--out", required=True, metavar="LOOP.fmu", help="the FMU to write")
    add_fmu_cache_argument(p)
    p.set_defaults(run=run)


def run(args) -> int:
    from flexsat.cosim.closed_loop import export_closed_loop

    return write_export(args.out, ".fmu", "an FMU", lambda out: export_closed_loop(args.system, out,
                                                                                     fmu_dir=args.fmu_cache))
