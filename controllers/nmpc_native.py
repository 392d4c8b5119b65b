"""The NMPC in compiled C, called from the Python NMPC (controllers/nmpc.py) through ctypes, so that the Python
NMPC and the NMPC C FMU (fmus/c/nmpc_controller.c) run one implementation:

    load(ctrl, step) -> (CompiledStep | None, CompiledKernels | None)

CompiledStep runs the whole sample (nmpc_step.c: the Kalman filter, the re-linearisation policy, DAQP's QP with
its warm start and fallback chain, the command); CompiledKernels its numerical kernels alone (nmpc_kernels.c: the
Kalman update and prediction, the linearisation with its zero-order hold, the condensing, the KKT check), for the
paths the step does not take (and the step's own, `CompiledStep.kernels`).

Neither, and the NMPC runs its numpy / SciPy code (ControlModel, KalmanEstimator, NMPCController.condense), where
    - the design model is not the coupled ROM (plant/rom.py): the C linearises the ROM's own equations, or
    - gcc is missing or the library cannot be built (a warning names the reason).
CompiledStep needs DAQP's C as well (core/daqp_source.py, from its PyPI sdist; without it a warning says that the
QP goes through the daqp Python package) and applies to the DAQP path without SQP iterations (NMPCSettings).

The library holds the kernels, dense_linalg.c, CasADi's C of the ROM's linearisation (plant/rom_core.py), the
sizes of the controller (nmpc_sizes.h, `sizes_header`) and, for the step, nmpc_step.c with DAQP; it is compiled
once per model size and horizon into the cache of core/casadi_c.py (~/.cache/flexsat/compiled). The design
(design_arrays: ROM data, scalings, weights, bounds, noise data) is passed at run time, so other weights or
parameters of the same size need no new compilation; the C FMU is built with the same arrays.

Matrices cross as column-major (Fortran-ordered) numpy arrays; the kernels' results are held in fresh arrays,
so a DiscreteModel or a QP handed out is never overwritten.
"""
from __future__ import annotations

import ctypes
import functools
import warnings
import weakref
from pathlib import Path

import numpy as np

from flexsat.core.casadi_c import CoreBuildError, load_native

from .control_model import DiscreteModel
from .qp import DAQP_ITERATION_LIMIT, DAQP_PRIMAL_TOL

HERE = Path(__file__).resolve().parent
LINALG_SOURCES = (HERE / "dense_linalg.c", HERE / "dense_linalg.h")        # also the C LQG's
KERNEL_SOURCES = (HERE / "nmpc_kernels.c", HERE / "nmpc_kernels.h", *LINALG_SOURCES)
STEP_SOURCES = (HERE / "nmpc_step.c", HERE / "nmpc_step.h", *KERNEL_SOURCES)
WHAT, FALLBACK = "the NMPC's linear algebra", "numpy and SciPy (slower)"
_P = ctypes.c_void_p
_KERNEL_ARRAYS = ("rom_p", "design_rows", "state_scale", "input_scale", "meas_c", "meas_d", "ky", "terminal",
                  "input_weight")
_STEP_ARRAYS = ("command_min", "command_max", "lqr_gain", "rate_gradient", "qp_lb", "qp_ub", "rest_a",
                "dist_input", "dist_var", "accel_per_time")
_SCALARS = ("sample_time", "kkt_tol", "initial_var", "daqp_primal_tol")
N_STATS = 6                     # nmpc_step.h NMPC_N_STATS, in the order of controllers/nmpc.py _COUNTERS


class _NmpcData(ctypes.Structure):
    """NmpcData of nmpc_kernels.h."""
    _fields_ = [(name, _P) for name in _KERNEL_ARRAYS + _STEP_ARRAYS] + [(name, ctypes.c_double)
                                                                         for name in _SCALARS]


