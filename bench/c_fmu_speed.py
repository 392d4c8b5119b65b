"""Benchmark: the C FMUs (fmus/c/) against the Python FMUs of the same blocks.

    python bench/c_fmu_speed.py

1. Per-step cost of the ROM plant FMU through fmpy (setReal of all inputs, doStep of 10 ms, getReal of all
   outputs): C FMU against the pythonfmu FMU (the baseline), in CPU time of this process (the FMUs run in it),
   from the difference of a long and a short run (instantiation cancels out), each the best of 3. Aim: ratio >= 50.
2. Real-time factor of ROM + PD through `flexsat run` (scenarios/pd_rom_impulse.toml with the FMUs given as
   files), excluding start-up: simulated seconds per CPU second of the `flexsat run` process from the difference
   of a long and a 10 s run, each the best of 5 (long: 1210 s for the C FMUs, so that the difference, 1-2 s of
   CPU, stands well above the start-up's scatter of 0.1-0.2 s; 160 s and best of 3 for the Python FMUs); C FMUs
   against the Python FMUs. Aim: C >= 500x real time.
3. Where the C pair's time goes (bench/master_overhead.py's measurements, in this process): the FMU calls
   through fmpy's API in a bare loop (the reference), the master on its Python loop without result files, the
   master on the compiled loop (cosim/stepping.py) without result files and, in the same runs, the CPU spent
   inside the loop's C (the FMU calls, exchanges and row copies), the master writing results.csv and
   results.mat; each as us per step and real-time factor, and as a ratio to the bare loop; then the split per
   step: the compiled loop's C, the master's Python, the recording.
"""
from __future__ import annotations

import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from flexsat.core.blas import pin_blas_threads
from flexsat.fmus.build import build_fmu
from flexsat.fmus.c.catalog import build_c
from master_overhead import ROM_PD, bare_time, master_time, python_loop_time, split_per_step
from master_overhead import per_step as system_per_step

ROOT = Path(__file__).resolve().parent.parent


def run_steps(path: Path, steps: int) -> float:
    """CPU seconds of instantiate + `steps` fmpy steps + free."""
    md = read_model_description(str(path))
    unzip = extract(str(path))
    inputs = [v.valueReference for v in md.modelVariables if v.causality == "input" and v.type == "Real"]
    outputs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
    start = time.process_time()
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="bench")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    u = [0.0] * len(inputs)
    for k in range(steps):
        u[0] = 10.0 * np.sin(0.1 * k)
        fmu.setReal(inputs, u)
        fmu.doStep(currentCommunicationPoint=k * 0.01, communicationStepSize=0.01)
        fmu.getReal(outputs)
    fmu.terminate()
    fmu.freeInstance()
    elapsed = time.process_time() - start
    shutil.rmtree(unzip, ignore_errors=True)
    return elapsed


def per_step(path: Path, short: int, long: int) -> float:
    run_steps(path, short)              # warm-up: imports and one-off compilations stay out of the difference
    t_short = min(run_steps(path, short) for _ in range(3))
    t_long = min(run_steps(path, long) for _ in range(3))
    return (t_long - t_short) / (long - short)


def system_file(folder: Path, plant: Path, ctrl: Path, stop: float) -> Path:
    text = (ROOT / "scenarios" / "pd_rom_impulse.toml").read_text()
    text = text.split("[metrics]")[0]
    text = text.replace('fmu = "rom_plant"', f'fmu = "{plant}"').replace('fmu = "pd_controller"', f'fmu = "{ctrl}"')
    text = text.replace("stop_time = 10.0", f"stop_time = {stop}")
    path = folder / f"system_{stop:g}.toml"
    path.write_text(text)
    return path


def run_cpu(system: Path, out: Path) -> float:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run([sys.executable, "-m", "flexsat.app.cli", "run", str(system), "--out", str(out)], check=True,
                   stdout=subprocess.DEVNULL)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)


def real_time_factor(folder: Path, plant: Path, ctrl: Path, long: float = 1210.0, repeats: int = 5) -> float:
    """Simulated seconds per CPU second of `flexsat run`, from the difference of a `long` and a 10 s run."""
    short, full = system_file(folder, plant, ctrl, 10.0), system_file(folder, plant, ctrl, long)
    t_short = min(run_cpu(short, folder / "short") for _ in range(repeats))
    t_long = min(run_cpu(full, folder / "long") for _ in range(repeats))
    return (long - 10.0) / (t_long - t_short)


def main() -> None:
    pin_blas_threads()          # as the flexsat command does: OpenBLAS's idle threads spin in this process
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        c = {n: build_c(n, tmp / "c") for n in ("rom_plant", "pd_controller")}
        py = {n: build_fmu(n, tmp / "py") for n in ("rom_plant", "pd_controller")}
        c_step = per_step(c["rom_plant"], 200, 2200)
        py_step = per_step(py["rom_plant"], 200, 1200)
        print(f"ROM plant FMU per 10 ms step through fmpy: C {c_step * 1e6:.1f} us, Python {py_step * 1e6:.1f} us, "
              f"ratio {py_step / c_step:.0f} (aim >= 50)")
        c_rtf = real_time_factor(tmp, c["rom_plant"], c["pd_controller"])
        py_rtf = real_time_factor(tmp, py["rom_plant"], py["pd_controller"], long=160.0, repeats=3)
        print(f"ROM + PD through flexsat run, real-time factor excluding start-up: C {c_rtf:.0f}x, "
              f"Python {py_rtf:.0f}x, ratio {c_rtf / py_rtf:.1f} (aim: C >= 500x)")
        pair = {"plant": c["rom_plant"], "ctrl": c["pd_controller"]}
        runs = (ROM_PD, 1000, 31000, 0.01, tmp, tmp / "cache")      # 30000 steps: tens of ms per us of a step
        no_files, c_part = split_per_step(*runs, **pair)
        parts = [(label, system_per_step(measure, *runs, **pair))
                 for label, measure in (("FMU calls only (bare fmpy loop)", bare_time),
                                        ("master, Python loop, no result files", python_loop_time))]
        parts += [("compiled loop's C (FMU calls, exchanges)", c_part),
                  ("master, compiled loop, no result files", no_files),
                  ("master + results.csv + results.mat", system_per_step(master_time, *runs, **pair))]
        print("C ROM + C PD, where the time goes (CPU per 10 ms step, in process):")
        for label, seconds in parts:
            print(f"  {label:42s} {seconds * 1e6:7.1f} us  {0.01 / seconds:6.0f}x real time  "
                  f"{seconds / parts[0][1]:5.2f} x bare")
        full = parts[4][1]
        print(f"  split: compiled loop's C {c_part * 1e6:.1f} us + master's Python {(no_files - c_part) * 1e6:.1f} us "
              f"+ recording {(full - no_files) * 1e6:.1f} us = {full * 1e6:.1f} us per step")


if __name__ == "__main__":
    main()
