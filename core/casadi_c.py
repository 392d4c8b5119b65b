"""CasADi functions as compiled C, called from Python: the generated source, a cached gcc build, a ctypes call.

    c_source(functions) -> str            CasADi's self-contained C of the functions, warning-free under -Wextra
    compile_source(source, what) -> Path  a shared library of the source, compiled once, cached by its SHA-256
    compile_files(files, what, fallback)  the same for hand-written C files (the NARX network, the NMPC kernels)
    callable_function(f, what)            f compiled and loaded (NativeFunction), or on CasADi's evaluator
                                          (EvaluatedFunction) where it cannot be compiled

The ROM's equations (plant/rom_core.py) and the PD law (controllers/pd_law.py) run through these; the C FMUs
(fmus/c/) compile the same generated source. The cache folder is $FLEXSAT_CACHE/compiled, default
~/.cache/flexsat/compiled. Calls go through ctypes with preallocated buffers (about 1 us of overhead).
"""
from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import re
import shutil
import subprocess
import tempfile
import warnings
from pathlib import Path

import casadi as ca
import numpy as np

CASADI_INT = ctypes.c_longlong      # casadi_int in the generated code (CasADi's default: long long int)
CFLAGS = ("-O2", "-fPIC", "-shared", "-std=c99")


class CoreBuildError(RuntimeError):
    """The generated C did not compile; the message has the compiler's output."""


def c_source(functions: list[ca.Function]) -> str:
    """CasADi's self-contained C of `functions` (double, casadi_int = long long), warning-free under -Wextra."""
    gen = ca.CodeGenerator("generated.c", {"casadi_real": "double", "casadi_int": "long long int"})
    for f in functions:
        gen.add(f)
    return _mark_parameters_used(gen.dump())


_DEFINITION = re.compile(r"^((?:static|CASADI_SYMBOL_EXPORT) [\w ]+?\**(\w+)\(([^)]*)\)) \{$", re.M)


def _mark_parameters_used(source: str) -> str:
    """Add `(void)name;` for every parameter of every generated function: CasADi's fixed calling convention
    leaves some unused, and the C FMUs compile with -Wall -Wextra -Werror."""
    def mark(match):
        params = [p.strip() for p in match.group(3).split(",") if p.strip() and p.strip() != "void"]
        names = [re.split(r"[\s*]+", p)[-1] for p in params]
        return match.group(1) + " {" + "".join(f" (void){n};" for n in names)
    return _DEFINITION.sub(mark, source)


def cache_dir() -> Path:
    root = os.environ.get("FLEXSAT_CACHE")
    base = Path(root) if root else Path.home() / ".cache" / "flexsat"
    return base / "compiled"


def compile_source(source: str, what: str) -> Path | None:
    """A shared library of C `source` in cache_dir(), keyed by its SHA-256 (compiled on first use); None without
    gcc (warns that `what` runs on CasADi's evaluator)."""
    digest = hashlib.sha256((source + " ".join(CFLAGS)).encode()).hexdigest()[:20]
    return compile_sources({"generated.c": source}, what, f"casadi_{digest}.so", "CasADi's evaluator (slower)")


def compile_files(files, what: str, fallback: str, generated: dict[str, str] | None = None) -> Path | None:
    """A shared library of the C files `files` (paths: the .c files and the headers they include) and the
    `generated` ones (file name -> text) in cache_dir(), keyed by their names and texts (compiled on first use);
    None without gcc (warns that `what` runs on `fallback`)."""
    texts = {Path(f).name: Path(f).read_text() for f in files} | dict(generated or {})
    digest = hashlib.sha256()
    for name in sorted(texts):
        digest.update(name.encode() + b"\0" + texts[name].encode() + b"\0")
    digest.update(" ".join(CFLAGS).encode())
    return compile_sources(texts, what, f"native_{digest.hexdigest()[:20]}.so", fallback)


def load_native(files, what: str, fallback: str, generated: dict[str, str] | None = None) -> ctypes.CDLL | None:
    """The shared library of `files` and `generated` (compile_files) loaded, or None where it cannot be built:
    without gcc (compile_files warns) or when it does not compile (warns here that `what` runs on `fallback`).
    Nothing about a failure is kept, so a later call tries again (gcc installed meanwhile, a test that hid it
    finished); a library that was built is loaded once (load_library)."""
    try:
        path = compile_files(files, what, fallback, generated)
    except (OSError, CoreBuildError) as exc:
        warnings.warn(f"{what} cannot be compiled ({exc}); it runs on {fallback}", RuntimeWarning, stacklevel=3)
        return None
    return None if path is None else load_library(str(path))


def compile_sources(texts: dict[str, str], what: str, name: str, fallback: str) -> Path | None:
    """cache_dir()/name, compiled from the C files `texts` (file name -> text; every .c file is compiled, the
    headers are found beside them) unless it is there; None without gcc (warns that `what` runs on `fallback`)."""
    target = cache_dir() / name
    if target.is_file():
        return target
    gcc = shutil.which("gcc")
    if gcc is None:
        warnings.warn(f"gcc not found: {what} runs on {fallback}; install gcc for the compiled C", RuntimeWarning,
                      stacklevel=3)
        return None
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
        for file, text in texts.items():
            (Path(tmp) / file).write_text(text)
        c_files = sorted(str(Path(tmp) / file) for file in texts if file.endswith(".c"))
        lib = Path(tmp) / target.name
        done = subprocess.run([gcc, *CFLAGS, f"-I{tmp}", "-o", str(lib), *c_files, "-lm"], capture_output=True,
                              text=True)
        if done.returncode != 0:
            raise CoreBuildError(f"gcc failed on the C of {what}:\n{done.stderr[-4000:]}")
        os.replace(lib, target)          # atomic: concurrent processes see a whole library or none
    return target


