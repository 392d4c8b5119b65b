"""Benchmark: CPU time of the whole NMPC control step, DAQP path, against cvxpy + Clarabel on the same problems.

Runs the NMPC closed loop on the ROM under the 20 N tip impulse and times every controller step (Kalman update +
linearisation + ZOH + condensing + QP + KKT check + Kalman prediction) as CPU time of the thread
(`NMPCController.timings`): the DAQP path with today's re-linearisation policy (relinearize_tol 2, the default:
the whole sample in C, controllers/nmpc_step.c; targets: median <= 100 us, p95 <= 300 us), the same sample in
Python with the compiled kernels (`native_step=False`) and on the numpy / SciPy path (`compiled=False`), DAQP
re-linearising every sample, and the baseline of the same run, the cvxpy + Clarabel path. Then it solves the QPs
recorded on the Python sample with both solvers (DAQP warm-started as in the controller) and times the step's
parts. Prints median and 95th percentile [us] and the ratios.

    python bench/nmpc_step.py [duration_s]        (default 3 s: 300 samples)

BLAS is held to one thread (core/blas.py): the matrices are tiny, threads only add contention.
"""
from flexsat.core.blas import pin_blas_threads

pin_blas_threads()

import sys      # noqa: E402
import time     # noqa: E402

import numpy as np      # noqa: E402

from flexsat.controllers.nmpc import NMPCController, NMPCSettings     # noqa: E402
from flexsat.controllers.qp import kkt_residual, make_solver           # noqa: E402
from flexsat.controllers.tuning import run_impulse                     # noqa: E402
from flexsat.core.params import default_params                         # noqa: E402

MEDIAN_TARGET, P95_TARGET = 100.0, 300.0     # [us] CPU, whole step, DAQP, default policy


def stats(samples):
    us = np.asarray(samples) * 1e6
    return np.median(us), np.percentile(us, 95)


def cpu_times(fun, repeats: int = 50) -> list[float]:
    out = []
    for _ in range(repeats):
        t0 = time.thread_time()
        fun()
        out.append(time.thread_time() - t0)
    return out


def main(duration: float = 3.0) -> int:
    params = default_params()
    recorded = []

    class Recorder(NMPCController):
        def _solve(self, H, f):
            recorded.append((H, f.copy()))
            return super()._solve(H, f)

    runs = {}
    for label, make in (("daqp, default policy (tol 2)", lambda: NMPCController(params)),
                        ("daqp, default, Python sample", lambda: Recorder(params, native_step=False)),
                        ("daqp, default, numpy path", lambda: NMPCController(params, compiled=False)),
                        ("daqp, every sample", lambda: NMPCController(params, NMPCSettings(relinearize_tol=0.0))),
                        ("clarabel, default policy", lambda: NMPCController(params, NMPCSettings(solver="clarabel")))):
        ctrl = make()
        run_impulse(params, ctrl, duration)
        runs[label] = ctrl
    base_med, base_p95 = stats(runs["clarabel, default policy"].timings["step_time"])
    print(f"whole controller step, CPU, {duration:g} s closed loop (20 N tip impulse):")
    for label, ctrl in runs.items():
        med, p95 = stats(ctrl.timings["step_time"])
        print(f"  {label:30s} median {med:8.1f} us   p95 {p95:8.1f} us   linearisations "
              f"{ctrl.stats['linearizations']}/{ctrl.stats['steps']}   clarabel / this: median {base_med / med:5.1f}x, "
              f"p95 {base_p95 / p95:5.1f}x")
    med, p95 = stats(runs["daqp, default policy (tol 2)"].timings["step_time"])
    print(f"  the default's sample runs in C: {runs['daqp, default policy (tol 2)'].native_step}")
    for label in ("daqp, default, Python sample", "daqp, default, numpy path"):
        other_med, other_p95 = stats(runs[label].timings["step_time"])
        print(f"  {label[15:]} / default: median {other_med / med:.2f}x, p95 {other_p95 / p95:.2f}x")
    print(f"  targets (daqp, default): median {med:.1f} <= {MEDIAN_TARGET:.0f} us: {med <= MEDIAN_TARGET}; "
          f"p95 {p95:.1f} <= {P95_TARGET:.0f} us: {p95 <= P95_TARGET}")

    ctrl = runs["daqp, default, Python sample"]
    nu = ctrl.model.n_u
    print(f"\n{len(recorded)} recorded QPs of size {ctrl.n_x}, solved again:")
    times, first = {}, {}
    for name in ("clarabel", "daqp"):
        solver = make_solver(name, ctrl.n_x, ctrl.lb, ctrl.ub)
        warm, t, u0, worst, failed = None, [], [], 0.0, 0
        for H, f in recorded:
            t0 = time.thread_time()
            res = solver.solve(H, f, warm)
            t.append(time.thread_time() - t0)
            warm = np.r_[res.multipliers[nu:], res.multipliers[-nu:]] if res.multipliers.size else None
            u0.append(res.x[:nu])
            if res.ok:
                worst = max(worst, kkt_residual(H, f, ctrl.lb, ctrl.ub, res.x))
            failed += not res.ok
        times[name], first[name] = t, np.array(u0)
        med, p95 = stats(t)
        print(f"  QP {name:9s} median {med:9.1f} us   p95 {p95:9.1f} us   max KKT residual {worst:.1e}, not ok: {failed}")
    print(f"  ratio clarabel / daqp (median): {np.median(times['clarabel']) / np.median(times['daqp']):.0f}x; "
          f"max |u0 difference| (scaled) {np.abs(first['clarabel'] - first['daqp']).max():.1e}")

    m, est, kernels = ctrl.model, ctrl.estimator, ctrl._kernels
    z, h_w = est.z.copy(), est.h_w.copy()
    dm = m.discrete(z, h_w)
    y = np.r_[np.zeros(m.n_pzt), 1.0, np.zeros(6)]
    reference = NMPCController(params, compiled=False).estimator
    reference.set_state(est.get_state())
    print("\nparts (CPU):")
    parts = [("design model linearize", lambda: m.design.linearize(m.full_state(z, h_w), np.zeros(nu))),
             ("ControlModel.continuous", lambda: m.continuous(z, h_w)),
             ("ControlModel.discrete (+ ZOH)", lambda: m.discrete(z, h_w)),
             ("NMPCController.condense (LTI)", lambda: ctrl.condense([dm] * ctrl.settings.prediction_horizon)),
             ("KalmanEstimator.update, numpy", lambda: reference.update(y)),
             ("KalmanEstimator.predict, numpy", lambda: reference.predict(np.zeros(nu), dm))]
    if kernels is not None:
        Q = est.process_noise_over(ctrl.sample_time)
        parts += [("C discrete (linearise + ZOH)", lambda: kernels.discrete(z, h_w, ctrl.sample_time)),
                  ("C condense", lambda: kernels.condense(dm, True)),
                  ("C Kalman update", lambda: kernels.kalman_update(y, est._R_diag, est.u_held, z, est.P)),
                  ("C Kalman predict", lambda: kernels.kalman_predict(dm, Q, est.u_held, z, est.P))]
    for label, fun in parts:
        med, p95 = stats(cpu_times(fun))
        print(f"  {label:32s} median {med:8.1f} us   p95 {p95:8.1f} us")
    return 0


if __name__ == "__main__":
    sys.exit(main(float(sys.argv[1]) if len(sys.argv) > 1 else 3.0))
