"""Sweep throughput with 1 and 2 local Dask workers, and the sweep layer's overhead per case.

    python bench/sweep_scaling.py [--cases 16] [--stop-time 30.0]

One sweep (ROM + PD of scenarios/pd_rom_impulse.toml with its open-loop twin, `--stop-time` seconds, the beam
stiffness drawn uniformly in +-20 %) is run three ways, in this order, in the same run:

    sequential   every case's system file (plan.write_case_files) run one after another through `flexsat run`'s
                 Python entry point, flexsat.app.cli.main(["run", FILE, "--out", DIR]), in this process:
                 the baseline
    1 worker     run_sweep on a LocalCluster of 1 process
    2 workers    run_sweep on a LocalCluster of 2 processes

Printed: wall time and cases per minute of each (the cluster's start-up, a few seconds, is timed apart and not
counted), the ratio 2 workers / 1 worker (aim >= 1.7 on 2 free cores), and the overhead per case of the sweep
layer, (1 worker - sequential) / cases: the Dask round trip, the case files, the journal, the worker's process.
Wall time, because the point is parallelism: on a machine shared with other work the ratio falls short of what
two free cores give. The default case (30 s of simulated time, about 1.5 s of wall time) is long enough that a
worker's one-off start-up (imports, FMU extraction on its first case) does not dominate; with `--stop-time 2` a
case lasts about 0.5 s and that start-up alone holds the ratio near 1.65 (docs/sweeps.md, "Speed").
"""
from __future__ import annotations

import argparse
import contextlib
import io
import re
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

from flexsat.app.cli import main as flexsat_main
from flexsat.cosim.sweep.execution import connect, run_sweep
from flexsat.cosim.sweep.plan import make_plan, write_case_files

SWEEP = """
[sweep]
system = "pd_rom_impulse.toml"
samples = {cases}
seed = 1
[sweep.vary]
"plant.params.beams[*].youngs_modulus" = {{ factor = {{ uniform = [0.8, 1.2] }} }}
"""


def make_sweep(folder: Path, cases: int, stop_time: float) -> Path:
    for name in ("pd_rom_impulse.toml", "open_loop_impulse.toml"):
        text = (ROOT / "scenarios" / name).read_text()
        (folder / name).write_text(re.sub(r"stop_time = [0-9.]+", f"stop_time = {stop_time}", text))
    path = folder / "sweep.toml"
    path.write_text(SWEEP.format(cases=cases))
    return path


def sequential(plan, folder: Path) -> float:
    files = [write_case_files(plan, case, folder / f"case-{case.id}") for case in plan.cases]
    start = time.perf_counter()
    for f in files:
        with contextlib.redirect_stdout(io.StringIO()):
            code = flexsat_main(["run", str(f), "--out", str(f.parent / "run")])
        if code != 0:
            sys.exit(f"flexsat run {f} failed with exit code {code}")
    return time.perf_counter() - start


def on_cluster(plan, folder: Path, workers: int) -> tuple[float, float]:
    start = time.perf_counter()
    with connect(workers=workers) as client:
        client.wait_for_workers(workers)
        started = time.perf_counter()
        outcome = run_sweep(plan, folder, client)
        elapsed = time.perf_counter() - started
    if outcome.failed:
        sys.exit(f"{len(outcome.failed)} case(s) failed: {outcome.failed[0]['error']}")
    return started - start, elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=16)
    parser.add_argument("--stop-time", type=float, default=30.0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        plan = make_plan(make_sweep(tmp, args.cases, args.stop_time))
        n = len(plan.cases)
        base = sequential(plan, tmp / "sequential")
        start1, one = on_cluster(plan, tmp / "one", 1)
        start2, two = on_cluster(plan, tmp / "two", 2)
    print(f"{n} cases of ROM + PD with its open-loop twin, {args.stop_time} s each")
    print(f"  sequential `flexsat run`: {base:7.2f} s  {60 * n / base:7.1f} cases/min")
    print(f"  sweep, 1 worker:          {one:7.2f} s  {60 * n / one:7.1f} cases/min  (cluster start {start1:.1f} s)")
    print(f"  sweep, 2 workers:         {two:7.2f} s  {60 * n / two:7.1f} cases/min  (cluster start {start2:.1f} s)")
    print(f"  ratio 2 workers / 1 worker: {one / two:.2f} (aim >= 1.7 on 2 free cores)")
    print(f"  overhead per case of the sweep layer: {1e3 * (one - base) / n:.0f} ms "
          f"({100 * (one - base) / base:+.0f} % of a sequential case, {1e3 * base / n:.0f} ms)")


if __name__ == "__main__":
    main()
