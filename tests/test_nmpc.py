"""Kalman estimator, QP solver paths and the LTV-MPC ("NMPC") controller on the coupled ROM."""
import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from conftest import REDUCED
from flexsat.controllers.control_model import ControlModel, DiscreteModel
from flexsat.controllers.estimator import KalmanEstimator
from flexsat.controllers.nmpc import TIMING_SAMPLES, NMPCController, NMPCSettings, NMPCWeights
from flexsat.controllers.pd import PDController
from flexsat.controllers.qp import QPResult, kkt_residual, make_solver
from flexsat.core.design_model import DesignModel, DesignStateLayout
from flexsat.controllers.tuning import SWEPT_BEST_PD as BEST_PD
from flexsat.controllers.tuning import pd_gain_sweep, run_impulse, tip_rms
from flexsat.core import metrics
from flexsat.plant.rom import CoupledROM
from flexsat.plant.rom_plant import ROMPlant



# --- design-model interface ------------------------------------------------------------------------------
class _InterfaceOnly:
    """Exposes exactly the members of DesignModel of a wrapped model and nothing else."""

    def __init__(self, model):
        for name in DesignModel.__annotations__:
            setattr(self, name, getattr(model, name))
        self.linearize = model.linearize


def test_the_rom_implements_the_design_model_interface(params):
    assert isinstance(CoupledROM(params), DesignModel)
    assert isinstance(CoupledROM(params).layout, DesignStateLayout)
    assert not isinstance(object(), DesignModel)


def test_controllers_use_only_the_design_model_interface(params):
    """The NMPC (with its Kalman filter) designed on a model that has the interface's members only gives the same
    commands, bit for bit, as the numpy path designed on the ROM itself: nothing else of CoupledROM is used. The
    compiled kernels (controllers/nmpc_native.py), which linearise the ROM's own equations, serve the ROM only."""
    runs = []
    for design in (None, _InterfaceOnly(CoupledROM(params))):
        ctrl = NMPCController(params, design_model=design, compiled=False)
        runs.append(run_impulse(params, ctrl, 0.2).commands)
    assert np.abs(runs[0]).max() > 1.0
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not NMPCController(params, design_model=_InterfaceOnly(CoupledROM(params))).compiled
    for module in ("control_model", "estimator"):
        source = (Path(__file__).parent.parent / "controllers" / f"{module}.py").read_text()
        assert "flexsat.plant.rom" not in source and "CoupledROM" not in source, module


# --- estimator -------------------------------------------------------------------------------------------
def test_estimator_converges_from_a_wrong_initial_state(params):
    """Plant deflected (tip ~2 cm, all modes), filter starts at rest; PZT excitation keeps all modes moving."""
    model = ControlModel(CoupledROM(params), params)
    rom = model.design
    x0 = rom.initial_state(modal=[0.012, 0.002, 4e-4, -0.01, 1e-3, -3e-4], rate=[0.01, 0.0, 0.0])
    x0[rom.layout.modal_rate] = [0.15, -0.05, 0.02, 0.1, 0.04, -0.02]
    plant = ROMPlant(params, initial_state=x0, seed=3)
    est = KalmanEstimator(model)
    nm = len(plant.output_names) - len(params.beams) - rom.n_q
    y, tip_err, modal_err, rate_err, tip_true = plant.outputs(), [], [], [], []
    for k in range(150):
        t = 0.01 * k
        est.update(y[:nm])
        x_true = plant.x
        z_err = (est.z - model.reduce(x_true)) * model.state_scale
        tip_err.append(np.abs(rom.tip_matrix @ z_err[model.modal]).max())
        modal_err.append(np.abs(z_err[model.modal]).max())
        rate_err.append(np.abs(z_err[model.modal_rate]).max())
        tip_true.append(np.abs(rom.tip_deflections(x_true)).max())
        u = np.r_[40 * np.sin(2 * np.pi * np.array([2, 10, 28, 2.5, 11, 29]) * t), np.zeros(3)]
        est.predict(u)
        y = plant.step(t, 0.01, np.r_[u, np.zeros(rom.n_d)])
    tip_err, modal_err, rate_err = np.array(tip_err), np.array(modal_err), np.array(rate_err)
    assert rate_err[0] > 0.1                      # it really starts wrong (W itself is read off the sensors)
    # Stated bounds: after 0.2 s the tip deflection error stays below 0.5 mm (2.5 % of the 2 cm amplitude),
    # every modal coordinate error below 2e-4 kg^0.5 m and every modal rate error below 1.5e-2 kg^0.5 m/s (10 % of the initial 0.15;
    # the floor is sensor noise through the fast, impulse-ready tuning force_std = 5 N).
    assert tip_err[20:].max() < 5e-4, tip_err[20:].max()
    assert modal_err[20:].max() < 2e-4, modal_err[20:].max()
    assert rate_err[20:].max() < 1.5e-2, rate_err[20:].max()
    assert np.mean(tip_true[20:]) > 20 * np.mean(tip_err[20:])


