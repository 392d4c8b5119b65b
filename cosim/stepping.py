"""The master's stepping loop in C (cosim/stepping.c) for chunks of communication steps.

    CompiledLoop.for_master(master) -> CompiledLoop | None     None where the Python loop must run
    loop.run(h, m) -> (done, stop)      m steps from loop.times[0] (times[1..m] and sources[:m] filled by the
                                        master), rows in loop.rows[:done]

Where every FMU of a system is a native FMI 2.0 co-simulation FMU, every exchanged and recorded port is Real
and rollback is off, a communication step is nothing but FMI calls and array copies; in Python that costs about
12 us (116 k instructions) per step for two FMUs (bench/master_overhead.py), more than the C ROM plant and the
C PD controller together. cosim/stepping.c does the same calls in the same order on the master's own arrays for
up to CHUNK steps per call (about 6 k instructions a step with the master's share). The master evaluates the
scenario sources at the chunk's communication points before the call, records the chunk's rows after it, and
calls its progress callback (the Ctrl-C check of cosim/interrupt.py) once per chunk. A status worse than
warning or a non-finite output stops the chunk before that step is recorded, and the master raises from the
FMU's status what its Python loop raises (cosim/master.py `_chunk_stop`): the same failures, messages and rows
on disk.

Not used (the Python loop runs) for an FMU built by pythonfmu (its step runs Python code of 100 us and more:
nothing to gain), FMI 3 FMUs, integer, Boolean or Float32 ports, rollback, `Master(compiled=False)`, or where
gcc is missing (the loop is compiled on first use, cached like the ROM core: core/casadi_c.py's compile_source).
"""
from __future__ import annotations

import ctypes
import shutil
from pathlib import Path

import numpy as np

from flexsat.core.casadi_c import CoreBuildError, compile_source, load_library

SOURCE = Path(__file__).with_name("stepping.c")
CHUNK = 256                                     # steps per call: a Ctrl-C waits for at most one chunk
STOP_NONE, STOP_SET, STOP_STEP, STOP_GET, STOP_NOT_FINITE = range(5)


class Unit(ctypes.Structure):
    _fields_ = [("component", ctypes.c_void_p), ("set_real", ctypes.c_void_p), ("do_step", ctypes.c_void_p),
                ("get_real", ctypes.c_void_p), ("in_vr", ctypes.c_void_p), ("n_in", ctypes.c_size_t),
                ("in_", ctypes.c_void_p), ("out_vr", ctypes.c_void_p), ("n_out", ctypes.c_size_t),
                ("out", ctypes.c_void_p), ("n_checked", ctypes.c_size_t), ("gather_dst", ctypes.c_void_p),
                ("gather_src", ctypes.c_void_p), ("n_gather", ctypes.c_size_t)]


class System(ctypes.Structure):
    _fields_ = [("units", ctypes.c_void_p), ("n_units", ctypes.c_size_t), ("out", ctypes.c_void_p),
                ("inp", ctypes.c_void_p), ("jacobi", ctypes.c_int), ("gather_dst", ctypes.c_void_p),
                ("gather_src", ctypes.c_void_p), ("n_gather", ctypes.c_size_t), ("source_idx", ctypes.c_void_p),
                ("n_sources", ctypes.c_size_t), ("rec_out_col", ctypes.c_void_p), ("rec_out_idx", ctypes.c_void_p),
                ("n_rec_out", ctypes.c_size_t), ("rec_in_col", ctypes.c_void_p), ("rec_in_idx", ctypes.c_void_p),
                ("n_rec_in", ctypes.c_size_t), ("row0", ctypes.c_void_p), ("n_cols", ctypes.c_size_t)]


class Stop(ctypes.Structure):
    _fields_ = [("unit", ctypes.c_longlong), ("phase", ctypes.c_int), ("status", ctypes.c_int),
                ("index", ctypes.c_longlong)]


