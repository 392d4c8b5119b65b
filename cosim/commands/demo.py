"""`flexsat demo`: the main job with no argument. Runs the paper's impulse scenario on the ROM, open loop and
under the PD baseline, prints the headline table and writes it to DIR/summary.json."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from controllers.closed_loop import simulate
from controllers.pd import PDController
from plant.disturbances import DisturbanceSet, Impulse
from plant.rom_plant import ROMPlant

from .. import metrics
from .common import add_config_argument, format_table, load_params


def register(sub) -> None:
    p = sub.add_parser("demo", help="run the default scenario end to end and print the headline table")
    add_config_argument(p)
    p.add_argument("--out", default="flexsat-demo", metavar="DIR", help="output folder (default: flexsat-demo)")
    p.add_argument("--duration", type=float, default=10.0, help="simulated time [s] (default 10)")
    p.set_defaults(run=run)


def run(args) -> int:
    params = load_params(args.config)
    d = params.disturbances
    impulse = DisturbanceSet([Impulse("beam1.force1", 10.0, start=0.1, duration=d.impulse_duration)])
    rows, summary = [], {}
    baseline = None
    for name, controller in [("open loop", None), ("PD", PDController(params))]:
        tr = simulate(ROMPlant(params, seed=1), controller, args.duration, 0.01, impulse)
        tip = tr.output("beam1.tip_deflection")
        entry = {"rms_tip_m": metrics.rms(tip), "peak_tip_m": metrics.peak(tip),
                 "settling_time_s": metrics.settling_time(tr.time, tip, band=1e-3, start=0.1)}
        baseline = baseline or entry["rms_tip_m"]
        entry["reduction_percent"] = metrics.reduction_percent(entry["rms_tip_m"], baseline)
        summary[name] = entry
        rows.append([name, entry["rms_tip_m"] * 1e3, entry["peak_tip_m"] * 1e3, entry["settling_time_s"],
                     entry["reduction_percent"]])
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=float))
    print("10 N, 10 ms impulse at the tip of beam1, ROM plant:")
    print(format_table(["controller", "RMS tip [mm]", "peak tip [mm]", "settling [s]", "reduction [%]"], rows))
    print(f"results: {out / 'summary.json'}")
    return 0 if np.isfinite(summary["PD"]["rms_tip_m"]) else 1