def test_estimator_covariance_converges_to_steady_state_kalman_filter(params):
    """With the model frozen at rest the time-varying filter's prior covariance tends to the DARE solution."""
    model = ControlModel(CoupledROM(params), params)
    est = KalmanEstimator(model)
    dm = model.discrete(np.zeros(model.n_z), np.zeros(3))
    y0 = np.r_[np.zeros(model.n_pzt), 1.0, np.zeros(6)]
    for _ in range(400):
        est.update(y0)
        est.predict(np.zeros(model.n_u), dm)
    P_ss = solve_discrete_are(dm.Ad.T, est.C.T, est.process_noise, est.R)
    assert np.abs(est.P - P_ss).max() < 1e-6 * np.abs(P_ss).max()


# --- QP paths ----------------------------------------------------------------------------------------------
def _random_qps(params, n_cases, seed=0):
    """Condensed QPs (default weights: input-rate penalty on) at random states and previous commands; states
    large enough that bounds are active."""
    ctrl = NMPCController(params, NMPCSettings(solver="daqp"))
    rng = np.random.default_rng(seed)
    for _ in range(n_cases):
        z = rng.standard_normal(ctrl.model.n_z) * 30.0
        dm = ctrl.model.discrete(z, 0.1 * rng.standard_normal(3))
        H, F, g0 = ctrl.condense([dm] * ctrl.settings.prediction_horizon)
        u_prev = rng.uniform(-1, 1, ctrl.model.n_u)
        yield ctrl, H, F @ z + g0 + ctrl._rate_gradient @ u_prev


def test_solver_paths_agree_and_satisfy_kkt(params):
    n_active = 0
    solvers = None
    for ctrl, H, f in _random_qps(params, 6):
        if solvers is None:
            solvers = [make_solver(name, ctrl.n_x, ctrl.lb, ctrl.ub) for name in ("daqp", "clarabel")]
        results = [s.solve(H, f) for s in solvers]
        for r, tol in zip(results, (1e-9, 1e-6)):      # active set: exact; interior point: ~1e-7 from bounds
            assert r.ok, r.message
            assert kkt_residual(H, f, ctrl.lb, ctrl.ub, r.x) < tol
        nu = ctrl.model.n_u
        assert np.abs(results[0].x[:nu] - results[1].x[:nu]).max() < 1e-6    # scaled inputs (|u| <= 1)
        x = results[0].x
        n_active += int(np.sum((x <= ctrl.lb + 1e-9) | (x >= ctrl.ub - 1e-9)))
    assert n_active > 0                          # bounds were active: a constrained, not just a linear, solve


def test_clarabel_is_accurate_on_recorded_closed_loop_qps(params):
    """The closed-loop QPs right after the impulse include a weakly active bound (multiplier ~3e-5, sample 31)
    on which a 1e-10 duality-gap tolerance left a 3.2e-5 KKT residual; with 1e-12 every solve is exact after the
    active-set polish and agrees with DAQP."""
    recorded = []

    class Recorder(NMPCController):
        def _solve(self, H, f):
            recorded.append((H.copy(), f.copy()))
            return super()._solve(H, f)

    ctrl = Recorder(params, NMPCSettings(relinearize_tol=0.0))
    run_impulse(params, ctrl, 0.4)
    clarabel = make_solver("clarabel", ctrl.n_x, ctrl.lb, ctrl.ub)
    daqp = make_solver("daqp", ctrl.n_x, ctrl.lb, ctrl.ub)
    worst = 0.0
    for H, f in recorded:
        r, d = clarabel.solve(H, f), daqp.solve(H, f)
        assert r.ok and d.ok
        worst = max(worst, kkt_residual(H, f, ctrl.lb, ctrl.ub, r.x))
        assert np.abs(r.x[:ctrl.n_u] - d.x[:ctrl.n_u]).max() < 1e-6
    assert worst < 1e-8, worst