def design_arrays(ctrl) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    """The design of NMPCController `ctrl` as nmpc_kernels.h's NmpcData holds it: its arrays (name -> array in
    the order of the struct; matrices are read column-major) and its scalars."""
    m, est = ctrl.model, ctrl.estimator
    accel = np.zeros(m.n_z)
    accel[m.rate] = est.tuning.accel_std / m.state_scale[m.rate]
    accel[m.modal_rate] = est.tuning.accel_std / m.state_scale[m.modal_rate]
    arrays = dict(rom_p=m.design.core.p, design_rows=np.asarray(m._design_rows, dtype=np.intc),
                  state_scale=m.state_scale, input_scale=m.input_scale, meas_c=m.measurement_matrix,
                  meas_d=m.measurement_feedthrough, ky=ctrl.Ky, terminal=ctrl.terminal,
                  input_weight=ctrl._input_weight, command_min=ctrl.command_min, command_max=ctrl.command_max,
                  lqr_gain=ctrl.lqr_gain, rate_gradient=ctrl._rate_gradient, qp_lb=ctrl.lb, qp_ub=ctrl.ub,
                  rest_a=est._rest, dist_input=est._disturbance_input, dist_var=est._disturbance_var,
                  accel_per_time=accel)
    arrays = {k: np.asfortranarray(v, dtype=np.intc if k == "design_rows" else float) for k, v in arrays.items()}
    scalars = dict(sample_time=ctrl.sample_time, kkt_tol=ctrl.settings.kkt_tol,
                   initial_var=est.tuning.initial_std ** 2, daqp_primal_tol=DAQP_PRIMAL_TOL)
    return arrays, scalars


class _Design:
    """design_arrays of a controller held alive, with the NmpcData that points into them."""

    def __init__(self, ctrl):
        self.arrays, scalars = design_arrays(ctrl)
        self.data = _NmpcData(*[self.arrays[k].ctypes.data for k in _KERNEL_ARRAYS + _STEP_ARRAYS],
                              *[scalars[k] for k in _SCALARS])
        self.pointer = ctypes.addressof(self.data)


def sizes(ctrl) -> dict[str, int]:
    """The compile-time sizes of the kernels for NMPCController `ctrl` (nmpc_kernels.h)."""
    m, s = ctrl.model, ctrl.settings
    rom, layout = m.design, m.design.layout
    return dict(NZ=m.n_z, NU=m.n_u, NPZT=m.n_pzt, NQ=m.n_q, NMEAS=m.n_pzt + 6, NXR=layout.size, ND=rom.n_d,
                NP=rom.core.p.size, NPRED=s.prediction_horizon, NCTRL=s.control_horizon, NQP=ctrl.n_x,
                X_QUATERNION=layout.quaternion.start, X_WHEEL_MOMENTUM=layout.wheel_momentum.start)


def sizes_header(values: dict[str, int]) -> str:
    """nmpc_sizes.h for the sizes `values`."""
    lines = ["/* Generated by flexsat (controllers/nmpc_native.py): the sizes of the NMPC kernels. */",
             "#ifndef FLEXSAT_NMPC_SIZES_H", "#define FLEXSAT_NMPC_SIZES_H"]
    lines += [f"#define {k} {int(v)}" for k, v in values.items()]
    return "\n".join(lines + ["#endif", ""])


def _declare(lib: ctypes.CDLL, signatures: dict) -> ctypes.CDLL:
    for name, (restype, args) in signatures.items():
        getattr(lib, name).restype = restype
        getattr(lib, name).argtypes = args
    return lib


_KERNEL_SIGNATURES = {
    "nmpc_linearize": (ctypes.c_int, [_P] * 6),
    "nmpc_zero_order_hold": (ctypes.c_int, [_P, _P, _P, ctypes.c_int, ctypes.c_double, _P, _P]),
    "nmpc_kalman_update": (ctypes.c_int, [_P] * 7),
    "nmpc_rom_work": (ctypes.c_int, [_P, _P]),
    "nmpc_condense": (None, [_P, _P, _P, _P, ctypes.c_int, _P, _P, _P]),
    "nmpc_kalman_predict": (None, [_P] * 7),
    "nmpc_work_bytes": (ctypes.c_long, []),
    "nmpc_kkt_residual": (ctypes.c_double, [_P] * 5),
    "nmpc_work_set": (None, [_P, _P, _P]),
}
_STEP_SIGNATURES = {
    "nmpc_step_work_bytes": (ctypes.c_long, []),
    "nmpc_daqp_workspace_bytes": (ctypes.c_long, []),
    "nmpc_state_bytes": (ctypes.c_long, []),
    "nmpc_step_init": (ctypes.c_int, [_P] * 5),
    "nmpc_step_free": (None, [_P]),
    "nmpc_state_reset": (None, [_P, _P]),
    "nmpc_step": (ctypes.c_int, [_P, _P, _P, _P, _P, ctypes.c_double, _P]),
}


