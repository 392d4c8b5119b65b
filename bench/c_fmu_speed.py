"""Benchmark: the C FMUs (fmus/c/) against the Python FMUs of the same blocks.

    python bench/c_fmu_speed.py

1. Per-step cost of the ROM plant FMU through fmpy (setReal of all inputs, doStep of 10 ms, getReal of all
   outputs): C FMU against the pythonfmu FMU (the baseline), in CPU time of this process (the FMUs run in it),
   from the difference of a long and a short run (instantiation cancels out), best of 3. Aim: ratio >= 50.
2. Real-time factor of ROM + PD through `flexsat run` (scenarios/pd_rom_impulse.toml with the FMUs given as
   files), excluding start-up: simulated seconds per CPU second of the `flexsat run` process from the difference
   of a 60 s and a 10 s run; C FMUs against the Python FMUs. Aim: C >= 500x real time.
3. Where the C pair's time goes (bench/master_overhead.py's measurements, in this process): the FMU calls alone
   (a bare fmpy loop), the master without result files, the master writing results.csv and results.mat; each
   as us per step and real-time factor, and as a ratio to the bare loop.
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

from flexsat.fmus.build import build_fmu
from flexsat.fmus.c.catalog import build_c
from master_overhead import ROM_PD, bare_time, master_time, memory_master_time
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
    best = min(run_steps(path, long) - run_steps(path, short) for _ in range(3))
    return best / (long - short)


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


def real_time_factor(folder: Path, plant: Path, ctrl: Path) -> float:
    short, long = system_file(folder, plant, ctrl, 10.0), system_file(folder, plant, ctrl, 60.0)
    best = min(run_cpu(long, folder / "long") - run_cpu(short, folder / "short") for _ in range(2))
    return 50.0 / best


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        c = {n: build_c(n, tmp / "c") for n in ("rom_plant", "pd_controller")}
        py = {n: build_fmu(n, tmp / "py") for n in ("rom_plant", "pd_controller")}
        c_step = per_step(c["rom_plant"], 200, 2200)
        py_step = per_step(py["rom_plant"], 200, 1200)
        print(f"ROM plant FMU per 10 ms step through fmpy: C {c_step * 1e6:.1f} us, Python {py_step * 1e6:.1f} us, "
              f"ratio {py_step / c_step:.0f} (aim >= 50)")
        c_rtf = real_time_factor(tmp, c["rom_plant"], c["pd_controller"])
        py_rtf = real_time_factor(tmp, py["rom_plant"], py["pd_controller"])
        print(f"ROM + PD through flexsat run, real-time factor excluding start-up: C {c_rtf:.0f}x, "
              f"Python {py_rtf:.0f}x, ratio {c_rtf / py_rtf:.1f} (aim: C >= 500x)")
        pair = {"plant": c["rom_plant"], "ctrl": c["pd_controller"]}
        parts = [(label, system_per_step(measure, ROM_PD, 1000, 6000, 0.01, tmp, tmp / "cache", **pair))
                 for label, measure in (("FMU calls only (bare fmpy loop)", bare_time),
                                        ("master, no result files", memory_master_time),
                                        ("master + results.csv + results.mat", master_time))]
        print("C ROM + C PD, where the time goes (CPU per 10 ms step, in process):")
        for label, seconds in parts:
            print(f"  {label:36s} {seconds * 1e6:7.1f} us  {0.01 / seconds:6.0f}x real time  "
                  f"{seconds / parts[0][1]:5.2f} x bare")


if __name__ == "__main__":
    main()