def test_kkt_residual_rejects_non_minimisers(params):
    """0 at the minimiser; positive off it along a free direction, inside an active bound, at the unconstrained
    minimiser (infeasible) and at its projection on the box (feasible, not optimal). The case (seed 4) has both
    free variables and active bounds (measured 10 free, 35 at a bound)."""
    ctrl, H, f = next(_random_qps(params, 1, seed=4))
    lb, ub = ctrl.lb, ctrl.ub
    x = make_solver("daqp", ctrl.n_x, lb, ub).solve(H, f).x
    assert kkt_residual(H, f, lb, ub, x) < 1e-8
    free = np.flatnonzero((x > lb + 1e-3) & (x < ub - 1e-3))
    active = np.flatnonzero((x <= lb + 1e-9) | (x >= ub - 1e-9))
    assert free.size and active.size
    along_free = x.copy()
    along_free[free[0]] += 1e-3
    inside = x.copy()
    k = active[0]
    inside[k] += 1e-3 if x[k] <= lb[k] + 1e-9 else -1e-3
    unconstrained = -np.linalg.solve(H, f)
    for y in (along_free, inside, np.clip(unconstrained, lb, ub)):
        assert kkt_residual(H, f, lb, ub, y) > 5e-4
    assert kkt_residual(H, f, lb, ub, unconstrained) > 1.0


class _FailingSolver:
    name = "failing"

    def solve(self, H, f, warm=None):
        return QPResult(np.full(len(f), np.nan), False, 0.0, message="injected failure")


@pytest.mark.parametrize("failure", ["injected solver", "iteration limit, C sample"])
def test_failed_solves_fall_back_and_never_stop_the_loop(params, failure):
    """Ten failed solves after five good ones: the shifted plan NCTRL - 1 times, then the linear feedback; on the
    Python sample with a solver that always fails, and on the C sample (nmpc_step.c) with DAQP's iteration limit
    at 1; then the C sample recovers with the limit back."""
    ctrl = NMPCController(params, native_step=failure != "injected solver")
    assert ctrl.native_step == (failure != "injected solver") or shutil.which("gcc") is None
    plant = ROMPlant(params, initial_state=ctrl.model.design.initial_state(modal=[0.02, 0, 0, 0.01, 0, 0]), seed=0)
    nm = len(ctrl.input_names)

    def sample(k):
        return ctrl.step(0.01 * k, 0.01, plant.step(0.01 * k, 0.01, np.r_[ctrl.outputs(), np.zeros(7)])[:nm])

    for k in range(5):                                   # good solves build a plan
        sample(k)
    if failure == "injected solver":
        ctrl.solver = _FailingSolver()
    else:
        ctrl.set_qp_iteration_limit(1)
    commands = [sample(k) for k in range(5, 15)]
    s = ctrl.stats
    assert s["solver_failures"] == 10
    assert s["fallback_shifted_plan"] == ctrl.settings.control_horizon - 1
    assert s["fallback_linear_feedback"] == 10 - (ctrl.settings.control_horizon - 1)
    c = np.array(commands)
    assert np.all(np.isfinite(c)) and np.all(c >= ctrl.command_min) and np.all(c <= ctrl.command_max)
    assert np.abs(c[-1, :6]).max() > 1.0                 # the linear feedback really acts
    if failure != "injected solver":
        ctrl.set_qp_iteration_limit(1000)
        sample(15)
        assert ctrl.stats["solver_failures"] == 10 and ctrl.stats["solves"] == 16


@pytest.mark.parametrize("native_step", [True, False])
def test_get_set_state_reproduces_the_next_commands(params, native_step):
    ctrl = NMPCController(params, native_step=native_step)
    plant = ROMPlant(params, initial_state=ctrl.model.design.initial_state(modal=[0.02, 0, 0, 0, 0, 0]), seed=0)
    nm = len(ctrl.input_names)
    ys = [plant.step(0.01 * k, 0.01, np.zeros(len(plant.input_names)))[:nm] for k in range(8)]
    for y in ys[:4]:
        ctrl.step(0, 0.01, y)
    saved = ctrl.get_state()
    first = [ctrl.step(0, 0.01, y).copy() for y in ys[4:]]
    ctrl.set_state(saved)
    again = [ctrl.step(0, 0.01, y).copy() for y in ys[4:]]
    np.testing.assert_array_equal(np.array(first), np.array(again))


def _measurements(ctrl, k):
    """A vibrating, measured satellite at sample k (sensor voltages [V], unit quaternion, rate [rad/s])."""
    t = 0.01 * k
    s = 0.5 * np.sin(2 * np.pi * np.array([1.7, 2.1, 2.4, 1.9, 2.2, 2.6]) * t)
    return np.r_[s[:ctrl.n_pzt], 1.0, 0.0, 0.0, 0.0, 0.01 * np.sin(t), 0.0, 0.0]