class NativeFunction:
    """One generated CasADi function in a loaded library, called with preallocated numpy buffers.

    `bind(k, array)` fixes input k to an array that stays alive (e.g. the model data); the others are copied in
    on each call.
    """

    def __init__(self, lib: ctypes.CDLL, f: ca.Function):
        self.name = f.name()
        self._fn = getattr(lib, self.name)
        self._fn.restype = ctypes.c_int
        sizes = [CASADI_INT() for _ in range(4)]
        getattr(lib, self.name + "_work")(*[ctypes.byref(s) for s in sizes])
        n_arg, n_res, n_iw, n_w = (s.value for s in sizes)
        if not all(f.sparsity_in(k).is_dense() for k in range(f.n_in())):
            raise CoreBuildError(f"{self.name}: sparse inputs are not supported")
        self._inputs = [np.zeros(f.nnz_in(k)) for k in range(f.n_in())]
        self._raw_out = [np.zeros(f.nnz_out(k)) for k in range(f.n_out())]
        # Dense outputs: shape (column-major); sparse ones: the flat column-major positions of the nonzeros.
        self._shapes = [f.size_out(k) for k in range(f.n_out())]
        self._scatter = [None if f.sparsity_out(k).is_dense() else
                         np.array(f.sparsity_out(k).find(), dtype=np.int64) for k in range(f.n_out())]
        self._arg = (ctypes.c_void_p * max(n_arg, 1))()
        self._res = (ctypes.c_void_p * max(n_res, 1))()
        self._iw = np.zeros(max(n_iw, 1), dtype=np.int64)
        self._w = np.zeros(max(n_w, 1))
        self._iw_p = self._iw.ctypes.data_as(ctypes.c_void_p)
        self._w_p = self._w.ctypes.data_as(ctypes.c_void_p)
        self._bound: dict[int, np.ndarray] = {}
        self._free = list(range(len(self._inputs)))
        for k, buf in enumerate(self._inputs):
            self._arg[k] = buf.ctypes.data
        for k, buf in enumerate(self._raw_out):
            self._res[k] = buf.ctypes.data

    def bind(self, k: int, array: np.ndarray) -> None:
        array = np.ascontiguousarray(array, dtype=float).ravel(order="F")
        if array.size != self._inputs[k].size:
            raise ValueError(f"{self.name}: input {k} holds {self._inputs[k].size} values, got {array.size}")
        self._bound[k] = array
        self._arg[k] = array.ctypes.data
        self._free = [j for j in range(len(self._inputs)) if j not in self._bound]

    def __call__(self, *args) -> list[np.ndarray]:
        """Outputs (dense numpy arrays, fresh copies) for the unbound inputs in order (1-D inputs)."""
        for k, value in zip(self._free, args):
            self._inputs[k][:] = value
        if self._fn(self._arg, self._res, self._iw_p, self._w_p, 0) != 0:
            raise FloatingPointError(f"{self.name} failed in its compiled C")
        out = []
        for raw, shape, scatter in zip(self._raw_out, self._shapes, self._scatter):
            if scatter is None:
                full = raw.copy()
            else:
                full = np.zeros(shape[0] * shape[1])
                full[scatter] = raw
            out.append(full.reshape(shape, order="F") if shape[1] > 1 else full)
        return out


class EvaluatedFunction:
    """The same interface on CasADi's evaluator (no compiler needed)."""

    def __init__(self, f: ca.Function):
        self._f = f
        self._bound: dict[int, np.ndarray] = {}

    def bind(self, k: int, array: np.ndarray) -> None:
        self._bound[k] = np.asarray(array, dtype=float)

    def __call__(self, *args) -> list[np.ndarray]:
        free = iter(args)
        full = [self._bound[k] if k in self._bound else next(free) for k in range(self._f.n_in())]
        res = self._f(*full)
        res = res if isinstance(res, tuple) else (res,)
        return [np.asarray(r) for r in res]


@functools.lru_cache(maxsize=None)
def load_library(path: str) -> ctypes.CDLL:
    return ctypes.CDLL(path)


def callable_function(f: ca.Function, what: str) -> NativeFunction | EvaluatedFunction:
    """`f` compiled from its generated C (compile_source) and loaded, or on CasADi's evaluator where it cannot be
    compiled (no gcc, an unwritable cache folder: warns)."""
    try:
        path = compile_source(c_source([f]), what)
    except (OSError, CoreBuildError) as exc:
        warnings.warn(f"{what} cannot be compiled ({exc}); it runs on CasADi's evaluator", RuntimeWarning,
                      stacklevel=2)
        path = None
    return EvaluatedFunction(f) if path is None else NativeFunction(load_library(str(path)), f)
