"""`flexsat modes`: natural frequencies of the coupled model (free-floating hub) or of the clamped beams."""
from __future__ import annotations

import json

from .common import add_config_argument, format_table, load_params

HELP = "print natural frequencies of the plant model"


def register(p) -> None:
    add_config_argument(p)
    p.add_argument("--plant", choices=["rom", "truth"], default="rom",
                   help="which model: the coupled ROM or the Exudyn truth plant (default: rom)")
    p.add_argument("--truth-config", choices=["planar", "3d"], default="planar",
                   help="truth plant configuration (default: planar)")
    p.add_argument("--clamped", action="store_true", help="beams clamped to a fixed hub")
    p.add_argument("--bare", action="store_true",
                   help="leave the PZT patches' passive mass and stiffness out of the beams (uniform beams, "
                        "the case of Euler-Bernoulli's closed form)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(run=run)


def frequencies(plant: str, params, clamped: bool, configuration: str = "planar") -> list[float]:
    if plant == "truth":
        from flexsat.plant.truth import truth_frequencies     # imports Exudyn only when asked for
        return [float(f) for f in truth_frequencies(params, clamped=clamped, configuration=configuration)]
    from flexsat.plant.rom import CoupledROM
    return [float(f) for f in CoupledROM(params).natural_frequencies(clamped=clamped)]


def run(args) -> int:
    params = load_params(args.config)
    params = params.bare() if args.bare else params
    configuration = args.truth_config if args.plant == "truth" else None
    freqs = frequencies(args.plant, params, args.clamped, configuration or "planar")
    if args.json:
        print(json.dumps({"plant": args.plant, "configuration": configuration, "clamped": args.clamped,
                          "bare": args.bare, "frequencies_hz": freqs}))
    else:
        kind = ("clamped beams" if args.clamped else "free-floating hub") + (", bare beams" if args.bare else "")
        name = f"{args.plant} ({configuration})" if configuration else args.plant
        print(f"{name} natural frequencies ({kind}):")
        print(format_table(["mode", "frequency [Hz]"], [[k + 1, f] for k, f in enumerate(freqs)]))
    return 0
