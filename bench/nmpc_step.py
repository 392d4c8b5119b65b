"""Benchmark: time per NMPC control step, cvxpy + Clarabel (DPP) against the DAQP fast path, same QPs.

Runs the NMPC closed loop on the ROM under the 20 N tip impulse, records the QP of every sample, then solves
each recorded QP with both paths (DAQP warm-started as in the controller) and times the whole controller step
(Kalman update + linearisation + ZOH + condensing + QP + Kalman prediction) in the closed loop, for the
Clarabel path and for DAQP with both linearisation policies, and its parts.
Prints median and 95th percentile [us] and the ratio. Usage: python bench/nmpc_step.py [duration_s]
BLAS threads are pinned to 1 (tiny matrices: threading only adds contention).
"""
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import sys
import time


import numpy as np

from flexsat.controllers.nmpc import NMPCController, NMPCSettings
from flexsat.controllers.qp import kkt_residual, make_solver
from flexsat.controllers.tuning import run_impulse
from flexsat.core.params import default_params


def stats(samples):
    us = np.asarray(samples) * 1e6
    return np.median(us), np.percentile(us, 95)


def main(duration: float = 1.0) -> None:
    params = default_params()
    recorded = []

    class Recorder(NMPCController):
        def _solve(self, H, f):
            recorded.append((H.copy(), f.copy()))
            return super()._solve(H, f)

    ctrl = Recorder(params, NMPCSettings(solver="daqp"))
    run_impulse(params, ctrl, duration)
    print(f"{len(recorded)} QPs of size {ctrl.n_x} from a {duration:g} s closed loop (20 N tip impulse)")

    times, first = {}, {}
    for name in ("clarabel", "daqp"):
        solver = make_solver(name, ctrl.n_x, ctrl.lb, ctrl.ub)
        warm, t, u0, worst, failed = None, [], [], 0.0, 0
        for H, f in recorded:
            t0 = time.perf_counter()
            res = solver.solve(H, f, warm)
            t.append(time.perf_counter() - t0)
            nu = ctrl.model.n_u
            warm = np.r_[res.multipliers[nu:], res.multipliers[-nu:]] if res.multipliers.size else None
            u0.append(res.x[:nu])
            if res.ok:
                worst = max(worst, kkt_residual(H, f, ctrl.lb, ctrl.ub, res.x))
            failed += not res.ok
        times[name], first[name] = t, np.array(u0)
        med, p95 = stats(t)
        print(f"QP {name:9s} median {med:9.1f} us   p95 {p95:9.1f} us   max KKT residual {worst:.1e} (ok solves), not ok: {failed}")
    ratio = np.median(times["clarabel"]) / np.median(times["daqp"])
    print(f"ratio clarabel / daqp (median): {ratio:.0f}x; max |u0 difference| (scaled) "
          f"{np.abs(first['clarabel'] - first['daqp']).max():.1e}")

    base = None
    for label, settings in (("clarabel, every sample", NMPCSettings(solver="clarabel", relinearize_tol=0.0)),
                            ("daqp, every sample", NMPCSettings(relinearize_tol=0.0)),
                            ("daqp, default tol 2", NMPCSettings())):
        c = NMPCController(params, settings)
        run_impulse(params, c, duration)
        med, p95 = stats(c.timings["step_time"])
        base = base or med
        print(f"controller step ({label:22s}) median {med:8.1f} us   p95 {p95:8.1f} us   "
              f"linearisations {c.stats['linearizations']}/{c.stats['steps']}   ratio vs clarabel {base / med:5.1f}x")
    m = ctrl.model
    z = np.ones(m.n_z)
    dm = m.discrete(z, np.zeros(3))
    y0 = np.r_[np.zeros(m.n_pzt), 1.0, np.zeros(6)]
    for label, fun in (("CoupledROM.linearize (closed form)", lambda: m.design.linearize(m.full_state(z), np.zeros(9))),
                       ("CoupledROM.jacobians (central diff.)", lambda: m.design.jacobians(m.full_state(z), np.zeros(9))),
                       ("ControlModel.discrete (lin. + ZOH)", lambda: m.discrete(z, np.zeros(3))),
                       ("NMPCController.condense (LTI)", lambda: ctrl.condense([dm] * ctrl.settings.prediction_horizon)),
                       ("KalmanEstimator.update", lambda: ctrl.estimator.update(y0))):
        t = []
        for _ in range(30):
            t0 = time.perf_counter()
            fun()
            t.append(time.perf_counter() - t0)
        med, p95 = stats(t)
        print(f"{label:38s} median {med:8.1f} us   p95 {p95:8.1f} us")


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else 1.0)