def test_state_size_does_not_grow_with_the_run(params):
    """get_state after 3000 steps holds the same arrays as after 10 (pickled, as the FMU serialises it: the same
    size to a few bytes of larger integer counters), so its cost does not grow either (before: 0.6 ms after 10
    steps, 17.7 ms after 3000, with every step and solve time in it). The timing diagnostics are outside the
    state and bounded (TIMING_SAMPLES)."""
    import pickle

    for native_step in (True, False):
        ctrl = NMPCController(params, native_step=native_step)
        sizes, shapes = {}, {}
        for k in range(3000):
            ctrl.step(0.01 * k, 0.01, _measurements(ctrl, k))
            if k + 1 in (10, 3000):
                state = ctrl.get_state()
                sizes[k + 1] = len(pickle.dumps(state))
                shapes[k + 1] = sorted((key, np.shape(v)) for key, v in state.get("estimator", {}).items())
        assert ctrl.stats["steps"] == 3000 and len(ctrl.timings["step_time"]) == 3000
        assert abs(sizes[3000] - sizes[10]) <= 16, sizes
        assert sizes[10] < 60_000, sizes
        assert shapes[3000] == shapes[10]
        assert ctrl.timings["step_time"].maxlen == TIMING_SAMPLES


def test_the_estimate_follows_the_step_length_it_is_given(params):
    """A master that halves a step gives the controller dt = 0.005: the prediction propagates over that dt. Two
    halves with the same held command equal one full step (exact for the affine model, ZOH semigroup), and a
    0.5 s step ends elsewhere than a 0.01 s step (the commands used to be identical)."""
    runs = {}
    for steps in ((0.01,), (0.005, 0.005), (0.5,)):
        ctrl = NMPCController(params, native_step=False)     # the Python estimator, stepped here by hand
        for k in range(5):
            ctrl.step(0.01 * k, 0.01, _measurements(ctrl, k))
        est = ctrl.estimator
        command = ctrl.outputs().copy()
        for h in steps:                                   # the command of sample 5 held over the steps
            est.predict(command, ctrl._held_over(h))
        runs[steps] = est.z.copy(), est.h_w.copy()
    (z1, h1), (z2, h2), (z5, h5) = runs.values()
    np.testing.assert_allclose(z2, z1, rtol=0, atol=1e-10 * np.abs(z1).max())
    np.testing.assert_allclose(h2, h1, rtol=0, atol=1e-15)
    assert np.abs(z5 - z1).max() > 0.1 * np.abs(z1).max()
    a, b = NMPCController(params), NMPCController(params)
    y = [_measurements(a, k) for k in range(3)]
    a.step(0.0, 0.01, y[0]), b.step(0.0, 0.5, y[0])
    assert np.abs(a.step(0.01, 0.01, y[1]) - b.step(0.5, 0.01, y[1])).max() > 1e-3
    with pytest.raises(ValueError, match="dt must be > 0"):
        a.step(0.02, 0.0, y[2])


def test_halved_steps_keep_the_closed_loop(params):
    """The closed loop on the ROM with every controller and plant step halved (dt = 0.005 s, the controller's
    QP still on its 0.01 s design grid) damps the impulse as well as the 0.01 s loop: tip RMS within 5 %."""
    from flexsat.controllers.closed_loop import simulate
    from flexsat.controllers.tuning import impulse_disturbance

    rms = {}
    for dt in (0.01, 0.005):
        tr = simulate(ROMPlant(params, seed=1), NMPCController(params), 1.5, dt, impulse_disturbance(params))
        rms[dt] = tip_rms(tr, params)
    print(rms)
    assert abs(rms[0.005] / rms[0.01] - 1) < 0.05, rms


