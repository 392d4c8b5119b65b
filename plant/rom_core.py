"""The ROM's equations (plant/rom_equations.py) as C, compiled once per model size and called from Python.

    generate_source(dims) -> str      the C of ROMEquations(dims).functions() (CasADi code generation)
    RomCore(dims, p)                  dynamics / linearize / step / outputs / mass_matrix with the data p bound:
                                      through the compiled C when gcc is available, else CasADi's evaluator

The C depends only on the model's dimensions (the data are an input), so it is compiled once per size by
core/casadi_c.py (cached by the SHA-256 of the source, ~/.cache/flexsat/compiled) and called through ctypes.
The same source is what the C FMU compiles (fmus/c/), so the Python ROM, the Python FMU and the C FMU run one
implementation of the equations.

The dense products z += X y of the ETDRK4 step (seven 28 x 28 operators, 13 products per step at 6 modes) are
the bulk of a step's work. CasADi emits them row by row, z_j += X_jk y_k over k: a strided walk through the
column-major X with every addition waiting for the one before (about 0.7 ns per multiply-add here). The
generated source replaces that loop (`_column_products`) by one that walks X by columns, four at a time:
z_j = (((z_j + X_jk y_k) + X_j,k+1 y_k+1) + ...), contiguous and independent over j, and the source is compiled at
-O3 by gcc (a pragma, as controllers/dense_linalg.c: the column updates vectorise). Every z_j is still summed in the
order k = 0, 1, ..., each element gets the same operations (C99 mode: no contraction into fused multiply-adds),
so the results are bit-identical; C rom_step went from 9.5 to 4.5 us (a C loop over the step, load about 2).
"""
from __future__ import annotations

import functools
import shutil
import warnings
from pathlib import Path

import numpy as np

from flexsat.core.casadi_c import (CoreBuildError, EvaluatedFunction, NativeFunction, c_source, compile_source,
                                load_library)

from .rom_equations import Dimensions, ROMEquations


@functools.lru_cache(maxsize=None)
def equations(dims: Dimensions) -> ROMEquations:
    return ROMEquations(dims)


@functools.lru_cache(maxsize=None)
def generate_source(dims: Dimensions, names: tuple[str, ...] | None = None) -> str:
    """Self-contained C (needs only math.h and string.h) of the functions `names` of ROMEquations(dims)
    (default: all)."""
    return _column_products(c_source([f for f in equations(dims).functions() if names is None or f.name() in names]))


_ROW_PRODUCT = """    for (i=0; i<ncol_y; ++i) {
      for (j=0; j<nrow_x; ++j) {
        for (k=0; k<ncol_x; ++k) {
          z[j + i*nrow_x] += x[j + k*nrow_x] * y[k + i*ncol_x];
        }
      }
    }"""

_COLUMN_PRODUCT = """    for (i=0; i<ncol_y; ++i) {
      casadi_real* zi = z + i*nrow_x;
      const casadi_real* yi = y + i*ncol_x;
      const casadi_int rest = ncol_x % 4;
      for (k=0; k<rest; ++k) {
        const casadi_real yk = yi[k];
        for (j=0; j<nrow_x; ++j) zi[j] += x[j + k*nrow_x]*yk;
      }
      for (k=rest; k<ncol_x; k+=4) {
        const casadi_real *x0 = x + k*nrow_x, *x1 = x0 + nrow_x, *x2 = x1 + nrow_x, *x3 = x2 + nrow_x;
        const casadi_real y0 = yi[k], y1 = yi[k+1], y2 = yi[k+2], y3 = yi[k+3];
        for (j=0; j<nrow_x; ++j) zi[j] = (((zi[j] + x0[j]*y0) + x1[j]*y1) + x2[j]*y2) + x3[j]*y3;
      }
    }"""


_OPTIMIZE = """#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC optimize("O3")     /* vectorises the column updates of casadi_mtimes_dense (the same result) */
#endif
"""


def _column_products(source: str) -> str:
    """`source` with casadi_mtimes_dense's untransposed loop walking X by columns and gcc's -O3 (module doc);
    unchanged if CasADi emits another loop (tests/test_rom_core.py checks that the pinned CasADi's loop is
    replaced)."""
    if _ROW_PRODUCT not in source:
        return source
    return _OPTIMIZE + source.replace(_ROW_PRODUCT, _COLUMN_PRODUCT)


def compiled_library(dims: Dimensions, name: str) -> Path | None:
    """Path of the compiled function `name` for `dims` (compiled on first use); None without gcc (warns)."""
    return compile_source(generate_source(dims, (name,)), "the ROM")