def _library(dims, size_items: tuple, step: bool) -> ctypes.CDLL | None:
    """The loaded library for these sizes, with the controller step and DAQP if `step` (else the kernels alone),
    its functions declared; None (warned) where it cannot be built (core/casadi_c.load_native: a failure is not
    remembered, so a later controller tries again)."""
    generated = _generated(dims, size_items)
    if step:
        from flexsat.core.daqp_source import daqp_sources

        lib = load_native(STEP_SOURCES, WHAT, FALLBACK, generated | daqp_sources())
        return None if lib is None else _declare(_declare(lib, _KERNEL_SIGNATURES), _STEP_SIGNATURES)
    lib = load_native(KERNEL_SOURCES, WHAT, FALLBACK, generated)
    return None if lib is None else _declare(lib, _KERNEL_SIGNATURES)


@functools.lru_cache(maxsize=None)
def _generated(dims, size_items: tuple) -> dict[str, str]:
    """The generated sources of the kernels for these sizes: nmpc_sizes.h and the ROM's linearisation in C."""
    from flexsat.plant.rom_core import generate_source

    return {"nmpc_sizes.h": sizes_header(dict(size_items)), "rom_core.c": generate_source(dims, ("rom_linearize",))}


def _rom_work(lib: ctypes.CDLL) -> tuple[np.ndarray, np.ndarray]:
    """rom_linearize's work arrays (iw, w), zeroed."""
    n_iw, n_w = ctypes.c_longlong(), ctypes.c_longlong()
    if lib.nmpc_rom_work(ctypes.addressof(n_iw), ctypes.addressof(n_w)) != 0:
        raise CoreBuildError("rom_linearize needs more arguments than the NMPC kernels hold")
    return np.zeros(n_iw.value + 1, dtype=np.int64), np.zeros(n_w.value + 1)


