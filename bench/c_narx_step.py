"""Benchmark: one step of the NARX controller in C (the narx_controller C FMU) against the Python controller.

    python bench/c_narx_step.py [--seconds 10]

Both controllers see the same measurements, recorded from a closed loop of the Python ROM and the Python NARX
(adaptation off; a 20 N tip impulse and the paper's random vibration; design.CLOSED_LOOP_INVERSE: H = 20,
3 Gauss-Newton iterations). Per step, in CPU time of this thread (time.thread_time):

    Python   NARXController.step (lags, the inverse in compiled C: narx_network.c, the FMU's own code, through
             ctypes; attitude PD)
    C        fmi2DoStep of the C FMU called through fmpy (ctypes): the same work in C plus fmpy's call overhead;
             the inputs are set before the timed call

median and p95 of each and the ratio Python / C of the medians. The trained network is the design cache's
(cosim/resolve.cached_fmu, trained on first use, about 30 s).
"""
from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from flexsat.controllers.closed_loop import simulate
from flexsat.controllers.narx.controller import NARXController
from flexsat.controllers.narx.design import CLOSED_LOOP_INVERSE, MODEL_FILE
from flexsat.core.blas import pin_blas_threads
from flexsat.core.params import default_params
from flexsat.cosim.resolve import cached_fmu
from flexsat.fmus.c.catalog import build_c
from flexsat.plant.disturbances import DisturbanceSet, Impulse, RandomVibration
from flexsat.plant.rom_plant import ROMPlant


def timed(call) -> float:
    start = time.thread_time()
    call()
    return time.thread_time() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="simulated seconds recorded (default 10)")
    args = parser.parse_args()
    pin_blas_threads()
    p = default_params()
    design = cached_fmu("narx_controller", p).design_dir
    model = design / MODEL_FILE
    dist = DisturbanceSet([Impulse("beam1.force1", amplitude=20.0, start=0.1, duration=0.01),
                           RandomVibration("beam2.force1", std=0.1, bandwidth=5.0, duration=args.seconds, seed=4)])
    python = NARXController(p, model, CLOSED_LOOP_INVERSE)
    run = simulate(ROMPlant(p, seed=2), python, args.seconds, 0.01, dist)
    y = run.outputs[:-1, [run.output_names.index(n) for n in python.input_names]]

    python.reset()
    py_times = np.array([timed(lambda k=k: python.step(k * 0.01, 0.01, y[k])) for k in range(len(y))])

    with tempfile.TemporaryDirectory() as tmp:
        path = build_c("narx_controller", tmp, p, design={MODEL_FILE: model})
        md = read_model_description(str(path))
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path), f"{tmp}/unzipped"),
                        modelIdentifier="narx_controller", instanceName="bench")
        refs = [v.valueReference for v in md.modelVariables if v.causality == "input"]
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        c_times = []
        for k in range(len(y)):
            fmu.setReal(refs, list(map(float, y[k])))
            c_times.append(timed(lambda k=k: fmu.doStep(currentCommunicationPoint=k * 0.01, communicationStepSize=0.01)))
        fmu.terminate()
        fmu.freeInstance()
    c_times = np.array(c_times)
    print(f"NARX controller step, {len(y)} samples of a closed loop on the ROM (H = {CLOSED_LOOP_INVERSE.horizon}, "
          f"CPU time of this thread):")
    for label, t in (("Python NARXController.step", py_times), ("C FMU fmi2DoStep (via fmpy)", c_times)):
        print(f"  {label:30s} median {1e6 * np.median(t):9.1f} us   p95 {1e6 * np.percentile(t, 95):9.1f} us")
    print(f"  ratio Python / C (medians): {np.median(py_times) / np.median(c_times):.0f}x")


if __name__ == "__main__":
    main()
