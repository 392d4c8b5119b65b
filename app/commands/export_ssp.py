"""`flexsat export-ssp SYSTEM.toml --out SYSTEM.ssp [--embed-fmus]`: a system file as an SSP 1.0 archive.

The system is checked first (exit 2 with every problem listed); the archive holds SystemStructure.ssd, one .ssv
parameter set per FMU with parameters and, with --embed-fmus, the FMUs (docs/ssp.md, cosim/ssp/write.py).
`flexsat run SYSTEM.ssp --out DIR` runs it back with the same results.
"""
from __future__ import annotations

from .common import add_fmu_cache_argument, write_export

HELP = "write a system file as an SSP 1.0 archive (SystemStructure.ssd, .ssv parameters, FMUs)"


def register(p) -> None:
    p.add_argument("system", metavar="SYSTEM.toml", help="system description file")
    p.add_argument("--out", required=True, metavar="SYSTEM.ssp", help="the archive to write")
    p.add_argument("--embed-fmus", action="store_true",
                   help="put the FMUs into the archive (resources/NAME.fmu); default: file: URIs to them")
    add_fmu_cache_argument(p)
    p.set_defaults(run=run)


def run(args) -> int:
    from flexsat.cosim.ssp.write import export_ssp

    return write_export(args.out, ".ssp", "an SSP archive",
                        lambda out: export_ssp(args.system, out, embed_fmus=args.embed_fmus, fmu_dir=args.fmu_cache))
