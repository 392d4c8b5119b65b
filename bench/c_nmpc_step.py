"""Benchmark: the C NMPC FMU's control step against the Python NMPC (DAQP path) and cvxpy + Clarabel, and the
real-time factor of the C ROM + C NMPC through `flexsat run`.

1. A 3 s closed loop of the Python NMPC on the ROM (20 N tip impulse, sensor noise) records the measurements;
   the C NMPC FMU, the Python NMPC (DAQP: its default runs the FMU's C sample, controllers/nmpc_step.c, through
   ctypes; `native_step=False` the sample in Python around the C kernels) and the Python NMPC with cvxpy +
   Clarabel are then fed the same 300 measurement vectors. CPU time of the thread per control step (Kalman update, linearisation when the policy
   asks, ZOH, condensing, QP, KKT check, Kalman prediction): the C step is timed around fmi2DoStep through fmpy
   (ctypes call included, setReal/getReal not), the Python steps by NMPCController.timings. Median and 95th
   percentile [us], ratios against the C step. Aim: C median <= 30 us.
2. Real-time factor of C ROM + C NMPC through `flexsat run` (scenarios/pd_rom_impulse.toml with the controller
   replaced), excluding start-up (difference of a 1210 s and a 10 s run, bench/c_fmu_speed.py), against C ROM + C PD
   in the same run (the master's own cost). Aim: C ROM + C NMPC >= 200x real time.

    python bench/c_nmpc_step.py [repeats]      (default 3: best of 3 passes over the 300 samples)

BLAS is held to one thread (core/blas.py) for the Python paths.
"""
from flexsat.core.blas import pin_blas_threads

pin_blas_threads()

import shutil    # noqa: E402
import sys       # noqa: E402
import tempfile  # noqa: E402
import time      # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402

from flexsat.controllers.nmpc import NMPCController, NMPCSettings  # noqa: E402
from flexsat.controllers.tuning import run_impulse  # noqa: E402
from flexsat.core.params import default_params  # noqa: E402
from flexsat.fmus.c.catalog import build_c  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from c_fmu_speed import real_time_factor  # noqa: E402

MEDIAN_AIM, RTF_AIM = 30.0, 200.0
DT = 0.01


def stats(seconds) -> tuple[float, float]:
    us = np.asarray(seconds) * 1e6
    return float(np.median(us)), float(np.percentile(us, 95))


def record(params, duration: float = 3.0) -> np.ndarray:
    seen = []

    class Recorder(NMPCController):
        def step(self, t, dt, y):
            seen.append(np.array(y, float))
            return super().step(t, dt, y)

    run_impulse(params, Recorder(params), duration)
    return np.array(seen)


def c_step_times(path: Path, measurements: np.ndarray) -> tuple[list[float], np.ndarray, dict]:
    """CPU time of each fmi2DoStep of the C NMPC fed `measurements`; its commands and counters."""
    md = read_model_description(str(path))
    unzip = extract(str(path))
    refs = {v.name: v.valueReference for v in md.modelVariables}
    inputs = [v.valueReference for v in md.modelVariables if v.causality == "input"]
    outputs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier="nmpc_controller", instanceName="bench")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    times, commands = [], []
    for k, y in enumerate(measurements):
        fmu.setReal(inputs, list(y))
        t0 = time.thread_time()
        fmu.doStep(currentCommunicationPoint=k * DT, communicationStepSize=DT)
        times.append(time.thread_time() - t0)
        commands.append(fmu.getReal(outputs))
    names = ("linearizations", "solver_failures")
    counters = dict(zip(names, fmu.getInteger([refs[f"stats.{n}"] for n in names])))
    fmu.terminate()
    fmu.freeInstance()
    shutil.rmtree(unzip, ignore_errors=True)
    return times, np.array(commands), counters


def python_step_times(params, settings: NMPCSettings, measurements: np.ndarray, native_step: bool = True):
    ctrl = NMPCController(params, settings, native_step=native_step)
    commands = [ctrl.step(k * DT, DT, y).copy() for k, y in enumerate(measurements)]
    return list(ctrl.timings["step_time"]), np.array(commands), ctrl


def main(repeats: int = 3) -> int:
    params = default_params()
    ys = record(params)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        c_path = build_c("nmpc_controller", tmp / "c")
        runs = [c_step_times(c_path, ys) for _ in range(repeats)]
        c_times = min((r[0] for r in runs), key=lambda t: np.median(t))
        _, c_commands, c_counters = runs[0]
        daqp = min((python_step_times(params, NMPCSettings(), ys) for _ in range(repeats)),
                   key=lambda r: np.median(r[0]))
        python_sample = min((python_step_times(params, NMPCSettings(), ys, native_step=False)
                             for _ in range(repeats)), key=lambda r: np.median(r[0]))
        clarabel = python_step_times(params, NMPCSettings(solver="clarabel"), ys)
        scale = daqp[2].model.input_scale
        # Rounding sensitivity of the recorded (open-loop fed) sequence: the Python NMPC against itself with the
        # first sensor reading changed by 1e-15 relative; differences C - Python of this size are rounding.
        perturbed = ys.copy()
        perturbed[0, 0] *= 1.0 + 1e-15
        _, reference, _ = python_step_times(params, NMPCSettings(), perturbed)
        sensitivity = np.abs((reference - daqp[1]) / scale).max()
        c_med, c_p95 = stats(c_times)
        print(f"NMPC control step, CPU, {len(ys)} recorded samples of a 3 s ROM closed loop (20 N tip impulse), "
              f"best of {repeats}:")
        print(f"  C FMU (doStep via fmpy)        median {c_med:7.1f} us   p95 {c_p95:7.1f} us   linearisations "
              f"{c_counters['linearizations']}/{len(ys)}")
        for label, (times, commands, ctrl) in (("Python NMPC, DAQP (C sample)", daqp),
                                               ("Python sample, C kernels", python_sample),
                                               ("Python, cvxpy + Clarabel", clarabel)):
            med, p95 = stats(times)
            diff = np.abs((commands - c_commands) / scale).max()
            print(f"  {label:30s} median {med:7.1f} us   p95 {p95:7.1f} us   this / C: median {med / c_med:5.1f}x, "
                  f"p95 {p95 / c_p95:5.1f}x   max |u - u_C| / u_max {diff:.1e}")
        print(f"  C mean {np.mean(c_times) * 1e6:.1f} us; rounding sensitivity of the sequence (Python NMPC against "
              f"itself, first reading x (1 + 1e-15)): max |du| / u_max {sensitivity:.1e}")
        print(f"  aim: C median <= {MEDIAN_AIM:.0f} us: {c_med <= MEDIAN_AIM}")
        rom = build_c("rom_plant", tmp / "c")
        pd = build_c("pd_controller", tmp / "c")
        rtf_nmpc = real_time_factor(tmp, rom, c_path)
        rtf_pd = real_time_factor(tmp, rom, pd)
        print(f"\nflexsat run, real-time factor excluding start-up: C ROM + C NMPC {rtf_nmpc:.0f}x, C ROM + C PD "
              f"{rtf_pd:.0f}x (the master's own cost; NMPC / PD {rtf_nmpc / rtf_pd:.2f}); aim C ROM + C NMPC >= "
              f"{RTF_AIM:.0f}x: {rtf_nmpc >= RTF_AIM}")
    return 0


if __name__ == "__main__":
    sys.exit(main(int(sys.argv[1]) if len(sys.argv) > 1 else 3))