def test_lti_condensing_equals_stage_by_stage_propagation(params):
    """The gathered LTI prediction matrices equal the generic stage-by-stage recursion (distinct copies of the
    same model take the time-varying path) and a brute-force evaluation of the cost, input-rate penalty
    (du_0 = u_0 - u_prev, ..., du_{Nc-1}; zero moves after Nc) included."""
    ctrl = NMPCController(params, NMPCSettings(weights=NMPCWeights(wheel_rate=0.3)))    # every input rate-weighted
    m, rng = ctrl.model, np.random.default_rng(7)
    z0 = rng.standard_normal(m.n_z)
    dm = m.discrete(z0, 0.1 * rng.standard_normal(3))
    fast = ctrl.condense([dm] * ctrl.settings.prediction_horizon)
    copies = [DiscreteModel(dm.Ad.copy(), dm.Bd.copy(), dm.cd.copy(), dm.point, dm.h_w, dm.dt, dm.continuous)
              for _ in range(ctrl.settings.prediction_horizon)]
    slow = ctrl.condense(copies)
    for a, b in zip(fast, slow):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * np.abs(b).max())
    # Brute force: 1/2 U^T H U + f^T U + const equals the simulated stage cost for random plans U.
    H, F, g0 = fast
    nu, nc = m.n_u, ctrl.settings.control_horizon

    u_prev = rng.uniform(-1, 1, nu)            # the applied command before the plan (input-rate penalty)
    assert np.all(np.diag(ctrl.Kd) > 0)

    def cost(U):
        z, c, u_last = z0, 0.0, u_prev
        for j in range(ctrl.settings.prediction_horizon):
            u = U[min(j, nc - 1) * nu:(min(j, nc - 1) + 1) * nu]
            z = dm.Ad @ z + dm.Bd @ u + dm.cd
            Q = ctrl.terminal if j == ctrl.settings.prediction_horizon - 1 else ctrl.Ky
            c += 0.5 * z @ Q @ z + 0.5 * u @ ctrl.Ks @ u + 0.5 * (u - u_last) @ ctrl.Kd @ (u - u_last)
            u_last = u
        return c

    U1, U2 = rng.uniform(-1, 1, (2, ctrl.n_x))
    quad = lambda U: 0.5 * U @ H @ U + (F @ z0 + g0 + ctrl._rate_gradient @ u_prev) @ U     # noqa: E731
    assert abs((cost(U1) - cost(U2)) - (quad(U1) - quad(U2))) < 1e-9 * abs(cost(U1))


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is not installed: no compiled kernels to compare")
def test_compiled_kernels_equal_the_numpy_path(params):
    """The C kernels (controllers/nmpc_native.py, the C FMU's nmpc_kernels.c) against the numpy / SciPy code at
    a random state: the ZOH model, the Kalman update and prediction and the KKT residual to 1e-12 of their
    largest entry, the condensed QP (with and without terminal cost, a rate weight on every input) to 1e-10 (the
    recursion and the stacked products sum in other orders; g0's sums cancel); the impulse closed loop of the
    controllers (the whole sample in C, controllers/nmpc_step.c; the Python sample on the C kernels; numpy) to
    1e-9 of the command bounds, with the same counters."""
    weights = NMPCWeights(wheel_rate=0.3)
    fast, slow = (NMPCController(params, NMPCSettings(weights=weights), compiled=c) for c in (True, False))
    assert fast.compiled and not slow.compiled
    k, m, rng = fast._kernels, fast.model, np.random.default_rng(3)
    z, h_w = rng.standard_normal(m.n_z), 0.1 * rng.standard_normal(3)
    dm, ref = k.discrete(z, h_w, 0.01), m.discrete(z, h_w)
    for a, b in ((dm.Ad, ref.Ad), (dm.Bd, ref.Bd), (dm.cd, ref.cd), *zip(dm.continuous, ref.continuous)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * np.abs(b).max())
    for terminal in (True, False):
        slow.settings.terminal_cost = terminal
        slow._condensing_structure()
        for a, b in zip(k.condense(dm, terminal), slow.condense([ref] * slow.settings.prediction_horizon)):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-10 * np.abs(b).max())     # g0: sums that cancel
    est, P = slow.estimator, np.eye(m.n_z) + 0.1 * np.ones((m.n_z, m.n_z))
    y = np.r_[rng.normal(0, 0.1, m.n_pzt), 1.0, rng.normal(0, 1e-3, 3), rng.normal(0, 1e-3, 3)]
    est.z, est.P, est.u_held = z.copy(), P.copy(), rng.uniform(-1, 1, m.n_u)
    zk, Pk = k.kalman_update(y, est._R_diag, est.u_held, z, P)
    est.update(y)
    np.testing.assert_allclose(zk, est.z, rtol=0, atol=1e-12 * np.abs(est.z).max())
    np.testing.assert_allclose(Pk, est.P, rtol=0, atol=1e-12 * np.abs(est.P).max())
    zk, Pk = k.kalman_predict(ref, est.process_noise_over(0.01), est.u_held, est.z, est.P)
    est.predict(m.unscale_input(est.u_held), ref)
    np.testing.assert_allclose(zk, est.z, rtol=0, atol=1e-12 * np.abs(est.z).max())
    np.testing.assert_allclose(Pk, est.P, rtol=0, atol=1e-12 * np.abs(est.P).max())
    H, F, g0 = k.condense(dm, True)
    x = rng.uniform(-1.2, 1.2, fast.n_x)
    assert k.kkt_residual(H, F @ z + g0, x, fast.lb, fast.ub) == pytest.approx(
        kkt_residual(H, F @ z + g0, fast.lb, fast.ub, x), rel=1e-12)
    runs = []
    for compiled, native_step in ((True, True), (True, False), (False, False)):
        ctrl = NMPCController(params, compiled=compiled, native_step=native_step)
        assert ctrl.native_step == native_step
        runs.append((run_impulse(params, ctrl, 0.5).commands, ctrl.stats))
    bound = np.abs(fast.command_max)
    assert np.abs(runs[0][0]).max() > 1.0
    counters = [{k: v for k, v in stats.items() if k != "max_kkt_residual"} for _, stats in runs]
    for (commands, _), count in zip(runs[1:], counters[1:]):     # the Python sample, kernels in C or numpy
        assert np.max(np.abs(runs[0][0] - commands) / bound) < 1e-9
        assert count == counters[0]


