"""`flexsat narx collect|train|evaluate`: the NARX pipeline (controllers/narx, docs/narx.md).

    flexsat narx collect  --out data.npz [--duration 200 --seed 0 ...]   simulate a training record (ROM)
    flexsat narx train    --data data.npz --out model.pt [--output-lags 2 --input-lags 3 ...] [--plain model.bin]
                                                                         split, train (LM), save the model (and
                                                                         its plain weight file for the C FMU)
    flexsat narx evaluate --model model.pt --data data.npz [--json]      one-step and free-run metrics (test split)

Seeds make every step repeatable; progress bars go to stderr when it is a terminal.
"""
from __future__ import annotations

import json
import sys
from dataclasses import fields

from flexsat.app import exit_codes

from .common import ProgressBar, add_config_argument, format_table, load_params

HELP = "NARX-NND controller: collect data, train, evaluate"


def register(p) -> None:
    """The steps' arguments come from the NARX settings classes (importing them imports torch: only here)."""
    from flexsat.controllers.narx.data import CollectSettings
    from flexsat.controllers.narx.model import NARXConfig

    cmds = p.add_subparsers(dest="narx_command", required=True, metavar="STEP")

    c = cmds.add_parser("collect", help="simulate a training record on the ROM and save it (.npz)")
    add_config_argument(c)
    c.add_argument("--out", required=True, metavar="FILE", help="dataset file (.npz)")
    defaults = CollectSettings()
    for f in fields(CollectSettings):
        if f.type in ("float", "int"):
            c.add_argument(f"--{f.name.replace('_', '-')}", type=float if f.type == "float" else int,
                           default=getattr(defaults, f.name), help=f"default {getattr(defaults, f.name)}")
    c.add_argument("--no-noise", action="store_true", help="exact sensor outputs")
    c.set_defaults(run=run_collect)

    t = cmds.add_parser("train", help="train a NARX model on a dataset (chronological split 70/15/15)")
    t.add_argument("--data", required=True, metavar="FILE")
    t.add_argument("--out", required=True, metavar="FILE", help="model file (.pt)")
    t.add_argument("--output-lags", type=int, default=NARXConfig.output_lags,
                   help=f"feedback delays dy (default {NARXConfig.output_lags}, the paper's)")
    t.add_argument("--input-lags", type=int, default=NARXConfig.input_lags,
                   help=f"input delays ds (default {NARXConfig.input_lags}; the paper's 2 + 1 for the sensor feedthrough)")
    t.add_argument("--hidden", type=int, default=10, help="hidden neurons (default 10)")
    t.add_argument("--activation", choices=["relu", "tanh"], default="relu")
    t.add_argument("--seed", type=int, default=0, help="weight initialisation seed")
    t.add_argument("--horizon", type=int, default=30,
                   help="multi-step refinement horizon [samples]; 0 = series-parallel only (default 30)")
    t.add_argument("--epochs", type=int, default=200, help="maximum LM epochs per stage")
    t.add_argument("--plain", metavar="FILE", default=None,
                   help="also write the network in the plain weight format (docs/narx.md): the C narx_controller "
                        "FMU's resources/narx_model.bin, replaceable without recompiling")
    t.set_defaults(run=run_train)

    e = cmds.add_parser("evaluate", help="one-step and free-run MSE / NRMSE of a model on a dataset's test split")
    e.add_argument("--model", required=True, metavar="FILE")
    e.add_argument("--data", required=True, metavar="FILE")
    e.add_argument("--json", action="store_true", help="print JSON")
    e.set_defaults(run=run_evaluate)


def run_collect(args) -> int:
    from flexsat.controllers.narx.data import CollectSettings, collect, save_dataset

    exit_codes.output_file(args.out)
    params = load_params(args.config)
    values = {f.name: getattr(args, f.name) for f in fields(CollectSettings) if hasattr(args, f.name)}
    settings = CollectSettings(**values, sensor_noise=not args.no_noise)
    data = collect(params, settings, progress=ProgressBar("collect"))
    path = save_dataset(data, args.out)
    print(f"{len(data)} samples ({settings.duration:g} s at {settings.dt:g} s) -> {path}")
    return 0


def run_train(args) -> int:
    from flexsat.controllers.narx.data import load_dataset, split
    from flexsat.controllers.narx.lm import LMSettings
    from flexsat.controllers.narx.model import NARXConfig
    from flexsat.controllers.narx.training import TrainSettings, train

    exit_codes.output_file(args.out)
    if args.plain:
        exit_codes.output_file(args.plain)
    data = load_dataset(args.data)
    tr, va, _ = split(data)
    config = NARXConfig(output_lags=args.output_lags, input_lags=args.input_lags, hidden=args.hidden,
                        activation=args.activation, seed=args.seed)
    settings = TrainSettings(one_step_epochs=args.epochs, multistep_epochs=args.epochs,
                             multistep_horizon=args.horizon, lm=LMSettings())
    bar = ProgressBar("train")
    model = train(tr, va, config, settings, progress=lambda stage, k, n, mse: bar(k, n, stage, mse))
    path = model.save(args.out)
    h = model.history
    last = h.get("multi_step", h["one_step"])
    print(f"trained in {h['seconds']:.1f} s; stage 1 {len(h['one_step']['train_mse'])} epochs "
          f"({h['one_step']['stop_reason']}), best validation MSE {min(h['one_step']['val_mse'] or [float('nan')]):.4g}"
          + (f"; stage 2 {len(last['train_mse'])} epochs ({last['stop_reason']}), best validation MSE "
             f"{min(last['val_mse'] or [float('nan')]):.4g}" if "multi_step" in h else "") + f" -> {path}")
    if args.plain:
        from flexsat.controllers.narx.plain_format import write_model
        print(f"plain weight file (C FMU resources/narx_model.bin) -> {write_model(model, args.plain)}")
    return 0


def run_evaluate(args) -> int:
    from flexsat.controllers.narx.data import load_dataset, split
    from flexsat.controllers.narx.model import NARXModel

    model = NARXModel.load(args.model)
    _, _, test = split(load_dataset(args.data))
    result = model.evaluate(test)
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    rows = [[name, a, b, c] for name, a, b, c in zip(result["output_names"], result["one_step_nrmse"],
                                                      result["free_run_nrmse"], result["free_run_measured_nrmse"])]
    print(f"test split: {len(test)} samples; one-step MSE {result['one_step_mse']:.4g} V^2 "
          f"(normalised {result['one_step_mse_normalised']:.4g}), free-run MSE {result['free_run_mse']:.4g} V^2")
    print(format_table(["output", "one-step NRMSE", "free-run NRMSE (driven)", "free-run NRMSE (measured)"], rows))
    sys.stdout.flush()
    return 0