class RomCore:
    """The ROM's functions for dimensions `dims` with the data vector `p` bound (see ROMEquations).

    Each of COMPILED runs on CasADi's evaluator for its first HOT_CALLS calls and is then compiled (its own
    library), unless compiled=False or gcc is missing; compiled=True compiles on the first call. If compiling
    fails (an unwritable cache folder, a broken compiler) the core warns and stays on the evaluator. One-off
    evaluations (the mass matrix for energies and frequencies, the linear part at rest) never compile.
    """

    COMPILED = ("rom_step", "rom_dynamics", "rom_outputs", "rom_linearize")
    HOT_CALLS = 50
    _DATA_INPUT = {"rom_mass_matrix": 1, "rom_outputs": 2}

    def __init__(self, dims: Dimensions, p: np.ndarray, compiled: bool | None = None):
        self.dims = dims
        self.p = np.ascontiguousarray(p, dtype=float)
        self._compiled = compiled
        if compiled and shutil.which("gcc") is None:
            raise CoreBuildError("a compiled ROM core was requested but gcc is not available")
        self._fns: dict[str, NativeFunction | EvaluatedFunction] = {}
        self._evaluated: dict[str, EvaluatedFunction] = {}
        self._calls: dict[str, int] = {}
        self._ops = None

    @property
    def compiled(self) -> bool:
        """Whether the hot functions run compiled (False without gcc or with compiled=False)."""
        return self._compiled is not False and shutil.which("gcc") is not None

    def _function(self, name: str, evaluated: bool = False):
        if name in self._fns and not evaluated:
            return self._fns[name]
        calls = self._calls[name] = self._calls.get(name, 0) + 1
        warm = self._compiled is True or calls > self.HOT_CALLS
        if evaluated or name not in self.COMPILED or not self.compiled or not warm:
            if name not in self._evaluated:
                f = EvaluatedFunction(getattr(equations(self.dims), name.removeprefix("rom_")))
                self._bind(name, f)
                self._evaluated[name] = f
            return self._evaluated[name]
        try:
            path = compiled_library(self.dims, name)
        except (OSError, CoreBuildError) as exc:       # e.g. a cache folder that cannot be written
            warnings.warn(f"the ROM core cannot be compiled ({exc}); it stays on CasADi's evaluator",
                          RuntimeWarning, stacklevel=3)
            self._compiled = False
            return self._function(name, evaluated=True)
        if path is None:
            self._compiled = False
            return self._function(name, evaluated=True)
        fn = NativeFunction(load_library(str(path)), getattr(equations(self.dims), name.removeprefix("rom_")))
        self._bind(name, fn)
        self._fns[name] = fn
        return fn

    def _bind(self, name: str, fn) -> None:
        fn.bind(self._DATA_INPUT.get(name, 3), self.p)
        if name == "rom_step" and self._ops is not None:
            fn.bind(4, self._ops)

    def dynamics(self, x, u, d) -> np.ndarray:
        return _squeeze(self._function("rom_dynamics")(x, u, d)[0])

    def linearize(self, x, u, d, evaluated: bool = False):
        """(f, A, B, E); evaluated=True uses CasADi's evaluator (a one-off call: no compilation)."""
        f, A, B, E = self._function("rom_linearize", evaluated)(x, u, d)
        return _squeeze(f), A, B, E

    def mass_matrix(self, eta) -> np.ndarray:
        return self._function("rom_mass_matrix")(eta)[0]

    def outputs(self, x, v_held) -> np.ndarray:
        return _squeeze(self._function("rom_outputs")(x, v_held)[0])

    def set_step_operators(self, stacked: np.ndarray) -> None:
        """Bind the ETDRK4 operators (ETDRK4Operators.stacked) used by `step`."""
        self._ops = np.asfortranarray(stacked)
        for store in (self._fns, self._evaluated):
            if "rom_step" in store:
                store["rom_step"].bind(4, self._ops)

    def step(self, x, u, d) -> np.ndarray:
        """One ETDRK4 step with the operators of `set_step_operators`."""
        if self._ops is None:
            raise RuntimeError("RomCore.step: no ETDRK4 operators bound (set_step_operators)")
        return _squeeze(self._function("rom_step")(x, u, d)[0])


def _squeeze(a: np.ndarray) -> np.ndarray:
    return a.ravel() if a.ndim == 2 and a.shape[1] == 1 else a