def test_without_a_compiler_the_nmpc_runs_on_numpy_and_says_so(params, monkeypatch, tmp_path):
    from flexsat.core import casadi_c
    monkeypatch.setenv("FLEXSAT_CACHE", str(tmp_path))
    monkeypatch.setattr(casadi_c.shutil, "which", lambda name: None)
    with pytest.warns(RuntimeWarning, match="gcc not found: the NMPC's linear algebra runs on numpy"):
        ctrl = NMPCController(params)
    assert not ctrl.compiled
    commands = run_impulse(params, ctrl, 0.1).commands
    assert np.all(np.isfinite(commands)) and np.abs(commands).max() > 1.0


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is not installed: no compiled sample")
def test_without_daqps_sources_the_sample_runs_in_python_and_says_so(params, monkeypatch):
    """DAQP's sdist neither cached nor downloadable: a warning names it, the kernels still run in C, the sample in
    Python (the daqp package's QP), and the controller damps."""
    from flexsat.core import daqp_source

    def unavailable(version=None):
        raise daqp_source.DaqpSourceUnavailable("DAQP 0.11.0's source distribution is not in /nowhere")

    monkeypatch.setattr(daqp_source, "daqp_sources", unavailable)
    with pytest.warns(RuntimeWarning, match="sample runs in Python with the daqp package's QP .*/nowhere"):
        ctrl = NMPCController(params)
    assert ctrl.compiled and not ctrl.native_step
    commands = run_impulse(params, ctrl, 0.1).commands
    assert np.all(np.isfinite(commands)) and np.abs(commands).max() > 1.0


def test_reusing_the_linearisation_within_the_threshold_keeps_the_closed_loop(params):
    """Default relinearize_tol (2 scaled units) against re-linearising every sample on the impulse: tip RMS
    within 1e-4 (relative), commands within 1 % of their limits (RMS); measured 87 linearisations in 150 samples
    (the transient right after the impulse needs most of them)."""
    assert NMPCSettings().relinearize_tol == 2.0
    runs = []
    for tol in (0.0, 2.0):
        ctrl = NMPCController(params, NMPCSettings(relinearize_tol=tol))
        tr = run_impulse(params, ctrl, 1.5)
        runs.append((tip_rms(tr, params), tr.commands / ctrl.model.input_scale, ctrl.stats))
    (rms0, c0, s0), (rms1, c1, s1) = runs
    assert s0["linearizations"] == s0["steps"]
    assert s1["linearizations"] < 0.7 * s1["steps"]
    assert abs(rms1 / rms0 - 1) < 1e-4, (rms0, rms1)
    assert np.sqrt(np.mean((c1 - c0) ** 2)) < 1e-2


# --- closed loop -------------------------------------------------------------------------------------------
DURATION = 3.0
SETTLING_BAND = 15e-3    # [m] tip band for the settling time: 30 % of the 49 mm open-loop peak


def _score(tr, ctrl, params):
    tips = np.column_stack([tr.output(f"beam{i + 1}.tip_deflection") for i in range(len(params.beams))])
    settle = max(metrics.settling_time(tr.time, tips[:, i], SETTLING_BAND) for i in range(tips.shape[1]))
    c = tr.commands
    within = np.all(c >= ctrl.command_min - 1e-12) and np.all(c <= ctrl.command_max + 1e-12)
    return tip_rms(tr, params), settle, within


def _chatter(tr, n_pzt):
    """(fraction of samples in which any PZT command sits at its bound, fraction of sample-to-sample changes of
    sign of a PZT command, over all channels). A bang-bang limit cycle at the sample rate gives (~1, ~1)."""
    V = tr.commands[:-1, :n_pzt]
    saturated = np.mean(np.any(np.abs(V) >= 100.0 - 1e-9, axis=1))
    return saturated, np.mean(V[1:] * V[:-1] < 0)


def test_nmpc_beats_the_best_swept_pd_on_the_impulse(params):
    """Measured (3 s, ROM with sensor noise and feedthrough, headline tip RMS): NMPC 13.41 mm, PD 14.68 mm (-8.7 %); settling into
    +-15 mm 2.05 s against 2.61 s. Stated margin: 5 %."""
    pd = PDController(params, BEST_PD)
    nmpc = NMPCController(params)
    rms_pd, settle_pd, ok_pd = _score(run_impulse(params, pd, DURATION), pd, params)
    rms_mpc, settle_mpc, ok_mpc = _score(run_impulse(params, nmpc, DURATION), nmpc, params)
    assert ok_pd and ok_mpc
    assert nmpc.stats["solver_failures"] == 0
    print(f"tip RMS: NMPC {rms_mpc * 1e3:.3f} mm, PD {rms_pd * 1e3:.3f} mm; settling "
          f"NMPC {settle_mpc:.2f} s, PD {settle_pd:.2f} s")
    assert rms_mpc < 0.95 * rms_pd
    assert settle_mpc < settle_pd


