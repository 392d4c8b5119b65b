"""The paper's NMPC (Section IV.A, Eq. 18-32) as linear time-varying MPC on measured signals only.

At each sample k (dt = 0.01 s):
1. Kalman update with the measurements (controllers/estimator.py) -> scaled state estimate z_k.
2. Linearise the design model (the nonlinear coupled ROM unless another DesignModel is given) at z_k and
   discretise with a ZOH (controllers/control_model.py, DesignModel.linearize): z(j+1) = Ad z(j) + Bd u(j) + cd
   (Eq. 22-24, with the affine term of a linearisation away from equilibrium). The linearisation and its
   condensed QP (H, F, g0) are reused while the estimate stays within `relinearize_tol` (scaled units, max norm;
   default 2) of the last linearisation point: the affine model's error there is second order in the distance
   (0: every sample, the paper's scheme).
   Optionally (`sqp_iterations` > 0) re-linearise along the predicted trajectory, Eq. 27's A(g(k+j)), and
   re-solve (SQP-style iterations).
3. Condensed QP over the prediction horizon Np = 10 with control horizon Nc = 5 (u(j) = u(Nc-1) for j >= Nc):

       z_j = Phi_j z_k + Gamma_j U + kappa_j,    U = [u_0 .. u_{Nc-1}] (scaled inputs, u / u_max)
       C = 1/2 sum_{j=1}^{Np} z_j^T K_y z_j + 1/2 sum_{j=0}^{Np-1} (u_j^T K_s u_j + du_j^T K_d du_j)
           (K_y -> P_f at j = Np; du_j = u_j - u_{j-1}, u_{-1} the command applied at the previous sample)
         = 1/2 U^T H U + f^T U + const,  H = sum Gamma_j^T K_y Gamma_j + sum E_j^T K_s E_j + Dif^T K_d Dif,
                                         f = sum Gamma_j^T K_y (Phi_j z_k + kappa_j) - Dif^T K_d e_0 u_{-1}

   subject to u_min <= u_j <= u_max (PZT voltages, wheel torques; Lambda = diag(1 / u_max) of Eq. 21).
   K_y = w_tip T^T T / tip_ref^2 + w_energy (modal energy, scaled) + w_att I_theta + w_rate I_omega in scaled
   states; K_s = diag(w_pzt, w_wheel) on scaled inputs; P_f (optional terminal cost) is the DARE solution of
   the linearisation at rest, which makes the short 0.1 s horizon behave like constrained LQR.
4. Solve with the selected path (controllers/qp.py: "daqp" or "clarabel"); apply u_0; Kalman prediction.

Where it can (the coupled ROM as design model, the DAQP path without SQP iterations, gcc and DAQP's sdist at
hand), the whole sample runs in compiled C (controllers/nmpc_step.c, the NMPC C FMU's own code, through
controllers/nmpc_native.py CompiledStep): the same algorithm, step by step (36 us median, 207 us p95
against 135 / 398 us for the same sample in Python around the C kernels, bench/nmpc_step.py). Otherwise the
kernels alone run in C (CompiledKernels) or everything in numpy.

A failed or inaccurate solve (solver status, non-finite x or KKT residual above `kkt_tol`) never stops the loop:
the shifted previous plan is applied (at most Nc - 1 times in a row), then the saturated linear feedback
u = sat(-K_lqr z) of the same DARE. `stats` counts solves, fallbacks and linearisations; `timings` keeps the
CPU times of the last TIMING_SAMPLES steps (diagnostics, not state: a rollback does not undo them).

Step length: `step(t, dt, y)` holds the command over dt, and the Kalman prediction propagates the estimate and the
wheel momentum over that dt (the same linearisation held over dt: exact for the affine model), so a master that
halves a step gets a consistent controller. The QP's prediction stages stay at the design sample time.

State (get_state / set_state): the estimate and covariance, the last command, plan, warm start, linearisation and
its condensed QP, and the counters (the C step's NmpcState as bytes where the sample runs in C): a few kB, the
same after 10 steps as after 10^5.
"""
from __future__ import annotations

