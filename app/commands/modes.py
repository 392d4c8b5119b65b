"""`flexsat modes`: natural frequencies of a plant (free-floating hub) or of its clamped beams.

The plants offered are those of the registry (fmus/registry.py) that declare their natural frequencies."""
from __future__ import annotations

import json

from flexsat.fmus import registry

from .common import add_config_argument, format_table, load_params

HELP = "print natural frequencies of the plant model"


def register(p) -> None:
    add_config_argument(p)
    plants = {name: spec for name, spec in registry.plants().items() if spec.frequencies}
    configurations = list(dict.fromkeys(c for spec in plants.values() for c in spec.configurations))
    p.add_argument("--plant", choices=list(plants), default="rom",
                   help="which model: " + "; ".join(f"{n}: {s.summary}" for n, s in plants.items())
                        + " (default: rom)")
    p.add_argument("--truth-config", choices=configurations, default=configurations[0] if configurations else None,
                   help="configuration of a plant that has several ("
                        + "; ".join(f"{n}: {', '.join(s.configurations)}" for n, s in plants.items()
                                    if s.configurations) + "; default: the first)")
    p.add_argument("--clamped", action="store_true", help="beams clamped to a fixed hub")
    p.add_argument("--bare", action="store_true",
                   help="leave the PZT patches' passive mass and stiffness out of the beams (uniform beams, "
                        "the case of Euler-Bernoulli's closed form)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(run=run)


def run(args) -> int:
    params = load_params(args.config)
    params = params.bare() if args.bare else params
    spec = registry.plant(args.plant)
    configuration = args.truth_config if args.truth_config in spec.configurations else None
    freqs = spec.natural_frequencies(params, args.clamped, configuration)   # imports Exudyn only for the truth
    if args.json:
        print(json.dumps({"plant": args.plant, "configuration": configuration, "clamped": args.clamped,
                          "bare": args.bare, "frequencies_hz": freqs}))
    else:
        kind = ("clamped beams" if args.clamped else "free-floating hub") + (", bare beams" if args.bare else "")
        name = f"{args.plant} ({configuration})" if configuration else args.plant
        print(f"{name} natural frequencies ({kind}):")
        print(format_table(["mode", "frequency [Hz]"], [[k + 1, f] for k, f in enumerate(freqs)]))
    return 0
