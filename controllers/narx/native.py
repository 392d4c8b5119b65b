"""The NARX inverse (inverse.py) in compiled C: narx_network.c and box_lsq.c, the same files the C FMU compiles
(fmus/c/narx_controller.c), so that the Python controller and the C FMU run one implementation.

    CompiledInverse.load() -> CompiledInverse | None    None (with a warning naming the reason) without gcc or
                                                        where the library cannot be built; inverse.py then runs
                                                        its numpy rollout and SciPy's lsq_linear
    CompiledInverse(...).command(y_lags, s_past, prev) -> S(t) [V]

The library is compiled once into the cache of core/casadi_c.py (~/.cache/flexsat/compiled), keyed by the
sources, and called through ctypes; the network's weights are read from the torch module at every call, so an
adapted network (output_rls.py, nnd.py, family.py) is the one inverted. A controller step costs about 1/20 of
the one with the numpy rollouts and SciPy's BVLS (bench/narx_inverse.py, docs/narx.md).
"""
from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np
import torch

from flexsat.core.casadi_c import load_native

HERE = Path(__file__).resolve().parent
NETWORK_SOURCES = tuple(HERE / name for name in ("box_lsq.c", "box_lsq.h", "narx_network.c", "narx_network.h"))
FALLBACK = "numpy and SciPy's lsq_linear (slower)"
_POINTER = ctypes.c_void_p


def _library() -> ctypes.CDLL | None:
    """The loaded library with its functions declared, or None (warned) where it cannot be built
    (core/casadi_c.load_native: a failure is not remembered)."""
    lib = load_native(NETWORK_SOURCES, "the NARX inverse", FALLBACK)
    if lib is not None:
        lib.narx_inverse_command.restype = ctypes.c_int
        lib.narx_inverse_command.argtypes = [_POINTER] * 7 + [ctypes.c_double, ctypes.c_double] + [_POINTER] * 3
        lib.narx_scratch_doubles_for.restype = ctypes.c_ulong
        lib.narx_scratch_doubles_for.argtypes = [_POINTER]
    return lib


class CompiledInverse:
    """narx_inverse_command of narx_network.c for one NARX model (its shapes fixed, its weights read per call)."""

    def __init__(self, lib: ctypes.CDLL, model, v_min, v_max):
        c = model.config
        self._lib, self._model = lib, model
        self._shape = np.array([model.n_y, model.n_s, c.output_lags, c.input_lags, c.hidden,
                                int(c.activation == "tanh"), 0, 0, 0], dtype=np.intc)
        n = model.norm
        self._norm = [np.ascontiguousarray(v, dtype=float) for v in (n.y_mean, n.y_std, n.s_mean, n.s_std)]
        self._lo, self._hi = (np.ascontiguousarray(v, dtype=float) for v in (v_min, v_max))
        self._iscratch = np.zeros(3 * model.n_s, dtype=np.intc)
        self._S = np.zeros(model.n_s)
        self._empty = np.zeros(1)
        self._network = (_POINTER * 8)(*[v.ctypes.data for v in self._norm], *[None] * 4)
        self._scratch, self._scratch_horizon = np.zeros(0), -1

    @classmethod
    def load(cls, model, v_min, v_max) -> "CompiledInverse | None":
        lib = _library()
        return None if lib is None else cls(lib, model, v_min, v_max)

    def command(self, y_lags, s_past, prev, horizon: int, iterations: int, backtracks: int, effort_weight: float,
                move_weight: float) -> np.ndarray:
        """S(t) [V] (inverse.py NARXInverse.command): y_lags (dy, n_y) and s_past (ds - 1, n_s) newest first,
        prev = S(t-1) [V]."""
        shape = self._shape
        shape[6:] = horizon, iterations, backtracks
        if horizon != self._scratch_horizon:
            self._scratch = np.zeros(self._lib.narx_scratch_doubles_for(shape.ctypes.data))
            self._scratch_horizon = horizon
        net = self._model.net
        keep = []                       # the weights as the C reads them, alive for the call
        for k, tensor in enumerate((net.hidden.weight, net.hidden.bias, net.out.weight, net.out.bias)):
            if tensor.dtype != torch.float64 or not tensor.is_contiguous():
                tensor = tensor.detach().to(torch.float64).contiguous()
                keep.append(tensor)
            self._network[4 + k] = tensor.data_ptr()
        y_lags = np.ascontiguousarray(y_lags, dtype=float)
        s_past = np.ascontiguousarray(s_past, dtype=float)
        prev = np.ascontiguousarray(prev, dtype=float)
        ok = self._lib.narx_inverse_command(shape.ctypes.data, self._network, y_lags.ctypes.data,
                                            (s_past if s_past.size else self._empty).ctypes.data, prev.ctypes.data,
                                            self._lo.ctypes.data, self._hi.ctypes.data, effort_weight, move_weight,
                                            self._scratch.ctypes.data, self._iscratch.ctypes.data,
                                            self._S.ctypes.data)
        if not ok:
            raise np.linalg.LinAlgError("NARX inverse: a least-squares subproblem is rank deficient (set "
                                        "effort_weight > 0)")
        return self._S.copy()