import copy
import math
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import solve_discrete_are

from flexsat.core.design_model import DesignModel
from flexsat.core.params import SatelliteParams
from flexsat.plant.rom import CoupledROM

from .base import Controller
from .control_model import ControlModel, DiscreteModel
from .estimator import EstimatorTuning, KalmanEstimator
from . import nmpc_native
from .qp import DAQP_ITERATION_LIMIT, kkt_residual, make_solver


TIMING_SAMPLES = 100_000     # step times kept in `timings` (the last ones)
_COUNTERS = ("steps", "solves", "solver_failures", "fallback_shifted_plan", "fallback_linear_feedback",
             "linearizations")


@dataclass
class NMPCWeights:
    tip: float = 10.0              # on (tip deflection / tip_ref)^2, each beam
    tip_ref: float = 0.01          # [m]
    modal_energy: float = 1.0      # on the scaled modal energy sum (z_W^2 + z_dW^2)
    attitude: float = 1e-3         # on (theta / 1e-3 rad)^2
    rate: float = 1e-3             # on (omega / 1e-2 rad/s)^2
    pzt: float = 5.0               # on (V / V_max)^2 (docs/nmpc.md: 1e-2 saturated 98 % of the time)
    wheel: float = 1e-2            # on (tau / tau_max)^2
    pzt_rate: float = 5.0          # on (Delta V / V_max)^2, Delta V = V(j) - V(j-1) (V(-1): the applied command)
    wheel_rate: float = 0.0        # on (Delta tau / tau_max)^2


@dataclass
class NMPCSettings:
    prediction_horizon: int = 10
    control_horizon: int = 5
    solver: str = "daqp"           # "daqp" (fast path) or "clarabel" (cvxpy + Clarabel, DPP)
    terminal_cost: bool = True
    relinearize_tol: float = 2.0   # re-linearise when max |z - z_lin| exceeds this (scaled); 0 = every sample
                                   # (docs/nmpc.md: tip RMS within 1e-5 of every-sample, ~1/3 of the samples)
    sqp_iterations: int = 0        # extra re-linearisations along the predicted trajectory per sample
    kkt_tol: float = 1e-6
    qp_iteration_limit: int = DAQP_ITERATION_LIMIT   # DAQP's (a solve that reaches it fails: the fallback acts)
    weights: NMPCWeights = field(default_factory=NMPCWeights)
    estimator: EstimatorTuning = field(default_factory=EstimatorTuning)


