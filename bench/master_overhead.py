"""Master overhead per communication step, against the same FMUs called through fmpy in a bare loop.

    python bench/master_overhead.py [--quick]

For each system, the time per communication step of
    master    cosim.master.Master (Gauss-Seidel, connections, sources, NaN/Inf checks) with the recorder writing
              results.csv as it goes and results.mat at the end (every port recorded, as by default); the C
              systems run on the compiled stepping loop (cosim/stepping.py), the pythonfmu one on the Python loop
    no files  the same master with a recorder that keeps the rows in memory only (what the run costs without
              its result files)
    py loop   no files, with the Python stepping loop (Master(compiled=False))
    bare      a hand-written loop: fmpy setReal / doStep / getReal on the same FMUs, same exchanges, no checks,
              no recording (the baseline, measured in the same run)
is measured as the difference between a long and a short run divided by the difference in steps (start-up and
FMU instantiation cancel out; the .mat write, proportional to the rows, does not), in CPU time of this process
(the FMUs run in it too) so that other load on a shared machine does not enter; best of 3. Printed: the three
times and the ratios master / bare (aim < 1.5) and no files / bare.

Systems: "rom+pd" (our ROM plant and PD controller FMUs, pythonfmu, 22 exchanged signals), "c-rom+c-pd" (the same
as C FMUs, fmus/c/: about 10 us of FMU work per step, where the master's share shows) and "c+c" (two of the C
test FMUs of tests/cfmu chained, 2 signals, about 2 us per doStep: the worst case for the overhead).
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))           # tests.cfmu (the C test FMU)

from fmpy import extract
from fmpy.fmi2 import FMU2Slave

from flexsat.core.blas import pin_blas_threads
from flexsat.cosim.master import Master
from flexsat.cosim.recorder import Recorder
from flexsat.cosim.stepping import CompiledLoop
from flexsat.cosim.system import check_system, parse_system
from flexsat.fmus.c.catalog import build_c
from tests.cfmu.build import build_c_fmu

ROM_PD = """
[system]
step = 0.01
stop_time = {stop}
sequence = ["ctrl", "plant"]
[fmus.plant]
fmu = "{plant}"
[fmus.ctrl]
fmu = "{ctrl}"
[[connections]]
from = "plant"
to = "ctrl"
[[connections]]
from = "ctrl"
to = "plant"
[[scenario.sources]]
kind = "impulse"
to = "plant.beam1.force1"
amplitude = 10.0
"""

C_C = """
[system]
step = 0.001
stop_time = {stop}
sequence = ["a", "b"]
[fmus.a]
fmu = "{fmu}"
[fmus.b]
fmu = "{fmu}"
[[connections]]
from = "a.y"
to = "b.u"
[[scenario.sources]]
kind = "sine"
to = "a.u"
amplitude = 1.0
frequency = 20.0
"""


class MemoryRecorder(Recorder):
    """Rows in memory only: no results.csv text, no results.mat (the recorder's file work left out)."""

    def write(self, t, values, integers=()) -> None:
        row = self.data[self.rows]
        row[0] = t
        row[1:] = values
        self.rows += 1

    def write_block(self, times, values) -> None:
        block = self.data[self.rows:self.rows + len(times)]
        block[:, 0] = times
        block[:, 1:] = values
        self.rows += len(times)

    def close(self, status: dict) -> None:
        self._file.close()


def master_time(text: str, folder: Path, cache: Path, recorder=Recorder, compiled=None) -> float:
    desc = parse_system(text, folder / "system.toml")
    checked = check_system(desc, cache)
    rec = recorder.for_ports(folder / "out", checked.record, desc.n_steps + 1, {})
    master = Master(checked, rec, compiled=compiled)
    t0 = time.process_time()
    result = master.run()
    rec.close(result.to_dict())
    elapsed = time.process_time() - t0
    assert result.ok, result.message
    return elapsed


def memory_master_time(text: str, folder: Path, cache: Path) -> float:
    return master_time(text, folder, cache, MemoryRecorder)


def python_loop_time(text: str, folder: Path, cache: Path) -> float:
    """No files, on the Python stepping loop."""
    return master_time(text, folder, cache, MemoryRecorder, compiled=False)


def c_loop_split(text: str, folder: Path, cache: Path) -> tuple[float, float]:
    """(CPU time of a no-files run, the part of it spent inside the compiled loop's C: the FMU calls, the
    exchanges, the row copies); the rest is the master's Python (sources, chunk bookkeeping)."""
    spent = [0.0]
    run = CompiledLoop.run

    def timed(self, h, m):
        t0 = time.process_time()
        out = run(self, h, m)
        spent[0] += time.process_time() - t0
        return out

    CompiledLoop.run = timed
    try:
        total = master_time(text, folder, cache, MemoryRecorder)
    finally:
        CompiledLoop.run = run
    return total, spent[0]


def split_per_step(template: str, short: int, long: int, step: float, folder: Path, cache: Path, **fmt):
    """c_loop_split per step, from the difference of a long and a short run (each the best of 3 by total)."""
    best = [min(c_loop_split(template.format(stop=n * step, **fmt), folder, cache) for _ in range(3))
            for n in (short, long)]
    return tuple((b - a) / (long - short) for a, b in zip(*best))


def bare_time(text: str, folder: Path, cache: Path) -> float:
    """The same FMUs, exchanges and sources, called through fmpy's plain API in a loop."""
    desc = parse_system(text, folder / "system.toml")
    checked = check_system(desc, cache)
    fmus, vr = {}, {}
    for name in desc.sequence:
        md = checked.model_descriptions[name]
        f = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(checked.paths[name])),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        f.instantiate()
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        f.exitInitializationMode()
        fmus[name] = f
        vr[name] = {v.name: v.valueReference for v in md.modelVariables}
    routes = {name: [(a.fmu, vr[a.fmu][a.variable.name], vr[name][b.variable.name])
                     for a, b in checked.connections if b.fmu == name] for name in desc.sequence}
    sources = {name: [(vr[name][p.variable.name], s) for p, s in checked.sources if p.fmu == name]
               for name in desc.sequence}
    outputs = {name: sorted({vr[name][a.variable.name] for a, _ in checked.connections if a.fmu == name})
               for name in desc.sequence}
    values = {name: dict.fromkeys(outputs[name], 0.0) for name in desc.sequence}
    t, h = desc.start_time, desc.step
    t0 = time.process_time()
    for _ in range(desc.n_steps):
        for name in desc.sequence:
            f = fmus[name]
            refs = [dst for _, _, dst in routes[name]] + [r for r, _ in sources[name]]
            vals = [values[src][ref] for src, ref, _ in routes[name]] + [s.value(t) for _, s in sources[name]]
            if refs:
                f.setReal(refs, vals)
            f.doStep(t, h)
            if outputs[name]:
                values[name] = dict(zip(outputs[name], f.getReal(outputs[name])))
        t += h
    elapsed = time.process_time() - t0
    for f in fmus.values():
        f.terminate()
        f.freeInstance()
    return elapsed


