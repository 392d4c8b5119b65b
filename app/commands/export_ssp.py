"""`flexsat export-ssp SYSTEM.toml --out SYSTEM.ssp [--embed-fmus]`: a system file as an SSP 1.0 archive.

The system is checked first (exit 2 with every problem listed); the archive holds SystemStructure.ssd, one .ssv
parameter set per FMU with parameters and, with --embed-fmus, the FMUs (docs/ssp.md, cosim/ssp/write.py).
`flexsat run SYSTEM.ssp --out DIR` runs it back with the same results.
"""
from __future__ import annotations

import sys

from flexsat.app import exit_codes

HELP = "write a system file as an SSP 1.0 archive (SystemStructure.ssd, .ssv parameters, FMUs)"


def register(p) -> None:
    p.add_argument("system", metavar="SYSTEM.toml", help="system description file")
    p.add_argument("--out", required=True, metavar="SYSTEM.ssp", help="the archive to write")
    p.add_argument("--embed-fmus", action="store_true",
                   help="put the FMUs into the archive (resources/NAME.fmu); default: file: URIs to them")
    p.add_argument("--fmu-cache", metavar="DIR", default=None,
                   help="where our FMUs are built (default: $FLEXSAT_FMU_CACHE or ~/.cache/flexsat/fmus)")
    p.set_defaults(run=run)


def run(args) -> int:
    from flexsat.cosim.ssp.write import export_ssp

    out = exit_codes.output_file(args.out)
    if out.suffix != ".ssp":
        raise exit_codes.UsageError(f"--out {out}: an SSP archive is named *.ssp")
    result = export_ssp(args.system, out, embed_fmus=args.embed_fmus, fmu_dir=args.fmu_cache)
    for note in result.notes:
        print(f"note: {note}", file=sys.stderr)
    print(f"wrote {result.path}")
    return exit_codes.OK