def library():
    """run_steps of the compiled loop, or None without gcc or if it does not compile (the Python loop runs)."""
    if shutil.which("gcc") is None:
        return None
    try:
        path = compile_source(SOURCE.read_text(), "the master's stepping loop")
    except (OSError, CoreBuildError):
        return None
    if path is None:
        return None
    fn = load_library(str(path)).run_steps
    fn.restype = ctypes.c_longlong
    fn.argtypes = [ctypes.POINTER(System), ctypes.c_longlong, ctypes.c_void_p, ctypes.c_double, ctypes.c_void_p,
                   ctypes.c_void_p, ctypes.POINTER(Stop)]
    return fn


def eligible(master) -> bool:
    """Whether the compiled loop can run `master`'s system (module doc)."""
    if master.desc.rollback.enabled or master._row_int.size or master._gather_int_all[0].size:
        return False
    for name, slave in master.slaves.items():
        md = master.system.model_descriptions[name]
        if slave.fmi3 or (md.generationTool or "").lower().startswith("pythonfmu"):
            return False
        if slave._other_in or slave._other_out or slave._int_in or slave._int_out:
            return False
    return True


def _index(values) -> np.ndarray:
    return np.ascontiguousarray(values, dtype=np.int64)


def _address(function) -> int:
    return ctypes.cast(function, ctypes.c_void_p).value


class CompiledLoop:
    """The compiled loop bound to one master's slaves and arrays (use `for_master`)."""

    def __init__(self, master, run_steps):
        self._run_steps = run_steps
        self._keep = []                                       # arrays the C structures point into
        units = (Unit * len(master.sequence))()
        for j, name in enumerate(master.sequence):
            slave = master.slaves[name]
            dst, src = (self._hold(_index(a)) for a in master._gather[name])
            in_sl, out_sl, real = master._in_slice[name], master._out_slice[name], master._real_out[name]
            units[j] = Unit(slave.fmu.component, _address(slave._c_set), _address(slave._c_step),
                            _address(slave._c_get), ctypes.addressof(slave._in_vr) if slave._n_in else None,
                            slave._n_in, master.inp[in_sl.start:].ctypes.data if slave._n_in else None,
                            ctypes.addressof(slave._out_vr) if slave._n_out else None, slave._n_out,
                            master.out[out_sl.start:].ctypes.data if slave._n_out else None,
                            real.stop - real.start, dst.ctypes.data, src.ctypes.data, dst.size)
        self._keep.append(units)
        sources = master._direct_idx if master._direct_sources is not None else master._source_idx
        self.n_sources = len(sources)
        arrays = [self._hold(_index(a)) for a in (*master._gather_all, sources, *master._rec_out, *master._rec_in)]
        g_dst, g_src, s_idx, ro_col, ro_idx, ri_col, ri_idx = arrays
        self.rows = np.zeros((CHUNK, master._row.size))
        self.sources = np.zeros((CHUNK, max(self.n_sources, 1)))
        self.times = np.zeros(CHUNK + 1)
        self._system = System(ctypes.addressof(units), len(units), master.out.ctypes.data, master.inp.ctypes.data,
                              int(master.desc.order != "gauss-seidel"), g_dst.ctypes.data, g_src.ctypes.data,
                              g_dst.size, s_idx.ctypes.data, self.n_sources, ro_col.ctypes.data, ro_idx.ctypes.data,
                              ro_col.size, ri_col.ctypes.data, ri_idx.ctypes.data, ri_col.size,
                              master._row.ctypes.data, master._row.size)
        self._stop = Stop()
        self._pointers = (ctypes.byref(self._system), self.times.ctypes.data, self.sources.ctypes.data,
                          self.rows.ctypes.data, ctypes.byref(self._stop))

    def _hold(self, array: np.ndarray) -> np.ndarray:
        self._keep.append(array)
        return array

    @classmethod
    def for_master(cls, master) -> "CompiledLoop | None":
        if not eligible(master):
            return None
        run_steps = library()
        return None if run_steps is None else cls(master, run_steps)

    def run(self, h: float, m: int) -> tuple[int, Stop]:
        """Steps from self.times[0] (times[1..m] filled by the caller, as are sources[:m]); returns the number
        of steps completed and the stop (phase STOP_NONE if all m)."""
        system, times, sources, rows, stop = self._pointers
        done = self._run_steps(system, m, times, h, sources, rows, stop)
        return int(done), self._stop