def per_step(measure, template: str, short: int, long: int, step: float, folder: Path, cache: Path, **fmt):
    times = []
    for n in (short, long):
        times.append(min(measure(template.format(stop=n * step, **fmt), folder, cache) for _ in range(3)))
    return (times[1] - times[0]) / (long - short)


def main() -> int:
    pin_blas_threads()          # as the flexsat command does: OpenBLAS's idle threads spin in this process
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer steps (a smoke run)")
    args = parser.parse_args()
    scale = 0.2 if args.quick else 1.0
    with tempfile.TemporaryDirectory(prefix="flexsat_bench_") as tmp:
        folder, cache = Path(tmp), Path(tmp) / "fmus"
        c_fmu = build_c_fmu(folder)
        c_pair = {"plant": build_c("rom_plant", folder / "c"), "ctrl": build_c("pd_controller", folder / "c")}
        cases = [("rom+pd", ROM_PD, int(100 * scale), int(600 * scale), 0.01,
                  {"plant": "rom_plant", "ctrl": "pd_controller"}),
                 ("c-rom+c-pd", ROM_PD, int(1000 * scale), int(6000 * scale), 0.01, c_pair),
                 ("c+c", C_C, int(1000 * scale), int(6000 * scale), 0.001, {"fmu": c_fmu})]
        print(f"{'system':11s} {'master [us/step]':>17s} {'no files [us/step]':>19s} {'py loop [us/step]':>18s} "
              f"{'bare fmpy [us/step]':>20s} {'master/bare':>12s} {'no files/bare':>14s}")
        for name, template, short, long, step, fmt in cases:
            m = per_step(master_time, template, short, long, step, folder, cache, **fmt)
            q = per_step(memory_master_time, template, short, long, step, folder, cache, **fmt)
            p = per_step(python_loop_time, template, short, long, step, folder, cache, **fmt)
            b = per_step(bare_time, template, short, long, step, folder, cache, **fmt)
            print(f"{name:11s} {m * 1e6:17.1f} {q * 1e6:19.1f} {p * 1e6:18.1f} {b * 1e6:20.1f} {m / b:12.2f} "
                  f"{q / b:14.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