def _bytes(n: int) -> np.ndarray:
    """n bytes of zeroed, 8-byte aligned memory."""
    return np.zeros(-(-n // 8))


def load(ctrl, step: bool) -> tuple["CompiledStep | None", "CompiledKernels | None"]:
    """The compiled sample (if `step`) and kernels for NMPCController `ctrl`, each None where it does not apply or
    cannot be built (module docstring; one warning says why)."""
    from flexsat.core.daqp_source import DaqpSourceUnavailable

    if not _applies(ctrl):
        return None, None
    key = (ctrl.model.design.dims, tuple(sizes(ctrl).items()))
    if step:
        try:
            lib = _library(*key, step=True)
        except DaqpSourceUnavailable as exc:
            warnings.warn(f"the NMPC's sample runs in Python with the daqp package's QP (slower): {exc}",
                          RuntimeWarning, stacklevel=3)
        else:
            if lib is None:                 # no compiler, or the C did not build: the kernels would not either
                return None, None
            native = CompiledStep(lib, ctrl)
            return native, native.kernels
    lib = _library(*key, step=False)
    return None, (None if lib is None else CompiledKernels(lib, ctrl))


def _applies(ctrl) -> bool:
    """Whether the C applies to `ctrl`: its design model is the coupled ROM, whose equations the C linearises."""
    from flexsat.plant.rom import CoupledROM

    return isinstance(ctrl.model.design, CoupledROM)


def _fortran(a) -> np.ndarray:
    return np.asfortranarray(a, dtype=float)


class CompiledKernels:
    """The kernels of nmpc_kernels.c bound to one NMPCController's design (module docstring)."""

    def __init__(self, lib: ctypes.CDLL, ctrl, design: _Design | None = None):
        m = ctrl.model
        self._lib, self.model = lib, m
        self.n_z, self.n_u, self.n_qp = m.n_z, m.n_u, ctrl.n_x
        self._design = design or _Design(ctrl)
        self._data_p = self._design.pointer
        self._iw, self._w = _rom_work(lib)
        self._work = _bytes(lib.nmpc_work_bytes())                        # NmpcWork
        self._wk = self._work.ctypes.data
        lib.nmpc_work_set(self._wk, self._iw.ctypes.data, self._w.ctypes.data)
        self._noise_seen = (None, None)
        self._bounds = (None, None, None, None)

    def discrete(self, z, h_w, dt: float) -> DiscreteModel:
        """ControlModel.discrete: the ZOH over dt [s] of the linearisation at the scaled state z."""
        n, nb = self.n_z, self.n_u + 1
        z = np.array(z, dtype=float)
        h_w = np.array(h_w, dtype=float)
        A, BC = np.empty((n, n), order="F"), np.empty((n, nb), order="F")
        if self._lib.nmpc_linearize(self._wk, self._data_p, z.ctypes.data, h_w.ctypes.data, A.ctypes.data,
                                    BC.ctypes.data) != 0:
            raise FloatingPointError("NMPC: the linearisation at the estimate is not finite")
        Ad, BCd = np.empty((n, n), order="F"), np.empty((n, nb), order="F")
        if self._lib.nmpc_zero_order_hold(self._wk, A.ctypes.data, BC.ctypes.data, nb, dt, Ad.ctypes.data,
                                          BCd.ctypes.data) != 0:
            raise FloatingPointError("NMPC: the zero-order hold of the linearisation is not finite")
        return DiscreteModel(Ad, BCd[:, :-1], BCd[:, -1], z, h_w, dt, (A, BC[:, :-1], BC[:, -1]))

    def _held(self, dm: DiscreteModel) -> tuple[np.ndarray, np.ndarray]:
        """Ad and [Bd cd] of dm as column-major arrays (those of `discrete` as they are, others copied)."""
        base = dm.Bd.base
        if base is not None and base is dm.cd.base and base.flags.f_contiguous and base.shape == (self.n_z,
                                                                                                 self.n_u + 1):
            return _fortran(dm.Ad), base
        BCd = np.empty((self.n_z, self.n_u + 1), order="F")
        BCd[:, :-1], BCd[:, -1] = dm.Bd, dm.cd
        return _fortran(dm.Ad), BCd

    def _noise(self, Q) -> np.ndarray:
        """Q as a column-major array (kept for the Q object last seen: the estimator holds one per step length)."""
        if Q is not self._noise_seen[0]:
            self._noise_seen = (Q, _fortran(Q))
        return self._noise_seen[1]

    def condense(self, dm: DiscreteModel, terminal_cost: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """NMPCController.condense for `dm` held over the horizon: (H, F, g0)."""
        Ad, BCd = self._held(dm)
        H = np.empty((self.n_qp, self.n_qp), order="F")
        F = np.empty((self.n_qp, self.n_z), order="F")
        g0 = np.empty(self.n_qp)
        self._lib.nmpc_condense(self._wk, self._data_p, Ad.ctypes.data, BCd.ctypes.data, int(terminal_cost),
                                H.ctypes.data, F.ctypes.data, g0.ctypes.data)
        return H.T, F, g0           # H is exactly symmetric (nmpc_condense): its transpose, C-contiguous for DAQP

    def kkt_residual(self, H, f, x, lb, ub) -> float:
        """controllers/qp.py kkt_residual for the controller's QP (H symmetric, NQP variables; float64 arrays, H
        contiguous in either order, the others contiguous); not finite for a non-finite x."""
        if lb is not self._bounds[0] or ub is not self._bounds[1]:
            self._bounds = (lb, ub, np.ascontiguousarray(lb, dtype=float), np.ascontiguousarray(ub, dtype=float))
        return self._lib.nmpc_kkt_residual(H.ctypes.data, f.ctypes.data, x.ctypes.data, self._bounds[2].ctypes.data,
                                           self._bounds[3].ctypes.data)

    def kalman_update(self, y, R_diag, u_held, z, P) -> tuple[np.ndarray, np.ndarray]:
        """KalmanEstimator.update on the measurement ports y: the new (z, P), fresh arrays."""
        y = np.ascontiguousarray(y, dtype=float)
        R_diag = np.ascontiguousarray(R_diag, dtype=float)
        u_held = np.ascontiguousarray(u_held, dtype=float)
        z, P = np.array(z, dtype=float), np.array(P, dtype=float, order="F")
        if self._lib.nmpc_kalman_update(self._wk, self._data_p, y.ctypes.data, R_diag.ctypes.data, u_held.ctypes.data,
                                        z.ctypes.data, P.ctypes.data) != 0:
            raise np.linalg.LinAlgError("KalmanEstimator.update: singular innovation covariance")
        return z, P

    def kalman_predict(self, dm: DiscreteModel, Q, u_held, z, P) -> tuple[np.ndarray, np.ndarray]:
        """KalmanEstimator.predict with the model dm: the new (z, P), fresh arrays."""
        Ad, BCd = self._held(dm)
        Q = self._noise(Q)
        u_held = np.ascontiguousarray(u_held, dtype=float)
        z, P = np.array(z, dtype=float), np.array(P, dtype=float, order="F")
        self._lib.nmpc_kalman_predict(self._wk, Ad.ctypes.data, BCd.ctypes.data, Q.ctypes.data, u_held.ctypes.data,
                                      z.ctypes.data, P.ctypes.data)
        return z, P


def _state_struct(nz: int, nu: int, nqp: int) -> type[ctypes.Structure]:
    """NmpcState of nmpc_step.h for these sizes (nmpc_sizes.h NZ, NU, NQP)."""
    d, i, nb = ctypes.c_double, ctypes.c_int, nu + 1
    fields = [("z", d * nz), ("P", d * (nz * nz)), ("h_w", d * 3), ("u_held", d * nu), ("command", d * nu),
              ("plan", d * nqp), ("multipliers", d * nqp), ("has_plan", i), ("has_multipliers", i), ("shifted", i),
              ("has_model", i), ("point", d * nz), ("point_h_w", d * 3), ("Ac", d * (nz * nz)), ("BCc", d * (nz * nb)),
              ("Ad", d * (nz * nz)), ("BCd", d * (nz * nb)), ("H", d * (nqp * nqp)), ("F", d * (nqp * nz)),
              ("g0", d * nqp), ("stats", i * N_STATS), ("max_kkt_residual", d)]
    return type("NmpcState", (ctypes.Structure,), {"_fields_": fields})


def _options_struct(n_meas: int) -> type[ctypes.Structure]:
    """NmpcOptions of nmpc_step.h for NMEAS = n_meas."""
    return type("NmpcOptions", (ctypes.Structure,), {"_fields_": [
        ("relinearize_tol", ctypes.c_double), ("noise_var", ctypes.c_double * n_meas),
        ("terminal_cost", ctypes.c_int), ("iteration_limit", ctypes.c_int)]})


class _NmpcStepInfo(ctypes.Structure):
    _fields_ = [("qp_failed", ctypes.c_int), ("exitflag", ctypes.c_int), ("residual", ctypes.c_double),
                ("fallback_linear_feedback", ctypes.c_int)]


_FAILURES = {  # nmpc_step.h NmpcStatus -> (exception, message)
    1: (np.linalg.LinAlgError, "the Kalman update's innovation covariance is singular (are all sensor noise "
                               "standard deviations zero?)"),
    2: (FloatingPointError, "the Kalman estimate became non-finite (measurements far out of range?)"),
    3: (FloatingPointError, "the linearisation at the estimate, or its hold over the step, is not finite"),
    4: (FloatingPointError, "a command is not finite"),
}


def _free_step(lib: ctypes.CDLL, work: np.ndarray, daqp: np.ndarray) -> None:
    lib.nmpc_step_free(work.ctypes.data)


class CompiledStep:
    """The whole NMPC sample of nmpc_step.c bound to one NMPCController's design (module docstring).

    The controller's state is the C struct `state` (NmpcState): `get_state` copies its bytes, `set_state` writes
    them back, so a restored controller replays its commands bit for bit (DAQP's workspace outside the state
    holds only a factorisation of H, which the step rewrites whenever the state's H differs)."""

    def __init__(self, lib: ctypes.CDLL, ctrl):
        m = ctrl.model
        self._lib = lib
        self._design = _Design(ctrl)
        self.kernels = CompiledKernels(lib, ctrl, self._design)
        self._state_type = _state_struct(m.n_z, m.n_u, ctrl.n_x)
        if ctypes.sizeof(self._state_type) != lib.nmpc_state_bytes():
            raise CoreBuildError("controllers/nmpc_native.py's NmpcState does not match nmpc_step.h's")
        self.state = self._state_type()
        self._state_p = ctypes.addressof(self.state)
        self.options = _options_struct(m.n_pzt + 6)()
        est = ctrl.estimator
        self.options.noise_var[:] = list(est._R_diag)
        self.options.terminal_cost = int(ctrl.settings.terminal_cost)
        self.options.iteration_limit = int(ctrl.settings.qp_iteration_limit)
        self.options.relinearize_tol = float(ctrl.settings.relinearize_tol)
        self._options_p = ctypes.addressof(self.options)
        self.info = _NmpcStepInfo()
        self._info_p = ctypes.addressof(self.info)
        self._iw, self._w = _rom_work(lib)
        self._work = _bytes(lib.nmpc_step_work_bytes())
        self._daqp = _bytes(lib.nmpc_daqp_workspace_bytes())
        self._wk = self._work.ctypes.data
        # DAQP's own arrays are released with the controller (nmpc_step_free), even if nmpc_step_init fails; the
        # finaliser holds the work memory until then.
        weakref.finalize(self, _free_step, lib, self._work, self._daqp)
        if lib.nmpc_step_init(self._wk, self._daqp.ctypes.data, self._iw.ctypes.data, self._w.ctypes.data,
                              self._design.pointer) != 0:
            raise CoreBuildError("the NMPC step could not set up DAQP or its process noise (nmpc_step_init)")
        self._command = np.ctypeslib.as_array(self.state.command)
        self._z = np.ctypeslib.as_array(self.state.z)
        self._y = np.empty(m.n_pzt + 7)
        self._step = lib.nmpc_step
        self.reset()

    def reset(self) -> None:
        self._lib.nmpc_state_reset(self._state_p, self._design.pointer)

    def step(self, y, h: float) -> np.ndarray:
        """One sample on the measurement ports y sampled at t, the command held over h [s]: the command (a fresh
        array); raises on the failures that stop the controller (nmpc_step.h NmpcStatus)."""
        self._y[:] = y
        status = self._step(self._wk, self._design.pointer, self._options_p, self._state_p, self._y.ctypes.data, h,
                            self._info_p)
        if status:
            exc, text = _FAILURES[status]
            raise exc(f"NMPC: {text}")
        return self._command.copy()

    @property
    def estimate(self) -> np.ndarray:
        """The posterior estimate z of the last sample (scaled), a copy."""
        return self._z.copy()

    def counters(self) -> tuple[list[int], float]:
        """The counters in the order of controllers/nmpc.py _COUNTERS, and the largest KKT residual."""
        return list(self.state.stats), self.state.max_kkt_residual

    def continue_from(self, estimator_state: dict, command: np.ndarray) -> None:
        """NMPCController.continue_from on the C state: the filter's z, P, h_w, u_held and the command written
        into NmpcState; no linearisation, plan or warm start."""
        st = self.state
        for name in ("z", "P", "h_w", "u_held"):
            np.ctypeslib.as_array(getattr(st, name))[:] = np.ravel(estimator_state[name])
        self._command[:] = command
        st.has_model = st.has_plan = st.has_multipliers = st.shifted = 0

    def get_state(self) -> bytes:
        return ctypes.string_at(self._state_p, ctypes.sizeof(self.state))

    def set_state(self, state: bytes) -> None:
        if len(state) != ctypes.sizeof(self.state):
            raise ValueError(f"NMPC state of {len(state)} bytes; this controller's is {ctypes.sizeof(self.state)}")
        ctypes.memmove(self._state_p, state, len(state))
