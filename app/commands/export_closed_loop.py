"""`flexsat export-closed-loop SYSTEM.toml --out LOOP.fmu`: a system file as one C FMU (controller, plant and
the scenario's disturbance sources inside), for a tool that imports a single FMU (Simulink's FMU Import block).

The system is checked first (exit 2 with every problem listed: an FMU of ours without a C build, rollback); the
FMU steps its components as `flexsat run` steps the system (docs/fmus.md, "Closed-loop FMU";
cosim/closed_loop.py).
"""
from __future__ import annotations

import sys

from flexsat.app import exit_codes

HELP = "write a system file as one closed-loop C FMU (controller, plant, disturbance sources)"


def register(p) -> None:
    p.add_argument("system", metavar="SYSTEM.toml", help="system description file")
    p.add_argument("--out", required=True, metavar="LOOP.fmu", help="the FMU to write")
    p.add_argument("--fmu-cache", metavar="DIR", default=None,
                   help="where FMUs are built (default: $FLEXSAT_FMU_CACHE or ~/.cache/flexsat/fmus)")
    p.set_defaults(run=run)


def run(args) -> int:
    from flexsat.cosim.closed_loop import export_closed_loop

    out = exit_codes.output_file(args.out)
    if out.suffix != ".fmu":
        raise exit_codes.UsageError(f"--out {out}: an FMU is named *.fmu")
    result = export_closed_loop(args.system, out, fmu_dir=args.fmu_cache)
    for note in result.notes:
        print(f"note: {note}", file=sys.stderr)
    print(f"wrote {result.path}")
    return exit_codes.OK