def stage_weights(m: ControlModel, w: NMPCWeights) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(K_y, K_s, K_d) of the module docstring in the scaled coordinates of control model m: the state weight
    (tip, modal energy, attitude, rate), the input weight and the input-rate weight (shared with the LQG,
    controllers/lqg.py, its unconstrained infinite-horizon limit)."""
    for name in ("tip", "modal_energy", "attitude", "rate", "pzt", "wheel", "pzt_rate", "wheel_rate"):
        if not getattr(w, name) >= 0:
            raise ValueError(f"NMPCWeights.{name}: must be >= 0, got {getattr(w, name)}")
    Ky = w.tip * m.tip_matrix.T @ m.tip_matrix / w.tip_ref**2
    d = np.zeros(m.n_z)
    d[m.modal] = d[m.modal_rate] = w.modal_energy
    d[m.theta] = w.attitude
    d[m.rate] = w.rate
    Ky = Ky + np.diag(d)
    Ks = np.diag(np.r_[np.full(m.n_pzt, w.pzt), np.full(3, w.wheel)])
    Kd = np.diag(np.r_[np.full(m.n_pzt, w.pzt_rate), np.full(3, w.wheel_rate)])
    return Ky, Ks, Kd


class NMPCController(Controller):
    """LTV-MPC with a Kalman filter, on the measurement ports only (see module docstring).

    Args:
        params: the satellite (ports, input limits, sensor noise).
        settings: horizons, weights, solver, linearisation policy.
        sample_time: dt [s].
        design_model: the model it is designed on (flexsat.core.design_model.DesignModel); default the coupled
            ROM of `params` (plant/rom.py).
        compiled: run the whole sample in compiled C where it applies, else the Kalman filter, the linearisation
            with its ZOH and the condensing (controllers/nmpc_native.py, the C FMU's code; module docstring);
            False: numpy and SciPy. The same equations either way.
        native_step: False keeps the sample in Python with the compiled kernels (the reference of the C step,
            and the path that other QP settings take).
    """

    _STATE = ("_command", "_plan", "_multipliers", "_shifted", "_model", "_qp")

    def __init__(self, params: SatelliteParams, settings: NMPCSettings | None = None, sample_time: float = 0.01,
                 design_model: DesignModel | None = None, compiled: bool = True, native_step: bool = True):
        super().__init__(params, sample_time)
        self.settings = s = settings or NMPCSettings()
        if not 1 <= s.control_horizon <= s.prediction_horizon:
            raise ValueError(f"NMPCSettings: need 1 <= control_horizon ({s.control_horizon}) <= "
                             f"prediction_horizon ({s.prediction_horizon})")
        self.model = m = ControlModel(design_model or CoupledROM(params), params, sample_time)
        self.n_u = m.n_u
        self.n_x = s.control_horizon * m.n_u
        self.lb = np.tile(m.input_min / m.input_scale, s.control_horizon)
        self.ub = np.tile(m.input_max / m.input_scale, s.control_horizon)
        self.Ky, self.Ks, self.Kd = stage_weights(m, s.weights)
        rest = m.discrete(np.zeros(m.n_z), np.zeros(3))
        self.terminal = solve_discrete_are(rest.Ad, rest.Bd, self.Ky, self.Ks)
        BtP = rest.Bd.T @ self.terminal
        self.lqr_gain = np.linalg.solve(self.Ks + BtP @ rest.Bd, BtP @ rest.Ad)
        self._condensing_structure()
        self.solver = make_solver(s.solver, self.n_x, self.lb, self.ub)
        if s.solver == "daqp":
            self.solver.set_iteration_limit(s.qp_iteration_limit)
        self.estimator = KalmanEstimator(m, s.estimator)
        self._native, self._kernels = None, None
        if compiled:
            self._native, self._kernels = nmpc_native.load(
                self, step=native_step and s.solver == "daqp" and s.sqp_iterations == 0)
        if self._kernels is not None:
            self.estimator.use_kernels(self._kernels)
        self.reset()

    @property
    def compiled(self) -> bool:
        """Whether the step's linear algebra runs in compiled C (the `compiled` argument)."""
        return self._kernels is not None

    @property
    def native_step(self) -> bool:
        """Whether the whole sample runs in compiled C (controllers/nmpc_step.c; module docstring)."""
        return self._native is not None

    @property
    def stats(self) -> dict:
        """The counters of _COUNTERS and the largest KKT residual of an accepted solution (a copy)."""
        if self._native is not None:
            counts, kkt = self._native.counters()
            return dict(zip(_COUNTERS, counts)) | {"max_kkt_residual": kkt}
        return dict(self._stats)

    def estimate(self) -> np.ndarray:
        """The posterior state estimate z of the last sample (scaled control state), a copy."""
        return self._native.estimate if self._native is not None else self.estimator.estimate()

    def set_qp_iteration_limit(self, limit: int) -> None:
        """DAQP's iteration limit from the next sample on, on either path (NMPCSettings.qp_iteration_limit)."""
        self.settings.qp_iteration_limit = int(limit)
        if self._native is not None:
            self._native.options.iteration_limit = int(limit)
        elif self.settings.solver == "daqp":
            self.solver.set_iteration_limit(limit)

    def reset(self, seed: int | None = None) -> None:
        self._command = np.zeros(self.n_u)
        self._plan = None
        self._multipliers = None
        self._shifted = 0
        self._model = None
        self._qp = None
        self._resampled = {}          # step length -> self._model held over it (derived, not state)
        self.estimator.reset()
        if self._native is not None:
            self._native.reset()
        self._stats = dict.fromkeys(_COUNTERS, 0) | {"max_kkt_residual": 0.0}
        self.timings = {"step_time": deque(maxlen=TIMING_SAMPLES)}

    def get_state(self) -> dict:
        """The whole state (module docstring), copied; its size does not depend on the run length."""
        if self._native is not None:
            return {"native": self._native.get_state()}
        state = {k: copy.deepcopy(getattr(self, k)) for k in self._STATE}
        state["stats"] = dict(self._stats)
        state["estimator"] = self.estimator.get_state()
        return state

    def set_state(self, state: dict) -> None:
        if self._native is not None:
            self._native.set_state(state["native"])
            self._command = np.array(self._native.state.command)
            return
        for k in self._STATE:
            setattr(self, k, copy.deepcopy(state[k]))
        self._stats = dict(state["stats"])
        self.estimator.set_state(state["estimator"])
        self._resampled = {}

    def new_filter(self) -> KalmanEstimator:
        """A Kalman filter on this controller's design model and estimator tuning, with its compiled kernels where
        it has them, independent of the controller's own (the filters of controllers/adaptive_nmpc.py)."""
        f = KalmanEstimator(self.model, self.settings.estimator)
        if self._kernels is not None:
            f.use_kernels(self._kernels)
        return f

    def continue_from(self, estimator_state: dict, command) -> None:
        """Go on from another filter's view of the plant: `estimator_state` (KalmanEstimator.get_state of a
        filter on this controller's model: prior estimate z, covariance P, wheel momentum h_w, scaled held
        command u_held) and the command applied last [physical units]. The linearisation, the plan and the warm
        start are dropped (the next sample re-linearises and solves cold); the counters go on. Used by
        controllers/adaptive_nmpc.py to hand the plant over to the NMPC of another design model."""
        command = np.asarray(command, float)
        if self._native is not None:
            self._native.continue_from(estimator_state, command)
        else:
            self.estimator.set_state(estimator_state)
            self._model = self._qp = self._plan = self._multipliers = None
            self._shifted = 0
            self._resampled = {}
        self._command = command.copy()

    # --- condensed QP ----------------------------------------------------------------------------------------
    def _condensing_structure(self):
        """Constant parts of the condensed QP: where the blocks of an LTI horizon's prediction matrix come from,
        the stage weights stacked (K_y, ..., K_y, P_f) and the summed input weights sum_j E_j^T K_s E_j."""
        s = self.settings
        npred, nc = s.prediction_horizon, s.control_horizon
        # Gamma block (j, k), z_j = ... + Gamma_jk u_k, j = 1..Np: Ad^(j-1-k) Bd for k < Nc - 1 (j - 1 >= k), and
        # sum_{l <= j-Nc} Ad^l Bd for k = Nc - 1 (j >= Nc): (stage, block, power) triples of each kind.
        held = [(j - 1, k, j - 1 - k) for j in range(1, npred + 1) for k in range(nc - 1) if j - 1 >= k]
        last = [(j - 1, j - nc) for j in range(nc, npred + 1)]
        self._gamma_moves = tuple(np.array(c, dtype=int) for c in zip(*held)) if held else None
        self._gamma_last = tuple(np.array(c, dtype=int) for c in zip(*last))
        self._partial_sums = np.tril(np.ones((npred, npred)))          # row j: sum over i <= j
        weights = np.repeat(self.Ky[None], npred, axis=0)
        if s.terminal_cost:
            weights[-1] = self.terminal
        self._stage_weights = weights
        counts = np.r_[np.ones(nc - 1), npred - nc + 1]
        # Input-rate penalty: Delta U = Dif U - e_0 u_prev (Dif: block first differences, e_0 the first block), so
        # 1/2 |Delta U|^2_Kd adds Dif^T Kd Dif to H and -Dif^T Kd e_0 u_prev to f (moves after Nc are zero).
        dif = np.eye(nc) - np.eye(nc, k=-1)
        rate_hessian = np.kron(dif.T @ dif, self.Kd)
        self._input_weight = np.kron(np.diag(counts), self.Ks) + rate_hessian
        self._rate_gradient = -np.kron(dif.T[:, :1], self.Kd)        # (n_x, n_u): f += this @ u_prev

    def _lti_prediction(self, dm: DiscreteModel):
        """Phi (Np, n, n), Gamma (Np, n, nx) and kappa (Np, n) of z_j = Phi_j z_0 + Gamma_j U + kappa_j, j = 1..Np,
        for one model over the horizon: Phi_j = Ad^j, kappa_j = sum_{i<j} Ad^i cd, the Gamma blocks placed from
        Ad^i Bd and their partial sums (one product for all the powers' input columns, one for the sums)."""
        s, m = self.settings, self.model
        n, nu, npred, nc = m.n_z, m.n_u, s.prediction_horizon, s.control_horizon
        powers = np.empty((npred + 1, n, n))
        powers[0] = np.eye(n)
        for j in range(npred):
            np.matmul(dm.Ad, powers[j], out=powers[j + 1])
        columns = powers[:npred] @ np.column_stack([dm.Bd, dm.cd])          # Ad^i [Bd cd], i < Np
        sums = (self._partial_sums @ columns.reshape(npred, -1)).reshape(npred, n, nu + 1)
        Gam = np.zeros((npred, n, nc, nu))
        if self._gamma_moves is not None:
            j, k, i = self._gamma_moves
            Gam[j, :, k, :] = columns[i, :, :nu]
        j, i = self._gamma_last
        Gam[j, :, nc - 1, :] = sums[i, :, :nu]
        return powers[1:], Gam.reshape(npred, n, nc * nu), sums[:, :, nu]

    def _tv_prediction(self, stages: list[DiscreteModel]):
        """Phi, Gamma (as in _lti_prediction) and kappa (Np, n) for one model per stage (SQP iterations):
        z_{j+1} = Ad_j z_j + Bd_j u_j + cd_j propagated stage by stage."""
        m, nc = self.model, self.settings.control_horizon
        n, nu, npred = m.n_z, m.n_u, len(stages)
        Phi, Gam, kap = np.empty((npred, n, n)), np.empty((npred, n, self.n_x)), np.empty((npred, n))
        P, G, k = np.eye(n), np.zeros((n, self.n_x)), np.zeros(n)
        for j, dm in enumerate(stages):
            blk = min(j, nc - 1) * nu
            P, k, G = dm.Ad @ P, dm.Ad @ k + dm.cd, dm.Ad @ G
            G[:, blk:blk + nu] += dm.Bd
            Phi[j], Gam[j], kap[j] = P, G, k
        return Phi, Gam, kap

    def _stacked_cost(self, Phi, Gam):
        """H = sum Gamma_j^T Q_j Gamma_j + sum E_j^T K_s E_j, F = sum Gamma_j^T Q_j Phi_j and the stack Q_j Gamma_j
        (Q_j = K_y, P_f at j = Np), as stacked matrix products."""
        npred, n = Phi.shape[:2]
        QG = (self._stage_weights[:npred] @ Gam).reshape(npred * n, -1)
        H = Gam.reshape(npred * n, -1).T @ QG
        return 0.5 * (H + H.T) + self._input_weight, QG.T @ Phi.reshape(npred * n, n), QG

    def condense(self, stages: list[DiscreteModel]):
        """(H, F, g0): f(z0) = F z0 + g0 for the stage models of the horizon (one per prediction step); one
        model for the whole horizon (the default) takes the LTI path without a loop over the stages."""
        if len(stages) == self.settings.prediction_horizon and all(st is stages[0] for st in stages):
            Phi, Gam, kap = self._lti_prediction(stages[0])
        else:
            Phi, Gam, kap = self._tv_prediction(stages)
        H, F, QG = self._stacked_cost(Phi, Gam)
        return H, F, QG.T @ kap.ravel()

    def predict(self, stages: list[DiscreteModel], z0, U) -> np.ndarray:
        """Predicted states z_0 .. z_{Np-1} under plan U (the points for re-linearisation)."""
        nu, nc = self.model.n_u, self.settings.control_horizon
        zs = [np.asarray(z0, float)]
        for j, dm in enumerate(stages[:-1]):
            k = min(j, nc - 1)
            zs.append(dm.Ad @ zs[-1] + dm.Bd @ U[k * nu:(k + 1) * nu] + dm.cd)
        return np.array(zs)

    def _solve(self, H, f):
        warm = None
        if self._multipliers is not None:
            nu = self.model.n_u
            warm = np.concatenate((self._multipliers[nu:], self._multipliers[-nu:]))
        res = self.solver.solve(H, f, warm)
        self._stats["solves"] += 1
        if self._kernels is not None:           # one C call; its residual is not finite for a non-finite x
            r = self._kernels.kkt_residual(H, f, res.x, self.lb, self.ub) if res.ok else math.inf
            ok = r <= self.settings.kkt_tol
            if math.isfinite(r):
                self._stats["max_kkt_residual"] = max(self._stats["max_kkt_residual"], r)
            return res, ok
        ok = res.ok and np.all(np.isfinite(res.x))
        if ok:
            r = kkt_residual(H, f, self.lb, self.ub, res.x)
            self._stats["max_kkt_residual"] = max(self._stats["max_kkt_residual"], r)
            ok = r <= self.settings.kkt_tol
        return res, ok

    # --- the control step ------------------------------------------------------------------------------------
    def _held_over(self, dt: float) -> DiscreteModel:
        """The current linearisation held over the step dt (the design model itself at the sample time)."""
        if abs(dt - self.sample_time) <= 1e-12 * self.sample_time:
            return self._model
        if dt not in self._resampled:
            self._resampled[dt] = self.model.resample(self._model, dt)
        return self._resampled[dt]

    def step(self, t: float, dt: float, y) -> np.ndarray:
        t0 = time.thread_time()
        if not dt > 0:
            raise ValueError(f"NMPCController.step: the step dt must be > 0 s, got {dt!r}")
        if self._native is not None:
            self._native.options.relinearize_tol = self.settings.relinearize_tol
            self._command = self._native.step(y, dt)
            self.timings["step_time"].append(time.thread_time() - t0)
            return self._command
        s, m, est = self.settings, self.model, self.estimator
        z = est.update(y)
        if (self._model is None or s.relinearize_tol <= 0
                or np.max(np.abs(z - self._model.point)) > s.relinearize_tol):
            self._model = est.linearize()
            if self._kernels is not None:
                self._qp = self._kernels.condense(self._model, s.terminal_cost)
            else:
                self._qp = self.condense([self._model] * s.prediction_horizon)
            self._resampled = {}
            self._stats["linearizations"] += 1
        H, F, g0 = self._qp
        u_prev = m.scale_input(self._command)
        rate_term = self._rate_gradient @ u_prev
        res, ok = self._solve(H, F @ z + g0 + rate_term)
        for _ in range(s.sqp_iterations if ok else 0):
            points = self.predict([self._model] * s.prediction_horizon, z, res.x)
            stages = [m.discrete(p, est.h_w) for p in points]
            self._stats["linearizations"] += len(stages)
            H2, F2, g2 = self.condense(stages)
            res2, ok2 = self._solve(H2, F2 @ z + g2 + rate_term)
            if not ok2:
                break
            res = res2
        if ok:
            self._plan, self._multipliers, self._shifted = res.x, res.multipliers if res.multipliers.size else None, 0
            u_scaled = res.x[:m.n_u]
        else:
            self._stats["solver_failures"] += 1
            self._multipliers = None
            if self._plan is not None and self._shifted < s.control_horizon - 1:
                nu = m.n_u
                self._plan = np.r_[self._plan[nu:], self._plan[-nu:]]
                self._shifted += 1
                self._stats["fallback_shifted_plan"] += 1
                u_scaled = self._plan[:nu]
            else:
                self._plan = None
                self._stats["fallback_linear_feedback"] += 1
                u_scaled = np.clip(-self.lqr_gain @ z, self.lb[:m.n_u], self.ub[:m.n_u])
        self._command = self.saturate(m.unscale_input(u_scaled))
        est.predict(self._command, self._held_over(dt))
        self._stats["steps"] += 1
        self.timings["step_time"].append(time.thread_time() - t0)
        return self._command