def test_nmpc_commands_do_not_chatter(params):
    """The 20 N impulse, 3 s on the ROM: the PZT commands change sign in fewer than 10 % of the samples (measured
    5.7 %, ~5.7 changes per second and channel; the old tuning on the truth plant 99 %: +-100 V every sample) and
    some PZT sits at its bound less often than under the swept PD (measured 55 % against 97 %)."""
    pd, nmpc = PDController(params, BEST_PD), NMPCController(params)
    sat_pd, _ = _chatter(run_impulse(params, pd, DURATION), pd.n_pzt)
    sat, sign_changes = _chatter(run_impulse(params, nmpc, DURATION), nmpc.n_pzt)
    print(f"saturated: NMPC {sat:.3f}, PD {sat_pd:.3f}; NMPC sign changes {sign_changes:.3f} of the samples")
    assert sign_changes < 0.10
    assert sat < 0.8 * sat_pd


def test_sqp_iterations_run_and_respect_bounds(params):
    """One SQP iteration on the 100 N impulse: re-linearises at every predicted stage, solves, stays in bounds."""
    ctrl = NMPCController(params, NMPCSettings(relinearize_tol=0.0, sqp_iterations=1))
    tr = run_impulse(params, ctrl, 0.3, amplitude=100.0)
    s = ctrl.stats
    assert s["solver_failures"] == 0
    assert s["linearizations"] == s["steps"] * (1 + ctrl.settings.prediction_horizon)
    assert s["solves"] == 2 * s["steps"]
    c = tr.commands
    assert np.all(c >= ctrl.command_min - 1e-12) and np.all(c <= ctrl.command_max + 1e-12)
    assert np.abs(c[:, :6]).max() > 99.0                 # the 100 N impulse saturates the PZTs


@pytest.mark.validation
def test_pd_sweep_best_is_the_documented_baseline(params):
    """Re-run the documented sweep (reduced grid under FLEXSAT_REDUCED=1) and check NMPC beats its best."""
    grid = dict(pzt_kd=(BEST_PD.pzt_kd, 1.0, 5.0), pzt_kp=(BEST_PD.pzt_kp,),
                attitude=((BEST_PD.attitude_kp, BEST_PD.attitude_kd), (0.5, 1.5))) if REDUCED else {}
    results = pd_gain_sweep(params, DURATION, **grid)
    best_gains, best_rms = results[0]
    assert best_gains == BEST_PD
    nmpc = NMPCController(params)
    assert tip_rms(run_impulse(params, nmpc, DURATION), params) < 0.95 * best_rms


def test_rom_sensor_feedthrough_matches_the_truth_plant_statically(params):
    """Static PZT sensor readings under held voltages: the 3-mode ROM plus its residual feedthrough equals the
    closed form (pzt.static_sensor_response), and the Exudyn truth plant's static solution equals it times the
    ratio of the two PZT laws (the truth's composite section, plant/truth_pzt.py: 0.9196 = 0.9962 curvature x
    0.9231 sensor lever, docs/truth.md); the kept modes alone read 1.10 instead of 3.73 V (collocated, 100 V) and
    -0.03 instead of -1.87 V (tip patch, -50 V)."""
    from flexsat.plant import pzt, truth_pzt
    from flexsat.plant.truth import TruthPlant

    rom = CoupledROM(params)
    truth = TruthPlant(params, seed=0)
    u = np.zeros(len(truth.input_names))
    u[:6] = [100.0, 0.0, -50.0, 0.0, 30.0, 0.0]
    V = u[:6]
    W = np.linalg.solve(rom.stiffness, rom.pzt_modal_force @ V)
    rom_static = rom.sensor_voltages(rom.initial_state(modal=W), V)
    truth_static = truth.static_outputs(u)[:6]
    patches = [(params.beams[i], p) for i, _, p in params.patches()]
    closed = [sum(pzt.static_sensor_response(b, p, q) * V[k] for k, (b2, q) in enumerate(patches) if b2 is b)
              for b, p in patches]
    np.testing.assert_allclose(rom_static, closed, atol=1e-9 * np.abs(closed).max())
    law = np.array([truth_pzt.sensor_gain(b, p) * truth_pzt.curvature_per_volt(b, p)
                    / (pzt.sensor_gain(b, p) * pzt.curvature_per_volt(b, p)) for b, p in patches])
    assert law == pytest.approx(0.9196, abs=2e-4)
    np.testing.assert_allclose(law * rom_static, truth_static, atol=1e-6 * np.abs(truth_static).max())
    modes_only = rom.sensor_matrix @ W
    assert abs(modes_only[0]) < 0.4 * abs(truth_static[0]) and abs(modes_only[2]) < 0.05 * abs(truth_static[2])


@pytest.mark.validation
def test_same_controller_beats_pd_on_the_truth_plant(params):
    """The NMPC designed on the 3-mode ROM, unchanged, on the Exudyn truth plant (plant/truth.py) under the 20 N
    tip impulse (2 s reduced, 3 s full; ~3 s wall): bounds respected, no solver failure, tip RMS below the swept PD's on the
    truth, no chatter, and within 15 % of the same closed loop on the ROM. Measured (3 s, headline tip RMS): NMPC
    13.44 mm on the truth, 13.41 mm on the ROM (+0.2 %), PD 14.81 mm on the truth (-9.3 %), PZTs off 17.97 mm; sign
    changes 5.6 % of the samples. Before the sensor feedthrough: 16.8 mm and +-100 V every sample (docs/nmpc.md)."""
    from flexsat.controllers.closed_loop import simulate
    from flexsat.controllers.tuning import impulse_disturbance
    from flexsat.plant.truth import TruthPlant

    duration = 2.0 if REDUCED else DURATION
    nmpc = NMPCController(params)
    rms = {}
    for name, ctrl in (("pd", PDController(params, BEST_PD)), ("nmpc", nmpc)):
        tr = simulate(TruthPlant(params, seed=1), ctrl, duration, 0.01, impulse_disturbance(params))
        rms[name] = tip_rms(tr, params)
        c = tr.commands
        assert np.all(np.isfinite(c)) and np.all(c >= nmpc.command_min - 1e-12) and np.all(c <= nmpc.command_max + 1e-12)
    _, sign_changes = _chatter(tr, nmpc.n_pzt)
    rms_rom = tip_rms(run_impulse(params, NMPCController(params), duration), params)
    print(f"truth plant tip RMS: PD {rms['pd'] * 1e3:.3f} mm, NMPC {rms['nmpc'] * 1e3:.3f} mm (ROM "
          f"{rms_rom * 1e3:.3f} mm); sign changes {sign_changes:.3f}")
    assert nmpc.stats["solver_failures"] == 0
    assert rms["nmpc"] < 0.95 * rms["pd"], rms
    assert sign_changes < 0.10
    assert abs(rms["nmpc"] / rms_rom - 1) < 0.15


def test_estimator_converges_on_truth_plant_data(params):
    """The Kalman filter (ROM model) on the Exudyn truth plant's noisy measurements, PZT excitation plus a
    10 N impulse it is not told about: its tip-deflection estimate follows the truth's exact tip."""
    from flexsat.plant.disturbances import DisturbanceSet, Impulse
    from flexsat.plant.truth import TruthPlant
    model = ControlModel(CoupledROM(params), params)
    rom = model.design
    plant = TruthPlant(params, seed=5)
    est = KalmanEstimator(model)
    nm = len(plant.output_names) - len(params.beams) - rom.n_q          # the measurement ports come first
    tip_index = [plant.output_names.index(f"beam{i + 1}.tip_deflection") for i in range(len(params.beams))]
    kick = DisturbanceSet([Impulse("beam1.force1", 10.0, start=0.05, duration=0.01)])
    dist_names = plant.input_names[rom.n_u:]
    y, errors, tips = plant.outputs(), [], []
    for k in range(150):
        t = 0.01 * k
        est.update(y[:nm])
        estimate = rom.tip_matrix @ (est.z * model.state_scale)[model.modal]
        errors.append(np.abs(estimate - y[tip_index]).max())
        tips.append(np.abs(y[tip_index]).max())
        u = np.r_[30 * np.sin(2 * np.pi * np.array([2, 10, 28, 2.5, 11, 29]) * t), np.zeros(3)]
        est.predict(u)
        y = plant.step(t, 0.01, np.r_[u, kick.vector(t, dist_names)])
    errors, tips = np.array(errors[40:]), np.array(tips[40:])
    # Stated bound: from 0.4 s on, the RMS tip-estimate error is below 10 % of the RMS tip deflection (7.4 %
    # measured; 0.4 % when the truth shared the ROM's PZT law: its own composite-section law reads 8 % less sensor
    # voltage per curvature, docs/truth.md, which the ROM's filter takes for less vibration).
    ratio = np.sqrt(np.mean(errors**2)) / np.sqrt(np.mean(tips**2))
    assert ratio < 0.1, ratio
